"""Model objects: prediction vs simulation, conversions, JSON round trips, validation tools."""

import json

import control
import numpy as np
import pytest
from scipy import signal

import sysid
from sysid import IOData, PolynomialModel, ProcessModel
from sysid.sim.generators import closed_loop_poly
from truths import ARMAX_A, ARMAX_B, ARMAX_C, BJ_B, BJ_C, BJ_D, BJ_F

STABLE = PolynomialModel(A=[1, -1.5, 0.7], B=[0, 1.0, 0.5], C=[1, 0.3], D=[1, -0.2], F=[1, -0.4], Ts=0.005,
                         noise_variance=0.01)


def test_one_step_prediction_is_y_minus_prediction_error():
    rng = np.random.default_rng(0)
    y, u = rng.standard_normal(500), rng.standard_normal(500)
    np.testing.assert_allclose(STABLE.predict(y, u, horizon=1), y - STABLE.prediction_error(y, u))


def test_long_horizon_prediction_tends_to_simulation():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(3000)
    y = STABLE.simulate(u) + 0.1 * rng.standard_normal(3000)
    far = STABLE.predict(y, u, horizon=400)
    np.testing.assert_allclose(far[500:], STABLE.predict(y, u, horizon=np.inf)[500:], atol=1e-8)


def test_k_step_predictor_closed_form_for_ar1_noise():
    # y = e/(1 - a q^-1): the k-step predictor is a^k y(t-k)
    m = PolynomialModel(A=[1, -0.8], B=[0, 0.0], Ts=1.0)
    y = np.random.default_rng(2).standard_normal(200)
    pred = m.predict(y, np.zeros(200), horizon=3)
    np.testing.assert_allclose(pred[3:], 0.8**3 * y[:-3], atol=1e-12)


def test_simulation_of_an_unstable_model_is_refused():
    m = PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=0.005)
    with pytest.raises(sysid.InputError, match="unstable"):
        m.simulate(np.ones(10))
    assert np.isfinite(m.predict(np.ones(50), np.ones(50), horizon=5)).all()


def test_control_conversions_agree_with_freqresp():
    w = np.array([0.3, 3.0, 30.0, 300.0])
    G = STABLE.to_control()
    np.testing.assert_allclose(G(np.exp(1j * w * 0.005)), STABLE.freqresp(w).response, rtol=1e-10)
    assert G.dt == 0.005
    np.testing.assert_allclose(np.sort_complex(control.poles(G)), np.sort_complex(STABLE.poles()), atol=1e-10)


def test_innovations_state_space_reproduces_the_model():
    m = PolynomialModel(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, Ts=0.005)
    Ao, Bo, Co, K = m.innovations_form()
    assert Ao.shape == (9, 9)  # max(na, nb + nk - 1, nc) = 9, the paper's order
    rng = np.random.default_rng(3)
    u, e = rng.standard_normal(300), rng.standard_normal(300)
    y_poly = signal.lfilter(ARMAX_B, ARMAX_A, u) + signal.lfilter(ARMAX_C, ARMAX_A, e)
    x = np.zeros(9)
    y_ss = np.empty(300)
    for k in range(300):
        y_ss[k] = (Co @ x)[0] + e[k]
        x = Ao @ x + Bo[:, 0] * u[k] + K[:, 0] * e[k]
    np.testing.assert_allclose(y_ss, y_poly, rtol=1e-8, atol=1e-8 * np.abs(y_poly).max())
    sys = m.to_statespace()
    assert sys.ninputs == 2 and sys.dt == 0.005


def test_bj_innovations_form_covers_F_and_D():
    m = PolynomialModel(B=BJ_B, C=BJ_C, D=BJ_D, F=BJ_F, Ts=0.005)
    Ao, Bo, Co, K = m.innovations_form()
    w = np.array([1.0, 50.0])
    z = np.exp(1j * w * 0.005)
    G_ss = np.array([(Co @ np.linalg.solve(zz * np.eye(len(Ao)) - Ao, Bo))[0, 0] for zz in z])
    np.testing.assert_allclose(G_ss, m.freqresp(w).response, rtol=1e-8)


def test_polynomial_json_round_trip():
    d, _ = closed_loop_poly(B=BJ_B, F=BJ_F, C=BJ_C, D=BJ_D, controller=None, N=3000, noise_std=0.1, seed=1)
    r = sysid.bj(d, nb=3, nc=3, nd=3, nf=7, nk=1)
    doc = json.loads(json.dumps(r.to_dict()))
    m = PolynomialModel.from_dict(doc)
    for k in "ABCDF":
        np.testing.assert_array_equal(getattr(m, k), getattr(r.model, k))
    np.testing.assert_array_equal(m.cov, r.cov)
    assert doc["structure"] == "bj" and doc["nk"] == 1 and len(doc["parameters"]["names"]) == 16
    assert doc["orders"] == {"na": 0, "nb": 3, "nc": 3, "nd": 3, "nf": 7, "nk": 1}
    assert m.orders == r.model.orders and (m.orders.nf, m.orders.nk) == (7, 1)


def test_process_model_json_and_frequency_response():
    m = ProcessModel(K=(8.5867,), T=(0.1328,), delay=(0.01,), Ts=0.005, cov=np.diag([0.01, 1e-4]))
    back = ProcessModel.from_dict(json.loads(json.dumps(m.to_dict())))
    assert back.K == m.K and back.T == m.T and back.delay == m.delay
    w = np.array([0.1, 1.0, 3.0])
    # well below Nyquist the ZOH model matches the continuous one up to the hold's half-sample lag
    np.testing.assert_allclose(m.freqresp(w, domain="discrete").response, m.freqresp(w).response, rtol=1e-2)
    assert m.K_std[0] == pytest.approx(0.1)


def test_freqresp_bounds_need_a_covariance():
    with pytest.raises(sysid.InputError, match="covariance"):
        STABLE.freqresp([1.0], confidence=0.99)


def test_freqresp_is_an_immutable_result_with_bounds_around_the_estimate():
    import dataclasses

    from sysid.models import FrequencyResponse

    m = dataclasses.replace(STABLE, parameter_names=("a1", "b1", "f1"), cov=np.diag([1e-4, 1e-4, 1e-5]))
    w = np.array([0.3, 30.0, 300.0])
    fr = m.freqresp(w, confidence=0.9)
    assert isinstance(fr, FrequencyResponse) and fr.confidence == 0.9 and fr.magnitude_bounds.shape == (2, 3)
    np.testing.assert_array_equal(fr.magnitude, np.abs(fr.response))
    np.testing.assert_array_equal(fr.phase, np.unwrap(np.angle(fr.response)))
    lo, hi = fr.magnitude_bounds
    assert np.all(lo < fr.magnitude) and np.all(fr.magnitude < hi)
    np.testing.assert_allclose(hi - fr.magnitude, 1.6448536 * fr.magnitude_std, rtol=1e-6)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fr.response = None
    plain = STABLE.freqresp(w)
    assert plain.confidence is None and plain.magnitude_bounds is None
    np.testing.assert_array_equal(plain.response, fr.response)


def test_compare_and_resid_on_the_true_model():
    A, B, C = np.r_[1, -1.5, 0.7], np.r_[0, 1.0, 0.5], np.r_[1, 0.4]
    d, _ = closed_loop_poly(A=A, B=B, C=C, controller=None, N=20000, noise_std=0.1, seed=4)
    true = PolynomialModel(A=A, B=B, C=C, Ts=0.005)
    c1 = sysid.compare(true, d, horizon=1)
    cinf = sysid.compare(true, d, horizon=np.inf)
    assert c1.fit > cinf.fit
    r = sysid.resid(true, d)
    assert r.white and r.independent and r.verdict.startswith("pass")
    wrong = PolynomialModel(A=A, B=B, Ts=0.005)  # noise model missing
    assert not sysid.resid(wrong, d).white


def test_select_order_finds_the_true_arx_order():
    A, B = np.r_[1, -1.2, 0.5], np.r_[0, 1.0, -0.4]
    d, _ = closed_loop_poly(A=A, B=B, controller=None, N=6000, noise_std=0.1, seed=5)
    sel = sysid.select_order(d, structure="arx", grid=[(na, nb) for na in (1, 2, 3) for nb in (1, 2, 3)],
                             criterion="bic")
    assert sel.best == (2, 2) and len(sel.table) == 9 and sel.table[0][0] == sel.best and sel.criterion == "bic"
    assert all(a[1] <= b[1] for a, b in zip(sel.table, sel.table[1:]))


def test_compare_checks_dimensions():
    with pytest.raises(sysid.DataError, match="1 input"):
        sysid.compare(STABLE, IOData(y=np.zeros(10), u=np.zeros((10, 2)), Ts=0.005), horizon=1)


def test_fit_percent_and_information_criteria():
    from sysid.metrics import aic, bic, fit_percent, fpe

    y = np.array([1.0, 2.0, 3.0, 6.0])
    assert fit_percent(y, y) == 100.0 and fit_percent(y, np.full(4, y.mean())) == 0.0
    assert np.isnan(fit_percent(np.ones(4), np.zeros(4)))
    e = y - np.array([1.5, 2.0, 2.0, 6.0])
    assert fit_percent(y, y - e) == pytest.approx(100 * (1 - np.sqrt(np.sum(e**2) / np.sum((y - 3.0) ** 2))))
    V, p, N = 0.5, 3, 200
    assert fpe(V, p, N) == pytest.approx(V * 203 / 197)
    assert aic(V, p, N) == pytest.approx(N * np.log(V) + 2 * p + N * (np.log(2 * np.pi) + 1))
    assert bic(V, p, N) - aic(V, p, N) == pytest.approx(p * np.log(N) - 2 * p)


def test_frequency_helpers_against_closed_forms():
    from sysid.models.frequency import poly_response, poly_values, tf_response, unit_delay

    Ts, w = 0.005, np.array([0.0, 0.3, 30.0, 300.0, np.pi / 0.005])
    q1 = np.cos(w * Ts) - 1j * np.sin(w * Ts)  # q^-1 on the unit circle, written out
    np.testing.assert_allclose(unit_delay(w, Ts), q1, rtol=1e-15)
    np.testing.assert_allclose(poly_values([1.0, 2.0, 3.0], w, Ts), 1 + 2 * q1 + 3 * q1**2, rtol=1e-14)
    # a delayed first-order filter b q^-2 / (1 - a q^-1), and scipy's freqz as a second opinion
    a, b = 0.9, 0.25
    G = poly_response([0.0, 0.0, b], [1.0, -a], w, Ts)
    np.testing.assert_allclose(G, b * q1**2 / (1 - a * q1), rtol=1e-13)
    np.testing.assert_allclose(G, signal.freqz([0.0, 0.0, b], [1.0, -a], worN=w * Ts)[1], rtol=1e-13)
    assert G[0] == pytest.approx(b / (1 - a))  # DC gain
    # descending powers: K / (T s + 1) at s = j w, and the same filter as b z^-1 ... in z
    np.testing.assert_allclose(tf_response([2.0], [0.1, 1.0], w), 2.0 / (0.1j * w + 1), rtol=1e-15)
    np.testing.assert_allclose(tf_response([b], [1.0, -a, 0.0], w, Ts), G, rtol=1e-13)
