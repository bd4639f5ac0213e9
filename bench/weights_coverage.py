"""Monte Carlo coverage of the uncertainty weights on realistic closed-loop data.

For each of ``--draws`` random plants of the classes in :mod:`sysid.sim.plants`, two 60 s
closed-loop logs are simulated (cut at random link gaps), the model is fitted as ``identify``
fits it (tilt: ARMAX(7, 7, 7, 3) with the zero at z = 1 held; wheel: BJ(3, 3, 3, 7, 1)), refitted
on each log alone, and its input-multiplicative weight derived as ``identify`` derives it
(:func:`sysid.weights.model_weights`'s rule with its default options: sampled parameters,
per-log refits and the model error model of the residuals; ``--variance-only`` leaves the last
out).  The true relative error ``|G_true - G0| / |G0|`` is then
compared with ``|W|`` on a log grid from 0.5 rad/s to 0.8 Nyquist.

Printed per model: the fraction of draws whose truth lies inside the covered set
``G0 (1 + W Delta)`` at >= 95 % of the grid (target >= 90 % of draws), the median fraction of the
grid covered, and the median over draws of the median over the grid of ``|W|`` / true relative
error (how tight the cover is: 1 would be exact).

Run:  python bench/weights_coverage.py [--draws 100] [--models tilt wheel]
"""

from __future__ import annotations

import argparse

import numpy as np

import sysid
from sysid.weights import UncertaintyOptions
from sysid.sim.plants import random_tilt_plant, random_wheel_plant
from sysid.uncertainty import model_error_model, nominal_response, uncertainty

TS = 0.005
OMEGA = np.geomspace(0.5, 0.8 * np.pi / TS, 120)


def fit(model, data):
    if model == "tilt":
        return sysid.armax(data, na=7, nb=7, nc=7, nk=3, b_factor=(1.0, -1.0))
    return sysid.bj(data, nb=3, nc=3, nd=3, nf=7, nk=1)


def one_draw(model, seed, options):
    draw = (random_tilt_plant if model == "tilt" else random_wheel_plant)(seed)
    logs = [draw.simulate(n_logs=1, seed=k)[0] for k in range(2)]
    data = logs[0].merge(logs[1])
    result = fit(model, data)
    refits = []
    for log in logs:
        try:
            refits.append(fit(model, log))
        except sysid.InputError:
            pass
    mem = model_error_model(result, data, criterion=options.error_criterion) if options.structure else None
    weight = uncertainty(result, refits=refits, model_error=mem, order=options.order, domain=options.domain,
                            kind=options.kind, confidence=options.confidence, n_samples=options.n_samples,
                            seed=options.seed)
    t = draw.truth
    G_true = sysid.PolynomialModel(A=t.A, B=t.B, F=t.F, Ts=TS).freqresp(OMEGA).response
    G0 = nominal_response(result, OMEGA)
    rel = np.abs(G_true - G0) / np.abs(G0)
    W = weight.magnitude(OMEGA)
    covered = rel <= W
    return float(np.mean(covered)), float(np.median(W / rel))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--models", nargs="+", default=["tilt", "wheel"], choices=["tilt", "wheel"])
    ap.add_argument("--variance-only", action="store_true", help="without the model error model")
    a = ap.parse_args(argv)
    options = UncertaintyOptions(structure=not a.variance_only)
    print(f"{'model':<8} {'draws':>5} {'covered (>=95% of grid)':>24} {'grid covered (median)':>22} "
          f"{'|W|/error (median)':>19}")
    for model in a.models:
        rows = [one_draw(model, s, options) for s in range(a.first_seed, a.first_seed + a.draws)]
        frac = np.array([r[0] for r in rows])
        tight = np.array([r[1] for r in rows])
        print(f"{model:<8} {len(rows):>5} {np.mean(frac >= 0.95):>24.0%} {np.median(frac):>22.1%} "
              f"{np.median(tight):>19.2f}")


if __name__ == "__main__":
    main()
