r"""Robustness on the physical family: the exported controller closed on perturbed copies of a robot.

When the logs come from one of the twin's robots (:data:`sysid.sim.ROBOTS`), the cascade is closed
(:meth:`sysid.design.Cascade.close_on`, without its yaw part) on many linearised copies of that
robot: every physical parameter of :class:`~sysid.sim.robot.RobotParams` scaled by its own random
factor in ``[1 - s, 1 + s]``, the gyro low-pass cut-off (its lag) too, and the actuation delay one
or two samples longer than the simulator's.  For each spread ``s`` the fraction of copies whose
closed loop is stable and the worst spectral radius are reported.

The draws are seeded and shared between spreads (common random numbers: the copy ``i`` at spread
``s`` has the factors ``1 + s * e_i`` with the same ``e_i`` in ``[-1, 1]`` for every ``s``, and the
same extra delay), so a larger spread only moves the same copies further from the nominal robot.

Beside it, what mu predicts (with ``robust``, the :func:`~sysid.analysis.robust.robust_stability`
of the identified models and weights): each copy, linearised, is measured in the units of the
identified uncertainty.  For every uncertain forward model ``k`` (``tilt`` ``u -> phi_dot``, the
theta_dot plant ``motor`` ``u -> theta_dot`` or ``wheel`` ``phi_dot -> theta_dot``) the copy's
response ``G_k^c`` is compared with the identified ``G_k``: ``delta_k = G_k^c / G_k - 1``
(multiplicative weights; ``G_k^c - G_k`` additive) and its size ``|delta_k| / |W_k|`` at each
frequency.  The copy's *weight multiple* is the largest size over frequency and models (the copy
lies within that many times the identified uncertainty), and mu *certifies* it when

.. math::  \max_\omega \; \mu(\omega)\, \max_k |\delta_k(\omega)| / |W_k(\omega)| < 1,

the pointwise form of the small-mu theorem (with ``Delta_k = delta_k / W_k``, ``det(I - M tau
Delta) != 0`` on the unit circle for every ``tau`` in [0, 1]).  The theorem needs ``Delta`` stable;
a physical copy moves the robot's unstable pole, which no stable input-multiplicative ``Delta``
does, so the certificate is a prediction, not a proof: ``certified_unstable`` counts the copies it
calls stable that are not.  Certified is a subset of "within the robust margin" only pointwise:
a copy with a weight multiple above ``1 / sup mu`` may still be certified where mu is small.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..sim.linear import planar_measurement_model
from .loop import analysis_loop, ss_response
from .robust import weight_response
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
    fraction_certified : float or None
        Fraction of the copies mu certifies (module docstring); None without ``robust``.
    median_weight_multiple : float or None
        Median over the copies of the weight multiple: within how many times the identified
        uncertainty a copy lies.
    certified_unstable : int or None
        Copies mu certifies that are unstable (the prediction's misses).
    """

    spread: float
    copies: int
    fraction_stable: float
    worst_spectral_radius: float
    median_spectral_radius: float
    fraction_certified: float | None = None
    median_weight_multiple: float | None = None
    certified_unstable: int | None = None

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
    mu : dict or None
        What mu predicts (with ``robust``): ``channels`` (the uncertain forward models compared),
        ``mu_peak`` and ``robust_margin`` of their group, ``nominal_weight_multiple`` and
        ``nominal_certified`` of the unperturbed robot (its difference from the identified models
        in units of the weights).
    """

    robot: str
    nominal_spectral_radius: float
    spreads: tuple
    copies: int
    seed: int
    extra_delay: tuple
    delay: int
    mu: dict | None = None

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
                "spreads": [r.to_dict() for r in self.spreads], "mu": self.mu}

    def to_json(self, **kw) -> str:
        return json.dumps(self.to_dict(), **kw)

    def summary(self) -> str:
        extra = "/".join(str(d) for d in self.extra_delay)
        lines = [f"physical family of {self.robot}: {self.copies} copies per spread, every parameter and the gyro "
                 f"lag scaled by U[1-s, 1+s], actuation delay {self.delay}+{extra} samples (seed {self.seed}); "
                 f"nominal spectral radius {self.nominal_spectral_radius:.4f}"]
        if self.mu is not None:
            m = self.mu
            multiple, margin = m["nominal_weight_multiple"], m["robust_margin"]
            pointwise = (" (frequency by frequency: mu is small where the robot lies farthest)"
                         if m["nominal_certified"] and margin is not None and multiple > margin else "")
            shown = "inf" if margin is None else f"{margin:.3g}"
            lines.append(f"  mu ({', '.join(m['channels'])} uncertain): robust margin {shown}; the "
                         f"nominal robot lies within {multiple:.3g} times the identified uncertainty at its worst "
                         f"frequency, {'certified' if m['nominal_certified'] else 'not certified'} by mu{pointwise}")
        for r in self.spreads:
            line = (f"  s = {r.spread:g}: {100 * r.fraction_stable:.1f} % stable, worst spectral radius "
                    f"{r.worst_spectral_radius:.4f} (median {r.median_spectral_radius:.4f})")
            if r.fraction_certified is not None:
                line += (f"; mu certifies {100 * r.fraction_certified:.1f} % (median copy within "
                         f"{r.median_weight_multiple:.3g} times the uncertainty; {r.certified_unstable} certified "
                         f"copies unstable)")
            lines.append(line)
        return "\n".join(lines)


def _as_params(robot) -> RobotParams:
    return robot if isinstance(robot, RobotParams) else get_robot(robot)


_FORWARD_OUTPUT = {"tilt": 2, "motor": 1}  # the channel's output in the planar model's [theta, theta_dot, phi_dot]


class _MuPrediction:
    """The certificate of the module docstring for copies of the planar model."""

    def __init__(self, robust, loop):
        groups = [g for g in robust.groups if g.name == "forward-backward loop"]
        if not groups:
            raise InputError("the mu prediction needs the forward models' uncertainty (tilt and the theta_dot "
                             f"plant); the robust stability has the channels {', '.join(robust.channels)}")
        g = groups[0]
        self.channels, self.mu_peak, self.robust_margin = g.channels, g.mu_peak, g.robust_margin
        self.omega, self.mu, self.T0 = g.frequencies, g.upper, robust.T0
        blocks = {b.channel: b for b in loop.blocks if b.channel}
        self.nominal, self.W, self.kinds = {}, {}, {}
        for c in g.channels:
            b = blocks[c]
            self.nominal[c] = ss_response(b.A, b.B, b.C, b.D, self.omega, self.T0)[:, 0, 0]
            self.W[c] = np.abs(weight_response(robust.weights[c], self.omega))
            self.kinds[c] = robust.kinds[c]

    def __call__(self, plant):
        """``(weight multiple, certified)`` of the planar model ``plant`` (u -> theta, theta_dot, phi_dot)."""
        G = ss_response(plant.A, plant.B, plant.C, plant.D, self.omega, self.T0)[:, :, 0]
        size = np.zeros(self.omega.size)
        for c in self.channels:
            copy = G[:, 1] / G[:, 2] if c == "wheel" else G[:, _FORWARD_OUTPUT[c]]
            err = copy / self.nominal[c] - 1 if self.kinds[c] == "multiplicative" else copy - self.nominal[c]
            size = np.maximum(size, np.abs(err) / np.maximum(self.W[c], np.finfo(float).tiny))
        return float(size.max()), bool(np.max(self.mu * size) < 1)


def family_robustness(cascade, robot, *, spreads=(0.2, 0.4), copies: int = 100, seed: int = 0,
                      extra_delay=(1, 2), delay: int = 2,
                      gyro_lowpass_hz: float | None = SensorParams().gyro_lowpass_hz,
                      robust=None, loop=None) -> FamilyRobustness:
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
    robust : RobustStability, optional
        The robust stability of the identified models with their weights: adds what mu predicts
        for each copy (module docstring).
    loop : AnalysisLoop, optional
        The loop ``robust`` was computed on (default: :func:`~sysid.analysis.loop.analysis_loop` of
        ``cascade``); its identified models are the nominal of the comparison.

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

    predict = None if robust is None else _MuPrediction(robust, loop if loop is not None else analysis_loop(cascade))
    nominal_plant = plant(params, gyro_lowpass_hz, delay)
    nominal = cascade.close_on(nominal_plant).spectral_radius
    mu = None
    if predict is not None:
        multiple, certified = predict(nominal_plant)
        mu = {"channels": list(predict.channels), "mu_peak": predict.mu_peak,
              "robust_margin": predict.robust_margin if np.isfinite(predict.robust_margin) else None,
              "nominal_weight_multiple": multiple, "nominal_certified": certified}
    results = []
    for s in spreads:
        radii, multiples, certified = np.empty(copies), np.empty(copies), np.zeros(copies, bool)
        for i in range(copies):
            f = 1.0 + s * e[i]
            p = perturbed_robot(params, dict(zip(PHYSICAL_PARAMETERS, f[:-1])))
            wc = None if gyro_lowpass_hz is None else gyro_lowpass_hz * f[-1]
            copy = plant(p, wc, delay + int(extra[i]))
            radii[i] = cascade.close_on(copy).spectral_radius
            if predict is not None:
                multiples[i], certified[i] = predict(copy)
        extra_fields = {} if predict is None else {
            "fraction_certified": float(certified.mean()), "median_weight_multiple": float(np.median(multiples)),
            "certified_unstable": int(np.sum(certified & (radii >= 1)))}
        results.append(SpreadResult(spread=s, copies=copies, fraction_stable=float(np.mean(radii < 1)),
                                    worst_spectral_radius=float(radii.max()),
                                    median_spectral_radius=float(np.median(radii)), **extra_fields))
    return FamilyRobustness(robot=params.name, nominal_spectral_radius=float(nominal), spreads=tuple(results),
                            copies=copies, seed=int(seed), extra_delay=extra_delay, delay=int(delay), mu=mu)
