"""Residual analysis and compare with estimated initial states (issue 10).

The null tests run the TRUE model on many seeded closed-loop data sets whose predictors have slow
poles (tilt ARMAX truths with a noise root of C in [0.90, 0.95]; wheel BJ truths with F poles up to
0.975 and a D root up to 0.985) and check that the Ljung-Box test rejects at its nominal rate.
The same data with the old rule (zero initial states, 25 samples skipped) reject far too often,
which shows that the null test can fail.
"""

from functools import lru_cache

import numpy as np
import pytest
from scipy import signal, stats

import sysid
from sysid.models.polynomial import PolynomialModel
from sysid.models.process import ProcessModel
from sysid.sim.generators import closed_loop_first_order, closed_loop_poly, lqg_controller
from sysid.sim.plants import random_tilt_plant, random_wheel_plant

ALPHA = 0.05
N_SETS = 200
LEVEL = 1e-3  # two-sided binomial test level of the calibration checks

_draw = {"tilt": lru_cache(None)(random_tilt_plant), "wheel": lru_cache(None)(random_wheel_plant)}


def _true_model(truth):
    return PolynomialModel(A=truth.A, B=truth.B, C=truth.C, D=truth.D, F=truth.F, Ts=truth.Ts)


def _null_sets(kind, n=N_SETS, seconds=15.0):
    """``n`` closed-loop data sets (3000 samples, cut at 0-2 gaps) from 10 random plants, with the truth.

    The data seeds differ between the kinds: with the same seed both kinds would share the
    innovation sequence (and the true model's residuals are the innovations).
    """
    offset = {"tilt": 0, "wheel": 10_000}[kind]
    for s in range(n):
        plant = _draw[kind](s % 10)
        data, truth = plant.simulate(seconds=seconds, n_logs=1, gaps_per_log=(0, 2), seed=offset + s)
        yield data, _true_model(truth)


def _rejections(kind, **options):
    return sum(not sysid.resid(m, d, alpha=ALPHA, **options).white for d, m in _null_sets(kind))


def _acceptance_region(n, p, level=LEVEL):
    """Counts k with a two-sided exact binomial p-value >= level."""
    ks = [k for k in range(n + 1) if stats.binomtest(k, n, p).pvalue >= level]
    return min(ks), max(ks)


@pytest.mark.parametrize("kind", ["tilt", "wheel"])
def test_true_model_whiteness_test_is_calibrated(kind):
    lo, hi = _acceptance_region(N_SETS, ALPHA)  # (2, 21) for 200 sets at 5 %
    k = _rejections(kind)
    assert lo <= k <= hi, f"{kind}: the true model was rejected in {k}/{N_SETS} sets at alpha = {ALPHA}"


def test_old_rule_zero_states_and_25_skipped_samples_rejects_the_truth():
    # the same null sets as above: with the transient left in, the rejection rate is far above alpha
    k = _rejections("tilt", initial="zero", skip=25)
    assert stats.binomtest(k, N_SETS, ALPHA, alternative="greater").pvalue < 1e-12, k
    assert k > 4 * ALPHA * N_SETS


def test_slow_noise_root_armax_true_model_passes_where_the_old_rule_fails():
    # the case: C with a root at 0.95, closed loop
    A, B, C = np.r_[1, -1.5, 0.7], np.r_[0, 1.0, 0.5], np.real(np.poly([0.95, 0.5]))
    K = lqg_controller(A, B)
    true = PolynomialModel(A=A, B=B, C=C, Ts=0.005)
    new = old = 0
    for s in range(N_SETS):
        d, _ = closed_loop_poly(A=A, B=B, C=C, controller=K, N=3000, noise_std=0.1, seed=s)
        new += not sysid.resid(true, d, alpha=ALPHA).white
        old += not sysid.resid(true, d, alpha=ALPHA, initial="zero", skip=25).white
    lo, hi = _acceptance_region(N_SETS, ALPHA)
    assert lo <= new <= hi, new
    assert old > N_SETS // 2, old


def test_process_model_whiteness_test_is_calibrated():
    # T = 0.5 s at Ts = 5 ms: a = 0.990, the zero-state transient lasts about a thousand samples
    rej = rej_old = 0
    for s in range(N_SETS):
        d, tr = closed_loop_first_order(K=(8.6,), T=(0.5,), delay=0.01, Ts=0.005, N=2000, noise_std=0.05, seed=s,
                                        burn_in=3000)
        m = ProcessModel(K=tr["K"], T=tr["T"], delay=tr["delay"], Ts=0.005)
        rej += not sysid.resid(m, d, alpha=ALPHA).white
        rej_old += not sysid.resid(m, d, alpha=ALPHA, initial="zero", skip=25).white
    lo, hi = _acceptance_region(N_SETS, ALPHA)
    assert lo <= rej <= hi, rej
    assert rej_old > N_SETS // 2, rej_old


def _move_pole(poly, root, to):
    r = np.roots(poly)
    i = int(np.argmin(np.abs(r - root)))
    assert abs(r[i].imag) < 1e-9
    r[i] = to
    return np.real(np.poly(r))


def test_one_wrong_pole_is_rejected():
    # tilt ARMAX: the slow stable real pole of A (0.974) placed at 0.95; 30 s = 6000 samples
    plant = random_tilt_plant(0)
    t = plant.truth
    slow = max((r.real for r in np.roots(t.A) if abs(r.imag) < 1e-9 and abs(r) < 1), key=abs)
    wrong_a = PolynomialModel(A=_move_pole(t.A, slow, 0.95), B=t.B, C=t.C, Ts=t.Ts)
    # wheel BJ: the slowest pole of F (0.973) placed at 0.94
    wplant = random_wheel_plant(0)
    w = wplant.truth
    fmax = np.roots(w.F)[np.argmax(np.abs(np.roots(w.F)))].real
    wrong_f = PolynomialModel(B=w.B, C=w.C, D=w.D, F=_move_pole(w.F, fmax, 0.94), Ts=w.Ts)
    true_rejected = 0
    for s in range(5):
        d, _ = plant.simulate(seconds=30.0, n_logs=1, seed=100 + s)
        r = sysid.resid(wrong_a, d)
        assert not r.white and r.verdict.startswith("fail"), r.verdict
        true_rejected += not sysid.resid(_true_model(t), d).white
        dw, _ = wplant.simulate(seconds=30.0, n_logs=1, seed=100 + s)
        r = sysid.resid(wrong_f, dw)
        assert not r.white and r.ljung_box_p < 1e-6, r.verdict
        true_rejected += not sysid.resid(_true_model(w), dw).white
    assert true_rejected <= 2  # 10 sets at alpha = 0.01


def test_resid_reports_states_and_degrees_of_freedom():
    plant = _draw["tilt"](3)
    d, truth = plant.simulate(seconds=15.0, n_logs=2, gaps_per_log=(1, 1), seed=7)
    r = sysid.resid(_true_model(truth), d)
    assert r.initial == "estimate" and r.skip == 0 and r.n_experiments == len(d.outputs)
    assert r.n_samples == d.N
    assert r.n_initial_states > 0
    assert abs(r.n_effective - (r.n_samples - r.n_initial_states - r.n_experiments)) < r.n_experiments
    # the estimated states bias the autocorrelation of white residuals by about -n_ic / N at small lags
    assert -3 * r.n_initial_states / r.n_samples < r.null_autocorrelation[1] < 0
    assert r.alpha == 0.01 and r.bound == pytest.approx(stats.norm.ppf(1 - 0.01 / 2) / np.sqrt(r.n_effective))
    r5 = sysid.resid(_true_model(truth), d, alpha=0.05)  # the bound follows alpha
    assert r5.alpha == 0.05 and r5.bound == pytest.approx(stats.norm.ppf(0.975) / np.sqrt(r5.n_effective))
    z = sysid.resid(_true_model(truth), d, initial="zero", skip=40)
    assert z.skip == 40 and z.n_initial_states == 0 and z.n_samples == d.N - 40 * len(d.outputs)
    # the default skip of "zero" follows the slowest predictor pole (C's root near 0.9): hundreds of samples
    assert sysid.resid(_true_model(truth), d, initial="zero").skip > 80


def test_null_mean_of_the_autocorrelation_matches_projected_white_noise():
    # 20 short experiments (a log cut by link gaps): the estimated states bias the pooled
    # autocorrelation of white residuals by about -n_ic / N per lag; the test subtracts that mean
    from sysid import validate

    m = _true_model(_draw["wheel"](2).truth)
    spec, theta = validate._predictor_spec(m)
    lengths = [300, 350, 400, 450, 500] * 4
    bases = [validate._free_response_basis(spec, theta, n) for n in lengths]
    K, R, N = 10, 1000, sum(lengths)
    mean, n_eff = validate._null_moments(bases, K)
    rng = np.random.default_rng(0)
    acc, energy = np.zeros(K + 1), 0.0
    for _ in range(R):
        num, den = np.zeros(K + 1), 0.0
        for Q in bases:
            e = rng.standard_normal(len(Q))
            e -= Q @ (Q.T @ e)
            e -= e.mean()
            num += [e @ e] + [e[k:] @ e[:-k] for k in range(1, K + 1)]
            den += e @ e
        acc += num / den
        energy += den
    se = 1.0 / np.sqrt(N * R)  # standard error of the Monte Carlo mean of one autocorrelation
    assert mean[1] < -30 * se  # the bias is real (the test below could fail) ...
    np.testing.assert_allclose(acc[1:] / R, mean[1:], atol=4 * se)  # ... and predicted
    assert energy / R == pytest.approx(n_eff, rel=2e-3)


def test_residuals_with_estimated_states_equal_the_zero_state_ones_after_the_transient():
    # a general model (A together with C, D and F) goes through its ARMAX form (A D F y - D B u)/(C F)
    A, B, C, D, F = np.r_[1, -0.7], np.r_[0, 0.5, 0.2], np.r_[1, -0.6], np.r_[1, -0.8], np.r_[1, -0.5]
    d, _ = closed_loop_poly(A=A, B=B, C=C, D=D, F=F, controller=None, N=3000, noise_std=0.1, seed=3)
    m = PolynomialModel(A=A, B=B, C=C, D=D, F=F, Ts=0.005)
    from sysid import validate

    y, U = d.outputs[0][:, 0], d.inputs[0]
    e_est, lead, n_ic, basis = validate._one_step_errors(m, y, U, "estimate")
    e_zero = m.prediction_error(y, U[:, 0])
    assert lead == 0 and n_ic == 3 == basis.shape[1]  # ARMAX form: max(deg ADF, nk + deg DB - 1, deg CF) = 3
    # the estimated states removed exactly the free-response directions
    np.testing.assert_allclose(e_est, e_zero - basis @ (basis.T @ e_zero), atol=1e-9)
    np.testing.assert_allclose(e_est[500:], e_zero[500:], atol=1e-8)
    assert np.linalg.norm(e_est[:20]) < np.linalg.norm(e_zero[:20])
    assert sysid.resid(m, d).white


@pytest.mark.parametrize("kind", ["tilt", "wheel"])
def test_estimated_states_remove_exactly_the_free_responses(kind):
    # the engine's least-squares states and the basis used for the degrees of freedom agree
    from sysid import validate

    d, truth = _draw[kind](4).simulate(seconds=5.0, n_logs=1, gaps_per_log=(0, 0), seed=3)
    m = _true_model(truth)
    y, U = d.outputs[0][:, 0], d.inputs[0]
    e_est, _, n_ic, basis = validate._one_step_errors(m, y, U, "estimate")
    e_zero = m.prediction_error(y, U[:, 0])
    assert n_ic == basis.shape[1] > 0
    np.testing.assert_allclose(e_est, e_zero - basis @ (basis.T @ e_zero), atol=1e-8 * np.abs(e_zero).max())


def test_compare_estimated_states_fit_at_least_as_well():
    plant = _draw["wheel"](1)
    d, truth = plant.simulate(seconds=10.0, n_logs=2, gaps_per_log=(1, 2), seed=5)
    m = _true_model(truth)
    for h in (1, 5, np.inf):
        est = sysid.compare(m, d, horizon=h)
        zero = sysid.compare(m, d, horizon=h, initial="zero")
        assert est.initial == "estimate" and zero.initial == "zero"
        assert len(est.predictions) == len(d.outputs)
        assert all(len(p) == len(y) for p, y in zip(est.predictions, d.outputs))
        assert all(fe >= fz - 1e-9 for fe, fz in zip(est.fits, zero.fits)), (h, est.fits, zero.fits)
    one = sysid.compare(m, d, horizon=1)
    y = d.outputs[0][:, 0]
    from sysid import validate

    e = validate._one_step_errors(m, y, d.inputs[0], "estimate")[0]
    np.testing.assert_allclose(one.predictions[0], y - e)
    # simulation with estimated states: beyond the transient it is G u
    sim = sysid.compare(m, d, horizon=np.inf).predictions[0]
    np.testing.assert_allclose(sim[1500:], m.simulate(d.inputs[0][:, 0])[1500:], atol=1e-6)


def test_compare_k_step_uses_the_noise_model_impulse_response():
    A, B, C = np.r_[1, -1.5, 0.7], np.r_[0, 1.0, 0.5], np.real(np.poly([0.95, 0.5]))
    d, _ = closed_loop_poly(A=A, B=B, C=C, controller=None, N=2000, noise_std=0.1, seed=2)
    m = PolynomialModel(A=A, B=B, C=C, Ts=0.005)
    y, u = d.outputs[0][:, 0], d.inputs[0]
    from sysid import validate

    e = validate._one_step_errors(m, y, u, "estimate")[0]
    h = signal.lfilter(C, A, np.r_[1.0, np.zeros(3)])
    np.testing.assert_allclose(sysid.compare(m, d, horizon=4).predictions[0], y - signal.lfilter(h, [1.0], e))
    f = [sysid.compare(m, d, horizon=k).fit for k in (1, 2, 8)]
    assert f[0] > f[1] > f[2]


def test_compare_process_model_estimates_one_state_per_input():
    d, tr = closed_loop_first_order(K=(1.2, -0.7), T=(0.3, 0.8), delay=(0.0, 0.01), Ts=0.005, N=3000,
                                    noise_std=0.01, seed=4, burn_in=3000)
    m = ProcessModel(K=tr["K"], T=tr["T"], delay=tr["delay"], Ts=0.005)
    est = sysid.compare(m, d, horizon=1)
    zero = sysid.compare(m, d, horizon=1, initial="zero")
    assert est.fit > zero.fit
    assert sysid.compare(m, d, horizon=np.inf).fit == pytest.approx(est.fit)
    r = sysid.resid(m, d)
    assert r.n_initial_states == 2 and r.n_samples == 3000 - 4  # the first d + 2 = 4 samples are past inputs


def test_process_model_free_response_is_not_extrapolated_before_the_delay_line_fills():
    # fast poles (a = 0.26 and 0.51) and a two-sample delay: c a^t fitted from sample 4 on must not
    # be carried back to samples 0..3, where it would be blown up by a^-4
    d, tr = closed_loop_first_order(K=(1.0, 0.5), T=(0.0037, 0.0074), delay=(0.01, 0.0), Ts=0.005, N=400,
                                    n_experiments=6, noise_std=0.05, seed=2, burn_in=500)
    m = ProcessModel(K=tr["K"], T=tr["T"], delay=tr["delay"], Ts=0.005)
    est, zero = (sysid.compare(m, d, horizon=1, initial=i) for i in ("estimate", "zero"))
    assert all(fe >= fz - 1e-9 for fe, fz in zip(est.fits, zero.fits)), (est.fits, zero.fits)
    for p, q in zip(est.predictions, zero.predictions):
        np.testing.assert_array_equal(p[:4], q[:4])


def test_compare_simulation_of_an_unstable_model_raises():
    plant = _draw["tilt"](0)
    d, truth = plant.simulate(seconds=5.0, n_logs=1, gaps_per_log=(0, 0), seed=1)
    with pytest.raises(sysid.InputError, match="unstable"):
        sysid.compare(_true_model(truth), d, horizon=np.inf)
    assert np.isfinite(sysid.compare(_true_model(truth), d, horizon=10).fit)


def test_options_are_checked():
    A, B = np.r_[1, -0.5], np.r_[0, 1.0]
    d, _ = closed_loop_poly(A=A, B=B, controller=None, N=500, noise_std=0.1, seed=1)
    m = PolynomialModel(A=A, B=B, Ts=0.005)
    with pytest.raises(sysid.OptionError, match="initial"):
        sysid.resid(m, d, initial="guess")
    with pytest.raises(sysid.OptionError, match="initial"):
        sysid.compare(m, d, horizon=1, initial="guess")
    for bad in (-1, 2.5, True):
        with pytest.raises(sysid.InputError, match="skip"):
            sysid.resid(m, d, skip=bad)
    for bad in (0.0, 1.0, "0.05"):
        with pytest.raises(sysid.InputError, match="alpha"):
            sysid.resid(m, d, alpha=bad)
    for bad in (0, 1.5, -2):
        with pytest.raises(sysid.InputError, match="horizon"):
            sysid.compare(m, d, horizon=bad)
    with pytest.raises(sysid.DataError, match="long enough"):
        sysid.resid(m, d, skip=480)
