"""KF_psi's odometry structure: the yaw angle itself on the twin, the bias estimate, the options.

The truth is the simulated robot (``nxtway_gs``), which the design never sees: its logs (seed 21,
as ``bench/closed_loop.py``) are identified, the derived cascade designed (the paper's KF_psi:
the geometry is not in the logs) and given the odometry structure with the robot's wheel radius
and track width.  README, "Controller design": 25 s after a 0.3 rad yaw step the paper's
structure leaves the yaw angle 3.9-4.8 % beyond it on this robot (three identifications); the
odometry structure within 1 %.
"""

import json
from dataclasses import replace

import numpy as np
import pytest

import sysid
from sysid.analysis.time import simulate_twin
from sysid.design import CascadeOptions, YawFilter, derived_options
from sysid.design.yaw import with_yaw_structure
from sysid.io.output import to_jsonable
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, SensorParams, get_robot, simulate

TS = 0.005
ROBOT = get_robot("nxtway_gs")
YAW_STEP = 0.3


@pytest.fixture(scope="module")
def designs(tmp_path_factory):
    d = tmp_path_factory.mktemp("nxtway")
    logs = [simulate(ExperimentConfig(experiment="balance", seconds=60, robot=ROBOT.name, link=SAMPLE_FAULTS),
                     seed=21).write(d / "balance.csv"),
            simulate(ExperimentConfig(experiment="yaw", seconds=30, robot=ROBOT.name, amplitude=20, band=(0, 0.1),
                                      link=SAMPLE_FAULTS), seed=22).write(d / "yaw.csv")]
    ident = sysid.identify(sysid.read_logs(logs))
    models = sysid.load_models_from_identification(ident)
    paper = sysid.design_cascade(models, levels=ident.levels)
    odometry = with_yaw_structure(paper, "odometry", wheel_radius=ROBOT.R, track_width=ROBOT.W)
    return {"paper": paper, "odometry": odometry, "levels": ident.levels}


def yaw_step(cas, sensors, seconds=25.0):
    """The README's run: 0.5 rad wheel-angle and 0.3 rad yaw steps at 1 s; the yaw angle at the end."""
    n = int(round(seconds / TS))
    ref = np.where(np.arange(n)[:, None] * TS >= 1.0, [0.5, YAW_STEP], 0.0)
    out = simulate_twin(cas.controller(), ROBOT.name, ref, sensors=sensors, seed=3)
    assert out["fell_at"] is None
    return out


def test_the_paper_structure_loses_the_angle_and_the_odometry_structure_keeps_it(designs):
    paper = yaw_step(designs["paper"], SensorParams.ideal())["psi"][-1]
    odometry = yaw_step(designs["odometry"], SensorParams.ideal())["psi"][-1]
    assert 1.03 * YAW_STEP < paper < 1.05 * YAW_STEP  # the README's +3.9 to +4.8 % on this robot
    assert abs(odometry - YAW_STEP) < 0.01 * YAW_STEP


def test_odometry_with_the_simulators_sensors(designs):
    # gyro noise, a random initial bias and its random walk, quantised encoders (360 counts per turn)
    out = yaw_step(designs["odometry"], SensorParams())
    assert abs(out["psi"][-1] - YAW_STEP) < 0.01 * YAW_STEP
    assert abs(out["psi_hat"][-1] - out["psi"][-1]) < 0.01 * YAW_STEP  # the estimate is the angle itself


def test_the_bias_estimate_converges_standing_still(designs):
    cas = designs["odometry"]
    bias, n = 0.01, int(30 / TS)
    out = simulate_twin(cas.controller(), ROBOT.name, np.zeros((n, 2)), gyro_bias=bias)
    names = cas.controller().state_names
    state = out["state"]
    correction = state[:, names.index("psi_dot_correction_prediction")]
    estimate = state[:, names.index("psi_dot_bias_prediction")]
    # what the controller subtracts from the gyro is the bias within 1 % from 1 s on: the robot keeps its heading
    assert np.abs(correction[int(1 / TS):] - bias).max() < 0.01 * bias
    assert np.abs(out["psi"]).max() < 1e-3 and np.abs(out["psi_hat"] - out["psi"]).max() < 1e-3
    # the filter's bias state converges at its slowest pole: bias (1 - rho^k)
    rho = np.abs(cas.yaw.poles()).max()
    k = np.arange(n)
    assert rho < 1
    np.testing.assert_allclose(estimate[int(2 / TS):], bias * (1 - rho ** k[int(2 / TS):]), atol=0.01 * bias)
    assert estimate[-1] == pytest.approx(bias * (1 - rho**n), rel=0.01)


def test_the_filter_is_the_angle_kalman_filter(designs):
    # the runtime controller's KF_psi against a direct implementation of the angle filter on [beta, b]
    cas = designs["odometry"]
    y = cas.yaw
    K1, K2 = y.angle_gain
    ratio = ROBOT.R / ROBOT.W
    np.testing.assert_allclose(y.odometry_gain, [-ratio, ratio])
    rng = np.random.default_rng(5)
    n = 3000
    omega = np.convolve(rng.standard_normal(n), np.ones(50) / 50, mode="same")  # real rotation, rad/s
    gyro = omega + 0.02 + 1e-4 * np.cumsum(rng.standard_normal(n)) + 0.004 * rng.standard_normal(n)
    forward = rng.standard_normal(n)  # the wheels' common motion, which cancels in their difference
    th1, th2 = forward - omega / (2 * ratio), forward + omega / (2 * ratio)
    ctl = cas.controller()
    i_psi = ctl.state_names.index("psi_estimate")
    psi_hat = np.empty(n)
    for k in range(n):
        psi_hat[k] = ctl.x[i_psi]
        ctl.step([0.0, 0.0, 0.0, 0.0, 0.0, gyro[k], th1[k], th2[k]])
    beta_bar = b_bar = z = 0.0
    beta_hat = np.empty(n)
    for k in range(n):
        e = z - beta_bar
        beta_hat[k], b_hat = beta_bar + K1 * e, b_bar + K2 * e
        beta_bar, b_bar = beta_hat[k] + TS * b_hat, b_hat
        z += TS * (gyro[k] - ratio * (th2[k] - th1[k]))
    # psi_hat(k + 1) = T0 sum_{j <= k} psi_dot(j) - beta_hat(k): the filter's yaw-angle estimate
    np.testing.assert_allclose(psi_hat[1:], TS * np.cumsum(gyro)[:-1] - beta_hat[:-1], atol=1e-10)
    # the angle itself: the odometry's, to the filter's noise, whatever the bias does
    assert np.abs(psi_hat - TS * np.r_[0.0, np.cumsum(omega)[:-1]])[500:].max() < 5e-3
    assert sorted(np.abs(y.poles()))[0] < 1e-12  # the angle filter's two poles and the correction's 0
    pa = np.linalg.eigvals((np.eye(2) - np.outer([K1, K2], [1, 0])) @ np.array([[1, TS], [0, 1]]))
    np.testing.assert_allclose(np.sort(np.abs(y.poles()))[1:], np.sort(np.abs(pa)), rtol=1e-9)


def test_without_bias_estimate_the_correction_stays_zero(designs):
    for name in ("paper", "odometry"):
        yaw = designs[name].yaw.without_bias_estimate()
        x = np.zeros(yaw.order)
        for g, w in ((0.3, [1.0, 2.0]), (-0.2, [0.5, -1.0]), (0.1, [3.0, 0.0])):
            xh = x + yaw.L[:, 0] * (g - yaw.C[0] @ x)
            assert xh[YawFilter.BIAS] == 0.0
            x = yaw.A @ xh + yaw.B @ np.array(w)


def test_options_presets_and_controller_json(designs):
    with pytest.raises(sysid.InputError, match="wheel_radius and track_width"):
        CascadeOptions(yaw_structure="odometry")
    with pytest.raises(sysid.OptionError, match="yaw_structure"):
        CascadeOptions(yaw_structure="gyro")
    with pytest.raises(sysid.InputError, match="track_width"):
        CascadeOptions(yaw_structure="odometry", wheel_radius=0.04, track_width=-0.1)
    assert CascadeOptions().yaw_structure == "paper"  # the paper preset keeps (22)-(26)
    paper, odo = designs["paper"], designs["odometry"]
    assert paper.options.yaw_structure == "paper" and paper.derivation["yaw_structure"]["structure"] == "paper"
    # the derived preset: odometry when the geometry is known; the geometry changes nothing else
    models = paper.models
    known = derived_options(models, designs["levels"], wheel_radius=ROBOT.R, track_width=ROBOT.W)
    unknown = derived_options(models, designs["levels"])
    assert known.options.yaw_structure == "odometry" and unknown.options.yaw_structure == "paper"
    assert known.derivation["yaw_structure"]["track_width_m"] == ROBOT.W
    assert replace(known.options, yaw_structure="paper", wheel_radius=None, track_width=None) == unknown.options
    assert derived_options(models, designs["levels"], yaw_structure="paper", wheel_radius=ROBOT.R,
                           track_width=ROBOT.W).options.yaw_structure == "paper"
    # controller.json: the option and geometry, the new states; the rest as the paper structure's
    doc = json.loads(json.dumps(to_jsonable(odo.to_dict())))
    ref = paper.to_dict()
    assert doc["options"]["yaw_structure"] == "odometry" and doc["options"]["wheel_radius"] == ROBOT.R
    assert doc["state_space"]["states"][-5:] == ["psi_dot_correction_prediction", "psi_dot_bias_prediction",
                                                 "psi_minus_odometry_prediction", "psi_estimate", "psi_integral"]
    assert doc["K_phidot"] == ref["K_phidot"] and doc["PI_psi"] == ref["PI_psi"]
    assert odo.yaw.odometry_dict()["K_KF_psi_angle"] == list(odo.yaw.angle_gain) and paper.yaw.odometry_dict() is None
    # the exported state space is the step-by-step controller
    A, B, C, D = odo.state_space()
    ctl = odo.controller(saturate=False)
    x = np.zeros(A.shape[0])
    for v in np.random.default_rng(2).standard_normal((200, 8)) * 0.01:
        np.testing.assert_allclose(ctl.step(v), C @ x + D @ v, atol=1e-12)
        x = A @ x + B @ v
