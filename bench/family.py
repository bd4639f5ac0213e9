"""Robustness on the physical family (issue 13): the designed cascade on perturbed copies of each robot.

For each robot of the simulator: simulate a 60 s balance log (with link faults), identify it, design
the ``derived`` cascade, and close it on ``--copies`` linearised copies of the robot per spread --
every physical parameter and the gyro lag scaled by a factor in [1 - s, 1 + s], the actuation delay
one or two samples longer (:func:`sysid.analysis.family.family_robustness`).

Run:  python bench/family.py [--copies 200] [--seed 0] [--spreads 0.2 0.4]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

import sysid
from sysid.analysis.family import family_robustness
from sysid.design import design_cascade
from sysid.identify import identify
from sysid.sim import ROBOTS, SAMPLE_FAULTS, ExperimentConfig, simulate


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--copies", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--log-seed", type=int, default=21)
    ap.add_argument("--spreads", type=float, nargs="+", default=[0.2, 0.4])
    args = ap.parse_args(argv)
    head = ("robot", "nominal rho", "spread", "copies", "stable %", "worst rho", "median rho", "time s")
    rows = []
    for robot in sorted(ROBOTS):
        with tempfile.TemporaryDirectory() as d:
            log = simulate(ExperimentConfig(experiment="balance", seconds=60, robot=robot, link=SAMPLE_FAULTS),
                           seed=args.log_seed).write(Path(d) / "balance.csv")
            ds = sysid.read_logs([log])
        ident = identify(ds)
        with contextlib.redirect_stdout(io.StringIO()):
            cas = design_cascade(sysid.load_models_from_identification(ident), levels=ident.levels)
        t0 = time.perf_counter()
        res = family_robustness(cas, robot, spreads=args.spreads, copies=args.copies, seed=args.seed)
        dt = time.perf_counter() - t0
        for r in res.spreads:
            rows.append((robot, f"{res.nominal_spectral_radius:.4f}", f"{r.spread:g}", str(r.copies),
                         f"{100 * r.fraction_stable:.1f}", f"{r.worst_spectral_radius:.4f}",
                         f"{r.median_spectral_radius:.4f}", f"{dt:.2f}"))
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths)))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))


if __name__ == "__main__":
    main()
