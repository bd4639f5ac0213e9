"""The structural part of the uncertainty weights: model error models against known plants.

A first-order process model of a second-order plant (two real poles) is structurally wrong: its
parameter spread is tiny next to the bias.  The model error model fitted to its residuals must
bring the true relative error ``|G_true - G0| / |G0|`` under the weight, in open and in closed
loop; for a first-order plant (the structure is right) the structural part must stay of the size
of the variance part.  Data from ``scipy.signal.lfilter`` (``closed_loop_poly`` filters the
closed-loop transfer functions with it).
"""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal

import sysid
from sysid.models.frequency import poly_response
from sysid.models.process import first_order_zoh
from sysid.sim.generators import closed_loop_poly, prbs
from sysid.uncertainty import (ModelErrorModel, model_error_model, nominal_response, structural_envelope,
                               uncertainty)

from helpers import real_log

TS = 0.005
K, T1, T2 = 1.5, 0.05, 0.01
_num, _den = signal.cont2discrete(([K], np.polymul([T1, 1.0], [T2, 1.0])), TS, method="zoh")[:2]
B2, F2 = np.ravel(_num), np.ravel(_den)  # K / ((T1 s + 1)(T2 s + 1)), ZOH
B1, F1 = first_order_zoh(K, T1, 0.0, TS)  # K / (T1 s + 1), ZOH
N = 10_000
SEEDS = range(10)
P_CONTROLLER = ([0.0, 0.5], [1.0])  # u = r - 0.5 y(t-1)


def data(B, F, loop, seed):
    if loop == "open":  # PRBS input, white output noise
        rng = np.random.default_rng(seed)
        u = prbs(N, amplitude=1.0, seed=seed)
        return sysid.IOData(y=signal.lfilter(B, F, u) + 0.05 * rng.standard_normal(N), u=u, Ts=TS)
    # closed loop: u is correlated with the noise; "closed" has coloured noise (1 + 0.5 q^-1)/(1 - 0.9 q^-1)
    C, D = ((1.0, 0.5), (1.0, -0.9)) if loop == "closed" else ((1.0,), (1.0,))
    d, _ = closed_loop_poly(B=B, F=F, C=C, D=D, controller=P_CONTROLLER, noise_std=0.02, N=N, seed=seed)
    return d


def true_relative_error(result, B, F, omega):
    Gt = poly_response(B, F, omega, TS)
    G0 = nominal_response(result, omega)
    return np.abs(Gt - G0) / np.abs(G0)


def band(omega):
    return (omega >= 0.5) & (omega <= 0.8 * np.pi / TS)


def runs(B, F, loop):
    """Per seed: coverage by the weight with structure, by the variance-only weight, and the parts."""
    out = []
    for seed in SEEDS:
        d = data(B, F, loop, seed)
        r = sysid.process_model(d)
        w = uncertainty(r, data=d)
        wv = uncertainty(r)
        om = w.frequencies
        b = band(om)
        rel = true_relative_error(r, B, F, om)
        out.append({"cover": np.mean(rel[b] <= w.magnitude(om)[b]),
                    "cover_variance_only": np.mean(rel[b] <= wv.magnitude(om)[b]),
                    "parts": w.parts(), "weight": w,
                    "inflation": np.median(w.magnitude(om)[b] / wv.magnitude(om)[b]),
                    "bound_over_truth": np.median(w.structure_envelope[b] / rel[b])})
    return out


@pytest.mark.parametrize("loop", ["open", "closed"])
def test_weight_covers_the_structural_error_of_a_first_order_fit(loop):
    res = runs(B2, F2, loop)
    # per frequency the bound holds with probability >= 0.95; >= 8 of 10 runs covering >= 95 % of
    # the band fails with probability < 0.012 if each run covers with probability 0.95
    assert sum(x["cover"] >= 0.95 for x in res) >= 8, [x["cover"] for x in res]
    # the parameter spread alone misses the bias (it is ~ 1/20 of it): it must fail everywhere
    assert all(x["cover_variance_only"] < 0.5 for x in res), [x["cover_variance_only"] for x in res]
    for x in res:
        p = x["parts"]
        assert p.structure_median > 5 * p.variance_median and p.structure_dominates > 0.9
        # the bound is |G_err| + 2.45 sigma: close to the truth where the error is large, not a blanket
        assert x["bound_over_truth"] < 1.5, x["bound_over_truth"]
        assert x["weight"].tightness_max >= 1.0 and x["weight"].structure["criterion"] == "bic"
        assert "+ structure (median" in x["weight"].summary()


@pytest.mark.parametrize("loop", ["open", "closed-white"])
def test_correct_structure_keeps_the_structural_part_small(loop):
    res = runs(B1, F1, loop)
    assert sum(x["cover"] >= 0.95 for x in res) >= 8, [x["cover"] for x in res]
    for x in res:
        p = x["parts"]
        # comparable to the variance part (about equal: the error model's basis holds the nominal
        # mode, whose uncertainty the parameter covariance also holds), not the 10-20x of a bias
        assert p.structure_median < 1.5 * p.variance_median, p
        assert x["inflation"] < 3.0, x["inflation"]


def _nominal(K_, T_):
    m = sysid.ProcessModel(K=K_, T=T_, delay=(0.0,) * len(K_), Ts=TS)
    return SimpleNamespace(model=m)


def test_a_known_error_in_the_basis_is_recovered():
    """Noise-free data y = G0 u + G_eps u with G_eps in the model set: the fit returns G_eps."""
    rng = np.random.default_rng(5)
    nominal = _nominal((1.5, -0.7), (0.05, 0.02))
    U = np.column_stack([prbs(6000, seed=1), rng.standard_normal(6000)])
    y = nominal.model.simulate(U)
    a = [np.exp(-TS / T) for T in nominal.model.T]
    # a gain error on the nominal mode of input 1, a one-sample lag on input 2
    G_eps = [(np.r_[0.0, 0.1 * np.sqrt(1 - a[0] ** 2)], np.r_[1.0, -a[0]]), (np.r_[0.0, 0.0, 0.05], np.r_[1.0])]
    for i, (b, f) in enumerate(G_eps):
        y = y + signal.lfilter(b, f, U[:, i])
    y = y + 1e-6 * rng.standard_normal(len(y))
    d = sysid.IOData(y=y, u=U, Ts=TS)
    mem = model_error_model(nominal, d)
    assert isinstance(mem, ModelErrorModel) and mem.na == 0 and mem.n_rep == 1 and mem.n_fir == 2
    om = np.geomspace(0.1, 600, 50)
    for i, (b, f) in enumerate(G_eps):
        G, cov = mem.response(om, input=i)
        np.testing.assert_allclose(G, poly_response(b, f, om, TS), rtol=1e-4, atol=1e-7)
        assert cov.shape == (50, 2, 2) and np.all(np.linalg.eigvalsh(cov) > -1e-20)
        bound, est = mem.bound(om, input=i)
        assert np.all(bound >= est) and np.allclose(est, np.abs(G))
        rel, _ = structural_envelope(nominal, mem, om, input=i)
        np.testing.assert_allclose(rel, bound / np.abs(nominal_response(nominal, om, input=i)))


def test_model_error_model_checks_its_input():
    nominal = _nominal((1.5,), (0.05,))
    u = prbs(3000, seed=2)
    d = sysid.IOData(y=nominal.model.simulate(u), u=u, Ts=TS)
    with pytest.raises(sysid.OptionError, match="criterion"):
        model_error_model(nominal, d, criterion="hqc")
    with pytest.raises(sysid.DataError, match="input"):
        model_error_model(nominal, sysid.IOData(y=d.y, u=np.column_stack([u, u]), Ts=TS))
    with pytest.raises(sysid.DataError, match="too short"):
        model_error_model(nominal, sysid.IOData(y=d.y[:15], u=u[:15], Ts=TS))
    small = model_error_model(nominal, sysid.IOData(y=d.y[:300], u=u[:300], Ts=TS))  # a smaller grid
    assert small.n_parameters <= 30
    # a predictor that diverges (unstable F) has no residuals to model
    unstable = SimpleNamespace(spec=None, model=sysid.PolynomialModel(B=[0.0, 0.1], F=[1.0, -1.01], Ts=TS))
    with pytest.raises(sysid.InputError, match="unstable"):
        model_error_model(unstable, d)
    with pytest.raises(sysid.InputError, match="confidence"):
        model_error_model(nominal, d).bound([1.0], confidence=1.5)


def test_a_fixed_factor_of_B_is_kept_by_the_error_model():
    """The tilt's zero at z = 1 (b_factor): the error has it too, so |G_err| / |G0| stays finite at DC."""
    from sysid.sim.generators import lqg_controller

    A = np.real(np.poly([0.95, 0.8]))
    B = np.convolve([0.0, 1.0, -1.0], [0.2, 0.1])  # q^-1 (1 - q^-1) (0.2 + 0.1 q^-1)
    d, _ = closed_loop_poly(A=A, B=B, C=[1.0, 0.5], controller=lqg_controller(A, B), noise_std=0.05, N=8000,
                            seed=4)
    r = sysid.armax(d, na=2, nb=2, nc=1, nk=1, b_factor=(1.0, -1.0))
    mem = model_error_model(r, d)
    assert mem.input_factor == (1.0, -1.0) and mem.to_dict()["input_factor"] == [1.0, -1.0]
    om = np.array([1e-4, 1e-3, 1e-2])
    G, _ = mem.response(om)
    np.testing.assert_allclose(np.abs(G[:2] / G[1:]), 0.1, rtol=0.02)  # a zero at z = 1: |G_err| ~ omega
    rel, _ = structural_envelope(r, mem, om)
    assert rel[0] < 2 * rel[2]


def test_aic_selects_at_least_as_large_an_error_model():
    d = data(B2, F2, "closed", 3)
    r = sysid.process_model(d)
    bic, aic = model_error_model(r, d), model_error_model(r, d, criterion="aic")
    assert aic.n_parameters >= bic.n_parameters
    assert bic.to_dict()["criterion"] == "bic" and aic.to_dict()["candidates"] > 50


def test_real_motor_models_get_their_structural_error():
    """LOG028 (Mini Segway driving on the ground): the first-order motor fits reach about 91 %
    with residuals far from white; the weights must hold more than the parameter spread."""
    schema = Path(__file__).resolve().parents[1] / "data" / "schemas" / "minisegway_drive.toml"
    ds = sysid.read_logs([real_log("LOG028.csv")], schema=schema)
    ident = sysid.identify(ds)
    from sysid.weights import UncertaintyOptions, model_weights

    weights = model_weights(ident, ds, options=UncertaintyOptions(n_samples=50))
    for key in ("theta1_u1", "theta2_u2"):
        w = weights[key]
        p = w.parts()
        assert p.structure_median > 5 * p.variance_median and p.structure_dominates > 0.9, p
        np.testing.assert_allclose(w.envelope, w.variance_envelope + w.structure_envelope)
        assert np.all(w.magnitude(w.frequencies) >= w.envelope)


def test_an_experiment_too_short_for_a_row_changes_nothing():
    # issue 25 item 15 (identify --Ts 0.01: "negative dimensions are not allowed"): the experiments too
    # short to give a row were left out of the raw regressors but not of the prefiltered ones, so that
    # every later experiment was paired with the one before it
    d = data(B2, F2, "closed", 0)
    nominal = sysid.process_model(d, delay=0.0)
    y, u = d.y[:, 0], d.u[:, 0]
    parts = [slice(0, 4000), slice(4000, 4012), slice(4012, N)]
    short = sysid.IOData(y=[y[s] for s in parts], u=[u[s] for s in parts], Ts=TS)
    without = sysid.IOData(y=[y[parts[0]], y[parts[2]]], u=[u[parts[0]], u[parts[2]]], Ts=TS)
    a, b = model_error_model(nominal, short), model_error_model(nominal, without)
    assert (a.na, a.n_fir, a.n_rep) == (b.na, b.n_fir, b.n_rep)
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-9, atol=1e-12)
