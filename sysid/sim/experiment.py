"""Closed-loop identification experiments on the nonlinear robot: the DSP loop and the log it writes.

Every DSP period ``T0`` (default 5 ms):

1. the sensors are read (:class:`~sysid.sim.sensors.Sensors`);
2. the stabiliser computes ``u`` and ``u_t``; the identification excitation
   is added to ``u`` (``balance``) or to ``u_t`` (``yaw``);
3. ``u1 = sat(u - u_t)``, ``u2 = sat(u + u_t)`` (saturation at the robot's
   ``duty_limit``) are logged with the measurements and sent to the motors,
   which apply them ``actuator_delay`` periods later (computation and
   serial link to the power amplifier);
4. the nonlinear dynamics are integrated over ``T0`` with ``substeps``
   fixed RK4 steps under zero-order-hold voltages.

The logged row at step ``k`` holds ``u1(k), u2(k)`` and the measurements
read at step ``k``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, check_choice
from ..io.writer import format_header
from ..signals import EXPERIMENTS
from .controller import design_stabilizer
from .excitation import KINDS, excitation
from .link import NO_FAULTS, LinkParams, transmit
from .robot import derivatives, duty_to_voltage, get_robot
from .sensors import SensorParams, Sensors

__all__ = ["ExperimentConfig", "SimulationResult", "RobotFell", "simulate", "rk4_step"]

LOG_COLUMNS = ("seq", "t", "u1", "u2", "theta1_dot", "theta2_dot", "phi_dot", "psi_dot")


class RobotFell(RuntimeError):
    """The robot fell over during a simulation (a failure of the experiment, not bad input)."""


MIN_PERIODS = 2
"""Shortest experiment, in DSP periods (``sysid simulate`` asks for the reader's --min-segment)."""
MAX_SECONDS = 3600.0
"""Longest experiment, seconds: an hour of the DSP loop (measured: about 0.15 MB and 30 ms of
simulation per simulated second at T0 = 5 ms, on top of 200 MB)."""

MAX_SEED = 2**63 - 1
"""Largest seed (numpy's SeedSequence takes any whole number >= 0; the log's name holds it)."""


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that defines a simulated experiment besides the seed.

    Attributes
    ----------
    experiment : {"balance", "yaw"}
    seconds : float
    robot : str
        Name of a parameter set in :data:`sysid.sim.robot.ROBOTS`.
    T0 : float
        DSP period, seconds.
    substeps : int
        RK4 steps per period.
    excitation : {"prbs", "multisine", "none"}
    amplitude : float
        Excitation amplitude, duty.
    band : (float, float)
        Excitation band, fractions of Nyquist.
    actuator_delay : int
        Periods between computing a duty and applying it (default 2: computation and the serial
        link to the power amplifier; the first response of ``phi_dot`` to ``u`` then appears at
        ``q^-3``, the paper's ``nk = 3``).
    sensors : SensorParams
    link : LinkParams
    initial_tilt : float
        Initial body tilt, rad.
    fall_angle : float
        |tilt| beyond which the robot counts as fallen, rad.
    """

    experiment: str = "balance"
    seconds: float = 60.0
    robot: str = "nxtway_gs"
    T0: float = 0.005
    substeps: int = 5
    excitation: str = "prbs"
    amplitude: float = 6.0
    band: tuple = (0.0, 0.25)
    actuator_delay: int = 2
    sensors: SensorParams = field(default_factory=SensorParams)
    link: LinkParams = NO_FAULTS
    initial_tilt: float = 0.0
    fall_angle: float = 0.6

    def __post_init__(self):
        check_choice("experiment", self.experiment, EXPERIMENTS)
        check_choice("excitation", self.excitation, KINDS)
        get_robot(self.robot)
        if not (isinstance(self.T0, (int, float)) and 0 < self.T0 <= 1):
            raise InputError(f"T0 must be a period of seconds in (0, 1], got {self.T0!r}")
        if not MIN_PERIODS * self.T0 <= self.seconds <= MAX_SECONDS:
            raise InputError(f"seconds must be from {MIN_PERIODS * self.T0:g} ({MIN_PERIODS} periods of {self.T0:g} s) "
                             f"to {MAX_SECONDS:g} (an hour of the DSP loop: about 0.75 GB and 2 min of simulation), "
                             f"got {self.seconds:g}")
        if not (isinstance(self.substeps, int) and self.substeps >= 1):
            raise InputError(f"substeps must be a positive integer, got {self.substeps}")
        if self.actuator_delay < 0:
            raise InputError(f"actuator_delay must be >= 0, got {self.actuator_delay}")


@dataclass(frozen=True)
class SimulationResult:
    """A simulated experiment.

    Attributes
    ----------
    config : ExperimentConfig
    seed : int
    t : ndarray (N,)
    states : ndarray (N, 6)
        True state ``[theta, phi, psi, theta_dot, phi_dot, psi_dot]`` at each sampling instant.
    signals : dict of str -> ndarray (N,)
        The logged signals, before the link.
    excitation : ndarray (N,)
    lines : list of str
        Data lines as delivered by the link.
    truth : LinkTruth
    """

    config: ExperimentConfig
    seed: int
    t: np.ndarray
    states: np.ndarray
    signals: dict
    excitation: np.ndarray
    lines: list
    truth: object

    def metadata(self):
        c = self.config
        return {
            "Ts": f"{c.T0:g}",
            "experiment": c.experiment,
            "robot": c.robot,
            "seed": str(self.seed),
            "source": "sysid.sim (nonlinear two-wheeled robot, DSP loop, sensor and link models)",
            "excitation": f"{c.excitation} amplitude {c.amplitude:g} duty, band {tuple(c.band)} of Nyquist",
            "link_faults": "on" if c.link != NO_FAULTS else "off",
        }

    def header_lines(self):
        return format_header(self.metadata(), LOG_COLUMNS)

    def text(self):
        """The whole log file (metadata, header, the link's lines) as text."""
        return "\n".join(self.header_lines() + self.lines) + "\n"

    def write(self, path):
        """Write the log (with the link's faults) in the canonical format."""
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(self.text())
        return path

    def file_line(self, data_index):
        """1-based file line number of data line ``data_index`` (0-based)."""
        return len(self.header_lines()) + 1 + data_index


def rk4_step(robot, x, v_l, v_r, h):
    """One classical Runge-Kutta step of the nonlinear dynamics."""
    k1 = derivatives(robot, x, v_l, v_r)
    x2 = [a + 0.5 * h * b for a, b in zip(x, k1)]
    k2 = derivatives(robot, x2, v_l, v_r)
    x3 = [a + 0.5 * h * b for a, b in zip(x, k2)]
    k3 = derivatives(robot, x3, v_l, v_r)
    x4 = [a + h * b for a, b in zip(x, k3)]
    k4 = derivatives(robot, x4, v_l, v_r)
    return [a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]


def simulate(config=None, *, seed=0, stabilizer=None, controller=None, reference=None):
    """Run a closed-loop identification experiment.

    Parameters
    ----------
    config : ExperimentConfig, optional
    seed : int
        Seeds sensors, excitation and link independently (``numpy.random.SeedSequence``).
    stabilizer : Stabilizer, optional
        Defaults to :func:`~sysid.sim.controller.design_stabilizer` for the robot.
    controller : object with ``step(measurements) -> (u1, u2)``, optional
        Replaces the stabiliser, e.g. a designed
        :class:`~sysid.design.CascadeController`.  It receives, every period,
        ``[r_theta, r_psi, theta, theta_dot, phi_dot, psi_dot, theta1_dot, theta2_dot]`` with
        ``theta`` the mean encoder angle (wheel relative to body, from the start) and the rates as
        logged; the excitation is added to its output as to the stabiliser's.
    reference : callable ``t -> (r_theta, r_psi)``, optional
        References for ``controller`` (default zero).

    Returns
    -------
    SimulationResult

    Raises
    ------
    RobotFell
        If the tilt exceeds ``config.fall_angle``.
    """
    c = config or ExperimentConfig()
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
        raise InputError(f"seed must be a whole number from 0 to {MAX_SEED}, got {seed!r}")
    robot = get_robot(c.robot)
    stab = stabilizer or design_stabilizer(robot, c.T0, delay=c.actuator_delay, sensors=c.sensors)
    ss_sensor, ss_exc, ss_link = np.random.SeedSequence(seed).spawn(3)
    sensors = Sensors(c.sensors, robot, np.random.default_rng(ss_sensor), c.T0)
    n = int(round(c.seconds / c.T0))
    exc = excitation(c.excitation, n, amplitude=c.amplitude, band=c.band, Ts=c.T0,
                     seed=int(np.random.default_rng(ss_exc).integers(2**31)))
    x = [0.0, c.initial_tilt, 0.0, 0.0, 0.0, 0.0]
    stab.reset(c.initial_tilt)
    pend = deque([(0.0, 0.0)] * stab.delay)  # commands waiting for the actuator
    h = c.T0 / c.substeps
    states = np.empty((n, 6))
    logged = np.empty((n, 6))
    lim = robot.duty_limit
    for k in range(n):
        states[k] = x
        m = sensors.measure(x)
        if controller is not None:
            r_theta, r_psi = reference(k * c.T0) if reference is not None else (0.0, 0.0)
            v1, v2 = controller.step([r_theta, r_psi, m["theta_enc"], 0.5 * (m["theta1_dot"] + m["theta2_dot"]),
                                      m["phi_dot"], m["psi_dot"], m["theta1_dot"], m["theta2_dot"]])
            u, ut = 0.5 * (v1 + v2), 0.5 * (v2 - v1)
        else:
            u, ut = stab.control(
                np.array([m["theta_enc"], m["phi_est"], m["phi_dot"]]),
                np.array([m["theta_diff_enc"], m["psi_dot"]]),
            )
        if c.experiment == "balance":
            u += exc[k]
        else:
            ut += exc[k]
        u1 = min(max(u - ut, -lim), lim)
        u2 = min(max(u + ut, -lim), lim)
        logged[k] = (u1, u2, m["theta1_dot"], m["theta2_dot"], m["phi_dot"], m["psi_dot"])
        if controller is None:
            stab.applied(0.5 * (u1 + u2), 0.5 * (u2 - u1))
        pend.append((u1, u2))
        a1, a2 = pend.popleft()
        v_l, v_r = duty_to_voltage(robot, a1), duty_to_voltage(robot, a2)
        for _ in range(c.substeps):
            x = rk4_step(robot, x, v_l, v_r, h)
            sensors.track(x, h)
        if abs(x[1]) > c.fall_angle:
            raise RobotFell(
                f"robot {c.robot} fell at t = {(k + 1) * c.T0:.3f} s (tilt {x[1]:.2f} rad) in a {c.experiment} "
                f"experiment with {c.excitation} amplitude {c.amplitude:g}; lower the amplitude"
            )
    t = np.arange(n) * c.T0
    signals = {nm: logged[:, i].copy() for i, nm in enumerate(LOG_COLUMNS[2:])}
    rows = [(float(tk), *r) for tk, r in zip(t, logged)]
    lines, truth = transmit(rows, c.link, np.random.default_rng(ss_link))
    return SimulationResult(c, seed, t, states, signals, exc, lines, truth)

