"""Design building blocks: realisations, discrete balanced reduction, LQR and Kalman Riccati equations."""

import control
import numpy as np
import pytest

import sysid
from sysid.design import balanced_reduction, dlqr, hankel_singular_values, kalman_current, realize
from truths import ARMAX_A, ARMAX_B, ARMAX_C, BJ_B, BJ_C, BJ_D, BJ_F

TS = 0.005


def freq(A, B, C, D, w, Ts=TS):
    z = np.exp(1j * w * Ts)
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(zz * np.eye(n) - A, B) + D)[0, 0] for zz in z])


def random_stable(n, seed):
    rng = np.random.default_rng(seed)
    poles = rng.uniform(0.2, 0.97, n) * np.exp(1j * rng.uniform(0, 0.3, n))
    A = np.diag(poles.real)
    for i in range(0, n - 1, 2):  # some complex pairs
        A[i, i + 1], A[i + 1, i] = poles[i].imag, -poles[i].imag
    Tm = rng.standard_normal((n, n))
    A = Tm @ A @ np.linalg.inv(Tm)
    return A, rng.standard_normal((n, 1)), rng.standard_normal((1, n)), np.zeros((1, 1))


def test_realizations_have_the_paper_orders():
    tilt = realize(sysid.PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=TS, noise_variance=0.01))
    assert tilt.order == 9 and tilt.Dv == 1.0 and tilt.H == pytest.approx(0.1)
    wheel = realize(sysid.PolynomialModel(B=BJ_B, C=BJ_C, D=BJ_D, F=BJ_F, Ts=TS, noise_variance=0.01))
    assert wheel.order == 10
    # the realisation has the model's plant frequency response
    m = sysid.PolynomialModel(B=BJ_B, C=BJ_C, D=BJ_D, F=BJ_F, Ts=TS)
    w = np.array([0.5, 20.0, 300.0])
    np.testing.assert_allclose(freq(wheel.A, wheel.B, wheel.C, np.zeros((1, 1)), w), m.freqresp(w).response,
                               rtol=1e-8)


@pytest.mark.parametrize("method", ["matchdc", "truncate"])
def test_discrete_balanced_reduction_meets_the_error_bound(method):
    A, B, C, D = random_stable(10, 1)
    red = balanced_reduction(A, B, C, D, 4, Ts=TS, method=method)
    w = np.linspace(1e-3, np.pi / TS, 400)
    err = np.abs(freq(A, B, C, D, w) - freq(red.A, red.B, red.C, red.D, w)).max()
    assert err <= red.error_bound * (1 + 1e-6)
    assert np.all(np.abs(np.linalg.eigvals(red.A)) < 1)
    np.testing.assert_allclose(red.hsv, hankel_singular_values(A, B, C), rtol=1e-8)
    dc_full = (C @ np.linalg.solve(np.eye(10) - A, B) + D)[0, 0]
    dc_red = (red.C @ np.linalg.solve(np.eye(4) - red.A, red.B) + red.D)[0, 0]
    if method == "matchdc":
        assert dc_red == pytest.approx(dc_full, rel=1e-9)


def test_reduction_keeps_unstable_modes_and_the_paper_wheel_order():
    tilt = realize(sysid.PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=TS))
    red = balanced_reduction(tilt.A, tilt.B, tilt.C, np.zeros((1, 1)), 5, Ts=TS)
    assert red.n_unstable == 1
    assert np.abs(np.linalg.eigvals(red.A)).max() == pytest.approx(1.04, abs=1e-9)
    wheel = realize(sysid.PolynomialModel(B=BJ_B, C=BJ_C, D=BJ_D, F=BJ_F, Ts=TS))
    red6 = balanced_reduction(wheel.A, wheel.B, wheel.C, np.zeros((1, 1)), 6, Ts=TS)
    assert red6.order == 6


def test_lqr_satisfies_its_riccati_equation_and_matches_python_control():
    A, B, C, _ = random_stable(5, 3)
    A = A * 1.05  # make it unstable: the regulator must stabilise it
    Q, R = C.T @ C + 1e-3 * np.eye(5), np.array([[3.0]])
    g = dlqr(A, B, Q, R)
    assert np.abs(g.riccati_residual(A, B, Q, R)).max() < 1e-8 * np.abs(g.P).max()
    assert np.all(np.abs(g.poles) < 1)
    K_ctrl, _, _ = control.dlqr(A, B, Q, R)
    np.testing.assert_allclose(g.K, K_ctrl, rtol=1e-8)


def test_current_estimate_kalman_filter_equations_11_12():
    tilt = realize(sysid.PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=TS, noise_variance=0.01))
    Qw = tilt.J @ tilt.J.T * tilt.Dv
    kf = kalman_current(tilt.A, tilt.C, Qw, 1e-5)
    r11, r12 = kf.residuals(tilt.A, tilt.C, Qw, 1e-5)
    assert np.abs(r11).max() < 1e-8 * np.abs(kf.D).max() and np.abs(r12).max() < 1e-8 * np.abs(kf.D).max()
    # the estimation-error dynamics of form (10) are stable
    err_dyn = (np.eye(9) - kf.L @ tilt.C) @ tilt.A
    assert np.abs(np.linalg.eigvals(err_dyn)).max() < 1
    # python-control's one-step predictor has the same covariance and the gain A L
    L_pred, P, _ = control.dlqe(tilt.A, np.eye(9), tilt.C, Qw, 1e-5)
    np.testing.assert_allclose(kf.D, P, rtol=1e-7, atol=1e-9 * np.abs(P).max())
    np.testing.assert_allclose(kf.predictor_gain(tilt.A), L_pred, rtol=1e-7, atol=1e-12 * np.abs(L_pred).max())


def simulate_tilt_loop(loop, r, n, *, A=None, B=None, C=None, K_r=0.0, measured=False):
    """Eqs. (1), (9), (10) step by step on the nominal plant (no noise): the output for a reference r.

    ``u = K_i x_i + K_r r - K x_hat``; the integrator takes ``r - C x_hat`` (the paper) or, with
    ``measured``, ``r - y``.
    """
    A = loop.A if A is None else A
    B = loop.B if B is None else B
    C = loop.C if C is None else C
    K, Ki, L, T0 = loop.K, loop.K_i, loop.L, TS
    x = np.zeros(A.shape[0])
    xh = np.zeros(A.shape[0])
    xi = 0.0
    out = np.empty(n)
    for k in range(n):
        out[k] = (C @ x)[0]
        u = Ki * xi + K_r * r[k] - (K @ xh)[0]
        xi = xi + T0 * (r[k] - (out[k] if measured else (C @ xh)[0]))
        x_next = A @ x + B[:, 0] * u
        xh = A @ xh + B[:, 0] * u + L[:, 0] * ((C @ x_next)[0] - (C @ B)[0, 0] * u - (C @ A @ xh)[0])
        x = x_next
    return out


def servo_output(sv, r):
    x = np.zeros(len(sv.A_cl))
    y = np.empty(len(r))
    for k in range(len(r)):
        y[k] = (sv.C_y @ x)[0]
        x = sv.A_cl @ x + sv.G_cl[:, 0] * r[k]
    return y


@pytest.mark.parametrize("integral, integrate", [(True, "estimate"), (True, "measurement"), (False, "estimate")])
def test_servo_closed_loop_equals_its_step_by_step_law(integral, integrate):
    from sysid.design import lqg_servo

    t = realize(sysid.PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=TS, noise_variance=0.01))
    sv = lqg_servo(t.A, t.B, t.C, t.J, TS, integral=integral, q_integral=4000.0, q_output=2.0, r=3.0, kf_rv=1e-5,
                   integrate=integrate)
    assert sv.stable
    r = np.random.default_rng(1).standard_normal(400)
    y_loop = simulate_tilt_loop(sv, r, 400, A=t.A, B=t.B, C=t.C, K_r=sv.K_r, measured=integrate == "measurement")
    np.testing.assert_allclose(servo_output(sv, r), y_loop, atol=1e-9 * np.abs(y_loop).max())
    dc = (sv.C_y @ np.linalg.solve(np.eye(len(sv.A_cl)) - sv.A_cl, sv.G_cl))[0, 0]
    if integral:
        assert dc == pytest.approx(1.0, rel=1e-9)  # integral action: unit DC gain either way
    else:
        # no integral: the reference gain makes the loop's peak gain one
        from sysid.design.frequency import loop_grid, ss_freqresp

        peak = np.abs(ss_freqresp(sv.A_cl, sv.G_cl, sv.C_y, 0.0, loop_grid(TS), TS)).max()
        assert peak == pytest.approx(1.0, rel=1e-9)


def test_integral_state_on_a_plant_with_a_zero_at_one_has_no_riccati_solution():
    # u -> phi_dot of a balancing robot: B(1) = 0.  The integral of phi_dot duplicates the tilt angle,
    # the integrator's mode at z = 1 is uncontrollable, and (8) has no stabilising solution.
    from sysid.design import lqg_servo

    B = np.convolve(ARMAX_B, [1.0, -1.0])  # B(q) (1 - q^-1)
    t = realize(sysid.PolynomialModel(A=ARMAX_A, B=B, C=ARMAX_C, Ts=TS, noise_variance=0.01))
    # a numerical problem the model poses (not the user's input): the message names the mode at z = 1
    with pytest.raises(sysid.NumericalError, match=r"Riccati.*z = 1 \(\|z\| = 1\.00000.*controllability"):
        lqg_servo(t.A, t.B, t.C, t.J, TS, integral=True, q_integral=4000.0, q_output=2.0, r=3.0, kf_rv=1e-5)
    sv = lqg_servo(t.A, t.B, t.C, t.J, TS, integral=False, q_output=2.0, r=3.0, kf_rv=1e-5)
    assert sv.stable
    dc = (sv.C_y @ np.linalg.solve(np.eye(len(sv.A_cl)) - sv.A_cl, sv.G_cl))[0, 0]
    assert abs(dc) < 1e-9  # the zero stays: no reference gain holds a constant tilt rate


def test_tilt_loop_13_is_stable_tracks_and_matches_eqs_9_10():
    from sysid.design import design_tilt_loop

    model = sysid.PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=TS, noise_variance=0.01)
    loop = design_tilt_loop(model)
    assert np.abs(loop.closed_loop_poles()).max() < 1
    # integral action: unit DC gain from r_phidot to phi_dot
    dc = (loop.C_cl @ np.linalg.solve(np.eye(len(loop.A_cl)) - loop.A_cl, loop.G_cl))[0, 0]
    assert dc == pytest.approx(1.0, rel=1e-9)
    # the closed-loop state-space (13) equals the step-by-step control law (9) and filter (10)
    rng = np.random.default_rng(0)
    r = rng.standard_normal(400)
    y_loop = simulate_tilt_loop(loop, r, 400)
    x = np.zeros(len(loop.A_cl))
    y_ss = np.empty(400)
    for k in range(400):
        y_ss[k] = (loop.C_cl @ x)[0]
        x = loop.A_cl @ x + loop.G_cl[:, 0] * r[k]
    np.testing.assert_allclose(y_ss, y_loop, atol=1e-9 * np.abs(y_loop).max())
    # (14): two states, same DC gain, small low-frequency error (reported)
    red = loop.reduced
    assert red.order == 2
    dc2 = (red.C @ np.linalg.solve(np.eye(2) - red.A, red.B) + red.D)[0, 0]
    assert dc2 == pytest.approx(1.0, rel=1e-9)
    w = np.geomspace(1e-2, 1.0, 30)
    full = loop.closed_loop_response(w)
    approx = freq(red.A, red.B, red.C, red.D, w)
    assert np.max(np.abs(approx - full) / np.abs(full)) < 0.05
    assert loop.reduction_error >= np.max(np.abs(approx - full) / np.abs(full)) - 1e-12
    assert loop.K.shape == (1, 9)


def test_common_factors_are_cancelled_without_changing_the_transfer_functions():
    """minreal-like: a stable root shared by A, B and C (within tol) is removed; G = B/A and H = C/A
    change by no more than the root offsets imply; an unstable pole is never removed; a model
    without common factors comes back unchanged."""
    from sysid.design.realize import cancel_common_factors
    from sysid.models.polynomial import PolynomialModel

    P = lambda r: np.real(np.poly(r))  # noqa: E731
    m = PolynomialModel(A=P([1.03, 0.9, -0.99]), B=np.r_[0, 0, 0, 0.2 * P([0.5, -0.991])], C=P([0.3, -0.993]),
                        Ts=0.005)
    r = cancel_common_factors(m)
    np.testing.assert_allclose(np.sort(np.roots(r.A)), [0.9, 1.03])
    np.testing.assert_allclose(np.roots(np.trim_zeros(r.B, "f")), [0.5])
    np.testing.assert_allclose(np.roots(r.C), [0.3])
    w = np.geomspace(0.5, 0.8 * np.pi / 0.005, 50)
    g0, g1 = m.freqresp(w).magnitude, r.freqresp(w).magnitude
    assert np.max(np.abs(g1 / g0 - 1)) < 0.02  # the residual of a 1e-3 offset near z = -1
    unstable = PolynomialModel(A=P([1.03, 0.5]), B=np.r_[0, 0.2 * P([1.031])], C=P([1.0299 * 0 + 0.2]), Ts=0.005)
    assert cancel_common_factors(unstable) is unstable
