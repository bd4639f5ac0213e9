r"""Time responses of the designed cascade at 200 Hz, saturation and anti-windup included (the
paper's figures 8-11).

The runtime controller (:class:`~sysid.design.CascadeController`, its duties limited to
``+-u_limit`` with conditional-integration anti-windup) is driven sample by sample

(a) on the identified models (:func:`identified_plant`): the forward-backward plant of
    :func:`~sysid.design.forward_plant` (the tilt model and the preset's ``theta_dot`` plant,
    as the nominal loop of :mod:`sysid.design.closed_loop`) for the common duty ``u``, the yaw
    motor models ``theta1_u1``, ``theta2_u2`` for the differential duty ``u_t``
    (``theta1_dot = theta_dot - W_1 u_t``, ``theta2_dot = theta_dot + W_2 u_t``), the yaw-rate
    model ``psi`` on those wheel rates and ``psi+ = psi + T0 psi_dot``;
(b) on the nonlinear twin (:func:`sysid.sim.simulate` with ``controller=``), when a robot is
    named.

Experiments (:class:`TimeOptions`), each a :class:`TimeResponse`:

- ``theta_profile``: a wheel-angle reference profile (by default a 0.5 rad step at 1 s, a ramp to
  1.5 rad over 11-16 s, a step back to 0 at 26 s);
- ``yaw_step``: a yaw step (0.3 rad at 1 s) with a constant yaw-gyro bias added to the
  measurement, and ``yaw_step_without_bias_estimate``: the same with KF_psi's gyro correction
  held at zero (:meth:`~sysid.design.YawFilter.without_bias_estimate`);
- ``tilt_disturbance``: an impulse on the tilt rate, delivered as a one-period duty pulse on both
  motors behind the controller (a torque impulse between body and wheels; on the simulated
  NXTway the tilt rate peaks at about 0.035 rad/s per duty of the pulse); the twin's
  :func:`~sysid.sim.simulate` has no input for a push on the body itself.

On the identified models the yaw angle is the yaw-rate model's: with KF_psi's ``"odometry"``
structure it ends off by as much as the identified gains ``K_psi`` differ from the odometry's
``r/b`` (the identification's error, which the twin does not have).

Metrics (:class:`ResponseMetrics`, :func:`step_metrics`): overshoot, 2 % settling time, static
error, peak ``|u|``, whether a duty saturated and, on the twin, whether the robot stayed upright.
Functions :func:`plot_response` and :func:`plot_time_responses` return matplotlib figures.

Units: s, rad, rad/s, duty (the logs' units of ``u1``, ``u2``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..errors import InputError

__all__ = ["TimeOptions", "ResponseMetrics", "TimeResponse", "TimeAnalysis", "overshoot", "settling_time",
           "step_metrics", "profile", "identified_plant", "simulate_loop", "simulate_twin", "time_responses",
           "plot_response", "plot_time_responses", "PLANT_SIGNALS"]

# the outputs of identified_plant: what the controller measures, then the yaw angle itself
PLANT_SIGNALS = ("theta", "theta_dot", "phi_dot", "psi_dot", "theta1_dot", "theta2_dot", "psi")
IDENTIFIED = "identified models"


@dataclass(frozen=True)
class TimeOptions:
    """The experiments of :func:`time_responses`.

    Attributes
    ----------
    theta_profile : tuple of (float, float)
        Breakpoints ``(t, r_theta)`` (s, rad) of the wheel-angle reference, linear in between; two
        points at one time are a step (see :func:`profile`).  The last time is the run's length.
    yaw_step : float
        Size of the yaw step, rad.
    yaw_seconds : float
        Length of the yaw runs, s.
    step_time : float
        When the yaw step and the disturbance come, s.
    gyro_bias : float
        Constant added to the yaw gyro's measurement in the yaw runs, rad/s.
    disturbance : float
        The duty pulse of ``tilt_disturbance`` (one period, both motors), duty.
    disturbance_seconds : float
        Length of the disturbance run, s.
    tolerance : float
        Settling band, a fraction of the step (0.02: the 2 % settling time).
    seed : int
        Seed of the twin's sensors.
    """

    theta_profile: tuple = ((0.0, 0.0), (1.0, 0.0), (1.0, 0.5), (11.0, 0.5), (16.0, 1.5), (26.0, 1.5),
                            (26.0, 0.0), (36.0, 0.0))
    yaw_step: float = 0.3
    yaw_seconds: float = 25.0
    step_time: float = 1.0
    gyro_bias: float = 0.005
    disturbance: float = 20.0
    disturbance_seconds: float = 10.0
    tolerance: float = 0.02
    seed: int = 0

    def __post_init__(self):
        pts = np.asarray(self.theta_profile, float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2 or not np.all(np.isfinite(pts)):
            raise InputError(f"TimeOptions.theta_profile must be at least two (t, r_theta) pairs, got "
                             f"{self.theta_profile!r}")
        if pts[0, 0] != 0 or np.any(np.diff(pts[:, 0]) < 0) or pts[-1, 0] <= 0:
            raise InputError("TimeOptions.theta_profile must start at t = 0 with non-decreasing times")
        if np.any((pts[2:, 0] == pts[1:-1, 0]) & (pts[1:-1, 0] == pts[:-2, 0])):
            raise InputError("TimeOptions.theta_profile has three points at one time")
        same = (np.diff(pts[:, 0]) == 0) & (np.diff(pts[:, 1]) != 0)
        if not np.any(same & (pts[1:, 0] < pts[-1, 0])):
            raise InputError("TimeOptions.theta_profile needs a step (two points at one time, before its end)")
        for name in ("yaw_seconds", "disturbance_seconds", "tolerance"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"TimeOptions.{name} must be positive, got {v!r}")
        for name in ("yaw_step", "gyro_bias", "disturbance"):
            if not np.isfinite(getattr(self, name)):
                raise InputError(f"TimeOptions.{name} must be a finite number")
        if not 0 <= self.step_time < min(self.yaw_seconds, self.disturbance_seconds):
            raise InputError(f"TimeOptions.step_time must lie in the yaw and disturbance runs, got {self.step_time!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["theta_profile"] = [list(map(float, p)) for p in self.theta_profile]
        return d


def profile(points, t) -> np.ndarray:
    """A piecewise linear reference: ``points`` ``(t_i, r_i)`` with non-decreasing ``t_i``.

    Two points at one time make a step, taken at that time (right-continuous); after the last
    point the reference holds its value.

    Parameters
    ----------
    points : sequence of (float, float)
    t : ndarray
        Times, s.
    """
    pts = np.asarray(points, float)
    ts, rs = pts[:, 0], pts[:, 1]
    t = np.asarray(t, float)
    i = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, len(ts) - 1)
    j = np.minimum(i + 1, len(ts) - 1)
    span = ts[j] - ts[i]
    frac = np.where(span > 0, (t - ts[i]) / np.where(span > 0, span, 1.0), 0.0)
    return rs[i] + np.clip(frac, 0.0, 1.0) * (rs[j] - rs[i])


# ----------------------------------------------------------------------------------------------
# metrics

def overshoot(y, *, start: float, target: float) -> float:
    """Largest excursion of ``y`` beyond ``target`` in the step's direction, a fraction of the step.

    ``max((y - target) sign(target - start)) / |target - start|``, 0 when ``y`` never passes
    ``target``.
    """
    size = target - start
    if size == 0:
        raise InputError("overshoot needs a step of non-zero size")
    return float(max(0.0, np.max((np.asarray(y, float) - target) * np.sign(size)) / abs(size)))


def settling_time(t, y, *, t_step: float, target: float, size: float, tolerance: float = 0.02) -> float | None:
    """Time after ``t_step`` from which ``y`` stays within ``tolerance |size|`` of ``target``.

    Parameters
    ----------
    t, y : ndarray (N,)
        Samples from ``t_step`` on (earlier ones are ignored) to the end of the window.
    t_step : float
        The step's instant, s.
    target : float
        The value the band is centred on (the reference; the final value for the classical
        definition).
    size : float
        The step's size (the band is a fraction of it).
    tolerance : float

    Returns
    -------
    float or None
        ``t_s - t_step`` with ``t_s`` the first sample from which every later one is inside the
        band (0 when all are); None when the last sample is outside (not settled in the window).
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    keep = t >= t_step
    t, y = t[keep], y[keep]
    out = np.nonzero(np.abs(y - target) > tolerance * abs(size))[0]
    if not out.size:
        return 0.0
    if out[-1] == len(y) - 1:
        return None
    return float(t[out[-1] + 1] - t_step)


@dataclass(frozen=True)
class ResponseMetrics:
    """Metrics of one response (:func:`step_metrics`).

    Attributes
    ----------
    signal : str
        The output they refer to (``"theta"`` or ``"psi"``).
    step_time : float
        Instant of the step (or the disturbance), s.
    step_size : float or None
        rad; None for a disturbance.
    overshoot : float or None
        Fraction of the step (:func:`overshoot`); None for a disturbance.
    settling_time : float or None
        s after ``step_time`` (:func:`settling_time`, band ``tolerance`` x the step around the
        reference; for a disturbance, x its peak deviation); None when not settled in the window.
    static_error : float or None
        ``reference - output`` at the end of the run, rad; None when the robot fell.
    peak_u : float
        Largest ``|u1|``, ``|u2|`` applied over the run, duty.
    saturated : bool
        Whether a duty reached the limit (``peak_u >= u_limit``).
    upright : bool or None
        The twin: whether the robot stayed up; None on the identified models.
    ramp_error : float or None
        ``reference - output`` at the end of the profile's first ramp, rad.
    peak_deviation : float or None
        Disturbance: the largest ``|reference - output|`` after it, rad.
    peak_tilt_rate : float
        Largest ``|phi_dot|`` over the run, rad/s.
    """

    signal: str
    step_time: float
    step_size: float | None
    overshoot: float | None
    settling_time: float | None
    static_error: float | None
    peak_u: float
    saturated: bool
    upright: bool | None = None
    ramp_error: float | None = None
    peak_deviation: float | None = None
    peak_tilt_rate: float = 0.0

    def to_dict(self) -> dict:
        return {k: (v if v is None or isinstance(v, (str, bool)) else float(v)) for k, v in asdict(self).items()}


def step_metrics(t, y, r, u1, u2, *, t_step: float, t_end: float | None = None, start: float = 0.0,
                 u_limit: float, tolerance: float = 0.02, signal: str = "theta", phi_dot=None,
                 upright: bool | None = None, disturbance: bool = False) -> ResponseMetrics:
    """Metrics of a response to a step of the reference at ``t_step`` (or to a disturbance).

    Parameters
    ----------
    t, y, r : ndarray (N,)
        Time (s), output and reference (rad).
    u1, u2 : ndarray (N,)
        The duties applied (for ``peak_u`` and ``saturated``, over the whole run).
    t_step : float
        The step's (disturbance's) instant, s.
    t_end : float, optional
        End of the window of overshoot and settling (the next change of the reference); default
        the end of the run.  ``static_error`` is taken at the end of the run.
    start : float
        The output's value before the step (its size is ``r(t_step) - start``).
    u_limit : float
        The duty limit, duty.
    tolerance : float
    signal : str
    phi_dot : ndarray (N,), optional
        Tilt rate for ``peak_tilt_rate`` (rad/s).
    upright : bool, optional
    disturbance : bool
        A disturbance, not a step: no overshoot; the settling band is ``tolerance`` x the peak
        deviation after ``t_step``.
    """
    t, y, r = (np.asarray(a, float) for a in (t, y, r))
    t_end = t[-1] if t_end is None else t_end
    win = (t >= t_step) & (t <= t_end)
    if not win.any():
        raise InputError(f"no samples between t_step = {t_step} and t_end = {t_end}")
    target = float(r[win][0])
    peak_u = float(max(np.max(np.abs(u1)), np.max(np.abs(u2))))
    common = dict(signal=signal, step_time=float(t_step), static_error=float(r[-1] - y[-1]), peak_u=peak_u,
                  saturated=bool(peak_u >= u_limit), upright=upright,
                  peak_tilt_rate=float(np.max(np.abs(phi_dot))) if phi_dot is not None else 0.0)
    if disturbance:
        dev = float(np.max(np.abs(r[win] - y[win])))
        settle = settling_time(t[win], y[win], t_step=t_step, target=target, size=dev, tolerance=tolerance) \
            if dev > 0 else 0.0
        return ResponseMetrics(step_size=None, overshoot=None, settling_time=settle, peak_deviation=dev, **common)
    size = target - start
    return ResponseMetrics(step_size=size, overshoot=overshoot(y[win], start=start, target=target),
                           settling_time=settling_time(t[win], y[win], t_step=t_step, target=target, size=size,
                                                       tolerance=tolerance), **common)


# ----------------------------------------------------------------------------------------------
# responses

@dataclass(frozen=True)
class TimeResponse:
    """One closed-loop run: time series (one sample per period) and their metrics.

    Attributes
    ----------
    name : str
        ``theta_profile``, ``yaw_step``, ``yaw_step_without_bias_estimate`` or ``tilt_disturbance``.
    plant : str
        ``"identified models"`` or the twin's robot.
    description : str
    t : ndarray (N,)
        s.
    r_theta, theta : ndarray (N,)
        Wheel-angle reference and wheel angle (the encoder angle, wheel relative to body), rad.
    r_psi, psi, psi_hat : ndarray (N,)
        Yaw reference, the yaw angle itself (NaN after a fall) and the controller's estimate, rad.
    phi_dot : ndarray (N,)
        Tilt rate, rad/s.
    u1, u2 : ndarray (N,)
        Duties applied to the motors (the controller's, plus a disturbance pulse), duty.
    u_limit : float
        The duty limit, duty.
    metrics : ResponseMetrics
    fell_at : float or None
        The twin: when the robot fell, s.
    """

    name: str
    plant: str
    description: str
    t: np.ndarray = field(repr=False)
    r_theta: np.ndarray = field(repr=False)
    theta: np.ndarray = field(repr=False)
    r_psi: np.ndarray = field(repr=False)
    psi: np.ndarray = field(repr=False)
    psi_hat: np.ndarray = field(repr=False)
    phi_dot: np.ndarray = field(repr=False)
    u1: np.ndarray = field(repr=False)
    u2: np.ndarray = field(repr=False)
    u_limit: float
    metrics: ResponseMetrics
    fell_at: float | None = None

    def summary(self) -> str:
        """One line: the response, the plant and its metrics."""
        return f"{self.name:<32} {self.plant:<18} {_metrics_line(self.metrics)}"

    def to_dict(self) -> dict:
        """The metrics (JSON-able), with the response's name, plant and description."""
        return {"name": self.name, "plant": self.plant, "description": self.description,
                "fell_at": self.fell_at, **self.metrics.to_dict()}


def _fmt(v, spec, unit=""):
    return "-" if v is None else f"{v:{spec}}{unit}"


_HEAD = (f"{'response':<32} {'plant':<18} {'signal':<6} {'overshoot':>9} {'settle s':>8} {'static err':>10} "
         f"{'ramp err':>8} {'peak dev':>8} {'peak|phidot|':>12} {'peak|u|':>7} {'sat':>3} {'upright':>7}")


def _metrics_line(m: ResponseMetrics) -> str:
    up = "-" if m.upright is None else ("yes" if m.upright else "FELL")
    return (f"{m.signal:<6} {_fmt(None if m.overshoot is None else 100 * m.overshoot, '8.1f', '%'):>9} "
            f"{_fmt(m.settling_time, '8.2f'):>8} {_fmt(m.static_error, '10.4f'):>10} {_fmt(m.ramp_error, '8.4f'):>8} "
            f"{_fmt(m.peak_deviation, '8.4f'):>8} {m.peak_tilt_rate:>12.3f} {m.peak_u:>7.1f} "
            f"{'yes' if m.saturated else 'no':>3} {up:>7}")


@dataclass(frozen=True)
class TimeAnalysis:
    """The time responses of a cascade on the identified models and (optionally) on the twin.

    Attributes
    ----------
    identified : tuple of TimeResponse
    twin : tuple of TimeResponse
        Empty without a robot.
    robot : str or None
    yaw_structure : str
        KF_psi's structure of the cascade (``"paper"``, ``"odometry"``).
    u_limit : float
        duty.
    T0 : float
        s.
    options : TimeOptions
    notes : tuple of str
    anti_windup : str
        The controller's anti-windup: ``"conditional-integration"`` (the cascade's held
        integrators) or ``"observer-based"`` (a synthesised controller's).
    """

    identified: tuple
    twin: tuple
    robot: str | None
    yaw_structure: str
    u_limit: float
    T0: float
    options: TimeOptions
    notes: tuple = ()
    anti_windup: str = "conditional-integration"

    @property
    def responses(self) -> tuple:
        return self.identified + self.twin

    def response(self, name: str, plant: str = IDENTIFIED) -> TimeResponse:
        """The response ``name`` on ``plant`` (``"identified models"`` or the robot)."""
        for r in self.responses:
            if r.name == name and r.plant == plant:
                return r
        raise KeyError(f"no response {name!r} on {plant!r}")

    def summary(self) -> str:
        """A table of the metrics, one line per response."""
        kf = f"; KF_psi structure '{self.yaw_structure}'" if self.anti_windup == "conditional-integration" else ""
        lines = [f"time responses at {1 / self.T0:g} Hz (duties limited to +-{self.u_limit:g}, {self.anti_windup} "
                 f"anti-windup{kf}):", "  " + _HEAD]
        lines += ["  " + r.summary() for r in self.responses]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """The metrics (JSON-able, no time series) and the options used."""
        return {"T0": self.T0, "u_limit": self.u_limit, "yaw_structure": self.yaw_structure, "robot": self.robot,
                "options": self.options.to_dict(), "notes": list(self.notes),
                "responses": [r.to_dict() for r in self.responses]}


# ----------------------------------------------------------------------------------------------
# the identified plant and the loop

def identified_plant(models: dict, *, thetadot_plant: str):
    """The identified models as one plant ``[u1, u2] -> PLANT_SIGNALS`` (module docstring, (a)).

    Parameters
    ----------
    models : dict
        ``tilt`` and ``motor`` (``"motor"``) or ``wheel`` (``"bj"``); optionally the yaw models
        ``theta1_u1``, ``theta2_u2``, ``psi`` (without them the wheels turn alike and
        ``psi_dot = psi = 0``).
    thetadot_plant : {"bj", "motor"}
        The ``theta_dot`` plant, as :func:`~sysid.design.forward_plant`.

    Returns
    -------
    control.StateSpace
        Inputs ``u1``, ``u2`` (duty), outputs :data:`PLANT_SIGNALS` (rad, rad/s), ``dt = T0``.
    """
    import control  # 0.3-0.5 s to import: see sysid.design.closed_loop.forward_plant

    from ..design.closed_loop import forward_plant
    from ..design.realize import realize_process

    T0 = models["tilt"].Ts
    fwd = forward_plant(models, thetadot_plant)
    mix = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), [[0.5, 0.5], [-0.5, 0.5]], T0,
                     inputs=["u1", "u2"], outputs=["u", "u_t"], name="mix")  # u = (u1+u2)/2, u_t = (u2-u1)/2
    blocks = [fwd, mix]
    yaw = all(k in models for k in ("theta1_u1", "theta2_u2", "psi"))
    if yaw:
        def first_order(model, i, inp, out, name):
            A, B, C, D = realize_process(model, i)
            return control.ss(A, B, C, D, T0, inputs=[inp], outputs=[out], name=name)

        psi = models["psi"]
        blocks += [first_order(models["theta1_u1"], 0, "u_t", "m1", "motor1"),
                   first_order(models["theta2_u2"], 0, "u_t", "m2", "motor2"),
                   first_order(psi, 0, "theta1_dot", "p1", "psi1"), first_order(psi, 1, "theta2_dot", "p2", "psi2"),
                   control.ss(np.zeros((0, 0)), np.zeros((0, 3)), np.zeros((2, 0)), [[1, -1, 0], [1, 0, 1]], T0,
                              inputs=["theta_dot", "m1", "m2"], outputs=["theta1_dot", "theta2_dot"], name="wheels"),
                   control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[1, 1]], T0,
                              inputs=["p1", "p2"], outputs=["psi_dot"], name="yaw_rate"),
                   control.ss([[1.0]], [[T0]], [[1.0]], 0.0, T0, inputs=["psi_dot"], outputs=["psi"], name="yaw")]
        outputs = list(PLANT_SIGNALS)
    else:
        blocks.append(control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((2, 0)), [[1.0], [1.0]], T0,
                                 inputs=["theta_dot"], outputs=["theta1_dot", "theta2_dot"], name="wheels"))
        outputs = [s for s in PLANT_SIGNALS if s not in ("psi_dot", "psi")]
    plant = control.interconnect(blocks, inplist=["u1", "u2"], inputs=["u1", "u2"], outlist=outputs,
                                 outputs=outputs, name="identified_plant", check_unused=False)
    if not yaw:  # psi_dot = psi = 0: zero rows
        n = plant.nstates
        C = np.zeros((len(PLANT_SIGNALS), n))
        D = np.zeros((len(PLANT_SIGNALS), 2))
        for i, s in enumerate(outputs):
            C[PLANT_SIGNALS.index(s)] = plant.C[i]
            D[PLANT_SIGNALS.index(s)] = plant.D[i]
        plant = control.ss(plant.A, plant.B, C, D, T0, inputs=["u1", "u2"], outputs=list(PLANT_SIGNALS),
                           name="identified_plant")
    return plant


def _psi_hat_index(controller):
    names = getattr(controller, "state_names", ())
    return names.index("psi_estimate") if "psi_estimate" in names else None


def simulate_loop(plant, controller, reference, *, u_limit: float | None = None, gyro_bias: float = 0.0,
                  disturbance=None) -> dict:
    """Drive ``plant`` with ``controller`` sample by sample.

    Per sample ``k``: the plant's outputs ``y = C x`` are measured (the yaw gyro plus
    ``gyro_bias``), the controller returns ``(u1, u2)``, the duties applied are
    ``clip(u_i + disturbance[k], -u_limit, u_limit)`` and ``x+ = A x + B [u1, u2]``.

    Parameters
    ----------
    plant : control.StateSpace
        Discrete, inputs ``u1``, ``u2``, outputs named among :data:`PLANT_SIGNALS` (missing
        ones read zero); no direct feedthrough (the controller's duty at ``k`` acts from ``k+1``).
    controller : object with ``step(measurements) -> (u1, u2)``
        Measurements ordered as :data:`sysid.design.CONTROLLER_INPUTS`, e.g. a
        :class:`~sysid.design.CascadeController`.
    reference : ndarray (N, 2)
        ``[r_theta, r_psi]`` per sample, rad.
    u_limit : float, optional
        The actuator's limit, duty (None: none).
    gyro_bias : float
        Added to the measured ``psi_dot``, rad/s.
    disturbance : ndarray (N,), optional
        Duty added to both duties at the plant input.

    Returns
    -------
    dict of str -> ndarray (N,)
        Every output of :data:`PLANT_SIGNALS`, ``u1``, ``u2`` (applied) and ``psi_hat`` (the
        controller's ``psi_estimate`` at each sample, before its step: its estimate of ``psi``
        there; NaN when it has none).
    """
    ref = np.asarray(reference, float)
    n = len(ref)
    names = list(plant.output_labels)
    unknown = [s for s in names if s not in PLANT_SIGNALS]
    if unknown:
        raise InputError(f"plant outputs {unknown} are not among {PLANT_SIGNALS}")
    if np.any(plant.D != 0):
        raise InputError("the plant has a direct feedthrough from the duties to its outputs; the loop needs a "
                         "delay or a lag in every model")
    A, B = np.asarray(plant.A), np.asarray(plant.B)
    C = np.zeros((len(PLANT_SIGNALS), A.shape[0]))
    for i, s in enumerate(names):
        C[PLANT_SIGNALS.index(s)] = plant.C[i]
    d = np.zeros(n) if disturbance is None else np.asarray(disturbance, float)
    lim = np.inf if u_limit is None else float(u_limit)
    ip = _psi_hat_index(controller)
    x = np.zeros(A.shape[0])
    Y = np.empty((n, len(PLANT_SIGNALS)))
    U = np.empty((n, 2))
    psi_hat = np.full(n, np.nan)
    for k in range(n):
        y = C @ x
        Y[k] = y
        th, thd, phd, psd, th1, th2, _ = y
        if ip is not None:
            psi_hat[k] = controller.x[ip]
        u = np.asarray(controller.step([ref[k, 0], ref[k, 1], th, thd, phd, psd + gyro_bias, th1, th2]), float)
        U[k] = np.clip(u + d[k], -lim, lim)
        x = A @ x + B @ U[k]
    out = {s: Y[:, i] for i, s in enumerate(PLANT_SIGNALS)}
    out.update(u1=U[:, 0], u2=U[:, 1], psi_hat=psi_hat)
    return out


class _Injector:
    """The cascade as the twin sees it: a gyro bias on the measurement, a duty pulse behind it,
    and a record of what it saw (the twin's states are lost when the robot falls)."""

    def __init__(self, controller, n, *, gyro_bias, disturbance, limit):
        self.ctl, self.bias, self.d, self.limit = controller, gyro_bias, disturbance, limit
        self.ip = _psi_hat_index(controller)
        self.k = 0
        self.meas = np.full((n, 8), np.nan)
        self.u = np.full((n, 2), np.nan)
        self.psi_hat = np.full(n, np.nan)
        self.state = np.full((n, len(controller.x)), np.nan) if hasattr(controller, "x") else None

    def step(self, meas):
        m = np.asarray(meas, float).copy()
        m[5] += self.bias
        if self.state is not None:
            self.state[self.k] = self.ctl.x
            if self.ip is not None:
                self.psi_hat[self.k] = self.state[self.k, self.ip]
        u = np.clip(np.asarray(self.ctl.step(m), float) + self.d[self.k], -self.limit, self.limit)
        self.meas[self.k], self.u[self.k] = m, u
        self.k += 1
        return u


def simulate_twin(controller, robot: str, reference, *, T0: float = 0.005, sensors=None, seed: int = 0,
                  gyro_bias: float = 0.0, disturbance=None, u_limit: float | None = None) -> dict:
    """Drive the nonlinear twin (:func:`sysid.sim.simulate`) with ``controller``, as :func:`simulate_loop`.

    The controller sees the twin's measurements with ``gyro_bias`` added to the yaw gyro; the
    duties applied are its output plus ``disturbance[k]``, limited to the smaller of ``u_limit``
    and the robot's ``duty_limit``.

    Parameters
    ----------
    controller : object with ``step(measurements) -> (u1, u2)``
    robot : str
        A robot of :data:`sysid.sim.ROBOTS`.
    reference : ndarray (N, 2)
        ``[r_theta, r_psi]`` per sample, rad.
    T0 : float
        s.
    sensors : SensorParams, optional
        Default :meth:`~sysid.sim.SensorParams.ideal`.
    seed : int
    gyro_bias : float
        rad/s.
    disturbance : ndarray (N,), optional
        duty.
    u_limit : float, optional
        duty.

    Returns
    -------
    dict
        ``theta`` (encoder angle, wheel relative to body), ``psi``, ``phi_dot`` (the true states; after a
        fall the measured ``theta`` and ``phi_dot`` up to it and ``psi`` NaN), ``u1``, ``u2``
        (applied), ``psi_hat`` (NaN when the controller has none), ``state`` (the controller's
        state vector at each sample, before its step, when it has ``x``; else None), ``fell_at``
        (s, or None) and ``u_limit`` (the limit applied, duty).
    """
    from ..sim import ExperimentConfig, RobotFell, SensorParams, get_robot, simulate

    ref = np.asarray(reference, float)
    n = len(ref)
    limit = get_robot(robot).duty_limit if u_limit is None else min(u_limit, get_robot(robot).duty_limit)
    d = np.zeros(n) if disturbance is None else np.asarray(disturbance, float)
    inj = _Injector(controller, n, gyro_bias=gyro_bias, disturbance=d, limit=limit)
    cfg = ExperimentConfig(experiment="balance", seconds=n * T0, robot=robot, T0=T0, excitation="none",
                           sensors=sensors or SensorParams.ideal())
    out = {"u1": inj.u[:, 0], "u2": inj.u[:, 1], "psi_hat": inj.psi_hat, "state": inj.state, "fell_at": None,
           "u_limit": limit}
    try:
        res = simulate(cfg, seed=seed, controller=inj, reference=lambda t: ref[min(int(round(t / T0)), n - 1)])
    except RobotFell:
        out.update(theta=inj.meas[:, 2], phi_dot=inj.meas[:, 4], psi=np.full(n, np.nan), fell_at=inj.k * T0)
        return out
    s = res.states
    out.update(theta=s[:, 0] - s[:, 1], phi_dot=s[:, 4], psi=s[:, 2])
    return out


def _response(name, plant, description, t, ref, sig, u, psi_hat, u_limit, metrics, fell_at=None):
    return TimeResponse(name, plant, description, t, ref[:, 0], sig["theta"], ref[:, 1], sig["psi"], psi_hat,
                        sig["phi_dot"], u[:, 0], u[:, 1], float(u_limit), metrics, fell_at)


def _experiments(opts: TimeOptions, T0: float, has_yaw: bool):
    """(name, description, reference (N, 2), gyro_bias, disturbance (N,), no_bias_estimate) per run."""
    pts = np.asarray(opts.theta_profile, float)
    n = int(round(pts[-1, 0] / T0))
    t = np.arange(n) * T0
    ref = np.column_stack((profile(pts, t), np.zeros(n)))
    runs = [("theta_profile", "wheel-angle reference profile: " + ", ".join(f"({a:g} s, {b:g} rad)" for a, b in pts),
             ref, 0.0, np.zeros(n), False)]
    if has_yaw:
        n = int(round(opts.yaw_seconds / T0))
        t = np.arange(n) * T0
        ref = np.column_stack((np.zeros(n), np.where(t >= opts.step_time, opts.yaw_step, 0.0)))
        what = f"yaw step of {opts.yaw_step:g} rad at {opts.step_time:g} s, yaw gyro bias {opts.gyro_bias:g} rad/s"
        runs += [("yaw_step", what + ", KF_psi's bias estimate on", ref, opts.gyro_bias, np.zeros(n), False),
                 ("yaw_step_without_bias_estimate", what + ", gyro correction held at zero", ref, opts.gyro_bias,
                  np.zeros(n), True)]
    n = int(round(opts.disturbance_seconds / T0))
    d = np.zeros(n)
    d[int(round(opts.step_time / T0))] = opts.disturbance
    runs.append(("tilt_disturbance", f"impulse on the tilt rate: a {opts.disturbance:g} duty pulse on both motors "
                 f"for one period at {opts.step_time:g} s", np.zeros((n, 2)), 0.0, d, False))
    return runs


def _first_step(pts):
    """Index of the profile's first step (TimeOptions holds one before the run's end)."""
    return next(i for i in range(1, len(pts)) if pts[i, 0] == pts[i - 1, 0] and pts[i, 1] != pts[i - 1, 1])


def _step_time(name, opts):
    if name == "theta_profile":
        pts = np.asarray(opts.theta_profile, float)
        return float(pts[_first_step(pts), 0])
    return float(opts.step_time)


def _metrics(name, t, sig, ref, u, opts, u_limit, upright):
    common = dict(u_limit=u_limit, tolerance=opts.tolerance, phi_dot=sig["phi_dot"], upright=upright)
    if name == "theta_profile":
        pts = np.asarray(opts.theta_profile, float)
        ramps = [i for i in range(1, len(pts)) if pts[i, 0] > pts[i - 1, 0] and pts[i, 1] != pts[i - 1, 1]]
        i = _first_step(pts)
        t_end = pts[i + 1, 0] if i + 1 < len(pts) else None
        m = step_metrics(t, sig["theta"], ref[:, 0], u[:, 0], u[:, 1], t_step=pts[i, 0], t_end=t_end,
                         start=pts[i - 1, 1], **common)
        if ramps:
            k = min(np.searchsorted(t, pts[ramps[0], 0]), len(t) - 1)
            m = replace(m, ramp_error=float(ref[k, 0] - sig["theta"][k]))
        return m
    if name.startswith("yaw_step"):
        return step_metrics(t, sig["psi"], ref[:, 1], u[:, 0], u[:, 1], t_step=opts.step_time, signal="psi",
                            **common)
    return step_metrics(t, sig["theta"], ref[:, 0], u[:, 0], u[:, 1], t_step=opts.step_time, disturbance=True,
                        **common)


def time_responses(cascade, *, robot: str | None = None, options: TimeOptions | None = None, sensors=None,
                   plant=None) -> TimeAnalysis:
    """Closed-loop time responses of ``cascade`` (module docstring).

    Parameters
    ----------
    cascade : Cascade
        The designed cascade; its ``models`` are the identified plant (a).
    robot : str, optional
        A robot of :data:`sysid.sim.ROBOTS`: also run every experiment on the nonlinear twin (b).
    options : TimeOptions, optional
    sensors : SensorParams, optional
        The twin's sensors (default :meth:`~sysid.sim.SensorParams.ideal`: no noise, no bias of
        their own, unquantised encoders, the gyro filter kept), so that the metrics are the loop's.
    plant : control.StateSpace, optional
        Replaces :func:`identified_plant` (inputs ``u1``, ``u2``, outputs among
        :data:`PLANT_SIGNALS`).

    Returns
    -------
    TimeAnalysis
    """
    opts = options or TimeOptions()
    T0, u_limit = cascade.T0, cascade.options.u_limit
    if plant is None:
        plant = identified_plant(cascade.models, thetadot_plant=cascade.options.thetadot_plant)
    notes = []
    if robot is not None:
        from ..sim import SensorParams, get_robot

        p = get_robot(robot)
        sensors = sensors or SensorParams.ideal()
        o = cascade.options
        if o.yaw_structure == "odometry" and not np.isclose(o.wheel_radius / o.track_width, p.R / p.W, rtol=1e-9):
            notes.append(f"KF_psi's odometry ratio r/b = {o.wheel_radius / o.track_width:.5g} is not {robot}'s "
                         f"{p.R / p.W:.5g}")
    if not cascade.has_yaw:
        notes.append("no yaw channel (no yaw models): no yaw steps")
    identified, twin = [], []
    for name, what, ref, bias, dist, no_bias in _experiments(opts, T0, cascade.has_yaw):
        cas = replace(cascade, yaw=cascade.yaw.without_bias_estimate()) if no_bias else cascade
        t = np.arange(len(ref)) * T0
        out = simulate_loop(plant, cas.controller(), ref, u_limit=u_limit, gyro_bias=bias, disturbance=dist)
        u = np.column_stack((out["u1"], out["u2"]))
        identified.append(_response(name, IDENTIFIED, what, t, ref, out, u, out["psi_hat"], u_limit,
                                    _metrics(name, t, out, ref, u, opts, u_limit, None)))
        if robot is None:
            continue
        sig = simulate_twin(cas.controller(), robot, ref, T0=T0, sensors=sensors, seed=opts.seed, gyro_bias=bias,
                            disturbance=dist, u_limit=u_limit)
        u = np.column_stack((sig["u1"], sig["u2"]))
        if sig["fell_at"] is None:
            m = _metrics(name, t, sig, ref, u, opts, sig["u_limit"], True)
        else:  # what it did until it fell
            peak = float(np.nanmax(np.abs(u)))
            m = ResponseMetrics(signal="psi" if name.startswith("yaw") else "theta", step_time=_step_time(name, opts),
                                step_size=None, overshoot=None, settling_time=None, static_error=None, peak_u=peak,
                                saturated=bool(peak >= sig["u_limit"]), upright=False,
                                peak_tilt_rate=float(np.nanmax(np.abs(sig["phi_dot"]))))
        twin.append(_response(name, robot, what, t, ref, sig, u, sig["psi_hat"], u_limit, m, sig["fell_at"]))
    from ..synthesis.controller import SynthesizedController  # (light: slycot is needed only to synthesise)

    law = "observer-based" if isinstance(cascade, SynthesizedController) else "conditional-integration"
    return TimeAnalysis(tuple(identified), tuple(twin), robot, cascade.options.yaw_structure, float(u_limit), T0,
                        opts, tuple(notes), law)


# ----------------------------------------------------------------------------------------------
# figures

def plot_response(*responses, title: str = "", axes=None):
    """Theta and its reference, psi, u1/u2 against the saturation limits and phi_dot over time.

    Parameters
    ----------
    *responses : TimeResponse
        Drawn over each other (e.g. one experiment on the identified models and on the twin).
    title : str
    axes : sequence of 4 matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not responses:
        raise InputError("plot_response needs at least one response")
    if axes is None:
        import matplotlib.pyplot as plt  # here, not at the top: matplotlib costs ~0.4 s to import

        fig, axes = plt.subplots(4, 1, sharex=True, figsize=(7.5, 8.5))
    else:
        fig = axes[0].figure
    ax_th, ax_psi, ax_u, ax_phi = axes
    first = responses[0]
    ax_th.plot(first.t, first.r_theta, color="k", lw=1.0, ls="--", label="r_theta")
    ax_psi.plot(first.t, first.r_psi, color="k", lw=1.0, ls="--", label="r_psi")
    for i, r in enumerate(responses):
        c = f"C{i}"
        ax_th.plot(r.t, r.theta, color=c, lw=1.4, label=f"theta, {r.plant}")
        ax_psi.plot(r.t, r.psi, color=c, lw=1.4, label=f"psi, {r.plant}")
        ax_psi.plot(r.t, r.psi_hat, color=c, lw=0.9, ls=":", label=f"psi_hat, {r.plant}")
        ax_u.plot(r.t, r.u1, color=c, lw=1.0, label=f"u1, {r.plant}")
        ax_u.plot(r.t, r.u2, color=c, lw=1.0, ls="-.", label=f"u2, {r.plant}")
        ax_phi.plot(r.t, r.phi_dot, color=c, lw=1.0, label=f"phi_dot, {r.plant}")
        if r.fell_at is not None:
            for ax in axes:
                ax.axvline(r.fell_at, color=c, lw=0.8, ls="--")
    lim = first.u_limit
    for v in (lim, -lim):
        ax_u.axhline(v, color="C3", lw=1.0, ls="--", label="saturation +-u_limit" if v > 0 else None)
    ax_th.set_ylabel("theta [rad]")
    ax_psi.set_ylabel("psi [rad]")
    ax_u.set_ylabel("u1, u2 [duty]")
    ax_phi.set_ylabel("phi_dot [rad/s]")
    ax_phi.set_xlabel("time [s]")
    from ..report.figures import fixed_margins, grid

    for ax in axes:
        grid(ax, lw=0.3)
        ax.legend(fontsize=7, loc="upper right")  # "best" searched every one of 4 x 5000 points
    import textwrap

    text = textwrap.fill(title or f"{first.name}: {first.description}", width=110)
    axes[0].set_title(text, fontsize=9)
    return fixed_margins(fig, left=1.0, top=0.2 + 0.17 * (text.count("\n") + 1), gap=0.25)


def plot_time_responses(analysis: TimeAnalysis) -> dict:
    """One figure per experiment (:func:`plot_response`), the identified models' response and the
    twin's drawn together.

    Returns
    -------
    dict of str -> matplotlib.figure.Figure
        Keyed by the experiment's name.
    """
    figs = {}
    for r in analysis.identified:
        twin = [w for w in analysis.twin if w.name == r.name]
        figs[r.name] = plot_response(r, *twin)
    return figs
