"""The physical family at 200 copies: the derived cascade, hinf and mu designed from each twin robot's
simulated logs (60 s balance, 30 s yaw, sample link faults, seeds 21/22, as tests/test_synthesis.py),
fraction of perturbed copies stable at +-20 % and +-40 % (one or two samples of extra actuation
delay), for two seeds of the family's draws.  The suite's check uses 40 copies; this is the larger
sample behind the README's statement.

    python bench/synthesis_family.py [--robots nxtway_gs mini_segway] [--copies 200] [--seeds 0 1]
"""

from __future__ import annotations

import argparse
import tempfile
import warnings
import sysid
from sysid.analysis.family import family_robustness
from sysid.design import design_cascade
from sysid.identify import identify
from sysid.synthesis import synthesize
from sysid.weights import model_weights
from synthesis import twin_logs  # (bench/synthesis.py: this script's folder is on the path)


def designs(robot):
    ds = sysid.read_logs(twin_logs(robot, tempfile.mkdtemp()))
    ident = identify(ds)
    models = sysid.load_models_from_identification(ident)
    w = model_weights(ident, ds)
    return {"cascade derived": design_cascade(models, levels=ident.levels),
            "hinf": synthesize(models, w, method="hinf", levels=ident.levels),
            "mu": synthesize(models, w, method="mu", levels=ident.levels)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=["nxtway_gs", "mini_segway"])
    ap.add_argument("--copies", type=int, default=200)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    args = ap.parse_args(argv)
    print(f"{'robot':<12} {'controller':<16} {'seed':>4} {'+-20 % stable':>14} {'+-40 % stable':>14}")
    for robot in args.robots:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            for name, design in designs(robot).items():
                for seed in args.seeds:
                    r = family_robustness(design, robot, spreads=(0.2, 0.4), copies=args.copies, seed=seed)
                    print(f"{robot:<12} {name:<16} {seed:>4} {100 * r.result(0.2).fraction_stable:13.1f}% "
                          f"{100 * r.result(0.4).fraction_stable:13.1f}%", flush=True)


if __name__ == "__main__":
    main()
