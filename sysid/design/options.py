"""Every number and structural choice of the cascade design: :class:`CascadeOptions`.

Its defaults are the paper's weights and structure (the ``"paper"`` preset); the ``"derived"``
preset replaces them by numbers computed from the robot at hand (:mod:`sysid.design.presets`).
Nothing else in the package writes these numbers again: the building blocks take their defaults
from :data:`PAPER`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError, check_choice
from .servo import INTEGRATE

__all__ = ["CascadeOptions", "PAPER", "THETADOT_PLANTS", "YAW_STRUCTURES"]

THETADOT_PLANTS = ("bj", "motor")
YAW_STRUCTURES = ("paper", "odometry")


@dataclass(frozen=True)
class CascadeOptions:
    """Every weight, gain and structural choice of the cascade (the defaults are the paper's).

    Units: duty for ``u`` and ``u_t``, rad/s for rates, rad for angles.

    Attributes
    ----------
    phidot_integral : bool
        Integral state on ``phi_dot`` in LQR_phidot (the paper) or the LQ tracker without it.
    q_phidot_integral, q_phidot_output, r_phidot : float
        LQR_phidot: ``Q = diag(q_phidot_integral, q_phidot_output C'C)``, ``R = r_phidot``.
    kf_phidot_rv : float
        KF_phidot measurement-noise variance, (rad/s)^2.
    reduced_order : int
        States of the reduced tilt loop (14).
    tilt_order : int or None
        Reduce the tilt model's realisation (1) to this many states (balanced truncation,
        unstable modes kept) before LQR_phidot and KF_phidot are designed; None: full order (9
        for ARMAX(7,7,7,3), the paper).
    integrate : {"estimate", "measurement"}
        What the integral states of both LQRs integrate: ``r - C x_hat`` (the paper's (9), (16))
        or ``r - y`` with the measured ``phi_dot``/``theta_dot`` (see :mod:`sysid.design.servo`).
    thetadot_plant : {"bj", "motor"}
        The plant LQR_thetadot is designed on (see :mod:`sysid.design.loops`).
    wheel_order : int or None
        ``"bj"`` plant: reduce the wheel model's realisation (2) (order 10 for BJ(3,3,3,7,1),
        noise input included) to this many states by balanced truncation; the paper's 6 give its
        8-state ``theta_dot`` plant (15) and, with the tilt model's 9, its "Kalman filter of 17th
        order".  None keeps the full realisation.
    q_thetadot_integral, q_thetadot_output, r_thetadot : float
        LQR_thetadot weights; ``r_thetadot`` weighs its output ``r_phidot``.
    kf_thetadot_rv : float
        KF_thetadot measurement-noise variance, (rad/s)^2.
    kf_thetadot_qw : float
        ``"motor"`` plant: variance of the process noise at the duty input, duty^2 (the ``"bj"``
        plant takes it from the wheel model's noise model).
    pid_kp, pid_ki, pid_kd : float
        PID_theta, 1/s, 1/s^2, 1 (``r_thetadot`` in rad/s from ``theta`` in rad).
    pi_psi_kp, pi_psi_ki : float
        PI_psi, duty/rad and duty/(rad s).
    yaw_structure : {"paper", "odometry"}
        KF_psi's structure (:mod:`sysid.design.yaw`): ``"paper"``, (22)-(26), predicts the yaw
        rate from the wheel rates through the identified yaw models, so their error is taken for
        gyro bias while the robot turns; ``"odometry"`` compares the integrated gyro with the
        wheel-odometry yaw angle ``(r/b)(theta2 - theta1)`` (``r = wheel_radius``, ``b =
        track_width``, both needed), which keeps the bias observable without absorbing real
        rotation.
    wheel_radius, track_width : float or None
        Wheel radius ``r`` and track width ``b`` (distance between the wheels' contact points),
        m; only their ratio enters.  None: unknown (the ``"odometry"`` structure then refuses).
    D_theta : float
        KF_psi: variance of the wheel-rate inputs' noise, (rad/s)^2 (the ``"odometry"``
        structure takes the odometry angle's noise variance as ``(r/b)^2 T0^2 D_theta``: wheel
        rates differenced from counts).
    bias_b : float
        KF_psi: the bias random walk ``b+ = b + bias_b T0 v`` of (23), rad/s^2.
    kf_psi_rv : float
        KF_psi measurement-noise variance of the yaw gyro, (rad/s)^2.
    u_limit : float
        Saturation of ``u1`` and ``u2``, duty (the logs' units: volts for the Mini Segway logs).
    """

    phidot_integral: bool = True
    q_phidot_integral: float = 4000.0
    q_phidot_output: float = 2.0
    r_phidot: float = 3.0
    kf_phidot_rv: float = 1e-5
    reduced_order: int = 2
    tilt_order: int | None = None
    integrate: str = "estimate"
    thetadot_plant: str = "bj"
    wheel_order: int | None = 6
    q_thetadot_integral: float = 30.0
    q_thetadot_output: float = 10.0
    r_thetadot: float = 30.0
    kf_thetadot_rv: float = 1e-5
    kf_thetadot_qw: float = 1.0
    pid_kp: float = 1.5
    pid_ki: float = 0.05
    pid_kd: float = 0.07
    pi_psi_kp: float = 2.0
    pi_psi_ki: float = 0.01
    yaw_structure: str = "paper"
    wheel_radius: float | None = None
    track_width: float | None = None
    D_theta: float = 9.0
    bias_b: float = 0.02
    kf_psi_rv: float = 1e-5
    u_limit: float = 50.0

    def __post_init__(self):
        check_choice("thetadot_plant", self.thetadot_plant, THETADOT_PLANTS)
        check_choice("integrate", self.integrate, INTEGRATE)
        check_choice("yaw_structure", self.yaw_structure, YAW_STRUCTURES)
        for name in ("q_phidot_output", "r_phidot", "kf_phidot_rv", "q_thetadot_output", "r_thetadot",
                     "kf_thetadot_rv", "kf_thetadot_qw", "D_theta", "kf_psi_rv", "u_limit"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"CascadeOptions.{name} must be a positive number, got {v!r}")
        for name in ("q_phidot_integral", "q_thetadot_integral", "pid_kp", "pid_ki", "pid_kd", "pi_psi_kp",
                     "pi_psi_ki", "bias_b"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InputError(f"CascadeOptions.{name} must be a number >= 0, got {v!r}")
        if not (isinstance(self.reduced_order, int) and self.reduced_order >= 1):
            raise InputError(f"CascadeOptions.reduced_order must be a positive integer, got {self.reduced_order!r}")
        for name in ("wheel_order", "tilt_order"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and v >= 1):
                raise InputError(f"CascadeOptions.{name} must be a positive integer or None, got {v!r}")
        for name in ("wheel_radius", "track_width"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"CascadeOptions.{name} must be a positive length in m or None, got {v!r}")
        if self.yaw_structure == "odometry" and (self.wheel_radius is None or self.track_width is None):
            raise InputError("CascadeOptions.yaw_structure 'odometry' needs the robot's wheel_radius and track_width "
                             "(m; for a simulated robot sysid.sim.get_robot(name).R and .W); they are unknown here "
                             "(use yaw_structure='paper' without them)")

    def to_dict(self) -> dict:
        return asdict(self)


PAPER = CascadeOptions()  # the paper's weights and structure (the "paper" preset)
