"""Benchmark of the PEM estimators on closed-loop data from known systems.

Prints one table: wall time, peak traced memory and accuracy of ARMAX(7,7,7,3) and
BJ(nb=3, nc=3, nd=3, nf=7, nk=1) fits for N = 1e3 ... 1e6 samples, and, when SIPPY
(PyPI ``sippy-unipi``) is installed, the same fits by SIPPY (ARMAX: ILLS and OPT; BJ: OPT)
on the same data.

Accuracy: ``G err`` is the median over a log-spaced frequency grid (0.5 rad/s to 0.9 Nyquist)
of ``|G_est - G_true| / |G_true|`` (the median, because the unstable tilt plant has a DC gain
near 2e4 that closed-loop data pin down poorly, and a norm would only measure that); ``rms z`` is the RMS of (estimate - truth) / standard error
over the parameters (sysid only; SIPPY reports no covariance).

Run:  python bench/pem.py [--max-n 1000000] [--sippy-max-n 24000]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import sysid  # noqa: E402
from sysid.models.frequency import poly_response, tf_response  # noqa: E402
from sysid.sim.generators import closed_loop_poly  # noqa: E402
from truths import (ARMAX_A, ARMAX_B, ARMAX_C, ARMAX_CONTROLLER, BJ_B, BJ_C, BJ_CONTROLLER,  # noqa: E402
                    BJ_D, BJ_F)

TS = 0.005
W = np.geomspace(0.5, 0.9 * np.pi / TS, 60)


def g_err(G, Gt):
    return float(np.median(np.abs(G - Gt) / np.abs(Gt)))


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def peak_mb(fn):
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1e6


def sysid_case(kind, d):
    if kind == "ARMAX":
        return lambda: sysid.armax(d, na=7, nb=7, nc=7, nk=3)
    return lambda: sysid.bj(d, nb=3, nc=3, nd=3, nf=7, nk=1)


def sippy_fit(kind, mode, d):
    from sippy_unipi import system_identification

    y, u = d.y[:, 0], d.u[:, 0]
    with contextlib.redirect_stdout(io.StringIO()):
        if kind == "ARMAX":
            m = system_identification(y, u, "ARMAX", ARMAX_orders=[7, 7, 7, 3], ARMAX_mod=mode, tsample=TS,
                                      max_iterations=200)
        else:
            m = system_identification(y, u, "BJ", BJ_orders=[3, 3, 3, 7, 1], tsample=TS, max_iterations=200)
    return tf_response(np.ravel(m.G.num[0][0]), np.ravel(m.G.den[0][0]), W, TS)  # descending powers of z


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-n", type=int, default=1_000_000)
    ap.add_argument("--sippy-max-n", type=int, default=24_000)
    args = ap.parse_args(argv)
    try:
        import sippy_unipi  # noqa: F401

        have_sippy = True
    except ImportError:
        have_sippy = False
    sizes = [n for n in (1_000, 10_000, 24_000, 100_000, 1_000_000) if n <= args.max_n]
    truths = {
        "ARMAX": (dict(A=ARMAX_A, B=ARMAX_B, C=ARMAX_C, controller=ARMAX_CONTROLLER), poly_response(ARMAX_B, ARMAX_A, W, TS),
                  np.r_[ARMAX_A[1:], ARMAX_B[3:], ARMAX_C[1:]]),
        "BJ": (dict(B=BJ_B, F=BJ_F, C=BJ_C, D=BJ_D, controller=BJ_CONTROLLER), poly_response(BJ_B, BJ_F, W, TS),
               np.r_[BJ_B[1:], BJ_C[1:], BJ_D[1:], BJ_F[1:]]),
    }
    print(f"{'model':<6} {'tool':<12} {'N':>9} {'time s':>8} {'us/sample':>9} {'peak MB':>8} {'iter':>5} "
          f"{'G err':>9} {'rms z':>7}")
    for kind, (kw, Gt, theta_true) in truths.items():
        for n in sizes:
            d, _ = closed_loop_poly(N=n, noise_std=0.1, seed=1, **kw)
            fit = sysid_case(kind, d)
            fit()  # warm-up (imports, caches)
            r, t = timed(fit)
            mem = peak_mb(fit) if n <= 100_000 else float("nan")
            z = np.sqrt(np.mean(((r.parameters - theta_true) / r.std) ** 2))
            G = r.model.freqresp(W).response
            print(f"{kind:<6} {'sysid':<12} {n:>9} {t:>8.3f} {1e6 * t / n:>9.2f} {mem:>8.1f} {r.iterations:>5} "
                  f"{g_err(G, Gt):>9.2e} {z:>7.2f}", flush=True)
            if have_sippy and n <= args.sippy_max_n:
                modes = ("ILLS", "OPT") if kind == "ARMAX" else ("OPT",)
                for mode in modes:
                    try:
                        G, t = timed(lambda: sippy_fit(kind, mode, d))
                        err = f"{g_err(G, Gt):>9.2e}"
                    except Exception as exc:  # SIPPY failing is a result, not a crash of the benchmark
                        t, err = float("nan"), f"failed: {type(exc).__name__}"
                    print(f"{kind:<6} {'SIPPY ' + mode:<12} {n:>9} {t:>8.3f} {1e6 * t / n:>9.2f} {'':>8} {'':>5} "
                          f"{err:>9} {'':>7}", flush=True)
    if not have_sippy:
        print("(SIPPY not installed: pip install sippy-unipi to compare)")


if __name__ == "__main__":
    main()
