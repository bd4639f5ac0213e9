"""The simulator's own stabilising DSP controller, designed on the linearised physical model.

This is the controller under which the identification experiments run (the
robot must balance while the data are logged); it is not the cascade that
sysid designs from identified models.

- Forward-backward: discrete LQR on ``[theta, phi, theta_dot, phi_dot]``
  (plus the actuator-delay states) for the common duty ``u``, weights by
  Bryson's rule from the maximum values in :class:`StabilizerParams`, with a
  steady-state Kalman filter (current-estimate form) on the encoder angle
  (wheel relative to body, ``theta - phi``), the tilt estimate and the tilt
  gyro.  Feeding back encoder-difference rates directly does not work: their
  half-sample lag on the fast motor mode destabilises the loop.
- Yaw: discrete LQR on ``[psi, psi_dot]`` for the differential duty ``u_t``,
  with a Kalman filter on the encoder difference (``(W/R) psi``) and the yaw gyro.

Duty convention: ``u1 = u - u_t`` (left), ``u2 = u + u_t`` (right), so a
positive ``u_t`` turns the robot counter-clockwise (positive ``psi_dot``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import signal

from ..design.riccati import dlqr, kalman_current
from .robot import linearize
from .sensors import SensorParams

__all__ = ["StabilizerParams", "Stabilizer", "design_stabilizer", "planar_model"]


@dataclass(frozen=True)
class StabilizerParams:
    """Bryson's-rule maxima for the stabiliser's LQR weights.

    ``input_noise_std`` (duty) is the process noise the Kalman filters assume
    on the input channel.
    """

    theta_max: float = 1.0
    phi_max: float = 0.05
    theta_dot_max: float = 10.0
    phi_dot_max: float = 1.0
    u_max: float = 15.0
    psi_max: float = 0.5
    psi_dot_max: float = 5.0
    ut_max: float = 10.0
    input_noise_std: float = 2.0

    def to_dict(self):
        return asdict(self)


def planar_continuous(robot):
    """Continuous planar linearisation from duty ``u`` (both wheels), state ``[theta, phi, theta_dot, phi_dot]``."""
    A, B = linearize(robot)
    idx = [0, 1, 3, 4]
    gain = robot.V_battery / robot.pwm_full_scale
    return A[np.ix_(idx, idx)], (B[idx, 0] + B[idx, 1])[:, None] * gain


def planar_model(robot, T0, delay):
    """Discrete planar model from duty ``u`` (both wheels) with ``delay`` samples of input delay.

    Returns ``(Ad, Bd)`` for the state ``[theta, phi, theta_dot, phi_dot, u(k-delay) ... u(k-1)]``.
    """
    Ac, Bc = planar_continuous(robot)
    Ad, Bd, *_ = signal.cont2discrete((Ac, Bc, np.eye(4), np.zeros((4, 1))), T0, method="zoh")
    return add_input_delay(Ad, Bd, delay)


def _yaw_model(robot, T0, delay):
    A, B = linearize(robot)
    gain = robot.V_battery / robot.pwm_full_scale
    Ac = A[np.ix_([2, 5], [2, 5])]
    Bc = ((B[[2, 5], 1] - B[[2, 5], 0]) * gain)[:, None]  # u_t: +on the right, -on the left
    Ad, Bd, *_ = signal.cont2discrete((Ac, Bc, np.eye(2), np.zeros((2, 1))), T0, method="zoh")
    return add_input_delay(Ad, Bd, delay)


def add_input_delay(Ad, Bd, d):
    """``(Ad, Bd)`` with ``d`` samples of input delay: the stored inputs ``u(k-d) .. u(k-1)`` follow the state."""
    n = Ad.shape[0]
    if d == 0:
        return Ad, Bd
    A = np.zeros((n + d, n + d))
    A[:n, :n] = Ad
    A[:n, n : n + 1] = Bd  # the oldest stored input acts now
    for i in range(d - 1):
        A[n + i, n + i + 1] = 1.0
    B = np.zeros((n + d, 1))
    B[-1, 0] = 1.0
    return A, B


# process-noise variance the stabiliser's filters add on every state, so that the Riccati
# equation stays well posed for states the input channel does not reach (the delay line)
INPUT_NOISE_FLOOR = 1e-9


def _input_noise(B, variance):
    """Process-noise covariance of noise of ``variance`` on the input channel ``B``, plus the floor."""
    return variance * (B @ B.T) + INPUT_NOISE_FLOOR * np.eye(B.shape[0])


class Stabilizer:
    """LQG stabiliser of the simulator's DSP: gains, filter gains and the estimator state.

    Use :meth:`reset` before a run and :meth:`control` once per period.
    """

    def __init__(self, robot, T0, delay, K_planar, L_planar, K_yaw, L_yaw):
        self.robot, self.T0, self.delay = robot, T0, delay
        self.K_planar, self.L_planar, self.K_yaw, self.L_yaw = K_planar, L_planar, K_yaw, L_yaw
        self.Ap, self.Bp = planar_model(robot, T0, delay)
        self.Ay, self.By = _yaw_model(robot, T0, delay)
        self.Cp, self.Cy = _planar_outputs(delay), _yaw_outputs(robot, delay)
        self.reset()

    def reset(self, tilt=0.0):
        self.xp = np.zeros(self.Ap.shape[0])
        self.xp[1] = tilt
        self.xy = np.zeros(self.Ay.shape[0])

    def control(self, y_planar, y_yaw):
        """Measurement update, then the commands ``(u, u_t)`` in duty.

        ``y_planar = [theta - phi (encoders), phi (tilt estimate), phi_dot (gyro)]``;
        ``y_yaw = [theta_r - theta_l (encoders), psi_dot (gyro)]``.
        """
        self.xp = self.xp + self.L_planar @ (y_planar - self.Cp @ self.xp)
        self.xy = self.xy + self.L_yaw @ (y_yaw - self.Cy @ self.xy)
        return -float(self.K_planar @ self.xp), -float(self.K_yaw @ self.xy)

    def applied(self, u, ut):
        """Time update with the commands actually sent (after saturation)."""
        self.xp = self.Ap @ self.xp + self.Bp[:, 0] * u
        self.xy = self.Ay @ self.xy + self.By[:, 0] * ut

    def closed_loop_poles(self):
        """Poles of the state-feedback loops (the estimator poles are separate)."""
        return (np.linalg.eigvals(self.Ap - self.Bp @ self.K_planar[None, :]),
                np.linalg.eigvals(self.Ay - self.By @ self.K_yaw[None, :]))


def _planar_outputs(delay):
    C = np.zeros((3, 4 + delay))
    C[0, 0], C[0, 1] = 1.0, -1.0
    C[1, 1] = 1.0
    C[2, 3] = 1.0
    return C


def _yaw_outputs(robot, delay):
    C = np.zeros((2, 2 + delay))
    C[0, 0] = robot.W / robot.R
    C[1, 1] = 1.0
    return C


def design_stabilizer(robot, T0, *, delay=1, params=None, sensors=None):
    """Design the LQG stabiliser for ``robot`` at ``T0`` with ``delay`` samples of actuator delay.

    ``sensors`` (a :class:`~sysid.sim.sensors.SensorParams`) sets the measurement
    noise the Kalman filters assume; encoder quantisation counts as uniform noise.
    """
    p = params or StabilizerParams()
    sp = sensors or SensorParams()
    cpr = sp.encoder_cpr or robot.encoder_cpr
    q_enc = (2 * np.pi / cpr) ** 2 / 12
    g2 = max(sp.gyro_noise_std, 1e-4) ** 2
    Ad, Bd = planar_model(robot, T0, delay)
    q = [1 / p.theta_max**2, 1 / p.phi_max**2, 1 / p.theta_dot_max**2, 1 / p.phi_dot_max**2] + [0.0] * delay
    Kp = dlqr(Ad, Bd, np.diag(q), np.array([[1 / p.u_max**2]])).K[0]
    Rp = np.diag([q_enc, max(sp.tilt_noise_std, 1e-4) ** 2, g2])
    Lp = kalman_current(Ad, _planar_outputs(delay), _input_noise(Bd, p.input_noise_std**2), Rp).L
    Ay, By = _yaw_model(robot, T0, delay)
    qy = [1 / p.psi_max**2, 1 / p.psi_dot_max**2] + [0.0] * delay
    Ky = dlqr(Ay, By, np.diag(qy), np.array([[1 / p.ut_max**2]])).K[0]
    Ry = np.diag([2 * q_enc, g2])  # theta_r - theta_l: two quantised encoders
    Ly = kalman_current(Ay, _yaw_outputs(robot, delay), _input_noise(By, p.input_noise_std**2), Ry).L
    return Stabilizer(robot, T0, delay, Kp, Lp, Ky, Ly)
