"""Robust synthesis (issue 16): H-infinity and mu controllers from the identified models and weights.

Designs are built once per robot from seeded simulated logs of the twin (a 60 s balance log and a
30 s yaw log with the sample link faults), as tests/test_analysis_family.py does.
"""

import json
import warnings
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import control
import numpy as np
import pytest

import sysid
from sysid.analysis import analysis_loop, robust_stability
from sysid.analysis.family import family_robustness
from sysid.analysis.mu import mu_upper
from sysid.analysis.time import identified_plant, simulate_loop, simulate_twin
from sysid.design import CONTROLLER_INPUTS, design_cascade
from sysid.errors import InputError
from sysid.identify import identify
from sysid.sim import ExperimentConfig, SAMPLE_FAULTS, simulate
from sysid.sim.linear import planar_measurement_model
from sysid.synthesis import DesignUncertainty, PerformanceRule, actuator_weight, optimal_gamma, synthesize
from sysid.synthesis.plant import _bilinear_tf
from sysid.synthesis.dk import closed_loop_mu, fit_dscale
from sysid.synthesis.hinf import d2w, hinf_norm, lft, norm_grid
from sysid.weights import model_weights

pytest.importorskip("slycot")

ROBOTS = ("nxtway_gs", "mini_segway")


def _identified(d, robot):
    logs = [simulate(ExperimentConfig(experiment="balance", seconds=60, robot=robot, link=SAMPLE_FAULTS),
                     seed=21).write(Path(d) / "balance.csv"),
            simulate(ExperimentConfig(experiment="yaw", seconds=30, robot=robot, link=SAMPLE_FAULTS),
                     seed=22).write(Path(d) / "yaw.csv")]
    ds = sysid.read_logs(logs)
    ident = identify(ds)
    models = sysid.load_models_from_identification(ident)
    weights = model_weights(ident, ds)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        designs = {m: synthesize(models, weights, method=m, levels=ident.levels) for m in ("hinf", "mu")}
        cascade = design_cascade(models, levels=ident.levels)
        robust = {k: robust_stability(analysis_loop(v), weights) for k, v in
                  (("cascade", cascade), *designs.items())}
    return SimpleNamespace(robot=robot, models=models, weights=weights, levels=ident.levels, cascade=cascade,
                           robust=robust, **designs)


@pytest.fixture(scope="module", params=ROBOTS)
def case(request, tmp_path_factory):
    return _identified(tmp_path_factory.mktemp(request.param), request.param)


def _parts(design):
    return [design.forward] + ([design.yaw.part] if design.yaw else [])


# ---------------------------------------------------------------------------------------------- nominal


@pytest.mark.parametrize("method", ["hinf", "mu"])
def test_stabilises_the_nominal_models(case, method):
    """Against the closed-loop poles of the identified models (forward and yaw blocks, analysis_loop)."""
    s = getattr(case, method)
    loop = analysis_loop(s)
    assert loop.has_yaw and loop.stable, loop.spectral_radius
    assert s.nominal_loop.stable
    # no static error on the identified models: r_theta -> theta at DC
    assert loop.dc_gain()[0, 0] == pytest.approx(1.0, abs=2e-3)


def test_gamma_is_achieved_on_a_frequency_grid(case):
    """Against the closed-loop H-infinity norm evaluated here on a finer grid than the synthesis' check,
    with the full-order controller: at most the design's gamma, at least the optimum."""
    for part in _parts(case.hinf):
        P, K = part.problem.P, part.full
        cl = lft((P.A, P.B, P.C, P.D), K.system, ncon=1, nmeas=part.problem.nmeas)
        assert np.abs(np.linalg.eigvals(cl[0])).max() < 1
        peak, _ = hinf_norm(*cl, P.dt, norm_grid(P.dt, n=6000, w_min=1e-5))
        assert peak <= K.gamma * (1 + 1e-6)
        assert peak >= K.gamma_optimal * (1 - 5e-3)  # no controller does better than the optimum


def test_optimal_gamma_agrees_with_hinfsyn(case):
    """Against python-control's hinfsyn (SB10AD's own gamma search) on the w-plane yaw plant."""
    if case.robot != "nxtway_gs":
        pytest.skip("one robot suffices (hinfsyn's search takes seconds)")
    P = case.hinf.yaw.part.problem.P
    Pw = control.ss(*d2w(P.A, P.B, P.C, P.D, P.dt))
    _, _, gamma, _ = control.hinfsyn(Pw, 2, 1)
    assert optimal_gamma(P, ncon=1, nmeas=2) == pytest.approx(gamma, rel=2e-3)


# ---------------------------------------------------------------------------------------------- D-K


def test_dk_iterations_mu_peaks_recomputed(case):
    """Against mu_upper recomputed here on a grid offset from the D-K grid: each reported peak is the
    controller's (within 3 %); every accepted iteration lowered the peak by more than the tolerance (so
    the kept last one has the lowest, and mu improves on the hinf design); every D step tried is
    reported, the accepted ones exactly once; and each accepted D fit's scaled peak of the previous
    controller is at least that controller's mu (no scaling does better than the pointwise optimum)."""
    for part in _parts(case.mu):
        dk, prob = part.dk, part.problem
        w = np.logspace(-3, np.log10(0.97 * np.pi / prob.T0), 97)
        for it in dk.iterations:
            rp, _, _ = closed_loop_mu(prob, it.hinf.system, w)
            assert rp.max() == pytest.approx(it.mu_peak, rel=0.03)
        assert dk.best == len(dk.iterations) - 1 == int(np.argmin(dk.peaks))
        assert all(b < a * (1 - 0.01) for a, b in zip(dk.peaks, dk.peaks[1:])), dk.peaks
        assert part.full is dk.controller
        assert [a["iteration"] for a in dk.attempts if a["accepted"]] == list(range(1, len(dk.iterations)))
        for prev, it in zip(dk.iterations, dk.iterations[1:]):
            assert it.scaled_peak >= prev.mu_peak * (1 - 1e-6)
    # the kept controller is the D-K's best: never above its H-infinity step
    assert case.mu.forward.dk.peaks[case.mu.forward.dk.best] <= case.mu.forward.dk.peaks[0]


def test_min_norm_dscales_minimise_the_scaled_peak(case):
    """Against the log-magnitude fit it starts from and the pointwise optimum: the min-norm D fit's scaled
    peak of the hinf controller's loop is no higher than the log fit's and no lower than mu_upper's."""
    from sysid.synthesis.dk import closed_loop_response, refine_dscales, scaled_norm, warped

    prob = case.mu.forward.problem
    K = case.mu.forward.dk.iterations[0].hinf.system
    w = np.logspace(-3, np.log10(0.98 * np.pi / prob.T0), 60)
    nu = warped(w, prob.T0)
    M = closed_loop_response(prob, K, w)
    rp, d, _ = closed_loop_mu(prob, K, w)
    start = tuple(fit_dscale(nu, d[:, j], order=2, lowest=10 * nu[0]) for j in range(d.shape[1]))
    fits = refine_dscales(M, nu, start, lowest=10 * nu[0], highest=nu[-1] / 2)
    assert np.all([np.all(f.zeros > 0) and np.all(f.poles > 0) for f in fits])
    peak = scaled_norm(M, nu, fits).max()
    assert peak <= scaled_norm(M, nu, start).max() * (1 + 1e-12)
    assert peak >= rp.max() * (1 - 1e-6)


def test_dscale_fit_is_stable_minimum_phase_and_fits():
    """Against a known first-order scaling: recovered, with positive poles and zeros."""
    w = np.logspace(-2, 2.5, 60)
    true = 3.0 * np.abs((1j * w + 2.0) / (1j * w + 0.2))
    fit = fit_dscale(w, true, order=1, lowest=1e-2)
    assert np.all(fit.zeros > 0) and np.all(fit.poles > 0)
    assert fit.rms_log_error < 1e-3
    np.testing.assert_allclose(np.abs(fit(w)), true, rtol=1e-2)


def test_mu_design_has_a_lower_mu_than_the_cascade(case):
    """Against the derived cascade's robust_stability on the same models and weights (the issue's
    comparison); also the hinf design."""
    for method in ("hinf", "mu"):
        assert case.robust[method].mu_peak < case.robust["cascade"].mu_peak
        assert case.robust[method].mu_peak < 1  # robustly stable for the identified uncertainty
        assert case.robust[method].mu_lower_peak <= case.robust[method].mu_peak * (1 + 1e-9)


# ---------------------------------------------------------------------------------------------- reduction


def test_reduced_controller_is_stable_and_within_the_reported_loss(case):
    """Against the full-order controller on the generalised plant (recomputed mu on another grid) and
    the analysis' mu of the whole controller."""
    for part in _parts(case.mu):
        r, prob = part.reduction, part.problem
        assert part.order == r["order"] <= r["full_order"]
        P = prob.P
        cl = lft((P.A, P.B, P.C, P.D), (part.A, part.B, part.C, part.D), ncon=1, nmeas=prob.nmeas)
        assert np.abs(np.linalg.eigvals(cl[0])).max() < 1
        w = np.logspace(-3, np.log10(0.97 * np.pi / prob.T0), 97)
        _, _, rs_full = closed_loop_mu(prob, part.full.system, w)
        _, _, rs_red = closed_loop_mu(prob, (part.A, part.B, part.C, part.D), w)
        assert rs_red.max() <= rs_full.max() * (1 + r["tolerance"]) * 1.02
        assert r["rs_mu"] <= r["rs_mu_full"] * (1 + r["tolerance"])
    assert case.mu.order < case.cascade.to_control().nstates  # smaller than the cascade's


# ---------------------------------------------------------------------------------------------- runtime


def test_runtime_is_the_exported_state_space_and_json_round_trips(case):
    """Against controller.json's state_space (the runtime unsaturated, step by step) and the analysis of
    the document (its JSON round trip) against that of the object."""
    s = case.mu
    doc = json.loads(json.dumps(s.to_dict()))
    A, B, C, D = (np.asarray(doc["state_space"][k]) for k in "ABCD")
    assert doc["preset"] == "mu" and doc["state_space"]["inputs"] == list(CONTROLLER_INPUTS)
    ctl = s.controller(saturate=False)
    rng = np.random.default_rng(0)
    x = np.zeros(ctl.n_states)
    for _ in range(50):
        y = rng.normal(size=8)
        np.testing.assert_allclose(ctl.step(y), C @ x + D @ y, rtol=1e-12, atol=1e-12)
        x = A @ x + B @ y
    a = robust_stability(analysis_loop(doc, case.models), case.weights)
    assert a.mu_peak == pytest.approx(case.robust["mu"].mu_peak, rel=1e-9)


def test_anti_windup_law(case):
    """Against the documented law x+ = A x + B y + L (v_applied - v): one step from random states, limited
    and not; and unlimited runs equal the linear controller's on the identified models."""
    s = case.mu
    ctl = s.controller()
    rng = np.random.default_rng(1)
    f, nf = s.forward, s.forward.order
    for _ in range(20):
        x, y = rng.normal(size=ctl.n_states) * 10, rng.normal(size=8)
        u_lin, x_lin = ctl.evaluate(x, y)
        u_sat, x_sat = ctl.evaluate(x, y, limit=0.1)
        np.testing.assert_allclose(u_sat, np.clip(u_lin, -0.1, 0.1), rtol=0, atol=1e-15)
        v, v_applied = 0.5 * (u_lin[0] + u_lin[1]), 0.5 * (u_sat[0] + u_sat[1])
        np.testing.assert_allclose(x_sat[:nf] - x_lin[:nf], f.L[:, 0] * (v_applied - v), rtol=1e-9,
                                   atol=1e-9 * np.abs(x_lin).max())
    plant = identified_plant(case.models, thetadot_plant="motor")
    ref = np.zeros((1500, 2))
    ref[100:, 0] = 0.5
    free = simulate_loop(plant, s.controller(), ref, u_limit=s.options.u_limit)
    lin = simulate_loop(plant, s.controller(saturate=False), ref, u_limit=None)
    assert np.max(np.abs(free["u1"])) < s.options.u_limit
    np.testing.assert_allclose(free["theta"], lin["theta"], rtol=1e-9, atol=1e-12)


# ---------------------------------------------------------------------------------------------- the twin


def test_mu_on_the_twin_linearised_and_nonlinear(case):
    """Against the twin: the linearised robot closed by the mu controller is stable; on the nonlinear
    robot a 0.5 rad wheel-angle step is tracked without static error (2 mrad after 24 s: measured, the
    NXTway's design overshoots by 1 % and creeps back with a slow mode, 5 mrad off after 11 s),
    |u| <= 50, upright."""
    s = case.mu
    assert s.close_on(planar_measurement_model(case.robot)).stable
    T0, n = s.T0, 5000
    ref = np.zeros((n, 2))
    ref[200:, 0] = 0.5
    out = simulate_twin(s.controller(), case.robot, ref, T0=T0)
    assert out["fell_at"] is None
    assert abs(out["theta"][-1] - 0.5) < 2e-3
    assert np.max(np.abs(np.concatenate((out["u1"], out["u2"])))) <= 50.0


def test_mu_holds_more_of_the_physical_family_than_the_cascade(case):
    """Against the derived cascade on the same 40 copies at +-40 % with one or two samples of extra delay
    (family_robustness, seed 0); the default design allowance (2 samples, +-40 %) is what makes it so."""
    fam = {k: family_robustness(v, case.robot, spreads=(0.4,), copies=40).result(0.4).fraction_stable
           for k, v in (("cascade", case.cascade), ("mu", case.mu))}
    if case.robot == "mini_segway":
        # thin there (bench/synthesis_family.py on 200 copies: 65.5-71 % against 63.5-68 %): which holds
        # more of one draw's 40 copies flips with the D-K step's round-off (issue 22); not asserted
        pytest.skip(f"the margin is thin on the Mini Segway (this draw: {fam})")
    assert fam["mu"] > fam["cascade"], fam


# ---------------------------------------------------------------------------------------------- options


def test_options_are_checked(case):
    """Against the documented choices and the required inputs."""
    with pytest.raises(InputError, match="method"):
        synthesize(case.models, case.weights, method="lqg", levels=case.levels)
    with pytest.raises(InputError, match="uncertainty weights"):
        synthesize(case.models, {}, method="hinf", levels=case.levels)
    with pytest.raises(InputError, match="PerformanceRule"):
        PerformanceRule(sensitivity_peak=-1.0)
    with pytest.raises(TypeError):
        synthesize(case.models, case.weights, "hinf", case.levels)  # keyword-only


def test_models_the_controller_does_not_feed_back_are_named_so(case):
    """The synthesised controllers do not feed the gyro back: the yaw-rate models' mu is round-off
    (1e-15). Those groups were called 'yaw loop' with margins of 6e14 in the report's verdict; they
    are 'not fed back', with no margin, and the loop's own peak is unchanged."""
    from sysid.analysis.robust import NOT_FED_BACK, NOT_FED_BACK_NAME

    rs = case.robust["hinf"]
    idle = [g for g in rs.groups if g.name == NOT_FED_BACK_NAME]
    assert idle and all(g.mu_peak < NOT_FED_BACK and g.to_dict()["robust_margin"] is None for g in idle)
    assert {c for g in idle for c in g.channels} <= {"psi_theta1", "psi_theta2"}
    assert rs.mu_peak == max(g.mu_peak for g in rs.groups) > 1e-3
    assert "e+14" not in rs.summary() and "round-off" in rs.summary()
    # the cascade feeds every model back: no such group
    assert all(g.name != NOT_FED_BACK_NAME for g in case.robust["cascade"].groups)


# ---------------------------------------------------------------------------------------------- design uncertainty


def test_actuator_weight_covers_gain_and_delay_error():
    """Against the closed form: on a grid 5x finer than the fit's, and offset from it, the discretised
    weight is at least |(1 + r) e^{-j w d T0} - 1| (the error of a gain 1 + r with d periods of extra
    delay) at every frequency up to Nyquist, and the weight is stable and minimum phase."""
    T0 = 0.005
    for du in (DesignUncertainty(), DesignUncertainty(1.0, 0.2, 1), DesignUncertainty(0.0, 0.4, 2)):
        W = actuator_weight(du, T0)
        assert np.all(np.roots(W["denominator"]).real < 0) and np.all(np.roots(W["numerator"]).real < 0)
        assert W["check"]["min_ratio"] >= 1 - 1e-9
        w = np.logspace(-3.01, np.log10(np.pi / T0) - 1e-4, 2003)
        numd, dend = _bilinear_tf(W["numerator"], W["denominator"], T0)
        z = np.exp(1j * w * T0)
        mag = np.abs(np.polyval(numd, z) / np.polyval(dend, z))
        for k in (1 - du.gain_spread, 1 + du.gain_spread):
            assert np.all(mag >= np.abs(k * np.exp(-1j * w * du.delay_samples * T0) - 1) * (1 - 2e-3))


def test_design_uncertainty_is_checked(case):
    """Against the documented ranges (InputError, a ValueError)."""
    for kw in ({"delay_allowance": -1.0}, {"gain_allowance": 1.0}, {"gain_allowance": float("nan")},
               {"allowance_order": 0}, {"allowance_order": 2.5}, {"delay_allowance": True},
               {"allowance_form": "both"}):
        with pytest.raises(InputError, match="DesignUncertainty|allowance_form"):
            synthesize(case.models, case.weights, method="hinf", levels=case.levels, **kw)
    with pytest.raises(InputError, match="tracking"):
        PerformanceRule(tracking="estimated")
    assert issubclass(InputError, ValueError)


def test_allowance_channel_form_adds_the_actuator_channel(case):
    """With allowance_form="channel" the forward plant carries the actuator channel (the weight in controller.json),
    the design stabilises the nominal models and the twin's linearisation, and the achieved gamma holds
    on a finer grid than the synthesis' check."""
    if case.robot != "nxtway_gs":
        pytest.skip("one robot suffices (a synthesis with the allowance takes seconds)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = synthesize(case.models, case.weights, method="hinf", levels=case.levels, delay_allowance=2.0,
                       gain_allowance=0.4, allowance_order=2, allowance_form="channel")
    assert s.forward.problem.channels == ("tilt", "motor", "actuator")
    du = json.loads(json.dumps(s.to_dict()))["synthesis"]["derivation"]["design_uncertainty"]
    assert du["asked"] == {"delay_samples": 2.0, "gain_spread": 0.4, "order": 2} and du["form"] == "channel"
    assert du["weight"]["check"]["min_ratio"] >= 1 - 1e-9 and du["robust_stability_mu"] > 0
    assert analysis_loop(s).stable and s.close_on(planar_measurement_model(case.robot)).stable
    P, K = s.forward.problem.P, s.forward.full
    cl = lft((P.A, P.B, P.C, P.D), K.system, ncon=1, nmeas=s.forward.problem.nmeas)
    assert hinf_norm(*cl, P.dt, norm_grid(P.dt, n=6000, w_min=1e-5))[0] <= K.gamma * (1 + 1e-6)


def test_design_weights_cover_the_identified_weights_and_the_allowance(case):
    """Against both targets on a grid 5x finer than the cover's and offset from it, over the band covered
    (1e-3 rad/s to Nyquist; the tilt weight grows without bound below it): the default design's
    tilt and motor weights (discretised, as the synthesis uses them) are at least the identified weight
    and the gain-and-delay error |(1 +- r) e^{-j w d T0} - 1| at every frequency up to Nyquist; the
    design's document says so; the analysis' mu uses the identified weights (robust_stability of the
    design with case.weights is what test_mu_design_has_a_lower_mu_than_the_cascade compares)."""
    from sysid.analysis.robust import _weights, weight_response

    doc = json.loads(json.dumps(case.mu.to_dict()))["synthesis"]["derivation"]["design_uncertainty"]
    assert doc["form"] == "max" and doc["scale"] == 1.0
    assert doc["achieved"] == {"delay_samples": 2.0, "gain_spread": 0.4, "order": 3}
    T0 = case.mu.T0
    w = np.logspace(-3, np.log10(np.pi / T0) - 1e-4, 2003)[1:]  # the covered band (from 1e-3 rad/s), offset
    z = np.exp(1j * w * T0)
    ident = _weights(case.weights)
    for c in ("tilt", "motor"):
        W = doc["design_weights"][c]
        assert np.all(np.roots(W["denominator"]).real < 0) and np.all(np.roots(W["numerator"]).real < 0)
        numd, dend = _bilinear_tf(W["numerator"], W["denominator"], T0)
        mag = np.abs(np.polyval(numd, z) / np.polyval(dend, z))
        assert np.all(mag >= np.abs(weight_response(ident[c], w)) * (1 - 2e-3))
        for k in (0.6, 1.4):
            assert np.all(mag >= np.abs(k * np.exp(-2j * w * T0) - 1) * (1 - 2e-3))
    assert case.mu.forward.problem.channels == ("tilt", "motor")
    assert case.mu.rule.tracking == "measured"


def test_anti_windup_under_saturation(case):
    """Against the same steps with the linear controller (anti-windup off) on the same clipped identified
    plant (windup_demonstration): every step saturates (peak |u| at the limit); measured here, with the
    searched gains (choose_anti_windup): a step 2 % beyond the largest unsaturated one settles with
    anti-windup on both designs and both robots, no later and with no more overshoot than without when
    the linear controller recovers at all (whether it does flips with round-off); 10 % beyond both fall.  controller.json records the choice, and its settling time at 1.02
    is the demonstration's."""
    from sysid.synthesis.windup import plot_windup, windup_demonstration

    lim = case.hinf.options.u_limit
    for design in (case.hinf, case.mu):
        demo = windup_demonstration(design, overdrive=(1.02, 1.1))
        assert all(r.peak_u == pytest.approx(lim) and r.time_saturated > 0 for s in demo.scenarios
                   for r in (s.on, s.off))
        first = demo.scenarios[0]
        assert first.on.bounded and first.on.settling_time < 6.5 and abs(first.on.final_error) < 0.02
        # no worse than without: whether the linear controller itself recovers 2 % beyond its largest
        # unsaturated step is a knife edge (it flipped between BLAS kernels, issue 22), so only when it
        # does is it compared, with a margin far above round-off (0.1 s, 1 % overshoot)
        if first.off.bounded and first.off.settling_time is not None:
            assert first.on.settling_time <= first.off.settling_time + 0.1
            assert first.on.overshoot <= first.off.overshoot + 0.01
        assert not demo.scenarios[1].on.bounded and not demo.scenarios[1].off.bounded
        assert json.loads(json.dumps(demo.to_dict()))["scenarios"][0]["anti_windup_helps"] is first.helps
        rec = json.loads(json.dumps(design.to_dict()))["synthesis"]
        aw = rec["forward"]["anti_windup"]
        assert rec["yaw"]["anti_windup"]["chosen"] == aw["chosen"] and aw["overdrive"][0] == 1.02
        assert aw["chosen"]["settling_time_s"][0] == pytest.approx(first.on.settling_time, abs=1.5 * design.T0)
        assert aw["chosen"]["not_bounded"][0] is False and aw["linear_controller"]["not_bounded"][0] is (
            not first.off.bounded)
    fig = plot_windup(demo)
    assert len(fig.axes) == 2 and len(fig.axes[0].lines) >= 3
    with pytest.raises(InputError, match="overdrive"):
        windup_demonstration(case.hinf, overdrive=(0.9,))


def test_dual_lqr_gain_resets_only_the_stabilising_mode(case):
    """The former rule's cause, measured: the dual-LQR gain (Q = I, R = 1e-4 C C') moves only the forward
    part's unstable mode (its output weight |C v| ~1e4) and leaves every other eigenvalue of A in A - L C,
    the wheel-angle integrator (1 - 3e-6) included; on the NXTway's mu design a 2 % overdrive then falls with
    it where the linear controller recovers.  The search's single-mode placement moves exactly one mode."""
    from sysid.synthesis.controller import _mode_gain, _mode_groups, _observer_gain

    s = case.mu
    f = s.forward
    L = _observer_gain(f.A, f.C)
    ev, evo = np.linalg.eigvals(f.A), np.linalg.eigvals(f.A - L @ f.C)
    unstable = np.abs(ev) >= 1 + 1e-6
    assert unstable.sum() == 1 and np.abs(evo).min() < 1e-3  # the unstable mode, moved to ~0
    kept = ev[~unstable]
    assert np.abs(kept).max() > 0.999  # the integrator stays
    # every other mode stays where it was: within 1e-5 (an LQR with Q = I moves each a little; how
    # little, here 1e-7 to 1.1e-6 for the integrator at 1 - 4e-6, depends on the Riccati solution's
    # last digits) and the integrator stays as slow as it was (|z| > 0.9999)
    assert all(np.abs(evo - z).min() < 1e-5 for z in kept)
    assert np.abs(evo).max() > 0.9999
    lam, Vs = _mode_groups(f.A)[0]
    moved = np.linalg.eigvals(f.A - np.outer(_mode_gain(f.A, f.C, Vs, lam, 0.5 * lam), f.C[0]))
    assert np.abs(moved - 0.5 * lam).min() < 1e-6
    assert all(np.abs(moved - z).min() < 1e-6 for z in ev if abs(z - lam) > 1e-9)
    # (the former rule's anti-windup falling at a 2 % overdrive where the linear controller recovers is
    # not asserted: the linear controller's recovery there is a knife edge, issue 22)
