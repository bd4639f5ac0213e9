r"""The generalised plants of the synthesis, from the identified models and their uncertainty weights.

The controller is designed as two decoupled parts, the two independent groups of the analysis'
mu (:mod:`sysid.analysis.robust`): the forward-backward channel (duty ``u`` from ``r_theta``,
``theta``, ``theta_dot``, ``phi_dot``) and, with yaw models, the yaw channel (``u_t`` from
``r_psi`` and the wheel rates).  The forward models never see ``u_t``, so the two closed loops are
block triangular and each part is synthesised on its own plant.

Forward plant (:func:`forward_problem`): the identified tilt model ``u -> phi_dot``
(:func:`~sysid.design.realize`), the motor model ``u -> theta_dot``
(:func:`~sysid.design.realize_process`) and ``theta+ = theta + T0 theta_dot`` -- the blocks of
:func:`sysid.analysis.analysis_loop` for the derived preset's theta_dot plant.

Yaw plant (:func:`yaw_problem`): the yaw logs' motor models ``u_t -> m1``, ``u_t -> m2``
(``theta1_dot = -m1``, ``theta2_dot = m2`` on this channel) and the yaw angle the controller
computes from the wheel rates through the identified yaw-rate model,
``psi_odo+ = psi_odo + T0 (K_psi1 theta1_dot + K_psi2 theta2_dot)`` (first-order filters as
identified).  The yaw gyro is not fed back: the yaw-rate model's weights exceed 1 at every
frequency on the twin's logs (1.2 on the NXTway, 7-10 on the Mini Segway), so any controller
that closes a loop through the gyro at low frequency has a mu above 1 for those models.

Uncertainty channels.  The analysis' perturbation of model ``k`` is ``G_k (1 + W_k Delta_k)``.
The synthesis writes the same set of models in output form, ``G_k + (W_k G_k) Delta_k``: the
perturbation's input is ``z_k = W_k y0_k`` (``y0_k = G_k v_k``, the nominal model's output) and its
output ``w_k`` is added to the model's output.  mu is the same (the two forms differ by the
diagonal scaling ``G_k``), but H-infinity is not: in input form the tilt weight's value at
s = 0 (1257 on the NXTway's logs, where the tilt model's zero at z = 1 makes the relative error
grow) meets the motor channel's input at DC and bounds gamma from below by it.

Design uncertainty (:class:`DesignUncertainty`, on by default: 2 samples, +-40 %): the identified
weights come from the logs of one robot and cover what the logs show -- the tilt weight is 0.002 at
30 rad/s on the NXTway's logs -- while the physical family of the analysis (every parameter within
+-40 %, one or two samples more delay) sits at relative errors of 0.3 (median) to 0.7 (90th
percentile) from 0.1 to 50 rad/s in both forward models.  The design is therefore made robust to an
actuation allowance besides them: a gain within ``1 +- gain_spread`` with up to ``delay_samples``
periods of unmodelled delay, whose error is ``max over the band below w of |(1 + r) e^{-j w d T0} - 1|``
(:func:`allowance_envelope`; the larger gain is the worse one; the envelope is taken non-decreasing
so that a low-order high-pass covers it).  Two forms (:func:`sysid.synthesis.synthesize`'s
``allowance_form``):

- ``"max"`` (default, :func:`design_weights`): each forward channel's weight covers ``max(|W_k|,
  envelope)``.  Both models see the same duty, so the common perturbation ``u (1 + W_a Delta_a)`` is a
  point of the independent ones ``G_k (1 + W'_k Delta_k)`` when ``|W'_k| >= |W_a|``: conservative, and
  the plant keeps the two scalar channels of the identified problem, which SB10AD solves.
- ``"channel"``: a separate input-multiplicative actuator channel at the duty, ``u_act = u (1 + W_a
  Delta_a)`` (input form: ``z_actuator = W_a u``, ``w_actuator`` added to ``u``), beside the identified
  channels (:func:`actuator_weight`).  SB10AD reports "not admissible" (INFO 6) at every gamma for it
  with the tilt channel; SB10DD finds badly conditioned controllers (:mod:`sysid.synthesis.hinf`).

Each weight is a stable minimum-phase rational function fitted to its target in log magnitude and
lifted by the largest ratio on a 400-point grid from 1e-3 rad/s to Nyquist, so it covers it there
(verified, :func:`covering_weight`).  The analysis' mu keeps the identified weights alone.

Performance weights (:class:`PerformanceRule`; the derived preset's rules,
:mod:`sysid.design.presets`):

- tracking ``z_e = W_e (r - y)``, ``y`` the measured angle, noise included (``tracking="measured"``,
  the default: what the controller can see and zero) or the true one (``"true"``).  With the true angle the measurement noise alone
  bounds the optimal gamma by ``W_e(0) n_theta`` whatever the controller (4.68 on the NXTway's
  logs: a 1e-3 relative error asked of an angle measured to 5e-3 rad; the forward optimum, 4.82,
  is that bound), so every uncertainty channel is slack below it and the D-K iteration cannot
  lower the robust-performance peak, which sits at DC.  ``"measured"`` removes that bound (the
  integral action then zeroes the measured error); ``W_e(s) = (s / M_s + w_b) / (s + eps w_b)``: ``|S| <= 1/|W_e|``
  is the target: below ``w_b`` the error is ``eps`` times the reference or less, the sensitivity
  peak at most ``M_s``.  ``w_b`` is the target bandwidth: for ``theta`` the derived cascade's
  wheel-angle crossover (``Kp`` of PID_theta, ``pid_bandwidth_ratio`` times the theta_dot loop's
  bandwidth), for ``psi`` the derived preset's ``yaw_bandwidth``.
- control effort ``z_u = u / u_limit`` (and ``u_t / u_limit``): the duty against its limit.
- tilt rate ``z_phidot = phi_dot / phidot_max`` with the Bryson maximum ``phidot_max =
  sigma_factor sigma_phidot`` of the logs.
- measurement noise: each measurement's noise input scaled by the identified model's innovation
  standard deviation (``phi_dot``: tilt, ``theta_dot``: motor, ``theta``: ``T0`` times the motor's,
  one period of the rate noise integrated; the yaw models' for the wheel rates).

Every weight is discretised by the bilinear transform at ``T0`` (the uncertainty weights too: the
analysis evaluates them at ``s = j w``; the two agree to 2 % below 100 rad/s).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal

from ..errors import InputError, check_choice

__all__ = ["PerformanceRule", "DesignUncertainty", "actuator_weight", "covering_weight", "design_weights", "allowance_envelope", "Problem", "forward_problem", "yaw_problem", "FORWARD_MEASUREMENTS",
           "YAW_MEASUREMENTS"]

TRACKING = ("true", "measured")
"""What ``z_e`` tracks (:attr:`PerformanceRule.tracking`)."""
FORWARD_MEASUREMENTS = ("r_theta", "theta", "theta_dot", "phi_dot")
"""Inputs of the forward part of the controller, in order."""
YAW_MEASUREMENTS = ("r_psi", "psi_odo")
"""Inputs of the yaw part (``psi_odo``: the yaw angle from the wheel rates, computed by the controller)."""


@dataclass(frozen=True)
class PerformanceRule:
    """Constants of the performance weights (module docstring).

    Attributes
    ----------
    sensitivity_peak : float
        ``M_s``, the largest sensitivity the tracking weight allows (high-frequency gain ``1/M_s``).
    low_frequency_error : float
        ``eps``: the tracking weight's low-frequency gain is ``1/eps``.
    theta_bandwidth : float or None
        ``w_b`` of the wheel angle, rad/s; None: the derived cascade's wheel-angle crossover.
    psi_bandwidth : float or None
        ``w_b`` of the yaw angle, rad/s; None: the derived preset's ``yaw_bandwidth``.
    sigma_factor : float or None
        Bryson maxima ``x_max = sigma_factor sigma_x``; None: the derived preset's.
    tracking : {"measured", "true"}
        The tracked angle in ``z_e``: the measured one, noise included (default), or the true one
        (module docstring: with the true angle the noise pins the optimal gamma, and D-K cannot act).
    """

    sensitivity_peak: float = 2.0
    low_frequency_error: float = 1e-3
    theta_bandwidth: float | None = None
    psi_bandwidth: float | None = None
    sigma_factor: float | None = None
    tracking: str = "measured"

    def __post_init__(self):
        check_choice("PerformanceRule.tracking", self.tracking, TRACKING)
        for name, v in asdict(self).items():
            if name == "tracking" or (v is None and name in ("theta_bandwidth", "psi_bandwidth", "sigma_factor")):
                continue
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"PerformanceRule.{name} must be a positive number, got {v!r}")
        if not self.low_frequency_error < 1 <= self.sensitivity_peak:
            raise InputError("PerformanceRule needs low_frequency_error < 1 <= sensitivity_peak")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DesignUncertainty:
    """The allowance the synthesis is robust to besides the identified uncertainty (module docstring).

    Attributes
    ----------
    delay_samples : float
        Unmodelled actuation delay allowed, periods of ``T0`` (>= 0; the physical family adds one or
        two samples).
    gain_spread : float
        Relative low-frequency gain spread of the actuation, ``0 <= r < 1`` (the duty's gain within
        ``1 +- r``).
    order : int
        Order of the rational overbound of the design weights (1-4).
    """

    delay_samples: float = 2.0
    gain_spread: float = 0.4
    order: int = 3

    def __post_init__(self):
        for name in ("delay_samples", "gain_spread"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
                raise InputError(f"DesignUncertainty.{name} must be a non-negative number, got {v!r}")
        if not self.gain_spread < 1:
            raise InputError(f"DesignUncertainty.gain_spread must be below 1 (a gain that may vanish cannot be "
                             f"stabilised), got {self.gain_spread!r}")
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)) or not 1 <= self.order <= 4:
            raise InputError(f"DesignUncertainty.order must be an integer 1-4, got {self.order!r}")

    @property
    def active(self) -> bool:
        return self.delay_samples > 0 or self.gain_spread > 0

    def scaled(self, scale: float) -> "DesignUncertainty":
        """The allowance times ``scale`` (delay and gain spread both; the back-off of :func:`synthesize`)."""
        return DesignUncertainty(self.delay_samples * scale, self.gain_spread * scale, self.order)

    def to_dict(self) -> dict:
        return asdict(self)


def allowance_envelope(omega, T0, design: DesignUncertainty):
    """``max over w' <= w of |(1 + r) e^{-j w' d T0} - 1|`` at ``omega`` (rad/s, increasing): the error of a
    gain within ``1 +- r`` and up to ``d`` periods of extra delay (module docstring)."""
    omega = np.asarray(omega, float)
    err = np.abs((1 + design.gain_spread) * np.exp(-1j * omega * design.delay_samples * T0) - 1)
    return np.maximum.accumulate(err)


def covering_weight(target, T0: float, *, order: int, omega, lowest: float | None = None) -> dict:
    """A stable minimum-phase continuous weight whose bilinear discretisation at ``T0`` is at least
    ``target`` at every frequency of ``omega`` (verified).

    The fit is least squares in log magnitude (:func:`~sysid.synthesis.dk.fit_dscale`) on the
    bilinear transform's warped axis ``(2/T0) tan(w T0/2)``, then lifted by the largest ratio
    ``target / |W(e^{j w T0})|`` on the grid.

    Parameters
    ----------
    target : array_like
        Magnitudes to cover (> 0) at ``omega``.
    T0 : float
        s.
    order : int
        Order of the weight (1-4).
    omega : array_like
        Increasing frequencies below Nyquist, rad/s.
    lowest : float, optional
        Lowest zero or pole of the fit, rad/s (default ``min(1e-2, 10 x the grid's first warped
        frequency)``).

    Returns
    -------
    dict
        An uncertainty.json-like entry (``numerator``, ``denominator``, ``domain`` "continuous",
        ``kind`` "multiplicative") with ``check``: the grid, the fit's RMS log error, the lift and
        the smallest ratio ``|W| / target`` on the grid (>= 1).
    """
    from .dk import fit_dscale

    w, target = np.asarray(omega, float), np.asarray(target, float)
    nu = (2 / T0) * np.tan(w * T0 / 2)
    fit = fit_dscale(nu, target, order=order, lowest=min(1e-2, nu[0] * 10) if lowest is None else lowest)
    num, den = fit.tf()
    numd, dend = _bilinear_tf(num, den, T0)
    z = np.exp(1j * w * T0)
    mag = np.abs(np.polyval(numd, z) / np.polyval(dend, z))
    lift = float(np.max(target / mag))
    num = np.asarray(num, float) * lift
    ratio = float(np.min(mag * lift / target))
    if not ratio >= 1 - 1e-9:  # pragma: no cover - the lift makes it so
        raise ArithmeticError(f"the weight does not cover its target (ratio {ratio:.6g})")
    return {"numerator": num.tolist(), "denominator": np.asarray(den, float).tolist(), "domain": "continuous",
            "kind": "multiplicative",
            "check": {"grid_rad_s": [float(w[0]), float(w[-1]), int(w.size)], "rms_log_error": fit.rms_log_error,
                      "lift": lift, "min_ratio": ratio}}


def _cover_grid(T0, n=400):
    return np.logspace(-3, np.log10(np.pi / T0) - 1e-6, n)


def actuator_weight(design: DesignUncertainty, T0: float, *, n: int = 400) -> dict:
    """The actuator channel's weight: a stable minimum-phase continuous ``W_a(s)`` whose bilinear
    discretisation at ``T0`` covers :func:`allowance_envelope` on ``n`` log-spaced points from 1e-3 rad/s
    to Nyquist (verified, :func:`covering_weight`).

    Returns
    -------
    dict
        An uncertainty.json-like entry (``numerator``, ``denominator``, ``domain`` "continuous",
        ``kind`` "multiplicative") with ``check``: the grid, the fit's RMS log error, the lift applied
        and the smallest ratio ``|W_a| / envelope`` on the grid (>= 1).
    """
    w = _cover_grid(T0, n)
    out = covering_weight(allowance_envelope(w, T0, design), T0, order=design.order, omega=w)
    out["check"]["rule"] = "|W_a(e^{jwT0})| >= max_{w' <= w} |(1 + r) e^{-j w' d T0} - 1| on the grid"
    return out


def design_weights(weights, design: DesignUncertainty, T0: float, *, channels=("tilt", "motor"),
                   n: int = 400) -> dict:
    """The identified weights of ``channels`` with the allowance max-ed in: each channel's design weight
    covers ``max(|W_k|, allowance envelope)`` on ``n`` log-spaced points from 1e-3 rad/s to Nyquist
    (:func:`covering_weight` of order ``design.order``); the other entries unchanged.

    Both forward models see the same duty, so a common input perturbation ``u (1 + W_a Delta_a)`` is one
    point of the set of independent output perturbations ``G_k (1 + W'_k Delta_k)`` with
    ``|W'_k| >= |W_a|`` (``Delta_k = W_a Delta_a / W'_k``): the design weights cover both the identified
    uncertainty and the allowance, with two scalar channels (the structure of the identified weights'
    problem, which SB10AD solves; module docstring).

    Returns
    -------
    dict
        Entry name -> weight (uncertainty.json-like entries for ``channels``, with ``check`` and
        ``identified``: the identified weight's numerator and denominator).
    """
    from ..analysis.robust import _weights, weight_response

    table = _weights(weights)
    missing = [c for c in channels if c not in table]
    if missing:
        raise InputError(f"the synthesis needs the uncertainty weights of {', '.join(missing)} (uncertainty.json)")
    out = dict(table)
    w = _cover_grid(T0, n)
    env = allowance_envelope(w, T0, design)
    for c in channels:
        if _weight_kind(table[c]) != "multiplicative":
            raise InputError(f"the allowance is max-ed into multiplicative weights only; {c} is additive")
        own = np.abs(weight_response(table[c], w))
        entry = covering_weight(np.maximum(own, env), T0, order=design.order, omega=w, lowest=w[0])
        entry["check"]["rule"] = ("|W'(e^{jwT0})| >= max(|W_identified|, max_{w' <= w} |(1 + r) e^{-j w' d T0} - 1|) "
                                  "on the grid")
        entry["check"]["allowance_dominates_above_rad_s"] = (float(w[np.argmax(env >= own)])
                                                             if np.any(env >= own) else None)
        out[c] = entry
    return out


def _weight_kind(weight):
    from ..analysis.robust import _weight_spec

    return _weight_spec(weight)[3]


@dataclass(frozen=True)
class Problem:
    """A generalised plant ``[w_unc, w_perf, u] -> [z_unc, z_perf, y]`` (discrete, ``dt = T0``).

    Attributes
    ----------
    name : str
        ``"forward"`` or ``"yaw"``.
    P : control.StateSpace
        Inputs: the uncertainty channels' ``w_<ch>``, the exogenous performance inputs, the control;
        outputs: ``z_<ch>``, the performance outputs, the measurements.
    channels : tuple of str
        The uncertain models (uncertainty.json entry names), one scalar block each.
    performance_inputs, performance_outputs : tuple of str
    measurements : tuple of str
        The controller's inputs, in order.
    control : str
        ``"u"`` or ``"u_t"``.
    T0 : float
        s.
    weights : dict
        How each performance weight was set (JSON-able).
    """

    name: str
    P: object
    channels: tuple
    performance_inputs: tuple
    performance_outputs: tuple
    measurements: tuple
    control: str
    T0: float
    weights: dict

    @property
    def n_unc(self) -> int:
        return len(self.channels)

    @property
    def nmeas(self) -> int:
        return len(self.measurements)

    @property
    def blocks(self) -> tuple:
        """mu structure of the closed loop ``[w_unc, w_perf] -> [z_unc, z_perf]``: one complex scalar per
        channel and one full performance block (square after padding, see :mod:`sysid.synthesis.dk`)."""
        return (1,) * self.n_unc + (max(len(self.performance_inputs), len(self.performance_outputs)),)


def _bilinear_tf(num, den, T0):
    numd, dend, _ = signal.cont2discrete((np.atleast_1d(num), np.atleast_1d(den)), T0, method="bilinear")
    return np.ravel(numd), np.ravel(dend)


def _ss_tf(num, den, T0, name, inp, out, *, continuous=True):
    import control  # 0.3-0.5 s to import: see sysid.design.loops.thetadot_plant

    if continuous:
        num, den = _bilinear_tf(num, den, T0)
    return control.ss(control.tf(num, den, T0), inputs=[inp], outputs=[out], name=name)


def uncertainty_weight_ss(weight, T0, name, inp, out):
    """An uncertainty weight (UncertaintyWeight or uncertainty.json entry) as a discrete state space
    at ``T0`` (bilinear transform of a continuous weight)."""
    from ..analysis.robust import _weight_spec

    num, den, Ts, _ = _weight_spec(weight)
    if Ts is not None and abs(Ts - T0) > 1e-9 * T0:
        raise InputError(f"a discrete uncertainty weight at Ts = {Ts} s cannot be used at T0 = {T0} s")
    return _ss_tf(num, den, T0, name, inp, out, continuous=Ts is None)


def tracking_weight(bandwidth, rule: PerformanceRule):
    """``W_e(s) = (s / M_s + w_b) / (s + eps w_b)`` as ``(num, den)`` (module docstring)."""
    return [1 / rule.sensitivity_peak, bandwidth], [1.0, bandwidth * rule.low_frequency_error]


def _static(D, inputs, outputs, name, T0):
    import control

    D = np.atleast_2d(np.asarray(D, float))
    return control.ss(np.zeros((0, 0)), np.zeros((0, len(inputs))), np.zeros((len(outputs), 0)), D, T0,
                      inputs=list(inputs), outputs=list(outputs), name=name)


def _weights_of(weights, channels):
    from ..analysis.robust import _weights

    table = _weights(weights)
    missing = [c for c in channels if c not in table]
    if missing:
        raise InputError(f"the synthesis needs the uncertainty weights of {', '.join(missing)} (uncertainty.json)")
    return {c: table[c] for c in channels}


def _assemble(name, systems, channels, w_perf, z_perf, measurements, control_name, T0, how):
    import control

    inputs = [f"w_{c}" for c in channels] + list(w_perf) + [control_name]
    outputs = [f"z_{c}" for c in channels] + list(z_perf) + [f"y_{m}" for m in measurements]
    P = control.interconnect(systems, inplist=inputs, inputs=inputs, outlist=outputs, outputs=outputs,
                             check_unused=False, dt=T0, name=f"{name}_generalised_plant")
    return Problem(name, P, tuple(channels), tuple(w_perf), tuple(z_perf), tuple(measurements), control_name, T0,
                   how)


def forward_problem(models, weights, *, levels, u_limit, bandwidth, rule: PerformanceRule, sigma_factor,
                    actuator: dict | None = None):
    """The forward-backward channel's generalised plant (module docstring).

    Parameters
    ----------
    models : dict
        ``tilt`` (PolynomialModel) and ``motor`` (ProcessModel).
    weights : Mapping
        Uncertainty weights with the entries ``tilt`` and ``motor``.
    levels : dict
        Standard deviations of ``u``, ``phi_dot``, ``theta_dot`` in the balance logs.
    u_limit : float
        Duty limit.
    bandwidth : float
        Target wheel-angle bandwidth ``w_b``, rad/s.
    rule : PerformanceRule
    sigma_factor : float
    actuator : dict, optional
        The actuator channel's weight (:func:`actuator_weight`); None: no actuator channel.

    Returns
    -------
    Problem
    """
    import control

    from ..design import realize, realize_process

    T0 = models["tilt"].Ts
    W = _weights_of(weights, ("tilt", "motor"))
    t = realize(models["tilt"])
    phid_max = sigma_factor * float(levels["phi_dot"])
    n_phid = float(np.sqrt(models["tilt"].noise_variance))
    n_thd = float(np.sqrt(models["motor"].noise_variance))
    n_th = T0 * n_thd
    num, den = tracking_weight(bandwidth, rule)
    u_in = "u" if actuator is None else "u_act"
    systems = [
        control.ss(t.A, t.B, t.C, 0.0, T0, inputs=[u_in], outputs=["phi0"], name="tilt"),
        control.ss(*realize_process(models["motor"]), T0, inputs=[u_in], outputs=["thd0"], name="motor"),
        control.ss([[1.0]], [[T0]], [[1.0]], 0.0, T0, inputs=["theta_dot"], outputs=["theta"], name="angle"),
        uncertainty_weight_ss(W["tilt"], T0, "W_tilt", "phi0", "z_tilt"),
        uncertainty_weight_ss(W["motor"], T0, "W_motor", "thd0", "z_motor"),
        _ss_tf(num, den, T0, "W_e", "e", "z_e"),
        control.summing_junction(["phi0", "w_tilt"], "phi_dot", dt=T0, name="tilt_out"),
        control.summing_junction(["thd0", "w_motor"], "theta_dot", dt=T0, name="motor_out"),
        control.summing_junction(["r", "-y_theta" if rule.tracking == "measured" else "-theta"], "e", dt=T0,
                                 name="error"),
        _static(np.hstack((np.eye(4), np.diag([0.0, n_th, n_thd, n_phid]))),
                ["r", "theta", "theta_dot", "phi_dot", "n_r", "n_theta", "n_theta_dot", "n_phi_dot"],
                [f"y_{m}" for m in FORWARD_MEASUREMENTS], "sensors", T0),
        _static(np.diag([1 / u_limit, 1 / phid_max]), ["u", "phi_dot"], ["z_u", "z_phi_dot"], "effort", T0),
    ]
    channels = ("tilt", "motor")
    if actuator is not None:
        systems += [uncertainty_weight_ss(actuator, T0, "W_actuator", "u", "z_actuator"),
                    control.summing_junction(["u", "w_actuator"], "u_act", dt=T0, name="actuator")]
        channels += ("actuator",)
    how = {"tracking": {"signal": f"theta ({rule.tracking})", "bandwidth_rad_s": bandwidth, "numerator": num,
                        "denominator": den, "rule": f"z_e = W_e (r - {'y_theta' if rule.tracking == 'measured' else 'theta'}), "
                                "W_e(s) = (s/M_s + w_b)/(s + eps w_b)"},
           "effort": {"u_max": u_limit, "rule": "z_u = u / u_limit"},
           "tilt_rate": {"phi_dot_max": phid_max, "rule": f"z = phi_dot / ({sigma_factor:g} sigma_phi_dot)"},
           "noise": {"theta": n_th, "theta_dot": n_thd, "phi_dot": n_phid,
                     "rule": "innovation std of the tilt and motor models; theta: T0 x the motor's"}}
    if actuator is not None:
        how["actuator"] = {k: actuator[k] for k in ("numerator", "denominator", "check") if k in actuator}
    return _assemble("forward", systems, channels, ("r", "n_theta", "n_theta_dot", "n_phi_dot"),
                     ("z_e", "z_u", "z_phi_dot"), FORWARD_MEASUREMENTS, "u", T0, how)


def yaw_odometry(models, T0):
    """The controller's yaw angle from the wheel rates: ``[theta1_dot, theta2_dot] -> psi_odo`` through the
    identified yaw-rate model and ``psi_odo+ = psi_odo + T0 psi_dot_model`` (a ``control.StateSpace``)."""
    import control

    from ..design import realize_process

    psi = models["psi"]
    parts = [control.ss(*realize_process(psi, input=i), T0, inputs=[f"theta{i + 1}_dot"], outputs=[f"p{i + 1}"],
                        name=f"psi_theta{i + 1}") for i in range(2)]
    parts.append(control.ss([[1.0]], [[T0, T0]], [[1.0]], [[0.0, 0.0]], T0, inputs=["p1", "p2"],
                            outputs=["psi_odo"], name="psi_integral"))
    return control.interconnect(parts, inplist=["theta1_dot", "theta2_dot"], outlist=["psi_odo"],
                                inputs=["theta1_dot", "theta2_dot"], outputs=["psi_odo"], name="yaw_odometry")


def yaw_problem(models, weights, *, u_limit, bandwidth, rule: PerformanceRule):
    """The yaw channel's generalised plant (module docstring): ``u_t -> m1, m2`` with their weights,
    the odometry yaw angle measured, its tracking error and the effort weighted.

    Parameters
    ----------
    models : dict
        ``theta1_u1``, ``theta2_u2`` (ProcessModel ``u_t -> wheel rate``) and ``psi``.
    weights : Mapping
        Entries ``theta1_u1`` and ``theta2_u2``.
    u_limit : float
    bandwidth : float
        Target yaw bandwidth, rad/s.
    rule : PerformanceRule

    Returns
    -------
    Problem
    """
    import control

    from ..design import realize_process

    T0 = models["psi"].Ts
    W = _weights_of(weights, ("theta1_u1", "theta2_u2"))
    n1, n2 = (float(np.sqrt(models[k].noise_variance)) for k in ("theta1_u1", "theta2_u2"))
    num, den = tracking_weight(bandwidth, rule)
    odo = yaw_odometry(models, T0)
    n_psi = T0 * float(np.hypot(*(k * n for k, n in zip(models["psi"].K, (n1, n2)))))
    systems = [
        control.ss(*realize_process(models["theta1_u1"]), T0, inputs=["u_t"], outputs=["m1_0"], name="theta1_u1"),
        control.ss(*realize_process(models["theta2_u2"]), T0, inputs=["u_t"], outputs=["m2_0"], name="theta2_u2"),
        uncertainty_weight_ss(W["theta1_u1"], T0, "W1", "m1_0", "z_theta1_u1"),
        uncertainty_weight_ss(W["theta2_u2"], T0, "W2", "m2_0", "z_theta2_u2"),
        control.summing_junction(["-m1_0", "-w_theta1_u1", "n_theta1_dot"], "theta1_dot", dt=T0, name="wheel1"),
        control.summing_junction(["m2_0", "w_theta2_u2", "n_theta2_dot"], "theta2_dot", dt=T0, name="wheel2"),
        odo.copy(name="odometry"),
        _ss_tf(num, den, T0, "W_e", "e", "z_e"),
        control.summing_junction(["r", "-y_psi_odo" if rule.tracking == "measured" else "-psi_odo"], "e", dt=T0,
                                 name="error"),
        _static([[1.0, 0.0, 0.0], [0.0, 1.0, n_psi]], ["r", "psi_odo", "v3"], [f"y_{m}" for m in YAW_MEASUREMENTS],
                "sensors", T0),
        _static([[1 / u_limit]], ["u_t"], ["z_u"], "effort", T0),
    ]
    # the wheel-rate noise inputs v1, v2 scaled to the models' innovation std
    systems.append(_static(np.diag([n1, n2]), ["v1", "v2"], ["n_theta1_dot", "n_theta2_dot"], "noise", T0))
    how = {"tracking": {"signal": f"psi_odo ({rule.tracking})", "bandwidth_rad_s": bandwidth, "numerator": num,
                        "denominator": den, "rule": f"z_e = W_e (r - {'y_psi_odo' if rule.tracking == 'measured' else 'psi_odo'}), "
                                "W_e(s) = (s/M_s + w_b)/(s + eps w_b)"},
           "effort": {"u_max": u_limit, "rule": "z_u = u_t / u_limit"},
           "noise": {"theta1_dot": n1, "theta2_dot": n2, "psi_odo": n_psi,
                     "rule": "innovation std of the yaw motor models; psi_odo: T0 x the yaw-rate model's gains "
                             "times them"}}
    return _assemble("yaw", systems, ("theta1_u1", "theta2_u2"), ("r", "v1", "v2", "v3"), ("z_e", "z_u"),
                     YAW_MEASUREMENTS, "u_t", T0, how)
