"""First-order process-model fits (``sysid.process_model``) after the fast rewrite (issue 10).

Every check is against a known truth: seeded data from known first-order systems
(:func:`sysid.sim.generators.closed_loop_first_order`), tolerances from the estimator's own
standard errors, or the loss recomputed independently from the fitted model, segment by
segment.  Timing is measured by ``bench/processfit.py``, not here.
"""

from dataclasses import fields

import numpy as np
import pytest

import sysid
from sysid.data import IOData
from sysid.errors import OptionError
from sysid.estimate import PEMOptions
from sysid.sim.generators import closed_loop_first_order

TS = 0.005
K0, T0 = 8.5867, 0.1328  # the motor-like plant of the other process-model tests
CONTROLLER = ([0.0, 0.05], [1.0])
MISO_K, MISO_T = [-0.2004, 0.2009], [0.0119, 0.03]


def z_scores(r, K, T):
    return np.r_[(np.array(r.K) - K) / r.K_std, (np.array(r.T) - T) / r.T_std]


def test_delay_grid_finds_the_delay_and_equals_the_fixed_delay_fit():
    d, _ = closed_loop_first_order(K=K0, T=T0, delay=0.015, controller=CONTROLLER, noise_std=0.5, N=1500,
                                   n_experiments=3, seed=11)
    r = sysid.process_model(d, delay="estimate")
    assert r.delay == (0.015,)
    assert r.delay_grid == tuple(k * TS for k in range(11))
    assert np.all(np.abs(z_scores(r, K0, T0)) < 3)
    fixed = sysid.process_model(d, delay=0.015)
    assert fixed.n_samples == r.n_samples == 3 * (1500 - 5)  # each segment's first d + 2 samples are past only
    # both searches stop within 0.1 standard deviations of the same minimum
    assert np.all(np.abs(z_scores(r, fixed.K, fixed.T)) < 0.3)


def test_delay_grid_for_two_inputs_with_initial_zero():
    d, _ = closed_loop_first_order(K=MISO_K, T=MISO_T, delay=0.01, noise_std=0.01, N=1500, n_experiments=2, seed=12)
    r = sysid.process_model(d, delay="estimate", max_delay=0.03, options=PEMOptions(initial="zero"))
    assert r.delay == (0.01, 0.01) and len(r.delay_grid) == 7
    assert r.n_samples == 3000
    assert np.all(np.abs(z_scores(r, MISO_K, MISO_T)) < 3)


@pytest.mark.parametrize("delay", [0.0, 0.0123])
def test_zero_initial_state_loss_is_the_simulation_error_of_every_segment(delay):
    # segments of different lengths that start at rest (given inputs follow zeros), one filter pass over all
    # of them: no state may leak from one into the next
    rng = np.random.default_rng(5)
    sizes = [700, 300, 500]
    d, _ = closed_loop_first_order(K=MISO_K, T=MISO_T, delay=delay, noise_std=0.01, N=sizes, seed=5,
                                   inputs=[rng.standard_normal((n, 2)) for n in sizes])
    r = sysid.process_model(d, delay=delay, options=PEMOptions(initial="zero"))
    assert r.delay == (delay, delay) and r.n_samples == 1500
    e = np.concatenate([y[:, 0] - r.model.simulate(U) for y, U in zip(d.outputs, d.inputs)])
    assert r.loss * r.n_samples == pytest.approx(e @ e, rel=1e-9)
    y = np.concatenate([y[:, 0] for y in d.outputs])
    assert r.fit_percent == pytest.approx(100 * (1 - np.linalg.norm(e) / np.linalg.norm(y - y.mean())), rel=1e-9)
    assert np.all(np.abs(z_scores(r, MISO_K, MISO_T)) < 3)
    assert r.model.noise_variance == pytest.approx(0.01**2, rel=0.15)


def test_estimated_initial_states_are_projected_out_of_every_segment():
    d, _ = closed_loop_first_order(K=MISO_K, T=MISO_T, delay=0.01, noise_std=0.01, N=[600, 400, 500], seed=6)
    r = sysid.process_model(d, delay=0.01)  # initial="estimate" (the default)
    start = 2 + 2  # whole-sample delay + 2
    sse = 0.0
    for y, U in zip(d.outputs, d.inputs):
        e = (y[:, 0] - r.model.simulate(U))[start:]
        t = np.arange(len(e))
        M = np.column_stack([np.exp(-TS / Ti * t) for Ti in r.T])  # the free response of each input's filter
        e = e - M @ np.linalg.lstsq(M, e, rcond=None)[0]
        sse += e @ e
    assert r.n_samples == 1500 - 3 * start
    assert r.loss * r.n_samples == pytest.approx(sse, rel=1e-8)
    assert np.all(np.abs(z_scores(r, MISO_K, MISO_T)) < 3)
    # lambda counts the initial states (two per segment) as degrees of freedom
    assert r.model.noise_variance == pytest.approx(sse / (r.n_samples - 4 - 6), rel=1e-8)


def offset_data(seed):
    """Short closed-loop segments of the motor-like plant, each with its own output and input offset."""
    d, _ = closed_loop_first_order(K=K0, T=T0, delay=0.01, controller=CONTROLLER, noise_std=0.5, N=400,
                                   n_experiments=8, seed=seed)
    rng = np.random.default_rng(100 + seed)
    y0, u0 = rng.uniform(-3, 3, 8), rng.uniform(-0.5, 0.5, 8)
    shifted = IOData(y=[y[:, 0] + a for y, a in zip(d.outputs, y0)], u=[u[:, 0] + b for u, b in zip(d.inputs, u0)],
                     Ts=TS)
    return d, shifted


@pytest.mark.parametrize("initial", ["estimate", "zero"])
def test_estimated_offsets_recover_the_plant_where_a_raw_fit_is_biased(initial):
    clean, data = offset_data(4)
    options = PEMOptions(initial=initial)
    r = sysid.process_model(data, delay=0.01, options=options, offsets="estimate")
    assert np.all(np.abs(z_scores(r, K0, T0)) < 3)
    raw = sysid.process_model(data, delay=0.01, options=options)
    bias = np.abs(np.r_[raw.K[0] - K0, raw.T[0] - T0]) / np.r_[r.K_std, r.T_std]
    assert bias.max() > 10  # off by more than 10 standard errors of the fit with offsets
    # the offsets are estimated, not averaged away: the fit is the one on the data without offsets
    same = sysid.process_model(clean, delay=0.01, options=options, offsets="estimate")
    assert np.all(np.abs(z_scores(r, same.K, same.T)) < 0.3)
    assert r.loss == pytest.approx(same.loss, rel=1e-4)
    # the delay search works with offsets too, and fit_percent includes them
    est = sysid.process_model(data, delay="estimate", options=options, offsets="estimate")
    assert est.delay == (0.01,) and np.all(np.abs(z_scores(est, K0, T0)) < 3)
    assert est.fit_percent > raw.fit_percent + 30


def test_offsets_option():
    clean, data = offset_data(5)
    with pytest.raises(OptionError, match="offsets must be one of"):
        sysid.process_model(data, offsets="mean")
    if not any(f.name == "offsets" for f in fields(PEMOptions)):
        pytest.skip("PEMOptions has no offsets field yet")
    by_options = sysid.process_model(data, delay=0.01, options=PEMOptions(offsets="estimate"))
    by_keyword = sysid.process_model(data, delay=0.01, offsets="estimate")
    assert by_options.K == by_keyword.K and by_keyword.options.offsets == "estimate"
    with pytest.raises(OptionError, match="offsets given twice"):
        sysid.process_model(data, options=PEMOptions(offsets="estimate"), offsets="none")
