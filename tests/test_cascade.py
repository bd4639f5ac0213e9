"""The full cascade on known models: stability, zero static error, export equals the step-by-step controller.

Every test runs for both presets: ``paper`` (the paper's numbers and structure, on the tilt and
BJ wheel models) and ``derived`` (weights from the models and signal levels, on the tilt and
motor models).
"""

import json

import numpy as np
import pytest

import sysid
from sysid.design.cascade import CONTROLLER_INPUTS, CascadeOptions, design_cascade, nominal_closed_loop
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


def forward_cascade(preset):
    return design_cascade(FORWARD, **PRESETS[preset])


def closed_loop(cas):
    return nominal_closed_loop(cas, FORWARD)


@pytest.fixture(scope="module", params=sorted(PRESETS))
def cascade(request):
    return design_cascade({**FORWARD, "psi": PSI, **YAW_MOTORS}, **PRESETS[request.param])


def test_every_loop_is_stable(cascade):
    for name, poles in cascade.closed_loop_poles().items():
        assert np.abs(poles).max() < 1, name
    # the whole forward-backward loop: nominal plant closed by the exported controller
    A, _, _ = closed_loop(forward_cascade(cascade.preset))
    assert np.abs(np.linalg.eigvals(A)).max() < 1


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_zero_static_error_for_a_wheel_angle_step(preset):
    A, B, C = closed_loop(forward_cascade(preset))
    dc = (C @ np.linalg.solve(np.eye(len(A)) - A, B))[0, 0]
    assert dc == pytest.approx(1.0, rel=1e-6)  # theta follows r_theta without static error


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
    return psi, ctl._split(ctl.x)


def test_zero_static_error_for_a_yaw_step(cascade):
    psi, _ = yaw_run(cascade, 0.0, 6000)
    assert psi == pytest.approx(0.5, abs=1e-3)


def test_kf_psi_learns_the_gyro_bias(cascade):
    # (22)-(26): the bias estimate converges; the angle error accumulated while it learned stays
    _, state = yaw_run(cascade, 0.01, 40000)
    assert state["xb_psi"][0] == pytest.approx(0.01, rel=0.05)
    assert state["psi_hat"][0] == pytest.approx(0.5, abs=1e-3)


def test_state_space_export_equals_the_step_by_step_controller(cascade):
    A, B, C, D = cascade.state_space()
    assert B.shape[1] == 8 and C.shape[0] == 2
    ctl = cascade.controller()
    ctl.saturate = False
    rng = np.random.default_rng(0)
    x = np.zeros(A.shape[0])
    for _ in range(300):
        v = 0.01 * rng.standard_normal(8)
        y_ss = C @ x + D @ v
        x = A @ x + B @ v
        np.testing.assert_allclose(ctl.step(v), y_ss, rtol=1e-9, atol=1e-12)


def test_saturation_and_anti_windup(cascade):
    ctl = cascade.controller()
    lim = cascade.options.u_limit
    saturated = 0
    for _ in range(400):
        before = ctl._split(ctl.x.copy())
        free, _ = ctl.evaluate(ctl.x, np.array([0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0]))
        out = ctl.step([0.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0])  # a large tilt rate: u saturates
        assert np.abs(out).max() <= lim
        if np.abs(free).max() > lim:
            saturated += 1
            after = ctl._split(ctl.x)
            for name in ("xi_phi", "xi_th", "I_th", "I_psi"):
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


def test_controller_json_has_every_gain(cascade):
    from sysid.io.output import to_jsonable

    d = json.loads(json.dumps(to_jsonable(cascade.to_dict())))
    for key in ("K_phidot", "K_phidot_i", "K_KF_phidot", "reduced_phidot_loop", "K_thetadot", "K_thetadot_i",
                "K_KF_thetadot", "PID_theta", "PI_psi", "K_KF_psi", "options", "state_space"):
        assert key in d
    ss = d["state_space"]
    assert ss["inputs"] == list(CONTROLLER_INPUTS) and ss["outputs"] == ["u1", "u2"]
    assert np.array(ss["A"]).shape[0] == np.array(ss["B"]).shape[0]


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
    from sysid.design.presets import DerivedRule

    rule = DerivedRule(sigma_factor=2.5, thetadot_integral_bandwidth=2.0, pid_bandwidth_ratio=0.3, yaw_bandwidth=1.5)
    SIGMA_FACTOR, THETADOT_INTEGRAL_BANDWIDTH = rule.sigma_factor, rule.thetadot_integral_bandwidth
    PID_BANDWIDTH_RATIO, YAW_BANDWIDTH = rule.pid_bandwidth_ratio, rule.yaw_bandwidth
    cas = design_cascade({**FORWARD, "psi": PSI, **YAW_MOTORS}, preset="derived", levels=LEVELS, rule=rule)
    o = cas.options
    # Bryson's rule on SIGMA_FACTOR x the signal levels, and the actuator limit for u
    assert o.q_phidot_output == pytest.approx(1 / (SIGMA_FACTOR * LEVELS["phi_dot"]) ** 2)
    assert o.r_phidot == pytest.approx(1 / o.u_limit**2)
    assert o.q_thetadot_output == pytest.approx(1 / (SIGMA_FACTOR * LEVELS["theta_dot"]) ** 2)
    assert o.q_thetadot_integral == pytest.approx(THETADOT_INTEGRAL_BANDWIDTH**2 * o.q_thetadot_output)
    assert o.kf_phidot_rv == TILT.noise_variance and o.kf_thetadot_rv == FORWARD_MOTOR.noise_variance
    assert not o.phidot_integral and o.thetadot_plant == "motor" and o.pid_ki == 0 and o.pid_kd == 0
    # Kp from the bandwidth of the theta_dot loop actually designed
    assert o.pid_kp == pytest.approx(PID_BANDWIDTH_RATIO * cas.thetadot_bandwidth(), rel=1e-9)
    # PI_psi: crossover YAW_BANDWIDTH of g Kp / s, g = K_psi2 K_2 - K_psi1 K_1
    g = 0.2009 * MOTOR[0] + 0.2004 * MOTOR[0]
    assert o.pi_psi_kp == pytest.approx(YAW_BANDWIDTH / g)
    assert o.pi_psi_ki == pytest.approx(o.pi_psi_kp * YAW_BANDWIDTH / 10)
    with pytest.raises(sysid.InputError, match="sigma_factor"):
        DerivedRule(sigma_factor=0.0)
    assert cas.to_dict()["derivation"]["signal_levels"] == LEVELS


def test_paper_preset_reproduces_the_paper_orders():
    # ERRATA: x_thetadot has 6 states (a reduced BJ realisation), (15) 2 + 6 = 8, the filters 9 + 8 = 17
    cas = forward_cascade("paper")
    assert cas.tilt.A.shape[0] == 9 and cas.tilt.reduced.order == 2
    assert cas.thetadot_A.shape[0] == 8
    assert cas.tilt.A.shape[0] + cas.thetadot_A.shape[0] == 17
    full = design_cascade(FORWARD, options=CascadeOptions(wheel_order=None))
    assert full.thetadot_A.shape[0] == 2 + 10


def test_loop_gains_satisfy_their_riccati_equations(cascade):
    for sv in (cascade.tilt.servo, cascade.thetadot_loop):
        A, B, Q, R = sv.lqr_problem
        res = sv.lqr.riccati_residual(A, B, Q, R)
        assert np.abs(res).max() <= 1e-8 * np.abs(sv.lqr.P).max()
        assert np.abs(np.linalg.eigvals(A - B @ sv.lqr.K)).max() < 1
        r11, r12 = sv.kf.residuals(*sv.kf_problem)  # (11), (12)
        assert max(np.abs(r11).max(), np.abs(r12).max()) <= 1e-8 * np.abs(sv.kf.D).max()
    y = cascade.yaw
    assert np.abs(np.linalg.eigvals((np.eye(len(y["A"])) - y["L"] @ y["C"]) @ y["A"])).max() < 1
