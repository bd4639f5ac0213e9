"""Robust synthesis beside the cascade (issue 16): one comparison table on the same identified models.

For the sample logs in data/ and for each of the twin's robots (seeded simulated logs: 60 s balance
and 30 s yaw with the sample link faults), the derived cascade, the paper preset (where it
stabilises the identified models), ``hinf`` and ``mu``: mu peak (upper/lower bound) and robust
margin of robust_stability with the identified weights, the theta profile's first step on the
identified models (overshoot, 2 % settling, peak |u|), controller order, the nonlinear twin
(upright through every time response and the step tracked to 1 %), and the physical family's
fraction stable at +-40 % on 40 copies (one or two samples of extra delay).  Below the table: each
mu design's D-K peaks per accepted iteration and the anti-windup demonstration (steps 2 % and 5 %
beyond the largest unsaturated one on the identified models, anti-windup on and off).

    python bench/synthesis.py
"""

from __future__ import annotations

import sys
import tempfile
import time
import warnings
from pathlib import Path


import sysid
from sysid.analysis import analysis_loop, robust_stability
from sysid.analysis.family import family_robustness
from sysid.analysis.time import time_responses
from sysid.design import design_cascade
from sysid.errors import InputError
from sysid.identify import identify
from sysid.sim import ExperimentConfig, SAMPLE_FAULTS, simulate
from sysid.synthesis import synthesize, windup_demonstration
from sysid.weights import model_weights

DATA = Path(__file__).resolve().parent.parent / "data"


def twin_logs(robot, folder):
    """The robot's simulated logs of the comparison (60 s balance, 30 s yaw, sample link faults, seeds
    21 and 22, as tests/test_synthesis.py), written into ``folder``: their paths."""
    folder = Path(folder)
    return [simulate(ExperimentConfig(experiment="balance", seconds=60, robot=robot, link=SAMPLE_FAULTS),
                     seed=21).write(folder / "balance.csv"),
            simulate(ExperimentConfig(experiment="yaw", seconds=30, robot=robot, link=SAMPLE_FAULTS),
                     seed=22).write(folder / "yaw.csv")]


def _identify(paths):
    ds = sysid.read_logs([str(p) for p in paths])
    ident = identify(ds)
    return sysid.load_models_from_identification(ident), ident.levels, model_weights(ident, ds)


def _designs(models, levels, weights):
    out = {"cascade derived": design_cascade(models, levels=levels)}
    try:  # the paper's integral state on phi_dot needs a tilt model without the zero at z = 1
        paper = design_cascade(models, preset="paper")
        out["cascade paper"] = paper if paper.nominal_loop.stable else None
    except InputError as exc:
        out["cascade paper"] = str(exc).split(",")[0]
    for m in ("hinf", "mu"):
        t = time.perf_counter()
        out[m] = synthesize(models, weights, method=m, levels=levels)
        out[m + " seconds"] = time.perf_counter() - t
    return out


def _row(label, name, design, weights, robot):
    if design is None or isinstance(design, str):
        why = "not stabilising on these models" if design is None else f"not designable: {design}"
        return f"| {label} | {name} | {why} | | | | | | | | |"
    rs = robust_stability(analysis_loop(design), weights)
    twin = robot if robot else None
    ta = time_responses(design, robot=twin)
    step = ta.response("theta_profile").metrics
    order = design.to_control().nstates
    up = "-"
    if twin:
        ok = all(r.metrics.upright for r in ta.twin)
        tr = ta.response("theta_profile", twin)
        tracks = ok and tr.metrics.static_error is not None and abs(tr.metrics.static_error) < 0.015
        up = f"{'yes' if ok else 'FELL'} / {'yes' if tracks else 'no'}"
    fam = "-"
    if twin:
        fam = f"{family_robustness(design, twin, spreads=(0.4,), copies=40).result(0.4).fraction_stable * 40:.0f}/40"
    settle = "-" if step.settling_time is None else f"{step.settling_time:.2f}"
    return (f"| {label} | {name} | {rs.mu_peak:.3g} / {rs.mu_lower_peak:.3g} | {rs.robust_margin:.3g} | "
            f"{100 * step.overshoot:.1f} | {settle} | {step.peak_u:.1f} | {order} | {up} | {fam} |")


def main(argv=None):
    warnings.simplefilter("ignore", RuntimeWarning)
    print("| logs | controller | mu peak upper / lower | robust margin | overshoot % | settling s | peak abs(u) "
          "| order | twin upright / tracks | family +-40 % stable |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |")
    cases = [("sample logs (data/)", sorted(DATA.glob("*.csv")), None)]
    with tempfile.TemporaryDirectory() as tmp:
        for robot in ("nxtway_gs", "mini_segway"):
            d = Path(tmp) / robot
            d.mkdir()
            logs = twin_logs(robot, d)
            cases.append((f"{robot} (simulated)", logs, robot))
        # the sample logs are of the nxtway_gs: closed on its twin too
        cases[0] = (cases[0][0], cases[0][1], "nxtway_gs")
        timings, details = [], []
        for label, logs, robot in cases:
            models, levels, weights = _identify(logs)
            designs = _designs(models, levels, weights)
            for name in ("cascade derived", "cascade paper", "hinf", "mu"):
                print(_row(label, name, designs[name], weights, robot))
            timings.append(f"{label}: hinf {designs['hinf seconds']:.1f} s, mu {designs['mu seconds']:.1f} s")
            mu = designs["mu"]
            for part, p in (("forward", mu.forward), ("yaw", mu.yaw.part if mu.yaw else None)):
                if p is not None and p.dk is not None:
                    details.append(f"{label} mu {part} D-K peaks: " + ", ".join(f"{v:.3g}" for v in p.dk.peaks)
                                   + f" ({p.dk.stop})")
            for m in ("hinf", "mu"):
                demo = windup_demonstration(designs[m], overdrive=(1.02, 1.05))
                details.append(f"{label} {m}: " + demo.summary().replace("\n", "\n    "))
    print()
    print("synthesis time (this machine): " + "; ".join(timings))
    print()
    print("\n".join(details))
    return 0


if __name__ == "__main__":
    sys.exit(main())
