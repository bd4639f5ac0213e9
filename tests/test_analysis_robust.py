"""Robust stability (mu) of the designed loop against closed forms and against the loop itself.

One identification of the sample logs (``data/*.csv``, as ``identify`` runs it) with the
weights' parameter-spread part (``structure=False, refits=False``: 0.5 s instead of 6 s; the
structural part changes the weights' size, not what is tested), designed with the default
preset.  The closed forms use the models' own frequency responses and python-control's
response of the exported controller, not the analysis' assembly.
"""

import json
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import sysid
from sysid.analysis.loop import analysis_loop
from sysid.analysis.mu import mu_frequency
from sysid.analysis.robust import robust_stability, weight_response
from sysid.design import design_cascade
from sysid.io.output import to_jsonable
from sysid.weights import UncertaintyOptions, model_weights

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def sample():
    ds = sysid.read_logs(sorted(DATA.glob("*.csv")))
    ident = sysid.identify(ds)
    weights = model_weights(ident, ds, options=UncertaintyOptions(structure=False, refits=False))
    cas = design_cascade(sysid.load_models_from_identification(ident), levels=ident.levels)
    loop = analysis_loop(cas)
    return SimpleNamespace(cascade=cas, loop=loop, weights=weights, robust=robust_stability(loop, weights))


def forward_responses(cas, w):
    """The tilt model, the motor model and the controller's forward paths ``phi_dot, theta_dot,
    theta -> u = (u1 + u2)/2``, each from its own object."""
    z = np.exp(1j * w * cas.T0)
    K = cas.to_control()
    Kz = np.moveaxis(K(z), -1, 0)  # (k, 2, 8)
    ku = {y: 0.5 * (Kz[:, 0, j] + Kz[:, 1, j]) for j, y in enumerate(K.input_labels)}
    tilt = cas.models["tilt"].freqresp(w).response
    motor = cas.models["motor"].freqresp(w, domain="discrete").response
    return tilt, motor, ku["phi_dot"], ku["theta_dot"] + ku["theta"] * cas.T0 / (z - 1)


@pytest.mark.parametrize("kind", ["multiplicative", "additive"])
def test_one_uncertain_model_in_closed_form(sample, kind):
    """Only the tilt model uncertain: mu = |M| with M the scalar seen by its perturbation,
    multiplicative ``|W T|`` (T the complementary sensitivity at the tilt model's input, the loop
    broken there), additive ``|W K_phidot / (1 - K_phidot G_tilt - K_rest G_motor)|``."""
    cas, loop = sample.cascade, sample.loop
    weight = replace(sample.weights["tilt"], kind=kind)
    rs = robust_stability(loop, {"tilt": weight})
    w = rs.frequencies
    tilt, motor, k_phi, k_rest = forward_responses(cas, w)
    W = weight_response(weight, w)
    if kind == "multiplicative":
        L = -k_phi * tilt / (1 - k_rest * motor)    # broken at the tilt model's input, the rest closed
        expected = np.abs(W * L / (1 + L))
    else:
        expected = np.abs(W * k_phi / (1 - k_phi * tilt - k_rest * motor))
    tol = {"rtol": 1e-7, "atol": 1e-9 * expected.max()}  # (|M| ~ 1e-11 near the tilt's zero at z = 1)
    np.testing.assert_allclose(rs.upper, expected, **tol)
    np.testing.assert_allclose(rs.lower, expected, **tol)   # one block: both bounds are |M|
    assert rs.channels == ("tilt",) and rs.kinds == {"tilt": kind}
    assert set(rs.certain) == set(loop.channels) - {"tilt"}
    assert rs.mu_peak >= expected.max() * (1 - 1e-12)           # the refined peak is no lower
    assert rs.mu_peak == pytest.approx(expected.max(), rel=1e-3)
    assert rs.robust_margin == pytest.approx(1 / rs.mu_peak)


def test_lower_bounds_perturbation_puts_a_pole_on_the_unit_circle(sample):
    rs, loop = sample.robust, sample.loop
    assert rs.delta is not None and set(rs.delta) == set(rs.channels)
    assert max(abs(d) for d in rs.delta.values()) == pytest.approx(1 / rs.mu_lower_peak, rel=1e-9)
    gains = rs.perturbation_gains()  # G_k (1 + W_k(w0) Delta_k), complex constants
    z0 = np.exp(1j * rs.delta_frequency * loop.T0)
    poles = loop.perturbed_poles(gains)
    assert np.abs(poles - z0).min() < 1e-6
    # the bounds meet, so any smaller perturbation of the same direction leaves the loop stable
    assert rs.mu_lower_peak > 0.99 * rs.mu_peak
    assert np.abs(loop.perturbed_poles({c: 0.98 * g for c, g in gains.items()})).max() < 1


def test_sample_design_numbers(sample):
    rs, loop = sample.robust, sample.loop
    assert rs.nominal_stable and loop.stable
    assert rs.channels == loop.channels == ("tilt", "motor", "theta1_u1", "theta2_u2", "psi_theta1", "psi_theta2")
    values = [rs.mu_peak, rs.mu_peak_frequency, rs.mu_lower_peak, rs.robust_margin, rs.delta_frequency]
    assert np.all(np.isfinite(values)) and np.all(np.isfinite(rs.upper)) and np.all(np.isfinite(rs.lower))
    assert 0 < rs.mu_lower_peak <= rs.mu_peak * (1 + 1e-9)
    assert np.all(rs.lower <= rs.upper * (1 + 1e-9))
    assert rs.robust_margin == pytest.approx(1 / rs.mu_peak)
    # the forward-backward models and the yaw models are the two independent parts of M
    assert [g.name for g in rs.groups] == ["forward-backward loop", "yaw loop"]
    assert [g.channels for g in rs.groups] == [("tilt", "motor"), ("theta1_u1", "theta2_u2", "psi_theta1",
                                                                     "psi_theta2")]
    assert rs.mu_peak == max(g.mu_peak for g in rs.groups)
    for lo, hi in rs.mu_band:  # the bands are where the curve is >= 1
        inside = (rs.frequencies > lo) & (rs.frequencies < hi)
        assert np.all(rs.upper[inside] >= 1 - 1e-9)
    assert (rs.mu_peak >= 1) == bool(rs.mu_band)
    doc = rs.to_dict()
    json.dumps(doc, allow_nan=False)
    assert doc["mu_peak"] == rs.mu_peak and doc["mu_band"] == [list(b) for b in rs.mu_band]
    assert "times the identified uncertainty" in rs.summary()


def test_groups_give_the_mu_of_the_whole_interconnection(sample):
    loop, weights = sample.loop, sample.weights
    w = np.geomspace(0.05, np.pi / loop.T0, 40)
    rs = robust_stability(loop, weights, omega=w, refine=False)
    ch = rs.channels
    G = loop.response(w, [f"w_{c}" for c in ch], [f"z_{c}" for c in ch])
    M = np.stack([weight_response(weights[c], w) for c in ch], axis=1)[:, :, None] * G
    whole = mu_frequency(M, w, refine=False)
    on = np.isin(rs.frequencies, w)
    np.testing.assert_allclose(rs.upper[on], whole.upper, rtol=1e-6)
    # lower bounds are what the power iterations found: valid, not unique (four yaw blocks leave a
    # gap of 5e-4 at some frequencies); the smaller problems find at least as much
    assert np.all(rs.lower[on] <= whole.upper * (1 + 1e-9))
    assert np.all(rs.lower[on] >= whole.lower * (1 - 1e-3))


def test_weights_from_uncertainty_json(sample):
    doc = json.loads(json.dumps(to_jsonable(sample.weights.to_dict())))
    rs = robust_stability(sample.loop, doc)
    assert rs.channels == sample.robust.channels
    assert rs.mu_peak == pytest.approx(sample.robust.mu_peak, rel=1e-12)
    with pytest.raises(sysid.InputError, match="no uncertainty weight"):
        robust_stability(sample.loop, {"wheel": sample.weights["wheel"]})
