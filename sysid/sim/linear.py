"""The simulator's forward-backward channel linearised, as the DSP sees it.

A discrete state space from the duty ``u`` (both wheels) to the three measurements a cascade
controller reads -- ``theta`` (mean encoder angle, wheel relative to body), ``theta_dot`` (the
encoder difference over the last period divided by ``T0``) and ``phi_dot`` (the gyro behind its
first-order low-pass) -- with the actuator delay of :class:`~sysid.sim.ExperimentConfig`.  It is
the linear twin of :func:`sysid.sim.simulate` without noise and quantisation, used to check
designed controllers on the true plant (:meth:`sysid.design.Cascade.close_on`).
"""

from __future__ import annotations

import control
import numpy as np
from scipy import signal

from ..design.closed_loop import PLANT_OUTPUTS
from .controller import add_input_delay, planar_continuous
from .robot import RobotParams, get_robot
from .sensors import SensorParams

__all__ = ["planar_measurement_model"]


def planar_measurement_model(robot: str | RobotParams, *, T0: float = 0.005, delay: int = 2,
                             sensors: SensorParams | None = None) -> control.StateSpace:
    """Linearised ``u -> [theta, theta_dot, phi_dot]`` of a simulated robot.

    Parameters
    ----------
    robot : str or RobotParams
        Name of a robot of :data:`sysid.sim.ROBOTS`, or a parameter set (e.g. a perturbed copy).
    T0 : float
        Sampling period, s.
    delay : int
        Actuator delay, periods (the simulator's default is 2).
    sensors : SensorParams, optional
        Its ``gyro_lowpass_hz`` sets the gyro filter (None: no filter).

    Returns
    -------
    control.StateSpace
        ``x(k+1) = A x(k) + B u(k)``, ``y(k) = C x(k)``: input ``u`` (duty), outputs
        :data:`~sysid.design.closed_loop.PLANT_OUTPUTS` (angles in rad, rates in rad/s), ``dt = T0``.
    """
    sp = sensors or SensorParams()
    params = get_robot(robot) if isinstance(robot, str) else robot
    Ap, Bp = planar_continuous(params)
    Ac = np.zeros((5, 5))
    Ac[:4, :4] = Ap
    Bc = np.vstack((Bp, [[0.0]]))
    if sp.gyro_lowpass_hz is None:
        Ac[4, 4] = -1.0  # unused state; the gyro reads phi_dot directly
        c_gyro = np.array([0, 0, 0, 1.0, 0])
    else:
        wc = 2 * np.pi * sp.gyro_lowpass_hz
        Ac[4, 3], Ac[4, 4] = wc, -wc
        c_gyro = np.array([0, 0, 0, 0, 1.0])
    Ad, Bd, *_ = signal.cont2discrete((Ac, Bc, np.eye(5), np.zeros((5, 1))), T0, method="zoh")
    # states: [theta, phi, theta_dot, phi_dot, gyro, u(k-delay) .. u(k-1), theta_rel(k-1)]
    Ax, Bx = add_input_delay(Ad, Bd, delay)
    n = Ax.shape[0] + 1
    A = np.zeros((n, n))
    A[:-1, :-1] = Ax
    B = np.vstack((Bx, [[0.0]]))
    A[-1, 0], A[-1, 1] = 1.0, -1.0  # theta_rel(k) stored for the next difference
    C = np.zeros((3, n))
    C[0, 0], C[0, 1] = 1.0, -1.0
    C[1, 0], C[1, 1], C[1, -1] = 1 / T0, -1 / T0, -1 / T0
    C[2, :5] = c_gyro
    return control.ss(A, B, C, np.zeros((3, 1)), T0, inputs=["u"], outputs=list(PLANT_OUTPUTS),
                      name=f"{params.name}_linearised")
