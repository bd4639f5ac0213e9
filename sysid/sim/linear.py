"""The simulator's forward-backward channel linearised, as the DSP sees it.

A discrete state space from the duty ``u`` (both wheels) to the three measurements a cascade
controller reads -- ``theta`` (mean encoder angle, wheel relative to body), ``theta_dot`` (the
encoder difference over the last period divided by ``T0``) and ``phi_dot`` (the gyro behind its
first-order low-pass) -- with the actuator delay of :class:`~sysid.sim.ExperimentConfig`.  It is
the linear twin of :func:`sysid.sim.simulate` without noise and quantisation, used to check
designed controllers on the true plant.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from .robot import get_robot, linearize
from .sensors import SensorParams

__all__ = ["planar_measurement_model", "PLANAR_MEASUREMENTS"]

PLANAR_MEASUREMENTS = ("theta", "theta_dot", "phi_dot")


def planar_measurement_model(robot, *, T0=0.005, delay=2, sensors=None):
    """Linearised ``u -> [theta, theta_dot, phi_dot]`` of a simulated robot.

    Parameters
    ----------
    robot : str
        Name of a robot of :data:`sysid.sim.ROBOTS`.
    T0 : float
        Sampling period, s.
    delay : int
        Actuator delay, periods (the simulator's default is 2).
    sensors : SensorParams, optional
        Its ``gyro_lowpass_hz`` sets the gyro filter (None: no filter).

    Returns
    -------
    A, B, C : ndarray
        ``x(k+1) = A x(k) + B u(k)``, ``y(k) = C x(k)`` with ``y`` ordered as
        :data:`PLANAR_MEASUREMENTS`; ``u`` in duty, angles in rad, rates in rad/s.
    """
    p = get_robot(robot)
    sp = sensors or SensorParams()
    Af, Bf = linearize(p)
    idx = [0, 1, 3, 4]  # theta, phi, theta_dot, phi_dot
    gain = p.V_battery / p.pwm_full_scale
    Ac = np.zeros((5, 5))
    Ac[:4, :4] = Af[np.ix_(idx, idx)]
    Bc = np.zeros((5, 1))
    Bc[:4, 0] = (Bf[idx, 0] + Bf[idx, 1]) * gain
    if sp.gyro_lowpass_hz is None:
        Ac[4, 4] = -1.0  # unused state; the gyro reads phi_dot directly
        c_gyro = np.array([0, 0, 0, 1.0, 0])
    else:
        wc = 2 * np.pi * sp.gyro_lowpass_hz
        Ac[4, 3], Ac[4, 4] = wc, -wc
        c_gyro = np.array([0, 0, 0, 0, 1.0])
    Ad, Bd, *_ = signal.cont2discrete((Ac, Bc, np.eye(5), np.zeros((5, 1))), T0, method="zoh")
    # states: [theta, phi, theta_dot, phi_dot, gyro, theta_rel(k-1), u(k-delay) .. u(k-1)]
    n = 6 + delay
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[:5, :5] = Ad
    if delay:
        A[:5, 6] = Bd[:, 0]
        for i in range(delay - 1):
            A[6 + i, 7 + i] = 1.0
        B[-1, 0] = 1.0
    else:
        B[:5, 0] = Bd[:, 0]
    A[5, 0], A[5, 1] = 1.0, -1.0  # theta_rel(k) stored for the next difference
    C = np.zeros((3, n))
    C[0, 0], C[0, 1] = 1.0, -1.0
    C[1, 0], C[1, 1], C[1, 5] = 1 / T0, -1 / T0, -1 / T0
    C[2, :5] = c_gyro
    return A, B, C
