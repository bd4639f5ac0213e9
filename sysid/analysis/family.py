"""Robustness on the physical family: the exported controller closed on perturbed copies of a robot.

When the logs come from one of the twin's robots (:data:`sysid.sim.ROBOTS`), the cascade is closed
(:meth:`sysid.design.Cascade.close_on`, without its yaw part) on many linearised copies of that
robot: every physical parameter of :class:`~sysid.sim.robot.RobotParams` scaled by its own random
factor in ``[1 - s, 1 + s]``, the gyro low-pass cut-off (its lag) too, and the actuation delay one
or two samples longer than the simulator's.  For each spread ``s`` the fraction of copies whose
closed loop is stable and the worst spectral radius are reported.

The draws are seeded and shared between spreads (common random numbers: the copy ``i`` at spread
``s`` has the factors ``1 + s * e_i`` with the same ``e_i`` in ``[-1, 1]`` for every ``s``, and the
same extra delay), so a larger spread only moves the same copies further from the nominal robot.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import numpy as np

from ..sim.linear import planar_measurement_model
from ..sim.robot import RobotParams, get_robot
from ..sim.sensors import SensorParams

__all__ = ["PHYSICAL_PARAMETERS", "FamilyRobustness", "SpreadResult", "family_robustness", "perturbed_robot"]

# the physical parameters that are scaled (not the duty scale, the encoder or gravity)
PHYSICAL_PARAMETERS = ("m", "R", "Jw", "M", "W", "L", "J_phi", "J_psi", "Jm", "Rm", "Kb", "Kt", "n", "fm", "fw",
                       "V_battery")


def perturbed_robot(params: RobotParams, factors: dict) -> RobotParams:
    """``params`` with each parameter named in ``factors`` multiplied by its factor."""
    return dataclasses.replace(params, **{k: getattr(params, k) * float(f) for k, f in factors.items()})


@dataclass(frozen=True)
class SpreadResult:
    """The family at one spread ``s``.

    Attributes
    ----------
    spread : float
    copies : int
    fraction_stable : float
        Fraction of the copies whose closed loop has every pole inside the unit circle.
    worst_spectral_radius : float
        The largest pole modulus over the copies.
    median_spectral_radius : float
    """

    spread: float
    copies: int
    fraction_stable: float
    worst_spectral_radius: float
    median_spectral_radius: float

    def to_dict(self):
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class FamilyRobustness:
    """:func:`family_robustness`'s result.

    Attributes
    ----------
    robot : str
    nominal_spectral_radius : float
        The controller closed on the unperturbed robot (nominal delay and gyro filter).
    spreads : tuple of SpreadResult
    copies : int
    seed : int
    extra_delay : tuple of int
        The extra actuation delays (samples) drawn from, uniformly.
    delay : int
        The nominal actuation delay, samples.
    """

    robot: str
    nominal_spectral_radius: float
    spreads: tuple
    copies: int
    seed: int
    extra_delay: tuple
    delay: int

    def result(self, spread: float) -> SpreadResult:
        for r in self.spreads:
            if np.isclose(r.spread, spread):
                return r
        raise KeyError(spread)

    @property
    def fraction_stable(self) -> dict:
        return {r.spread: r.fraction_stable for r in self.spreads}

    @property
    def worst_spectral_radius(self) -> dict:
        return {r.spread: r.worst_spectral_radius for r in self.spreads}

    def to_dict(self):
        return {"robot": self.robot, "nominal_spectral_radius": self.nominal_spectral_radius, "copies": self.copies,
                "seed": self.seed, "delay": self.delay, "extra_delay": list(self.extra_delay),
                "parameters": list(PHYSICAL_PARAMETERS) + ["gyro_lowpass_hz"],
                "spreads": [r.to_dict() for r in self.spreads]}

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), **kw)

    def summary(self) -> str:
        extra = "/".join(str(d) for d in self.extra_delay)
        lines = [f"physical family of {self.robot}: {self.copies} copies per spread, every parameter and the gyro "
                 f"lag scaled by U[1-s, 1+s], actuation delay {self.delay}+{extra} samples (seed {self.seed}); "
                 f"nominal spectral radius {self.nominal_spectral_radius:.4f}"]
        for r in self.spreads:
            lines.append(f"  s = {r.spread:g}: {100 * r.fraction_stable:.0f} % stable, worst spectral radius "
                         f"{r.worst_spectral_radius:.4f} (median {r.median_spectral_radius:.4f})")
        return "\n".join(lines)


def _as_params(robot) -> RobotParams:
    return robot if isinstance(robot, RobotParams) else get_robot(robot)


def family_robustness(cascade, robot, *, spreads=(0.2, 0.4), copies: int = 100, seed: int = 0,
                      extra_delay=(1, 2), delay: int = 2,
                      gyro_lowpass_hz: float | None = SensorParams().gyro_lowpass_hz) -> FamilyRobustness:
    """Close ``cascade`` on ``copies`` perturbed copies of ``robot`` for each spread.

    Parameters
    ----------
    cascade : Cascade
        The exported controller (closed without its yaw part, :meth:`~sysid.design.Cascade.close_on`).
    robot : str or RobotParams
        A robot of :data:`sysid.sim.ROBOTS` or a parameter set.
    spreads : sequence of float
        Each parameter of :data:`PHYSICAL_PARAMETERS` and the gyro cut-off are multiplied by a factor
        drawn uniformly in ``[1 - s, 1 + s]``, independently per parameter and per copy (``0 <= s < 1``).
    copies : int
    seed : int
        The draws are deterministic for a seed and shared between spreads.
    extra_delay : sequence of int
        The actuation delay of a copy is ``delay`` plus one of these, drawn uniformly (default one or
        two samples longer; ``(0,)`` keeps the nominal delay).
    delay : int
        The nominal actuation delay, samples (the simulator's 2).
    gyro_lowpass_hz : float or None
        The nominal gyro filter cut-off (the simulator's default; None: no filter, not perturbed).

    Returns
    -------
    FamilyRobustness
    """
    params = _as_params(robot)
    spreads = tuple(float(s) for s in spreads)
    if any(not 0 <= s < 1 for s in spreads):
        raise ValueError(f"spreads must be in [0, 1), got {spreads}")
    copies = int(copies)
    if copies < 1:
        raise ValueError("copies must be at least 1")
    extra_delay = tuple(int(d) for d in extra_delay)
    if not extra_delay or min(extra_delay) < 0:
        raise ValueError("extra_delay must be a non-empty sequence of non-negative integers")
    T0 = cascade.T0
    rng = np.random.default_rng(seed)
    names = PHYSICAL_PARAMETERS + ("gyro_lowpass_hz",)
    e = rng.uniform(-1.0, 1.0, size=(copies, len(names)))
    extra = rng.choice(np.array(extra_delay), size=copies)
    def plant(p, lowpass, d):
        return planar_measurement_model(p, T0=T0, delay=d,
                                        sensors=dataclasses.replace(SensorParams(), gyro_lowpass_hz=lowpass))

    nominal = cascade.close_on(plant(params, gyro_lowpass_hz, delay)).spectral_radius
    results = []
    for s in spreads:
        radii = np.empty(copies)
        for i in range(copies):
            f = 1.0 + s * e[i]
            p = perturbed_robot(params, dict(zip(PHYSICAL_PARAMETERS, f[:-1])))
            wc = None if gyro_lowpass_hz is None else gyro_lowpass_hz * f[-1]
            radii[i] = cascade.close_on(plant(p, wc, delay + int(extra[i]))).spectral_radius
        results.append(SpreadResult(spread=s, copies=copies, fraction_stable=float(np.mean(radii < 1)),
                                    worst_spectral_radius=float(radii.max()),
                                    median_spectral_radius=float(np.median(radii))))
    return FamilyRobustness(robot=params.name, nominal_spectral_radius=float(nominal), spreads=tuple(results),
                            copies=copies, seed=int(seed), extra_delay=extra_delay, delay=int(delay))
