"""The full cascade on known models: stability, zero static error, export equals the step-by-step controller.

Every test runs for both presets: ``paper`` (the paper's numbers and structure, on the tilt and
BJ wheel models) and ``derived`` (weights from the models and signal levels, on the tilt and
motor models).
"""

import json
import re

import control
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import sysid
from sysid.design import CONTROLLER_INPUTS, CascadeOptions, DerivedRule, YawFilter, design_cascade, forward_plant
from sysid.design.frequency import loop_grid
from sysid.io.output import to_jsonable
from helpers import dare_gain_tolerance, kf_gain
from truths import ARMAX_A, ARMAX_B, ARMAX_C, BJ_B, BJ_C, BJ_D, BJ_F

TS = 0.005
TILT = sysid.PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=TS, noise_variance=0.01)
WHEEL = sysid.PolynomialModel(B=BJ_B, C=BJ_C, D=BJ_D, F=BJ_F, Ts=TS, noise_variance=0.01)
# yaw: psi_dot from the wheel rates (the paper's (19) numbers)
PSI = sysid.ProcessModel(K=(-0.2004, 0.2009), T=(0.0119, 0.0119), delay=(0.0, 0.0), Ts=TS,
                         input_names=("theta1_dot", "theta2_dot"), output_name="psi_dot")
MOTOR = 8.6, 0.13  # u_i -> theta_i_dot, K/(Tp+1) (the paper's (19))
YAW_MOTORS = {k: sysid.ProcessModel(K=(MOTOR[0],), T=(MOTOR[1],), delay=(0.0,), Ts=TS, input_names=(u,),
                                    output_name=y, noise_variance=0.5)
              for k, u, y in (("theta1_u1", "u1", "theta1_dot"), ("theta2_u2", "u2", "theta2_dot"))}
# u -> theta_dot of the forward channel (the derived preset's theta_dot plant), 2 samples of delay
FORWARD_MOTOR = sysid.ProcessModel(K=(0.16,), T=(0.008,), delay=(0.01,), Ts=TS, input_names=("u",),
                                   output_name="theta_dot", noise_variance=0.5)
LEVELS = {"u": 5.0, "phi_dot": 0.3, "theta_dot": 1.0}
FORWARD = {"tilt": TILT, "wheel": WHEEL, "motor": FORWARD_MOTOR}
PRESETS = {"paper": {"preset": "paper"}, "derived": {"preset": "derived", "levels": LEVELS}}
ZERO = np.zeros(len(CONTROLLER_INPUTS))


def forward_cascade(preset):
    return design_cascade(FORWARD, **PRESETS[preset])


@pytest.fixture(scope="module", params=sorted(PRESETS))
def cascade(request):
    return design_cascade({**FORWARD, "psi": PSI, **YAW_MOTORS}, **PRESETS[request.param])


def hand_closed_loop(cas, A, B, C):
    """The loop of ``u -> [theta, theta_dot, phi_dot]`` closed by the controller's forward part, by hand:
    ``theta1_dot = theta2_dot = theta_dot``, ``u = (u1 + u2)/2``."""
    from dataclasses import replace

    Ac, Bc, Cc, Dc = replace(cas, yaw=None).state_space()
    idx = [CONTROLLER_INPUTS.index(n) for n in ("theta", "theta_dot", "phi_dot")]
    Bm, Dm = Bc[:, idx].copy(), Dc[:, idx].copy()
    for wheel in ("theta1_dot", "theta2_dot"):
        Bm[:, 1] += Bc[:, CONTROLLER_INPUTS.index(wheel)]
        Dm[:, 1] += Dc[:, CONTROLLER_INPUTS.index(wheel)]
    u_x, u_y, u_r = 0.5 * (Cc[0] + Cc[1]), 0.5 * (Dm[0] + Dm[1]), 0.5 * (Dc[0, 0] + Dc[1, 0])
    return np.block([[A + B @ u_y[None, :] @ C, B @ u_x[None, :]], [Bm @ C, Ac]]), np.vstack((B * u_r, Bc[:, [0]]))


def test_every_loop_is_stable(cascade):
    radii = {name: float(np.abs(poles).max()) for name, poles in cascade.closed_loop_poles().items()}
    assert set(radii) == {"phidot_loop", "thetadot_loop", "KF_psi"}
    assert max(radii.values()) < 1, radii
    # the whole forward-backward loop: nominal plant closed by the exported controller
    loop = forward_cascade(cascade.preset).nominal_loop
    assert loop.spectral_radius < 1 and loop.stable, loop.spectral_radius


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_nominal_loop_is_the_plant_closed_by_the_exported_controller(preset):
    cas = forward_cascade(preset)
    plant = forward_plant(FORWARD, cas.options.thetadot_plant)
    assert list(plant.output_labels) == ["theta", "theta_dot", "phi_dot"] and list(plant.input_labels) == ["u"]
    A, B = hand_closed_loop(cas, plant.A, plant.B, plant.C)
    loop = cas.nominal_loop
    np.testing.assert_allclose(loop.A, A, rtol=0, atol=1e-12 * np.abs(A).max())
    np.testing.assert_allclose(loop.B, B, rtol=0, atol=1e-12 * np.abs(B).max())
    assert loop.spectral_radius == pytest.approx(np.abs(np.linalg.eigvals(A)).max(), rel=1e-9)
    assert loop.dc_gain() == pytest.approx(1.0, rel=1e-6)  # theta follows r_theta without static error
    theta, u = loop.step(4000, amplitude=0.5)
    x, by_hand = np.zeros(len(A)), np.empty(4000)
    for k in range(4000):
        by_hand[k] = 0.5 * (loop.C[0] @ x)
        x = A @ x + B[:, 0]
    np.testing.assert_allclose(theta, by_hand, rtol=1e-9, atol=1e-12)
    if preset == "paper":  # the derived theta_dot loop of these models is far slower (1.4e-3 rad/s)
        assert theta[-1] == pytest.approx(0.5, rel=2e-2)
    # the duty output is u = (u1 + u2)/2 of the controller driven by the plant's measurements
    x = np.zeros(len(A))
    x[:plant.nstates] = 0.01
    y = plant.C @ x[:plant.nstates]
    v = np.array([0.0, 0.0, y[0], y[1], y[2], 0.0, y[1], y[1]])
    Ac, Bc, Cc, Dc = cas.state_space()
    assert (loop.C[1] @ x) == pytest.approx(0.5 * (Dc[0] + Dc[1]) @ v, rel=1e-12)


def yaw_run(cascade, bias, n):
    """Yaw channel: u_t -> theta_i_dot by first-order motor models, psi_dot by PSI, plus a gyro bias."""
    ctl = cascade.controller()
    K, T = MOTOR
    a = np.exp(-TS / T)
    ap = np.exp(-TS / 0.0119)
    th1 = th2 = psi = m1 = m2 = 0.0
    for _ in range(n):
        psi_dot = m1 + m2
        u1, u2 = ctl.step([0.0, 0.5, 0.0, 0.0, 0.0, psi_dot + bias, th1, th2])
        m1 = ap * m1 + (1 - ap) * -0.2004 * th1
        m2 = ap * m2 + (1 - ap) * 0.2009 * th2
        th1 = a * th1 + K * (1 - a) * u1
        th2 = a * th2 + K * (1 - a) * u2
        psi += TS * psi_dot
    return psi, ctl.state


def test_zero_static_error_for_a_yaw_step(cascade):
    psi, state = yaw_run(cascade, 0.0, 6000)
    assert psi == pytest.approx(0.5, abs=1e-3)
    assert state["psi_estimate"][0] == pytest.approx(psi, abs=1e-3)


def test_kf_psi_learns_the_gyro_bias(cascade):
    # (22)-(26): the bias estimate converges; the angle error accumulated while it learned stays
    _, state = yaw_run(cascade, 0.01, 40000)
    assert state["psi_dot_prediction"][YawFilter.BIAS] == pytest.approx(0.01, rel=0.05)
    assert state["psi_estimate"][0] == pytest.approx(0.5, abs=1e-3)


def test_controller_state_view_and_reset(cascade):
    ctl = cascade.controller()
    assert len(ctl.state_names) == ctl.n_states == cascade.state_space()[0].shape[0]
    first = ("phidot_integral", "tilt_prediction[0]") if cascade.tilt.integral else ("tilt_prediction[0]",)
    assert ctl.state_names[:len(first)] == first
    assert ("theta_integral" in ctl.state_names) == (cascade.options.pid_ki > 0)
    assert ctl.state_names[-5:] == ("psi_dot_bias_prediction", "psi_dot_from_theta1_dot_prediction",
                                    "psi_dot_from_theta2_dot_prediction", "psi_estimate", "psi_integral")
    ctl.step([0.1, 0.2, 0.0, 0.3, 0.1, 0.0, 0.0, 0.0])
    state = ctl.state
    assert sum(v.size for v in state.values()) == ctl.n_states
    np.testing.assert_array_equal(np.concatenate(list(state.values())), ctl.x)
    state["thetadot_integral"][0] = 99.0  # a copy: the controller's state does not move
    assert ctl.state["thetadot_integral"][0] != 99.0
    assert np.any(ctl.x != 0)
    ctl.reset()
    np.testing.assert_array_equal(ctl.x, np.zeros(ctl.n_states))
    assert cascade.controller().saturate and not cascade.controller(saturate=False).saturate


def test_state_space_export_equals_the_step_by_step_controller(cascade):
    A, B, C, D = cascade.state_space()
    assert B.shape[1] == 8 and C.shape[0] == 2
    ctl = cascade.controller(saturate=False)
    rng = np.random.default_rng(0)
    x = np.zeros(A.shape[0])
    for _ in range(300):
        v = 0.01 * rng.standard_normal(8)
        y_ss = C @ x + D @ v
        x = A @ x + B @ v
        np.testing.assert_allclose(ctl.step(v), y_ss, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ctl.x, x, rtol=1e-9, atol=1e-12)


def test_every_step_is_evaluate_s_saturated_or_not(cascade):
    """step (the state space's matrices while unsaturated) against evaluate, the DSP's equations,
    from the same state at every step, on inputs that saturate the last steps of every 20."""
    ctl = cascade.controller()
    lim = cascade.options.u_limit
    rng = np.random.default_rng(1)
    saturated = 0
    for k in range(600):
        if k % 20 == 0:
            ctl.reset()  # (no plant closes the loop: the integrators would wind up for good)
        v = rng.standard_normal(8) * (0.01 if k % 20 < 12 else 2.0)  # the window's end saturates
        x = ctl.x
        y_ref, x_ref = ctl.evaluate(x, v, limit=lim)
        y = ctl.step(v)
        saturated += bool(np.abs(y_ref).max() >= lim)
        np.testing.assert_allclose(y, y_ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ctl.x, x_ref, rtol=1e-9, atol=1e-12)
    assert 50 < saturated < 550, saturated


def test_saturation_and_anti_windup(cascade):
    ctl = cascade.controller()
    lim = cascade.options.u_limit
    meas = np.array([0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0])  # a large tilt rate: u saturates
    saturated = 0
    for _ in range(400):
        before = ctl.state
        free, _ = ctl.evaluate(ctl.x, meas)
        out = ctl.step(meas)
        assert np.abs(out).max() <= lim
        if np.abs(free).max() > lim:
            saturated += 1
            np.testing.assert_allclose(out, np.clip(free, -lim, lim))
            after = ctl.state
            for name in ("phidot_integral", "thetadot_integral", "theta_integral", "psi_integral"):
                np.testing.assert_array_equal(after[name], before[name])  # integrators held
    assert saturated > 0


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_without_yaw_models_u1_equals_u2(preset):
    cas = forward_cascade(preset)
    assert not cas.has_yaw and "no yaw models" in cas.notes[0]
    _, _, C, D = cas.state_space()
    np.testing.assert_allclose(C[0], C[1])
    np.testing.assert_allclose(D[0], D[1])


def test_no_design_without_the_models_a_preset_needs():
    with pytest.raises(sysid.InputError, match="wheel"):
        design_cascade({"tilt": TILT}, preset="paper")
    with pytest.raises(sysid.InputError, match="motor"):
        design_cascade({"tilt": TILT, "wheel": WHEEL}, preset="derived", levels=LEVELS)
    with pytest.raises(sysid.InputError, match="signal levels"):
        design_cascade(FORWARD, preset="derived")
    with pytest.raises(sysid.OptionError, match="derived"):
        design_cascade(FORWARD, preset="papr")


def current_estimate_gain(A, C, Qw, Rv):
    """KF gain of form (10) from python-control's predictor design, and its a-priori covariance P."""
    _, P, _ = control.dlqe(A, np.eye(len(A)), C, Qw, Rv)
    return kf_gain(A, C, Qw, Rv, P), P


def assert_same_lqr(K_ours, P_ours, A, B, Q, R, **dlqr_options):
    """Our LQR gain equals python-control's to the accuracy the Riccati equation determines it."""
    K, P, _ = control.dlqr(A, B, Q, R, **dlqr_options)
    tol = dare_gain_tolerance(A, B, Q, R, [P_ours, P])
    np.testing.assert_allclose(K_ours, K, rtol=tol, atol=tol * np.abs(K).max())


def assert_same_kf(L_ours, A, C, Qw, Rv, P_ours):
    """Our current-estimate KF gain equals python-control's, to the dual Riccati equation's accuracy."""
    Qw, Rv = 0.5 * (Qw + Qw.T), np.atleast_2d(Rv)
    L, P = current_estimate_gain(A, C, Qw, Rv)
    tol = dare_gain_tolerance(A.T, C.T, Qw, Rv, [P_ours, P])
    np.testing.assert_allclose(L_ours, L, rtol=tol, atol=tol * np.abs(L).max())


def test_gains_equal_an_independent_design(cascade):
    o, t, plant = cascade.options, cascade.tilt, cascade.thetadot_plant
    # LQR_phidot: (5)-(8) with the paper's integral state, or the LQ tracker without it
    if o.phidot_integral:
        n = len(t.A)
        Abar = np.block([[np.ones((1, 1)), -TS * t.C], [np.zeros((n, 1)), t.A]])
        Bbar = np.vstack(([[0.0]], t.B))
        Q = np.diag(np.r_[o.q_phidot_integral, np.zeros(n)])
        Q[1:, 1:] = o.q_phidot_output * (t.C.T @ t.C)
        Q = 0.5 * (Q + Q.T)
        assert_same_lqr(np.c_[[[-t.K_i]], t.K], t.servo.lqr.P, Abar, Bbar, Q, np.array([[o.r_phidot]]))
        assert t.K_r == 0
    else:
        Q = o.q_phidot_output * (t.C.T @ t.C)
        assert_same_lqr(t.K, t.servo.lqr.P, t.A, t.B, 0.5 * (Q + Q.T), np.array([[o.r_phidot]]))
        assert t.K_i == 0
        # the reference gain makes the peak gain of r_phidot -> phi_dot one
        w = loop_grid(TS)
        mag = control.ss(t.A - t.B @ t.K, t.B, t.C, 0, TS).frequency_response(w).magnitude.ravel()
        assert t.K_r == pytest.approx(1 / mag.max(), rel=1e-9)
    assert_same_kf(t.L, t.A, t.C, t.J @ t.J.T, o.kf_phidot_rv, t.servo.kf.D)
    # LQR_thetadot (15)-(18): integral state on theta_dot, on the plant it was designed on
    m = plant.order
    Abar = np.block([[np.ones((1, 1)), -TS * plant.C], [np.zeros((m, 1)), plant.A]])
    Bbar = np.vstack(([[0.0]], plant.B))
    Q = np.zeros((m + 1, m + 1))
    Q[0, 0], Q[1:, 1:] = o.q_thetadot_integral, o.q_thetadot_output * (plant.C.T @ plant.C)
    assert_same_lqr(np.c_[[[-cascade.K_thetadot_i]], cascade.K_thetadot], cascade.thetadot_loop.lqr.P, Abar, Bbar,
                    0.5 * (Q + Q.T), np.array([[o.r_thetadot]]), method="scipy")
    assert_same_kf(cascade.K_KF_thetadot, plant.A, plant.C, plant.J @ plant.J.T, o.kf_thetadot_rv,
                   cascade.thetadot_loop.kf.D)
    # KF_psi (22)-(25): bias random walk and the wheel-rate noise through the yaw models
    y = cascade.yaw
    Qw = np.diag([(o.bias_b * TS) ** 2, y.B[1, 0] ** 2 * o.D_theta, y.B[2, 1] ** 2 * o.D_theta])
    L, _ = current_estimate_gain(y.A, y.C, Qw, o.kf_psi_rv)
    np.testing.assert_allclose(y.L, L, rtol=1e-7)  # a well-conditioned 3-state filter
    ap = np.exp(-TS / 0.0119)
    np.testing.assert_allclose(np.diag(y.A), [1.0, ap, ap], rtol=1e-12)
    np.testing.assert_allclose([y.B[1, 0], y.B[2, 1]], [-0.2004 * (1 - ap), 0.2009 * (1 - ap)], rtol=1e-12)


def test_loop_poles_are_the_regulator_and_the_estimator_poles(cascade):
    # separation: the closed loop (13)/(17) has the poles of A - B K (augmented) and of (I - L C) A
    for sv in (cascade.tilt.servo, cascade.thetadot_loop):
        A, B, _, _ = sv.lqr_problem
        Akf, Ckf = sv.kf_problem[:2]
        expected = np.r_[np.linalg.eigvals(A - B @ sv.lqr.K),
                         np.linalg.eigvals((np.eye(len(Akf)) - sv.L @ Ckf) @ Akf)]
        d = np.abs(np.subtract.outer(sv.poles, expected))
        rows, cols = linear_sum_assignment(d)
        # a cluster of k poles at 0 (delay states, deadbeat modes) moves by round-off^(1/k) (1e-3 for
        # k = 3 with gains of 1e3: a bound there tests round-off); those stay in the cluster
        far = np.abs(expected[cols]) > 0.05
        assert d[rows, cols][far].max() < 1e-6 and np.abs(sv.poles[rows][~far]).max() < 0.05
        assert np.abs(expected).max() < 1, np.abs(expected).max()


def test_controller_json_round_trip_reproduces_the_state_space(cascade):
    d = json.loads(json.dumps(to_jsonable(cascade.to_dict())))
    ss = d["state_space"]
    A, B, C, D = cascade.state_space()
    for name, M in zip("ABCD", (A, B, C, D)):
        np.testing.assert_array_equal(np.array(ss[name]), M)  # exact: JSON floats round trip
    assert ss["inputs"] == list(CONTROLLER_INPUTS) and ss["outputs"] == ["u1", "u2"] and ss["dt"] == TS
    assert ss["states"] == list(cascade.controller().state_names)
    K = control.ss(ss["A"], ss["B"], ss["C"], ss["D"], ss["dt"])
    np.testing.assert_array_equal(K.A, cascade.to_control().A)
    # the named gains are the design's, and the state space's feedthrough follows from them
    t, o = cascade.tilt, cascade.options
    np.testing.assert_array_equal(d["K_phidot"], t.K)
    np.testing.assert_array_equal(d["K_KF_phidot"], t.L)
    np.testing.assert_array_equal(d["K_thetadot"], cascade.K_thetadot)
    np.testing.assert_array_equal(d["K_KF_thetadot"], cascade.K_KF_thetadot)
    np.testing.assert_array_equal(d["K_KF_psi"], cascade.yaw.L)
    assert d["PID_theta"]["Kp"] == o.pid_kp and d["PI_psi"] == {"Kp": o.pi_psi_kp, "Ki": o.pi_psi_ki}
    col = {n: i for i, n in enumerate(CONTROLLER_INPUTS)}
    du_dphidot = -(np.array(d["K_phidot"]) @ np.array(d["K_KF_phidot"]))[0, 0]  # u = ... - K (x_bar + L phi_dot)
    np.testing.assert_allclose(D[:, col["phi_dot"]], [du_dphidot, du_dphidot], rtol=1e-12)
    du_dthetadot = d["K_phidot_r"] * -(np.array(d["K_thetadot"]) @ np.array(d["K_KF_thetadot"]))[0, 0]
    np.testing.assert_allclose(D[:, col["theta_dot"]], [du_dthetadot, du_dthetadot], rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(D[:, col["r_psi"]], [-d["PI_psi"]["Kp"], d["PI_psi"]["Kp"]], rtol=1e-12)
    assert d["closed_loop_poles_max_modulus"] == {k: float(np.abs(v).max())
                                                  for k, v in cascade.closed_loop_poles().items()}


def test_options_are_used():
    cas = design_cascade(FORWARD, options=CascadeOptions(r_phidot=30.0))
    base = design_cascade(FORWARD, preset="paper")
    assert cas.preset == "custom"
    assert np.linalg.norm(cas.tilt.K) < np.linalg.norm(base.tilt.K)  # a heavier control weight, smaller gains
    with pytest.raises(sysid.OptionError, match="bj"):
        CascadeOptions(thetadot_plant="wheel")
    with pytest.raises(sysid.InputError, match="r_phidot"):
        CascadeOptions(r_phidot=-1.0)


def test_derived_preset_follows_its_stated_rules():
    rule = DerivedRule(sigma_factor=2.5, thetadot_integral_bandwidth=2.0, pid_bandwidth_ratio=0.3, yaw_bandwidth=1.5,
                       yaw_pi_zero_factor=8.0)
    SIGMA_FACTOR, THETADOT_INTEGRAL_BANDWIDTH = rule.sigma_factor, rule.thetadot_integral_bandwidth
    PID_BANDWIDTH_RATIO, YAW_BANDWIDTH, YAW_PI_ZERO_FACTOR = rule.pid_bandwidth_ratio, rule.yaw_bandwidth, 8.0
    cas = design_cascade({**FORWARD, "psi": PSI, **YAW_MOTORS}, preset="derived", levels=LEVELS, rule=rule)
    o = cas.options
    # Bryson's rule on SIGMA_FACTOR x the signal levels, and the actuator limit for u
    assert o.q_phidot_output == pytest.approx(1 / (SIGMA_FACTOR * LEVELS["phi_dot"]) ** 2)
    assert o.u_limit == CascadeOptions().u_limit == 50.0
    assert o.r_phidot == pytest.approx(1 / o.u_limit**2)
    assert o.q_thetadot_output == pytest.approx(1 / (SIGMA_FACTOR * LEVELS["theta_dot"]) ** 2)
    assert o.q_thetadot_integral == pytest.approx(THETADOT_INTEGRAL_BANDWIDTH**2 * o.q_thetadot_output)
    assert o.kf_phidot_rv == TILT.noise_variance and o.kf_thetadot_rv == FORWARD_MOTOR.noise_variance
    assert not o.phidot_integral and o.thetadot_plant == "motor" and o.pid_ki == 0 and o.pid_kd == 0
    # Kp from the bandwidth of the theta_dot loop actually designed
    assert o.pid_kp == pytest.approx(PID_BANDWIDTH_RATIO * cas.thetadot_bandwidth(), rel=1e-9)
    # PI_psi: crossover YAW_BANDWIDTH of g Kp / s, g = K_psi2 K_2 - K_psi1 K_1, its zero YAW_PI_ZERO_FACTOR below
    g = 0.2009 * MOTOR[0] + 0.2004 * MOTOR[0]
    assert o.pi_psi_kp == pytest.approx(YAW_BANDWIDTH / g)
    assert o.pi_psi_ki == pytest.approx(o.pi_psi_kp * YAW_BANDWIDTH / YAW_PI_ZERO_FACTOR)
    with pytest.raises(sysid.InputError, match="sigma_factor"):
        DerivedRule(sigma_factor=0.0)
    how = cas.to_dict()["derivation"]
    assert how["signal_levels"] == LEVELS and how["rule"]["yaw_pi_zero_factor"] == YAW_PI_ZERO_FACTOR
    assert how["pi_psi_rule"] == "Kp = yaw bandwidth / yaw gain, Ki = Kp x bandwidth / 8"
    u12 = design_cascade(FORWARD, preset="derived", levels=LEVELS, u_limit=12.0).options
    assert u12.u_limit == 12.0 and u12.r_phidot == pytest.approx(1 / 12.0**2)


def test_paper_preset_reproduces_the_paper_orders():
    # ERRATA: x_thetadot has 6 states (a reduced BJ realisation), (15) 2 + 6 = 8, the filters 9 + 8 = 17
    cas = forward_cascade("paper")
    assert cas.tilt.A.shape[0] == 9 and cas.tilt.reduced.order == 2
    assert cas.thetadot_plant.order == 8 and cas.thetadot_plant.kind == "bj"
    assert cas.tilt.A.shape[0] + cas.thetadot_plant.order == 17
    full = design_cascade(FORWARD, options=CascadeOptions(wheel_order=None))
    # 2 + 10 states, less those whose Hankel singular value is below 1e-9 of the largest (reported)
    rec = full.thetadot_plant.realization_record
    assert full.thetadot_plant.order + rec.removed == 2 + 10 and rec.removed <= 1
    assert rec.smallest_hsv_kept > rec.tolerance


def test_loop_gains_satisfy_their_riccati_equations(cascade):
    for sv in (cascade.tilt.servo, cascade.thetadot_loop):
        A, B, Q, R = sv.lqr_problem
        res = sv.lqr.riccati_residual(A, B, Q, R)
        assert np.abs(res).max() <= 1e-8 * np.abs(sv.lqr.P).max()
        assert np.abs(np.linalg.eigvals(A - B @ sv.lqr.K)).max() < 1
        r11, r12 = sv.kf.residuals(*sv.kf_problem)  # (11), (12)
        assert max(np.abs(r11).max(), np.abs(r12).max()) <= 1e-8 * np.abs(sv.kf.D).max()
    y = cascade.yaw
    assert np.abs(y.poles()).max() < 1
    np.testing.assert_allclose(np.sort(np.abs(y.poles())),
                               np.sort(np.abs(np.linalg.eigvals(y.A - y.A @ y.L @ y.C))), rtol=1e-9)


def number(text, label):
    """The number printed after ``label`` in ``text``."""
    m = re.search(re.escape(label) + r"\s*(-?[0-9.]+(?:e[-+]?[0-9]+)?)", text)
    assert m, (label, text)
    return float(m.group(1))


def test_summary_states_the_designs_own_numbers(cascade):
    text = cascade.summary()
    lines = text.splitlines()
    o, t = cascade.options, cascade.tilt
    assert lines[0] == (f"controller design (preset {cascade.preset}; theta_dot plant '{o.thetadot_plant}', "
                        f"{'with' if o.phidot_integral else 'no'} integral state on phi_dot):")
    gain = ("K_phidot_i =", t.K_i) if t.integral else ("K_phidot_r =", t.K_r)
    printed = {gain[0]: gain[1], "|K_phidot| =": np.abs(t.K).max(), "K_thetadot_i =": cascade.K_thetadot_i,
               "|K_thetadot| =": np.abs(cascade.K_thetadot).max(), "PID_theta: Kp =": o.pid_kp,
               "PI_psi: Kp =": o.pi_psi_kp}
    for label, value in printed.items():  # 4 significant digits
        assert number(text, label) == pytest.approx(value, rel=5e-4), label
    assert number(text, "theta_dot loop bandwidth") == pytest.approx(cascade.thetadot_bandwidth(), rel=5e-3)
    for name, poles in cascade.closed_loop_poles().items():
        assert number(text, f"{name}: largest pole modulus") == pytest.approx(np.abs(poles).max(), abs=1e-6)
    # the nominal loop: the identified models closed by the exported controller (independently by hand)
    models = cascade.models
    plant = forward_plant(models, o.thetadot_plant)
    A, _ = hand_closed_loop(cascade, plant.A, plant.B, plant.C)
    rho = np.abs(np.linalg.eigvals(A)).max()
    assert number(text, "whole forward-backward loop on the identified models: largest pole modulus") \
        == pytest.approx(rho, abs=1e-6)
    assert rho < 1 and "NOT STABLE" not in text and "caution" not in text
    assert cascade.to_dict()["nominal_forward_loop_max_pole_modulus"] == cascade.nominal_loop.spectral_radius
    if o.thetadot_plant == "bj":
        assert f"reduced phi_dot loop (14): {t.reduced.order} states" in text
    else:
        assert "no reduction (14)" in text
    assert len(lines) == 4 + 3 + 1  # header, gains, PID/PI, bandwidth; three loops; the nominal loop
    no_yaw = forward_cascade(cascade.preset).summary()
    assert "PI_psi" not in no_yaw and "KF_psi" not in no_yaw
    assert no_yaw.splitlines()[-1] == f"  note: {forward_cascade(cascade.preset).notes[0]}"


def test_summary_flags_an_unstable_nominal_loop():
    # the paper's heavy PID_theta gains on a slow theta_dot loop: the designed loops are stable, the whole one not
    cas = design_cascade(FORWARD, options=CascadeOptions(pid_kp=300.0, pid_ki=200.0))
    assert cas.nominal_loop.spectral_radius >= 1
    lines = cas.summary().splitlines()
    assert lines[-3].endswith("  (NOT STABLE)")
    assert lines[-1].startswith("  caution: preset 'custom' does not stabilise the cascade on these models")
