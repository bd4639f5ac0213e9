"""Time responses (sysid.analysis.time): metrics against closed forms, the loop driver, the sample design.

Known truths: a first-order plant under a P controller (its step response, settling time and
static error in closed form), synthetic responses with a known overshoot and settling time, the
saturation flag at exactly the limit, the identified plant against the models' own simulation, and
the raw gyro's drift when KF_psi's correction is held at zero (``psi_hat - psi = bias t``).
"""

import json
from pathlib import Path

import control
import matplotlib
import numpy as np
import pytest

import sysid
from sysid.analysis.time import (PLANT_SIGNALS, TimeOptions, identified_plant, overshoot, profile, settling_time,
                                 simulate_loop, simulate_twin, step_metrics, time_responses, plot_time_responses)
from sysid.design import forward_plant

matplotlib.use("Agg")  # the tests draw into files' backend; the library leaves the choice to its caller

TS = 0.005
DATA = Path(__file__).resolve().parents[1] / "data"
STEP_ONLY = ((0.0, 0.0), (1.0, 0.0), (1.0, 0.5), (21.0, 0.5))  # a 0.5 rad wheel-angle step at 1 s


@pytest.fixture(scope="module")
def sample():
    """The sample design: identify on data/*.csv (the nxtway_gs twin's logs), derived preset."""
    ident = sysid.identify(sysid.read_logs(sorted(DATA.glob("*.csv"))))
    models = sysid.load_models_from_identification(ident)
    return sysid.design_cascade(models, levels=ident.levels)


class PController:
    """``u1 = u2 = clip(Kp (r_theta - theta))``: the loop driver's controller interface."""

    def __init__(self, kp, limit=np.inf):
        self.kp, self.limit = kp, limit

    def step(self, meas):
        u = float(np.clip(self.kp * (meas[0] - meas[2]), -self.limit, self.limit))
        return u, u


def first_order(a, b):
    """``theta+ = a theta + b (u1 + u2)/2``."""
    return control.ss([[a]], [[b / 2, b / 2]], [[1.0]], [[0.0, 0.0]], TS, inputs=["u1", "u2"], outputs=["theta"])


def step_reference(n, k0, r):
    ref = np.zeros((n, 2))
    ref[k0:, 0] = r
    return ref


def test_profile_is_piecewise_linear_with_steps():
    pts = ((0, 0), (1, 0), (1, 0.5), (3, 0.5), (5, 1.5), (6, 1.5), (6, 0), (7, 0))
    t = np.array([0.0, 0.999, 1.0, 2.0, 3.0, 4.0, 5.0, 5.999, 6.0, 9.0])
    np.testing.assert_allclose(profile(pts, t), [0, 0, 0.5, 0.5, 0.5, 1.0, 1.5, 1.5, 0, 0], atol=1e-12)
    with pytest.raises(sysid.InputError, match="step"):
        TimeOptions(theta_profile=((0, 0), (5, 1)))  # a ramp alone: no step to measure
    with pytest.raises(sysid.InputError, match="non-decreasing"):
        TimeOptions(theta_profile=((0, 0), (2, 0), (1, 1), (1, 2)))


def test_metrics_of_synthetic_responses():
    # underdamped second order: overshoot exp(-pi zeta / sqrt(1 - zeta^2)), its peak at t = pi / w_d on the grid
    zeta, wn = 0.3, 4.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0, 10 * np.pi / wd, 10001)  # t = pi / wd is sample 1000
    y = 1 - np.exp(-zeta * wn * t) / np.sqrt(1 - zeta**2) * np.sin(wd * t + np.arccos(zeta))
    assert overshoot(y, start=0.0, target=1.0) == pytest.approx(np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2)), rel=1e-9)
    assert overshoot(2 - y, start=2.0, target=1.0) == pytest.approx(overshoot(y, start=0.0, target=1.0))  # downward
    assert overshoot(np.minimum(y, 1.0), start=0.0, target=1.0) == 0.0
    # first order: the 2 % band is reached at tau ln 50 (the first sample at or after it)
    tau = 0.7
    t = np.arange(0, 6, TS)
    y = 1 - np.exp(-t / tau)
    ts = settling_time(t, y, t_step=0.0, target=1.0, size=1.0)
    assert ts == pytest.approx(np.ceil(tau * np.log(50) / TS - 1e-9) * TS, abs=1e-12)
    assert settling_time(t + 2.0, y, t_step=2.0, target=1.0, size=1.0) == pytest.approx(ts)  # measured from the step
    assert settling_time(t, y, t_step=0.0, target=1.0, size=1.0, tolerance=0.5) == pytest.approx(
        np.ceil(tau * np.log(2) / TS - 1e-9) * TS, abs=1e-12)
    assert settling_time(t, y, t_step=0.0, target=1.0, size=1.0, tolerance=1e-4) is None  # not by the end
    assert settling_time(t, np.ones_like(t), t_step=0.0, target=1.0, size=1.0) == 0.0
    spike = np.ones_like(t)
    spike[500] = 1.1  # leaves the band once at t = 2.5 s: settled from the next sample
    assert settling_time(t, spike, t_step=0.0, target=1.0, size=1.0) == pytest.approx(t[501])


def test_first_order_loop_with_a_p_controller_has_its_closed_form():
    a, b, kp, r, k0, n = 0.999, 0.01, 10.0, 0.4, 20, 2000  # static error 1 % of the step
    out = simulate_loop(first_order(a, b), PController(kp), step_reference(n, k0, r))
    lam = a - b * kp
    y_ss = b * kp * r / (1 - lam)
    j = np.arange(n - k0)
    np.testing.assert_allclose(out["theta"][k0:], y_ss * (1 - lam**j), rtol=0, atol=1e-12)
    assert np.all(out["theta"][:k0] == 0) and np.isnan(out["psi_hat"]).all()
    t = np.arange(n) * TS
    ref = step_reference(n, k0, r)[:, 0]
    m = step_metrics(t, out["theta"], ref, out["u1"], out["u2"], t_step=k0 * TS, u_limit=50.0)
    e_s = r * (1 - a) / (1 - a + b * kp)  # static error of a P loop on a first-order plant
    assert m.static_error == pytest.approx(e_s, rel=1e-9) and m.step_size == r and m.overshoot == 0.0
    # band of 2 % of the step around the reference: e_s + y_ss lam^j <= 0.02 r
    j_s = np.ceil(np.log((0.02 * r - e_s) / y_ss) / np.log(lam))
    assert m.settling_time == pytest.approx(j_s * TS, abs=1e-12)
    # the classical band around the final value: lam^j <= 0.02
    assert settling_time(t, out["theta"], t_step=k0 * TS, target=y_ss, size=y_ss) == pytest.approx(
        np.ceil(np.log(0.02) / np.log(lam)) * TS, abs=1e-12)
    assert m.peak_u == pytest.approx(kp * r) and not m.saturated


def test_saturation_is_flagged_exactly_at_the_limit():
    t = np.arange(5) * TS
    y = r = np.ones(5)
    u = np.array([0.0, 3.0, -5.0, 2.0, 0.0])
    assert step_metrics(t, y, r, u, 0 * u, t_step=0.0, start=0.0, u_limit=5.0).saturated  # |u| reaches 5
    assert not step_metrics(t, y, r, u, 0 * u, t_step=0.0, start=0.0, u_limit=5.0 + 1e-12).saturated
    assert not step_metrics(t, y, r, np.nextafter(u, 0), u * 0, t_step=0.0, start=0.0, u_limit=5.0).saturated
    # in the loop: a P controller limited to 3 duty; its largest duty kp r comes at the step
    n, k0 = 400, 10
    for r_step, saturates in ((2.5, True), (2.0, True), (2.0 * (1 - 1e-9), False), (1.0, False)):
        out = simulate_loop(first_order(0.98, 0.01), PController(1.5, limit=3.0), step_reference(n, k0, r_step),
                            u_limit=3.0)
        m = step_metrics(np.arange(n) * TS, out["theta"], step_reference(n, k0, r_step)[:, 0], out["u1"], out["u2"],
                         t_step=k0 * TS, u_limit=3.0)
        assert m.saturated is saturates
        assert (m.peak_u == 3.0) is saturates


def test_identified_plant_is_the_models_composed(sample):
    models = sample.models
    plant = identified_plant(models, thetadot_plant="motor")
    assert list(plant.output_labels) == list(PLANT_SIGNALS) and np.all(plant.D == 0)
    rng = np.random.default_rng(1)
    v = rng.standard_normal(400)
    # common duty: the forward plant's outputs, both wheels alike
    y = control.forced_response(plant, U=np.vstack((v, v))).outputs
    fwd = control.forced_response(forward_plant(models, "motor"), U=v).outputs
    np.testing.assert_allclose(y[:3], fwd, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(y[4], y[1], atol=1e-12)
    np.testing.assert_allclose(y[5], y[1], atol=1e-12)
    # differential duty u_t = v (u1 = -v, u2 = v): the yaw motor models, the yaw-rate model on them, its integral
    y = control.forced_response(plant, U=np.vstack((-v, v))).outputs
    th1 = -models["theta1_u1"].simulate(v[:, None])
    th2 = models["theta2_u2"].simulate(v[:, None])
    np.testing.assert_allclose(y[4], th1, atol=1e-9)
    np.testing.assert_allclose(y[5], th2, atol=1e-9)
    psi_dot = models["psi"].simulate(np.column_stack((th1, th2)))
    np.testing.assert_allclose(y[3], psi_dot, atol=1e-9)
    np.testing.assert_allclose(y[6], TS * np.r_[0.0, np.cumsum(psi_dot)[:-1]], atol=1e-9)
    np.testing.assert_allclose(y[:3], 0.0, atol=1e-9)


def test_sample_design_on_the_identified_models(sample):
    opts = TimeOptions(theta_profile=STEP_ONLY, gyro_bias=0.0)
    a = time_responses(sample, options=opts)
    assert a.twin == () and a.robot is None and a.yaw_structure == "paper"
    m = a.response("theta_profile").metrics
    assert abs(m.static_error) < 0.01 * 0.5  # theta follows the step: static error below 1 %
    assert m.settling_time is not None and m.settling_time < 10 and m.overshoot < 0.1
    assert not m.saturated and m.peak_u < sample.options.u_limit and m.upright is None
    # KF_psi on its own models: the yaw angle follows its step (no gyro bias here)
    assert abs(a.response("yaw_step").metrics.static_error) < 0.01 * 0.3
    # the correction held at zero: psi_hat integrates the raw gyro, so psi_hat - psi = bias t exactly
    bias = 0.004
    a = time_responses(sample, options=TimeOptions(theta_profile=STEP_ONLY, gyro_bias=bias, yaw_seconds=10.0))
    r = a.response("yaw_step_without_bias_estimate")
    np.testing.assert_allclose(r.psi_hat - r.psi, bias * r.t, atol=1e-9)
    # the profile's default: a step, a ramp (its following error) and a step back
    a = time_responses(sample)
    m = a.response("theta_profile").metrics
    assert m.step_size == 0.5 and 0 < m.ramp_error < 0.5 and abs(m.static_error) < 0.005
    d = a.response("tilt_disturbance").metrics
    assert d.overshoot is None and d.peak_deviation > 0 and d.peak_tilt_rate > 0.1 and abs(d.static_error) < 1e-3
    doc = json.loads(json.dumps(a.to_dict()))
    assert [r["name"] for r in doc["responses"]] == ["theta_profile", "yaw_step", "yaw_step_without_bias_estimate",
                                                     "tilt_disturbance"]
    assert doc["responses"][0]["static_error"] == m.static_error and doc["options"]["yaw_step"] == 0.3
    assert a.summary().count("identified models") == 4


def test_a_disturbance_beyond_the_limit_saturates(sample):
    for pulse, saturates in ((60.0, True), (20.0, False)):
        a = time_responses(sample, options=TimeOptions(theta_profile=STEP_ONLY, disturbance=pulse, yaw_seconds=2.0,
                                                       disturbance_seconds=4.0))
        m = a.response("tilt_disturbance").metrics
        assert m.saturated is saturates and (m.peak_u == sample.options.u_limit) is saturates


def test_on_the_twin(sample):
    opts = TimeOptions(theta_profile=((0, 0), (1, 0), (1, 0.5), (12, 0.5)), yaw_seconds=8.0, disturbance_seconds=5.0)
    a = time_responses(sample, robot="nxtway_gs", options=opts)
    assert [r.plant for r in a.twin] == ["nxtway_gs"] * 4
    assert all(r.metrics.upright for r in a.twin) and all(r.fell_at is None for r in a.twin)
    twin, ident = a.response("theta_profile", "nxtway_gs").metrics, a.response("theta_profile").metrics
    assert abs(twin.static_error) < 0.02 * 0.5 and twin.settling_time == pytest.approx(ident.settling_time, rel=0.2)
    assert json.loads(json.dumps(a.to_dict()))["robot"] == "nxtway_gs"
    figs = plot_time_responses(a)
    assert sorted(figs) == sorted(r.name for r in a.identified)
    fig = figs["theta_profile"]
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["theta [rad]", "psi [rad]", "u1, u2 [duty]", "phi_dot [rad/s]"]
    assert fig.axes[-1].get_xlabel() == "time [s]"
    limits = [ln.get_ydata()[0] for ln in fig.axes[2].lines if len(set(ln.get_ydata())) == 1]
    assert sorted(limits) == [-sample.options.u_limit, sample.options.u_limit]
    assert len(fig.axes[0].lines) == 3  # r_theta, theta on the models and on the twin
    import matplotlib.pyplot as plt

    plt.close("all")


class FullDuty:
    x = np.zeros(1)
    state_names = ()

    def step(self, meas):
        return 50.0, 50.0


def test_a_fall_on_the_twin_is_reported():
    out = simulate_twin(FullDuty(), "nxtway_gs", np.zeros((1000, 2)))
    assert out["fell_at"] is not None and 0 < out["fell_at"] < 5.0
    k = int(round(out["fell_at"] / TS))
    assert np.isnan(out["psi"]).all() and np.isfinite(out["theta"][:k]).all() and np.isnan(out["u1"][k:]).all()
