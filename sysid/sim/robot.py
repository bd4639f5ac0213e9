r"""Nonlinear dynamics of a two-wheeled inverted pendulum driven by two DC motors.

Derivation (after Y. Yamamoto, "NXTway-GS Model-Based Design", 2008)
--------------------------------------------------------------------
Generalised coordinates: ``theta`` the mean wheel angle (rad, w.r.t. the
ground), ``phi`` the body tilt (rad, 0 = upright, positive when the top
leans in the direction of positive ``theta``) and ``psi`` the yaw (rad,
positive counter-clockwise seen from above).  The left/right wheel angles are
``theta_l = theta - (W / 2R) psi`` and ``theta_r = theta + (W / 2R) psi``.

With wheel mass ``m``, radius ``R``, inertia ``Jw``; body mass ``M``, centre
of mass at distance ``L`` above the axle, pitch inertia ``J_phi`` and yaw
inertia ``J_psi``; motor rotor inertia ``Jm`` behind a gear ratio ``n``;
wheel spacing ``W``; the kinetic energy

.. math::
   T = \tfrac12 (2m + M) R^2 \dot\theta^2 + Jw \dot\theta^2 + M L R \cos\phi\,\dot\theta\dot\phi
       + \tfrac12 (M L^2 + J_\phi) \dot\phi^2 + n^2 Jm (\dot\theta - \dot\phi)^2 + (\text{yaw terms})

and potential ``V = M g L cos(phi)`` give, by Lagrange's equations,

.. math::
   [(2m + M) R^2 + 2 Jw + 2 n^2 Jm]\,\ddot\theta + (M L R \cos\phi - 2 n^2 Jm)\,\ddot\phi
       - M L R \dot\phi^2 \sin\phi = F_\theta

   (M L R \cos\phi - 2 n^2 Jm)\,\ddot\theta + (M L^2 + J_\phi + 2 n^2 Jm)\,\ddot\phi
       - M g L \sin\phi - M L^2 \dot\psi^2 \sin\phi\cos\phi = F_\phi

   [\tfrac12 m W^2 + J_\psi + \tfrac{W^2}{2R^2}(Jw + n^2 Jm) + M L^2 \sin^2\phi]\,\ddot\psi
       + 2 M L^2 \dot\phi\dot\psi \sin\phi\cos\phi = F_\psi

The generalised forces come from the DC motors (torque ``n Kt i``, armature
current ``i = (v - n Kb (wheel rate - tilt rate)) / Rm``, inductance
neglected), viscous friction ``fm`` between body and motor and ``fw``
between wheel and floor.  With ``alpha = n Kt / Rm`` and
``beta = n^2 Kt Kb / Rm + fm``:

.. math::
   F_\theta = \alpha (v_l + v_r) - 2(\beta + f_w)\dot\theta + 2\beta\dot\phi

   F_\phi = -\alpha (v_l + v_r) + 2\beta\dot\theta - 2\beta\dot\phi

   F_\psi = \tfrac{W}{2R}\alpha (v_r - v_l) - \tfrac{W^2}{2R^2}(\beta + f_w)\dot\psi

(Yamamoto writes ``Kb`` and ``Kt`` referred to the wheel with n = 1; here
``Kb`` and ``Kt`` are the motor's own constants and ``n`` the gear ratio, so
the back-EMF term carries ``n^2``.)  The motor voltage is the PWM duty times
``V_battery / pwm_full_scale``; the duty is limited to ``+-duty_limit``.

State vector used throughout: ``x = [theta, phi, psi, theta_dot, phi_dot, psi_dot]``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import check_choice

__all__ = ["RobotParams", "NXTWAY_GS", "MINI_SEGWAY", "ROBOTS", "get_robot", "derivatives", "linearize",
           "duty_to_voltage"]


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of a two-wheeled robot (SI units).

    Attributes
    ----------
    name : str
    m : float
        Mass of one wheel, kg.
    R : float
        Wheel radius, m.
    Jw : float
        Inertia of one wheel about its axle, kg m^2.
    M : float
        Body mass, kg.
    W : float
        Wheel spacing (track width), m.
    L : float
        Axle to body centre of mass, m.
    J_phi : float
        Body pitch inertia about the centre of mass, kg m^2.
    J_psi : float
        Body yaw inertia, kg m^2.
    Jm : float
        Motor rotor inertia, kg m^2.
    Rm : float
        Armature resistance, ohm.
    Kb : float
        Back-EMF constant, V s / rad (motor side).
    Kt : float
        Torque constant, N m / A (motor side).
    n : float
        Gear ratio.
    fm : float
        Viscous friction body-motor, N m s / rad (wheel side).
    fw : float
        Viscous friction wheel-floor, N m s / rad.
    V_battery : float
        Battery voltage, V.
    pwm_full_scale : float
        Duty value that gives the full battery voltage.
    duty_limit : float
        Saturation of the duty command (the paper's +-50).
    encoder_cpr : int
        Encoder counts per wheel revolution.
    g : float
        Gravity, m/s^2.
    note : str
        Where the numbers come from.
    """

    name: str
    m: float
    R: float
    Jw: float
    M: float
    W: float
    L: float
    J_phi: float
    J_psi: float
    Jm: float
    Rm: float
    Kb: float
    Kt: float
    n: float
    fm: float
    fw: float
    V_battery: float
    pwm_full_scale: float = 100.0
    duty_limit: float = 50.0
    encoder_cpr: int = 360
    g: float = 9.81
    note: str = ""

    def to_dict(self):
        return asdict(self)


# Yamamoto's NXTway-GS numbers; Kb, Kt are his wheel-referred constants with n = 1.
NXTWAY_GS = RobotParams(
    name="nxtway_gs",
    m=0.03, R=0.04, Jw=0.03 * 0.04**2 / 2,
    M=0.6, W=0.14, L=0.144 / 2, J_phi=0.6 * (0.144 / 2) ** 2 / 3, J_psi=0.6 * (0.14**2 + 0.04**2) / 12,
    Jm=1e-5, Rm=6.69, Kb=0.468, Kt=0.317, n=1.0, fm=0.0022, fw=0.0,
    V_battery=8.0, pwm_full_scale=100.0, duty_limit=50.0, encoder_cpr=360,
    note="LEGO NXTway-GS, parameters of Yamamoto (2008); battery 8 V at 100 % duty",
)

# Mini Segway (github pichim/Mini_Segway): r and b from its parameter file; the rest chosen to be
# plausible for a 12 V, 47:1 geared DC motor robot (no-load wheel speed about 24 rad/s at 12 V,
# stall torque about 2.4 N m at the wheel) of about 1 kg.
MINI_SEGWAY = RobotParams(
    name="mini_segway",
    m=0.05, R=0.0415, Jw=0.05 * 0.0415**2 / 2,
    M=0.9, W=0.174, L=0.06, J_phi=0.9 * 0.12**2 / 12, J_psi=0.9 * (0.174**2 + 0.06**2) / 12,
    Jm=3e-7, Rm=2.2, Kb=0.0106, Kt=0.0106, n=47.0, fm=0.01, fw=0.0,
    V_battery=12.0, pwm_full_scale=100.0, duty_limit=50.0, encoder_cpr=64 * 47,
    note="Mini Segway: R = 0.0415 m and W = 0.174 m from the robot's repository; masses, inertias and "
         "motor constants chosen plausibly (assumed, not measured)",
)

ROBOTS = {p.name: p for p in (NXTWAY_GS, MINI_SEGWAY)}


def get_robot(name):
    """Return a parameter set by name (``nxtway_gs`` or ``mini_segway``)."""
    check_choice("robot", name, tuple(ROBOTS))
    return ROBOTS[name]


def duty_to_voltage(p, duty):
    """Motor voltage for a PWM duty after saturation at ``+-duty_limit``."""
    d = min(max(duty, -p.duty_limit), p.duty_limit)
    return d * p.V_battery / p.pwm_full_scale


def _coefficients(p):
    alpha = p.n * p.Kt / p.Rm
    beta = p.n**2 * p.Kt * p.Kb / p.Rm + p.fm
    return alpha, beta


def derivatives(p, x, v_l, v_r):
    """Time derivative of the state for motor voltages ``v_l``, ``v_r`` (V).

    Parameters
    ----------
    p : RobotParams
    x : sequence of 6 floats
        ``[theta, phi, psi, theta_dot, phi_dot, psi_dot]``.
    v_l, v_r : float

    Returns
    -------
    list of 6 floats
    """
    _, phi, _, th_d, ph_d, ps_d = x
    alpha, beta = _coefficients(p)
    s, c = math.sin(phi), math.cos(phi)
    n2Jm = p.n**2 * p.Jm
    m11 = (2 * p.m + p.M) * p.R**2 + 2 * p.Jw + 2 * n2Jm
    m12 = p.M * p.L * p.R * c - 2 * n2Jm
    m22 = p.M * p.L**2 + p.J_phi + 2 * n2Jm
    vs = v_l + v_r
    f1 = alpha * vs - 2 * (beta + p.fw) * th_d + 2 * beta * ph_d + p.M * p.L * p.R * ph_d**2 * s
    f2 = (-alpha * vs + 2 * beta * th_d - 2 * beta * ph_d + p.M * p.g * p.L * s
          + p.M * p.L**2 * ps_d**2 * s * c)
    det = m11 * m22 - m12 * m12
    th_dd = (m22 * f1 - m12 * f2) / det
    ph_dd = (m11 * f2 - m12 * f1) / det
    k = p.W / (2 * p.R)
    j3 = 0.5 * p.m * p.W**2 + p.J_psi + 2 * k**2 * (p.Jw + n2Jm) + p.M * p.L**2 * s * s
    f3 = k * alpha * (v_r - v_l) - 2 * k**2 * (beta + p.fw) * ps_d - 2 * p.M * p.L**2 * ph_d * ps_d * s * c
    ps_dd = f3 / j3
    return [th_d, ph_d, ps_d, th_dd, ph_dd, ps_dd]


def linearize(p):
    """Continuous-time linearisation at the upright equilibrium (closed form).

    Returns
    -------
    A : ndarray, shape (6, 6)
    B : ndarray, shape (6, 2)
        Inputs ``[v_l, v_r]`` in volts.
    """
    alpha, beta = _coefficients(p)
    n2Jm = p.n**2 * p.Jm
    Mm = np.array([
        [(2 * p.m + p.M) * p.R**2 + 2 * p.Jw + 2 * n2Jm, p.M * p.L * p.R - 2 * n2Jm],
        [p.M * p.L * p.R - 2 * n2Jm, p.M * p.L**2 + p.J_phi + 2 * n2Jm],
    ])
    Minv = np.linalg.inv(Mm)
    # forces as linear functions of [theta, phi, theta_dot, phi_dot] and v_sum
    Fx = np.array([[0, 0, -2 * (beta + p.fw), 2 * beta], [0, p.M * p.g * p.L, 2 * beta, -2 * beta]])
    Fv = np.array([alpha, -alpha])
    k = p.W / (2 * p.R)
    j3 = 0.5 * p.m * p.W**2 + p.J_psi + 2 * k**2 * (p.Jw + n2Jm)
    A = np.zeros((6, 6))
    A[0:3, 3:6] = np.eye(3)
    acc = Minv @ Fx  # rows: theta_dd, phi_dd; cols: theta, phi, theta_dot, phi_dot
    A[3:5, [0, 1, 3, 4]] = acc
    A[5, 5] = -2 * k**2 * (beta + p.fw) / j3
    B = np.zeros((6, 2))
    B[3:5, 0] = B[3:5, 1] = Minv @ Fv
    B[5, 0], B[5, 1] = -k * alpha / j3, k * alpha / j3
    return A, B
