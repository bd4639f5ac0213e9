r"""Presets of the cascade design: the paper's numbers, and weights derived from the robot at hand.

``"paper"`` -- :class:`~sysid.design.options.CascadeOptions` defaults: the paper's weights,
its integral state on ``phi_dot`` and its ``theta_dot`` plant (14) x BJ.  They were tuned for
the paper's robot and signal units.

``"derived"`` (default) -- every number from the identified models and the signal levels of the
balance logs (``sigma_x``: standard deviation of signal ``x`` after detrending), with Bryson's
rule (a weight is one over the square of the largest acceptable value) and the maxima
``x_max = sigma_factor sigma_x`` (the constants are the fields of :class:`DerivedRule`):

- LQR_phidot: no integral state (the tilt model's ``u -> phi_dot`` has a zero at ``z = 1``;
  see the README, "Controller design"), ``Q = C'C / phidot_max^2``, ``R = 1 / u_limit^2``;
  KF_phidot: the identified noise model (process noise ``J J'``, measurement variance the
  innovation variance ``lambda`` of the tilt model), i.e. the model's own predictor.
- LQR_thetadot on the ``"motor"`` plant: ``Q = diag((w_i / thetadot_max)^2, 1 / thetadot_max^2)``
  with the integral bandwidth ``w_i = thetadot_integral_bandwidth`` (the integral state's
  largest value is ``thetadot_max / w_i``), ``R = 1 / phidot_max^2`` (``r_phidot`` is a tilt
  rate); KF_thetadot: measurement variance the motor model's noise variance, process noise
  ``sigma_u^2`` at the duty.
  Its integrator integrates the measured ``theta_dot`` (``integrate="measurement"``): the
  paper's integral of the estimate leaves a static wheel-angle error under a constant gyro bias
  (about 0.07 rad for a 5 mrad/s bias on the simulated NXTway), because KF_thetadot's model
  cannot explain the duty the bias causes in the inner loop.
- PID_theta: ``Kp = pid_bandwidth_ratio w_b`` with ``w_b`` the -3 dB bandwidth of the designed
  ``theta_dot`` loop, so the wheel-angle loop crosses over below it; ``Ki = Kd = 0`` because the
  ``theta_dot`` loop's integrator already gives zero static error in ``theta`` (the same
  redundancy as the paper's integral of ``phi_dot``) and it damps ``theta`` itself.
- PI_psi (with yaw models): crossover ``w_psi = yaw_bandwidth``: ``Kp = w_psi / g`` with the yaw gain
  ``g = K_psi2 K_2 - K_psi1 K_1`` (rad/s of ``psi_dot`` per duty of ``u_t``, from the motor and
  yaw-rate models), ``Ki = Kp w_psi / yaw_pi_zero_factor`` (the PI's zero a decade below the
  crossover); KF_psi: measurement variance the yaw-rate model's noise variance, ``D_theta`` the
  wheel-rate models' noise variance.
- KF_psi's structure: ``"odometry"`` when the wheel radius and the track width are given
  (:func:`derived_options`), otherwise the paper's (they are not in the logs).  Closed on both
  simulated robots (three identifications each) the odometry structure ends a 0.3 rad yaw step
  within 0.25 % of it 25 s later, with ideal and with the simulator's noisy, drifting sensors, and
  a robot standing still with a 0.01 rad/s gyro bias keeps its heading; the paper's, whose bias
  estimate takes the identified yaw models' error for bias, ends the step 1.5-4.8 % off with ideal
  sensors and 10-12 % with the drifting ones, and the robot standing still turns by 0.19-0.22 rad
  in 30 s (README, "Controller design"; ``bench/closed_loop.py``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from ..errors import InputError
from .frequency import bandwidth
from .loops import Loops, design_loops
from .options import CascadeOptions

__all__ = ["PRESETS", "DerivedRule", "Derived", "derived_options"]

PRESETS = ("derived", "paper")


@dataclass(frozen=True)
class DerivedRule:
    """The constants of the ``"derived"`` preset's rules (module docstring).

    Attributes
    ----------
    sigma_factor : float
        Bryson maxima ``x_max = sigma_factor sigma_x``.
    thetadot_integral_bandwidth : float
        ``w_i``, rad/s: the theta_dot integral state's weight is ``(w_i / thetadot_max)^2``.
    pid_bandwidth_ratio : float
        ``Kp`` of PID_theta as a fraction of the theta_dot loop's -3 dB bandwidth.
    yaw_bandwidth : float
        ``w_psi``, rad/s: crossover of the yaw-angle loop.
    yaw_pi_zero_factor : float
        PI_psi's zero ``Ki / Kp`` lies this factor below ``w_psi`` (``Ki = Kp w_psi /
        yaw_pi_zero_factor``): a decade, so that the integral action, which only has to remove
        the static error, adds little phase lag at the crossover.
    """

    sigma_factor: float = 3.0
    thetadot_integral_bandwidth: float = 3.0
    pid_bandwidth_ratio: float = 0.25
    yaw_bandwidth: float = 2.0
    yaw_pi_zero_factor: float = 10.0

    def __post_init__(self):
        for name, v in asdict(self).items():
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"DerivedRule.{name} must be a positive number, got {v!r}")

LEVEL_SIGNALS = ("u", "phi_dot", "theta_dot")


def _levels(levels):
    if levels is None:
        raise InputError("the 'derived' preset needs the signal levels of the balance logs (models.json "
                         "'signal_levels', written by identify); use preset='paper' or explicit options")
    missing = [k for k in LEVEL_SIGNALS if k not in levels]
    if missing:
        raise InputError(f"signal_levels lacks {', '.join(missing)}; expected standard deviations of "
                         f"{', '.join(LEVEL_SIGNALS)}")
    out = {k: float(levels[k]) for k in LEVEL_SIGNALS}
    bad = [k for k, v in out.items() if not (np.isfinite(v) and v > 0)]
    if bad:
        raise InputError(f"signal_levels must be positive standard deviations; got {', '.join(bad)} = "
                         f"{', '.join(str(out[k]) for k in bad)}")
    return out


@dataclass(frozen=True)
class Derived:
    """The ``"derived"`` preset for a set of models: the options and how each number came.

    Attributes
    ----------
    options : CascadeOptions
    derivation : dict
        The inputs and rules used (written to controller.json as ``derivation``).
    loops : Loops
        :func:`~sysid.design.loops.design_loops` for ``options`` (the PID and PI gains do not enter
        them), so that the cascade need not design them again.
    """

    options: CascadeOptions
    derivation: dict
    loops: Loops


def derived_options(models: dict, levels: dict | None, *, u_limit: float | None = None,
                    rule: DerivedRule | None = None, yaw_structure: str | None = None,
                    wheel_radius: float | None = None, track_width: float | None = None) -> Derived:
    """The ``"derived"`` preset's :class:`~sysid.design.options.CascadeOptions` for these models.

    Parameters
    ----------
    models : dict
        As for :func:`~sysid.design.cascade.design_cascade`; needs ``tilt`` and ``motor``.
    levels : dict
        Standard deviations of ``u`` (duty), ``phi_dot`` and ``theta_dot`` (rad/s) in the balance logs.
    u_limit : float, optional
        Saturation of ``u1`` and ``u2`` in the logs' units (duty; volts for the Mini Segway logs);
        default ``CascadeOptions.u_limit``.
    rule : DerivedRule, optional
        The rules' constants (default ``DerivedRule()``).
    yaw_structure : {"paper", "odometry"}, optional
        KF_psi's structure; default ``"odometry"`` when ``wheel_radius`` and ``track_width`` are
        both given, else ``"paper"`` (module docstring).
    wheel_radius, track_width : float, optional
        The robot's wheel radius and track width, m (the ``"odometry"`` structure needs both).

    Returns
    -------
    Derived
    """
    c = rule or DerivedRule()
    lv = _levels(levels)
    if "tilt" not in models or "motor" not in models:
        raise InputError("the 'derived' preset needs the tilt (u -> phi_dot) and motor (u -> theta_dot) models "
                         "from balance logs")
    if u_limit is None:
        u_limit = CascadeOptions.u_limit
    if not (np.isfinite(u_limit) and u_limit > 0):
        raise InputError(f"u_limit must be a positive number (the duty limit in the logs' units), got {u_limit}")
    known = wheel_radius is not None and track_width is not None
    if yaw_structure is None:
        yaw_structure = "odometry" if known else "paper"
        yaw_rule = ("odometry: the wheel radius and the track width are known" if known else
                    "paper: the wheel radius and the track width are unknown (give them for 'odometry')")
    else:
        yaw_rule = "chosen explicitly"
    base = CascadeOptions(u_limit=float(u_limit), yaw_structure=yaw_structure, wheel_radius=wheel_radius,
                          track_width=track_width)
    u_max = base.u_limit
    phid_max = c.sigma_factor * lv["phi_dot"]
    thd_max = c.sigma_factor * lv["theta_dot"]
    o = replace(
        base,
        phidot_integral=False, q_phidot_integral=0.0, q_phidot_output=1 / phid_max**2, r_phidot=1 / u_max**2,
        kf_phidot_rv=float(models["tilt"].noise_variance),
        thetadot_plant="motor", integrate="measurement",
        q_thetadot_integral=(c.thetadot_integral_bandwidth / thd_max) ** 2, q_thetadot_output=1 / thd_max**2,
        r_thetadot=1 / phid_max**2, kf_thetadot_rv=float(models["motor"].noise_variance),
        kf_thetadot_qw=lv["u"] ** 2,
        pid_ki=0.0, pid_kd=0.0,
    )
    loops = design_loops(models, o)
    sv = loops.thetadot
    w_b = bandwidth(sv.A_cl, sv.G_cl, sv.C_y, models["tilt"].Ts)
    o = replace(o, pid_kp=c.pid_bandwidth_ratio * w_b)
    how = {
        "preset": "derived", "rule": asdict(c),
        "signal_levels": lv,
        "maxima": {"u": u_max, "phi_dot": phid_max, "theta_dot": thd_max,
                   "rule": f"Bryson: weight = 1/max^2, max = {c.sigma_factor:g} x standard deviation in the logs"},
        "thetadot_integral_bandwidth_rad_s": c.thetadot_integral_bandwidth,
        "thetadot_bandwidth_rad_s": w_b,
        "pid_rule": f"Kp = {c.pid_bandwidth_ratio:g} x theta_dot loop bandwidth; Ki = Kd = 0",
        "yaw_structure": {"structure": yaw_structure, "rule": yaw_rule, "wheel_radius_m": wheel_radius,
                          "track_width_m": track_width},
    }
    yaw = ("psi", "theta1_u1", "theta2_u2")
    if all(k in models for k in yaw):
        psi, m1, m2 = (models[k] for k in yaw)
        g = psi.K[1] * m2.K[0] - psi.K[0] * m1.K[0]
        if not g > 0:
            raise InputError(f"the yaw models give a yaw gain g = K_psi2 K_2 - K_psi1 K_1 = {g:.4g} <= 0 "
                             "(psi_dot per duty of u_t); check the sign convention of the yaw logs")
        kp = c.yaw_bandwidth / g
        o = replace(o, pi_psi_kp=kp, pi_psi_ki=kp * c.yaw_bandwidth / c.yaw_pi_zero_factor,
                    kf_psi_rv=float(psi.noise_variance) if psi.noise_variance > 0 else base.kf_psi_rv,
                    D_theta=float(np.mean([m1.noise_variance, m2.noise_variance])) or base.D_theta)
        how.update(yaw_gain=g, yaw_bandwidth_rad_s=c.yaw_bandwidth,
                   pi_psi_rule=f"Kp = yaw bandwidth / yaw gain, Ki = Kp x bandwidth / {c.yaw_pi_zero_factor:g}")
    else:
        how["pi_psi_rule"] = "yaw models incomplete: the paper's PI_psi numbers"
    return Derived(o, how, loops)
