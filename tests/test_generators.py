"""Exact-structure generators: the data satisfy the model equations exactly."""

import numpy as np
import pytest
from scipy import signal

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


def test_closed_loop_bj_data_satisfy_the_bj_equation():
    d, _ = closed_loop_poly(B=BJ_B, F=BJ_F, C=BJ_C, D=BJ_D, controller=BJ_CONTROLLER, noise_std=0.1, N=4000,
                            burn_in=0, seed=2)
    y, u = d.y[:, 0], d.u[:, 0]
    v = y - signal.lfilter(BJ_B, BJ_F, u)
    e = signal.lfilter(BJ_D, BJ_C, v)
    assert e.std() == pytest.approx(0.1, rel=0.05)


def test_unstable_loop_is_rejected():
    with pytest.raises(InputError, match="closed loop is unstable"):
        closed_loop_poly(A=ARMAX_A, B=ARMAX_B, controller=None, N=100)


def test_several_experiments_are_independent():
    d, _ = closed_loop_poly(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, controller=ARMAX_CONTROLLER, N=[500, 800], seed=3)
    assert d.n_samples == (500, 800)
    assert not np.allclose(d.outputs[0][:500], d.outputs[1][:500])


def test_lqg_controller_stabilizes_the_bj_plant():
    Kn, Kd = lqg_controller(np.r_[1.0], BJ_B, BJ_F)
    P = characteristic_polynomial([1.0], BJ_B, BJ_F, Kn, Kd)
    assert np.abs(np.roots(P)).max() < 1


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
    assert res.std() < 0.01  # noise plus the burn-in transient of the dropped part


def test_first_order_generator_in_closed_loop():
    d, _ = closed_loop_first_order(K=8.6, T=0.13, controller=([0.0, 0.05], [1.0]), N=1000, seed=1)
    assert d.nu == 1 and np.isfinite(d.y).all()
