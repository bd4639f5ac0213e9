"""Exact-structure generators: the data satisfy the model equations exactly."""

import control
import numpy as np
import pytest
from scipy import signal
from scipy.optimize import linear_sum_assignment

from sysid import InputError
from sysid.models import first_order_zoh
from sysid.sim.generators import characteristic_polynomial, closed_loop_first_order, closed_loop_poly, lqg_controller
from truths import ARMAX_A, ARMAX_B, ARMAX_C, ARMAX_CONTROLLER, BJ_B, BJ_C, BJ_CONTROLLER, BJ_D, BJ_F


def test_armax_truth_is_unstable_and_its_loop_stable():
    assert np.abs(np.roots(ARMAX_A)).max() > 1
    P = characteristic_polynomial(ARMAX_A, ARMAX_B, [1.0], *ARMAX_CONTROLLER)
    assert np.abs(np.roots(P)).max() < 1


def test_closed_loop_armax_data_satisfy_plant_and_controller_equations():
    rng = np.random.default_rng(0)
    r = rng.standard_normal(3000)
    d, truth = closed_loop_poly(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, controller=ARMAX_CONTROLLER, noise_std=0.3,
                                N=3000, excitation=r, burn_in=0, seed=1)
    y, u = d.y[:, 0], d.u[:, 0]
    # plant: C^-1 (A y - B u) is the white innovation of variance 0.09
    e = signal.lfilter(ARMAX_A, ARMAX_C, y) - signal.lfilter(ARMAX_B, ARMAX_C, u)
    assert e.std() == pytest.approx(0.3, rel=0.05)
    assert abs(np.corrcoef(e[1:], e[:-1])[0, 1]) < 0.06
    # controller: Kd u = Kd r - Kn y, exactly
    Kn, Kd = ARMAX_CONTROLLER
    np.testing.assert_allclose(signal.lfilter(Kd, [1], u), signal.lfilter(Kd, [1], r) - signal.lfilter(Kn, [1], y),
                               atol=1e-8 * np.abs(u).max())
    # without noise the plant's difference equation A y = B u holds to round-off
    d0, _ = closed_loop_poly(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, controller=ARMAX_CONTROLLER, noise_std=0.0,
                             N=3000, excitation=r, burn_in=0, seed=1)
    y0, u0 = d0.y[:, 0], d0.u[:, 0]
    np.testing.assert_allclose(signal.lfilter(ARMAX_A, [1], y0), signal.lfilter(ARMAX_B, [1], u0),
                               atol=1e-9 * np.abs(y0).max())
    # the data are the superposition of the excitation's and the noise's parts
    dn, _ = closed_loop_poly(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, controller=ARMAX_CONTROLLER, noise_std=0.3,
                             N=3000, excitation=np.zeros(3000), burn_in=0, seed=1)
    np.testing.assert_allclose(y, y0 + dn.y[:, 0], atol=1e-9 * np.abs(y).max())


def test_closed_loop_bj_data_satisfy_the_bj_equation():
    d, _ = closed_loop_poly(B=BJ_B, F=BJ_F, C=BJ_C, D=BJ_D, controller=BJ_CONTROLLER, noise_std=0.1, N=4000,
                            burn_in=0, seed=2)
    y, u = d.y[:, 0], d.u[:, 0]
    v = y - signal.lfilter(BJ_B, BJ_F, u)
    e = signal.lfilter(BJ_D, BJ_C, v)
    assert e.std() == pytest.approx(0.1, rel=0.05)
    assert abs(np.corrcoef(e[1:], e[:-1])[0, 1]) < 0.06


def test_closed_loop_noise_variance_is_the_closed_form():
    # r = 0: y = C F Kd / (D P) e, so var y = lambda sum h_k^2 with h that filter's impulse response
    n = 20000
    d, _ = closed_loop_poly(B=BJ_B, F=BJ_F, C=BJ_C, D=BJ_D, controller=BJ_CONTROLLER, noise_std=0.1, N=n,
                            excitation=np.zeros(n), seed=4)
    Kn, Kd = BJ_CONTROLLER
    P = characteristic_polynomial([1.0], BJ_B, BJ_F, Kn, Kd)
    h = signal.lfilter(np.convolve(np.convolve(BJ_C, BJ_F), Kd), np.convolve(BJ_D, P), np.r_[1.0, np.zeros(5000)])
    assert d.y[:, 0].var() == pytest.approx(0.1**2 * np.sum(h**2), rel=0.1)
    assert d.y[:, 0].mean() == pytest.approx(0.0, abs=4 * np.sqrt(0.1**2 * np.sum(h**2) / n * 50))


def test_unstable_loop_is_rejected():
    with pytest.raises(InputError, match="closed loop is unstable"):
        closed_loop_poly(A=ARMAX_A, B=ARMAX_B, controller=None, N=100)


def test_several_experiments_are_independent():
    d, _ = closed_loop_poly(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, controller=ARMAX_CONTROLLER, N=[500, 800], seed=3)
    assert d.n_samples == (500, 800)
    assert not np.allclose(d.outputs[0][:500], d.outputs[1][:500])


@pytest.mark.parametrize("A, B, F, rho", [([1.0], BJ_B, BJ_F, 10.0),
                                         (np.poly([1.05, 0.7]), [0, 0, 0.5, 0.2], [1.0], 1.0)])
def test_lqg_controller_places_the_lqr_and_kalman_poles(A, B, F, rho):
    # separation: the loop's poles (roots of A F Kd + B Kn) are those of the LQR and of the
    # Kalman predictor, here designed independently by python-control on its own realisation
    Kn, Kd = lqg_controller(A, B, F, rho=rho)
    P = characteristic_polynomial(A, B, F, Kn, Kd)
    den = np.convolve(A, F)
    n = max(len(den), len(B))
    G = control.ss(control.tf(np.pad(B, (0, n - len(B))), np.pad(den, (0, n - len(den))), 0.005))
    _, _, lqr_poles = control.dlqr(G.A, G.B, G.C.T @ G.C, rho)
    _, _, kf_poles = control.dlqe(G.A, G.B, G.C, 1.0, 1.0)
    expected = np.r_[lqr_poles, kf_poles]
    got = np.roots(P)
    assert len(got) == len(expected) and np.abs(got).max() < 1
    d = np.abs(np.subtract.outer(got, expected))
    rows, cols = linear_sum_assignment(d)
    far = np.abs(expected[cols]) > 0.05  # a cluster of poles at 0 (the delay) moves by round-off^(1/k)
    # 1e-6: python-control's filter has no STATE_NOISE_FLOOR, which moves the poles by ~1e-8
    assert d[rows, cols][far].max() < 1e-6 and d[rows, cols].max() < 1e-2


@pytest.mark.parametrize("delay", [0.0, 0.01, 0.0125])
def test_first_order_zoh_is_exact_for_steps(delay):
    K, T, Ts = 8.5867, 0.1328, 0.005
    B, F = first_order_zoh(K, T, delay, Ts)
    k = np.arange(200)
    y = signal.lfilter(B, F, np.ones(200))
    t = k * Ts
    exact = np.where(t >= delay, K * (1 - np.exp(-np.clip(t - delay, 0, None) / T)), 0.0)
    np.testing.assert_allclose(y, exact, atol=1e-12)


def test_first_order_zoh_matches_scipy_without_delay():
    B, F = first_order_zoh(2.0, 0.05, 0.0, 0.005)
    num, den, _ = signal.cont2discrete(([2.0], [0.05, 1.0]), 0.005, method="zoh")
    np.testing.assert_allclose(B, np.ravel(num)[: len(B)], atol=1e-12)
    np.testing.assert_allclose(F, den, atol=1e-12)


def test_first_order_generator_two_inputs():
    d, truth = closed_loop_first_order(K=[-0.2004, 0.2009], T=[0.0119, 0.0119], noise_std=0.001, N=2000, seed=1)
    assert d.nu == 2 and truth["K"] == (-0.2004, 0.2009)
    B1, F1 = first_order_zoh(-0.2004, 0.0119, 0, 0.005)
    B2, F2 = first_order_zoh(0.2009, 0.0119, 0, 0.005)
    res = d.y[:, 0] - signal.lfilter(B1, F1, d.u[:, 0]) - signal.lfilter(B2, F2, d.u[:, 1])
    res = res[200:]  # after the burn-in's transient (0.0119 s time constants: 1e-16 after 200 samples)
    assert res.std() == pytest.approx(0.001, rel=0.05)
    assert abs(res.mean()) < 4 * 0.001 / np.sqrt(len(res))
    assert abs(np.corrcoef(res[1:], res[:-1])[0, 1]) < 0.1


def test_first_order_generator_in_closed_loop():
    d, truth = closed_loop_first_order(K=8.6, T=0.13, controller=([0.0, 0.05], [1.0]), N=3000, seed=1)
    y, u = d.y[:, 0], d.u[:, 0]
    assert d.nu == 1 and truth == {"K": (8.6,), "T": (0.13,), "delay": (0.0,), "noise_variance": 0.01**2}
    # controller u = r - 0.05 y(k-1) with r the PRBS of amplitude 1: r is +-1 to round-off
    r = u[1:] + 0.05 * y[:-1]
    np.testing.assert_allclose(np.abs(r), 1.0, atol=1e-12)
    assert 0.3 < np.mean(r > 0) < 0.7
    # plant y = K/(T p + 1) u + e: after the burn-in's transient (exp(-5 ms/0.13 s)^1000 = 2e-17) e is white
    B, F = first_order_zoh(8.6, 0.13, 0.0, 0.005)
    e = (y - signal.lfilter(B, F, u))[1000:]
    assert e.std() == pytest.approx(0.01, rel=0.05)
    assert abs(np.corrcoef(e[1:], e[:-1])[0, 1]) < 0.1
