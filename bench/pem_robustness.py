"""Monte Carlo robustness of the PEM search on realistic closed-loop data.

For each of ``--draws`` random plants of the physical classes in :mod:`sysid.sim.plants`
(the tilt plant ``u -> phi_dot`` as ARMAX(7, 7, 7, 3), free (``armax``) and with the known zero
at z = 1 held as ``identify`` fits it (``armax-zero``); the wheel plant ``phi_dot -> theta_dot``
as BJ(nb=3, nc=3, nd=3, nf=7, nk=1)), two 60 s closed-loop logs at 200 Hz are simulated,
cut at random link gaps, and fitted by ``sysid.armax`` / ``sysid.bj`` with their defaults.
Printed per structure:

* ``global``: fraction of draws whose loss is at or below the loss at the true parameters
  (``N (V_hat - V_true) / V_true <= 0``; the global minimum of a correctly parameterised model
  lies near ``-p`` below the truth);
* ``converged``: fraction that ended on the convergence criterion, not the iteration limit;
* iterations and wall time (median, 95th percentile);
* ``N dV/V``: median and worst of ``N (V_hat - V_true) / V_true``;
* ``d'Fd/p``: median over draws of the normalised error ``d' cov^-1 d / p`` with ``d`` the
  estimate minus the truth and ``cov`` the reported covariance (1 for an efficient estimate
  with honest standard errors; per-coefficient z-scores mislead on these badly conditioned
  parameterisations).

``--previous COMMIT`` runs the same fits with the search engine of an earlier commit
(``sysid/estimate/engine.py`` loaded from git), for comparison.

Run:  python bench/pem_robustness.py [--draws 100] [--structures armax bj] [--previous 3731c5b]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import sysid
from sysid.estimate import polyfit
from sysid.sim.plants import random_tilt_plant, random_wheel_plant

ROOT = Path(__file__).resolve().parents[1]


def fit(draw, data, structure):
    o = draw.orders
    if structure == "armax":
        return sysid.armax(data, na=o["na"], nb=o["nb"], nc=o["nc"], nk=o["nk"])
    if structure == "armax-zero":  # identify's tilt fit: the zero at z = 1 held
        return sysid.armax(data, na=o["na"], nb=o["nb"], nc=o["nc"], nk=o["nk"], b_factor=(1.0, -1.0))
    return sysid.bj(data, nb=o["nb"], nc=o["nc"], nd=o["nd"], nf=o["nf"], nk=o["nk"])


@contextlib.contextmanager
def engine_from(commit):
    """Temporarily replace the search of ``polyfit`` by ``engine.py`` of an earlier commit."""
    if commit is None:
        yield
        return
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:sysid/estimate/engine.py"], check=True,
                         capture_output=True, text=True).stdout
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "engine_previous.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location("engine_previous", path)
        old = importlib.util.module_from_spec(spec)
        sys.modules["engine_previous"] = old  # dataclasses look their module up
        spec.loader.exec_module(old)
        saved = polyfit.engine.poly_search
        polyfit.engine.poly_search = lambda *a, **k: old.poly_search(*a, **{x: y for x, y in k.items()
                                                                            if x != "offsets"})
        try:
            yield
        finally:
            polyfit.engine.poly_search = saved


def run(structure, draws, first_seed):
    make = random_wheel_plant if structure == "bj" else random_tilt_plant
    rows = []
    for seed in range(first_seed, first_seed + draws):
        draw = make(seed)
        data, _ = draw.simulate()
        t0 = time.perf_counter()
        r = fit(draw, data, structure)
        dt = time.perf_counter() - t0
        _, dV = draw.true_loss(r, data)
        t = draw.truth
        d = r.parameters - r.spec.pack(t.A, t.B, t.C, t.D, t.F)
        z = float(d @ np.linalg.pinv(r.cov, rcond=1e-12, hermitian=True) @ d) / len(d)  # d' F d / p
        rows.append(dict(seed=seed, dV=dV, converged=r.termination.startswith("converged"), it=r.iterations,
                         t=dt, z=z, segments=data.n_experiments))
    return rows


def summarise(label, rows):
    dV = np.array([r["dV"] for r in rows])
    it = np.array([r["it"] for r in rows])
    t = np.array([r["t"] for r in rows])
    z = np.array([r["z"] for r in rows])
    conv = np.mean([r["converged"] for r in rows])
    print(f"{label:<22} {len(rows):>5} {np.mean(dV <= 0):>7.0%} {conv:>9.0%} {np.median(it):>6.0f} "
          f"{np.percentile(it, 95):>6.0f} {np.median(t):>7.2f} {np.percentile(t, 95):>7.2f} "
          f"{np.median(dV):>8.1f} {dV.max():>8.1f} {np.median(z):>6.2f}")
    bad = [r for r in rows if r["dV"] > 0 or not r["converged"]]
    for r in bad[:10]:
        print(f"    seed {r['seed']}: N dV/V {r['dV']:+.1f}, {r['it']} iterations, converged {r['converged']}, "
              f"{r['segments']} segments")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--structures", nargs="+", default=["armax", "armax-zero", "bj"],
                    choices=["armax", "armax-zero", "bj"])
    ap.add_argument("--previous", default=None, help="git commit whose search engine to compare with")
    a = ap.parse_args(argv)
    print(f"{'search':<22} {'draws':>5} {'global':>7} {'converged':>9} {'it med':>6} {'it 95':>6} "
          f"{'t med':>7} {'t 95':>7} {'NdV/V md':>8} {'worst':>8} {'dFd/p':>6}")
    for structure in a.structures:
        summarise(f"{structure} (this)", run(structure, a.draws, a.first_seed))
        if a.previous:
            with engine_from(a.previous):
                summarise(f"{structure} ({a.previous[:7]})", run(structure, a.draws, a.first_seed))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
