"""The linearised measurement model of the simulator against the nonlinear simulator itself."""

from dataclasses import replace

import numpy as np
import pytest

from sysid.design import dlqr, kalman_current
from sysid.sim import ROBOTS, ExperimentConfig, SensorParams, simulate
from sysid.sim.linear import planar_measurement_model

TS = 0.005
QUIET = SensorParams.ideal()


class LinearLQG:
    """An LQG on the linear model's measurements [theta, theta_dot, phi_dot] plus a known excitation."""

    def __init__(self, A, B, C, excitation):
        n = A.shape[0]
        self.A, self.B, self.C = A, B, C
        self.K = dlqr(A, B, C.T @ np.diag([1.0, 0.1, 1.0]) @ C + 1e-6 * np.eye(n), np.array([[1e-3]])).K
        self.L = kalman_current(A, C, B @ B.T + 1e-8 * np.eye(n), np.diag([1e-6, 1e-4, 1e-4])).L
        self.xb = np.zeros(n)
        self.exc = excitation
        self.k = 0

    def step(self, meas):
        y = np.array([meas[2], meas[3], meas[4]])
        xh = self.xb + self.L @ (y - self.C @ self.xb)
        u = float(-(self.K @ xh)[0]) + self.exc[self.k]
        self.xb = self.A @ xh + self.B[:, 0] * u
        self.k += 1
        return u, u


@pytest.mark.parametrize("robot", sorted(ROBOTS))
@pytest.mark.parametrize("lowpass, tol", [(None, 0.002), (60.0, 0.05)])
def test_linear_measurement_model_matches_the_nonlinear_simulator(robot, lowpass, tol):
    # Without the gyro filter the two agree to 0.05 % (small signals: the nonlinear terms are
    # negligible).  The simulator integrates the gyro's 60 Hz low-pass with first-order accuracy
    # per RK4 sub-step (3 % rms on phi_dot with 5 sub-steps, 0.9 % with 20); the linear model
    # discretises it exactly.
    sensors = replace(QUIET, gyro_lowpass_hz=lowpass)
    plant = planar_measurement_model(robot, T0=TS, delay=2, sensors=sensors)
    assert list(plant.input_labels) == ["u"] and list(plant.output_labels) == ["theta", "theta_dot", "phi_dot"]
    assert plant.dt == TS
    A, B, C = plant.A, plant.B, plant.C
    n = 1200
    exc = 0.5 * np.sign(np.sin(2 * np.pi * np.arange(n) * TS * 1.3))  # small: the linear regime
    res = simulate(ExperimentConfig(seconds=n * TS, robot=robot, excitation="none", sensors=sensors), seed=0,
                   controller=LinearLQG(A, B, C, exc))
    # the same controller on the linear model
    ctl = LinearLQG(A, B, C, exc)
    x = np.zeros(A.shape[0])
    ys = np.empty((n, 3))
    for k in range(n):
        ys[k] = C @ x
        u, _ = ctl.step([0.0, 0.0, *ys[k]])
        x = A @ x + B[:, 0] * u
    logged = np.column_stack((0.5 * (res.signals["theta1_dot"] + res.signals["theta2_dot"]), res.signals["phi_dot"]))
    for j, name in enumerate(("theta_dot", "phi_dot")):
        err = np.sqrt(np.mean((logged[:, j] - ys[:, j + 1]) ** 2)) / np.sqrt(np.mean(ys[:, j + 1] ** 2))
        assert err < tol, (name, err)
