"""Uncertainty weights: stable, minimum phase, covering, and covering the truth on synthetic data."""

import json

import numpy as np
import pytest

import sysid
from sysid.cli import identify_main
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, simulate
from sysid.sim.generators import closed_loop_first_order, closed_loop_poly
from sysid.uncertainty import envelope, fit_weight, nominal_response, uncertainty
from truths import BJ_B, BJ_C, BJ_CONTROLLER, BJ_D, BJ_F


def bj_fit(seed, n):
    d, _ = closed_loop_poly(B=BJ_B, F=BJ_F, C=BJ_C, D=BJ_D, controller=BJ_CONTROLLER, N=n, noise_std=0.1, seed=seed)
    return sysid.bj(d, nb=3, nc=3, nd=3, nf=7, nk=1)


def true_relative_error(result, omega):
    G0 = nominal_response(result, omega)
    Gt = sysid.PolynomialModel(B=BJ_B, F=BJ_F, Ts=0.005).freqresp(omega).response
    return np.abs(Gt - G0) / np.abs(G0)


def test_truth_lies_in_the_covered_set_in_most_runs():
    """The BJ structure is right: the variance part alone must cover, and the structural part
    (a model error model on the residuals) must not inflate the weight."""
    covered, covered_structure, inflation = [], [], []
    for seed in range(10):
        d, _ = closed_loop_poly(B=BJ_B, F=BJ_F, C=BJ_C, D=BJ_D, controller=BJ_CONTROLLER, N=12000, noise_std=0.1,
                                seed=200 + seed)
        r = sysid.bj(d, nb=3, nc=3, nd=3, nf=7, nk=1)
        w = uncertainty(r, order=2, confidence=0.95, seed=seed)
        ws = uncertainty(r, data=d, order=2, confidence=0.95, seed=seed)
        om = w.frequencies
        band = om < 0.8 * np.pi / 0.005  # the PRBS excites the whole band; keep off Nyquist
        rel = true_relative_error(r, om)
        covered.append(np.mean(rel[band] <= w.magnitude(om)[band]))
        covered_structure.append(np.mean(rel[band] <= ws.magnitude(om)[band]))
        inflation.append(np.median(ws.magnitude(om)[band] / w.magnitude(om)[band]))
        np.testing.assert_allclose(ws.variance_envelope, w.envelope)
    # >= 8 of 10 runs at >= 95 %: fails with probability < 0.012 if each run covers with probability 0.95
    assert sum(c >= 0.95 for c in covered) >= 8, covered
    assert sum(c >= 0.95 for c in covered_structure) >= 8, covered_structure
    # variance + structure with a structural part of the variance part's size: about twice, not more
    assert max(inflation) < 3.0, inflation


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("domain", ["continuous", "discrete"])
def test_weights_are_stable_minimum_phase_and_cover_every_grid_point(order, domain):
    r = bj_fit(1, 8000)
    w = uncertainty(r, order=order, domain=domain)
    assert w.order == order and len(w.poles()) == order
    if domain == "continuous":
        assert np.all(w.poles().real < 0) and np.all(w.zeros().real < 0)
    else:
        assert np.all(np.abs(w.poles()) < 1) and np.all(np.abs(w.zeros()) < 1)
    mag = w.magnitude(w.frequencies)
    assert np.all(mag >= w.envelope)
    assert w.tightness_max >= 1.0 and w.tightness_median >= 1.0
    # the envelope is the stated quantile of the sampled errors (no data: no structural part)
    np.testing.assert_allclose(w.envelope, np.quantile(w.errors, 0.95, axis=0))
    assert w.structure_envelope is None and w.parts() is None and "variance only" in w.summary()
    sys = w.to_control()
    assert (sys.dt == 0.005) if domain == "discrete" else (sys.dt == 0)


def test_more_data_gives_a_smaller_weight():
    small = uncertainty(bj_fit(3, 6000), order=2)
    large = uncertainty(bj_fit(3, 60000), order=2)
    w = small.frequencies
    assert np.median(large.magnitude(w)) < 0.6 * np.median(small.magnitude(w))  # ~ 1/sqrt(10) expected


def test_refits_enter_the_envelope():
    r = bj_fit(4, 8000)
    others = [bj_fit(5, 8000), bj_fit(6, 8000)]
    w = uncertainty(r, refits=others, order=2)
    G0 = nominal_response(r, w.frequencies)
    for o in others:
        assert np.all(np.abs(nominal_response(o, w.frequencies) - G0) / np.abs(G0) <= w.envelope + 1e-15)
    assert w.n_refits == 2 and w.errors.shape == (202, len(w.frequencies))


def test_additive_weight_covers_absolute_errors():
    r = bj_fit(7, 8000)
    w = uncertainty(r, kind="additive")
    G0 = nominal_response(r, w.frequencies)
    env, _ = envelope(G0, [nominal_response(r, w.frequencies)], kind="additive")
    assert np.all(env == 0)
    assert w.kind == "additive" and np.all(w.magnitude(w.frequencies) >= w.envelope)


def test_process_model_weight_for_each_input():
    d, _ = closed_loop_first_order(K=[-0.2004, 0.2009], T=[0.0119, 0.0119], noise_std=0.01, N=4000, seed=3)
    r = sysid.process_model(d)
    w0 = uncertainty(r, input=0)
    w1 = uncertainty(r, input=1)
    assert w0.magnitude([1.0])[0] < 0.1 and w1.magnitude([1.0])[0] < 0.1


def test_fit_weight_checks_options():
    w = np.geomspace(0.1, 600, 50)
    with pytest.raises(sysid.InputError, match="order must be 1, 2 or 3"):
        fit_weight(w, np.ones(50), order=4)
    with pytest.raises(sysid.OptionError, match="domain must be one of"):
        fit_weight(w, np.ones(50), domain="laplace")
    with pytest.raises(sysid.InputError, match="too few"):
        fit_weight(w, np.r_[np.ones(3), np.zeros(47)], order=2)
    # a known first-order envelope is met almost exactly
    env = 0.1 * np.abs((1j * w / 5 + 1) / (1j * w / 50 + 1))
    fw = fit_weight(w, env, order=1)
    assert fw.tightness_max < 1.05


@pytest.mark.parametrize("domain", ["continuous", "discrete"])
def test_fit_weight_meets_known_weights_of_every_order(domain):
    """Envelopes that are |W| of a weight of the fitted order: the fit finds them (real corners
    and a complex pair with damping 0.8), on the unit circle too (prewarped fit)."""
    Ts = 0.005
    w = np.geomspace(0.05, 0.999 * np.pi / Ts, 200)
    x = 1j * w if domain == "continuous" else 2j / Ts * np.tan(w * Ts / 2)
    envs = {1: 0.02 * np.abs((x / 3 + 1) / (x / 300 + 1)),
            2: 0.5 * np.abs((x / 20 + 1) ** 2 / ((x / 2) ** 2 + 1.6 * x / 2 + 1)),
            3: 0.01 * np.abs((x / 1 + 1) * (x / 10 + 1) * (x / 100 + 1) / ((x / 5 + 1) * (x / 50 + 1) * (x / 500 + 1)))}
    for order, env in envs.items():
        fw = fit_weight(w, env, order=order, domain=domain, Ts=Ts)
        assert fw.tightness_max < 1.05 and np.all(fw.magnitude(w) >= env), (order, fw.tightness_max)


def test_fit_weight_covers_random_envelopes():
    """Stable, minimum phase, of the stated order and covering, for rough envelopes of any shape
    (spanning up to eight decades), in both domains; the grid's order does not matter."""
    Ts = 0.005
    w = np.geomspace(0.0628, 0.999 * np.pi / Ts, 200)
    rng = np.random.default_rng(11)
    for trial in range(6):
        walk = np.cumsum(rng.standard_normal(200)) * rng.uniform(0.05, 0.3)
        env = np.exp(walk - walk.mean() + rng.uniform(-8, 2))
        for order in (1, 2, 3):
            for domain in ("continuous", "discrete"):
                fw = fit_weight(w, env, order=order, domain=domain, Ts=Ts)
                assert len(fw.poles()) == order and len(fw.zeros()) == order
                if domain == "continuous":
                    assert np.all(fw.poles().real < 0) and np.all(fw.zeros().real < 0)
                else:
                    assert np.all(np.abs(fw.poles()) < 1) and np.all(np.abs(fw.zeros()) < 1)
                assert np.all(fw.magnitude(w) >= env) and fw.tightness_max >= 1.0
    perm = rng.permutation(200)
    a, b = fit_weight(w, env, order=2), fit_weight(w[perm], env[perm], order=2)
    np.testing.assert_allclose(a.magnitude(w), b.magnitude(w), rtol=1e-6)


def test_identify_writes_uncertainty_json(tmp_path, capsys):
    bal = simulate(ExperimentConfig(seconds=30, link=SAMPLE_FAULTS), seed=21).write(tmp_path / "b.csv")
    out = tmp_path / "out"
    assert identify_main([str(bal), "--out", str(out)]) == 0
    assert "uncertainty weights:" in capsys.readouterr().out
    doc = json.loads((out / "uncertainty.json").read_text())
    assert doc["options"]["structure"] is True and doc["options"]["error_criterion"] == "bic"
    for key in ("tilt", "wheel", "motor"):
        m = doc["models"][key]
        for field in ("numerator", "denominator", "domain", "order", "frequencies", "envelope", "confidence",
                      "tightness", "models", "envelope_variance", "envelope_structure", "structure", "parts"):
            assert field in m
        assert m["domain"] == "continuous" and m["order"] == 2 and len(m["frequencies"]) == len(m["envelope"])
        assert max(m["frequencies"]) <= np.pi / 0.005
        if m["envelope_structure"] is None:  # e.g. a predictor that diverges: the reason is given
            assert m["structure"]["skipped"] and m["parts"] is None
            np.testing.assert_allclose(m["envelope"], m["envelope_variance"])
        else:
            np.testing.assert_allclose(m["envelope"], np.add(m["envelope_variance"], m["envelope_structure"]))
            assert {"na", "n_fir", "basis_passes", "samples"} <= set(m["structure"])
            assert {"variance_median", "structure_median", "structure_dominates"} <= set(m["parts"])
    assert doc["models"]["motor"]["envelope_structure"] is not None
    assert (out / "figures" / "uncertainty_tilt.png").stat().st_size > 1000


def test_segments_of_a_single_log_are_refitted(tmp_path):
    from sysid.weights import UncertaintyOptions, model_weights

    res = simulate(ExperimentConfig(seconds=40), seed=22)
    lines = res.lines[:4000] + res.lines[4010:]  # 10 packets lost: two segments of 20 s
    path = tmp_path / "gap.csv"
    path.write_text("\n".join(res.header_lines() + lines) + "\n")
    ds = sysid.read_logs([path])
    assert len(ds.segments("balance")) == 2
    ident = sysid.identify(ds)
    weights = model_weights(ident, ds, options=UncertaintyOptions(n_samples=50))
    assert weights["tilt"].n_refits == 2 and weights["wheel"].n_refits == 2
    # structure=False: the variance part alone, the same one
    plain = model_weights(ident, ds, options=UncertaintyOptions(n_samples=50, structure=False))
    for key, w in plain.items():
        assert w.structure is None and w.structure_envelope is None
        np.testing.assert_allclose(w.envelope, weights[key].variance_envelope)
    with pytest.raises(sysid.OptionError, match="error_criterion"):
        UncertaintyOptions(error_criterion="hqc")
