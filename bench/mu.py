"""Benchmark of the structured singular value (``sysid.analysis.mu``).

For n = 1, 2, 3, 4 complex scalar blocks: a seeded random stable discrete-time interconnection
``M(z)`` (n inputs and outputs, two lightly damped modes and two real poles, Ts = 0.005 s as the
robot's DSP) scaled so that its peak mu is 1.2, on a 300-point log grid from 0.1 rad/s to the
Nyquist frequency.  Columns:

- ``analysis``: wall time of one whole ``mu_frequency`` (grid, pole frequencies, peak and band
  refinement; median of ``--repeat`` runs), ``points`` the frequencies it evaluated and
  ``per point`` the time per evaluated frequency;
- ``upper``, ``lower``: time per frequency of ``mu_upper`` and of ``mu_lower`` (its default
  random starts and the scaled start) on the 300 grid matrices as one stack;
- ``peak up/low``: the peak bounds found; ``gap max`` the largest (upper - lower) / upper over
  the evaluated points and ``gap>1e-6`` how many points have a gap above 1e-6 (for n <= 3 the
  D-scaling bound is mu, Doyle 1982, so the gap closes; for 4 blocks it can be genuine).

Run:  python bench/mu.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import control
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sysid.analysis import mu_frequency, mu_lower, mu_upper  # noqa: E402

TS = 0.005
GRID = np.geomspace(0.1, np.pi / TS, 300)
PEAK = 1.2


def interconnection(n, seed):
    """A stable discrete n x n state space: modes 0.98 e^{+-0.1j}, 0.95 e^{+-0.6j}, poles 0.9, 0.5."""
    rng = np.random.default_rng(seed)
    A = np.zeros((6, 6))
    for k, (r, th) in enumerate([(0.98, 0.1), (0.95, 0.6)]):
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    A[4, 4], A[5, 5] = 0.9, 0.5
    T = rng.standard_normal((6, 6))
    A = T @ A @ np.linalg.inv(T)
    B, C, D = rng.standard_normal((6, n)), 0.05 * rng.standard_normal((n, 6)), 0.2 * rng.standard_normal((n, n))
    peak = mu_frequency(control.ss(A, B, C, D, dt=TS), GRID).peak_upper
    return control.ss(A, B, C * PEAK / peak, D * PEAK / peak, dt=TS)


def median_time(fun, repeat):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = fun()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"300-point grid 0.1 .. {np.pi / TS:.0f} rad/s, Ts = {TS} s, peak mu scaled to {PEAK}; "
          f"median of {args.repeat} runs")
    head = (f"{'blocks':>6} {'analysis':>10} {'points':>6} {'per point':>10} {'upper':>9} {'lower':>9} "
            f"{'peak up':>8} {'peak low':>8} {'gap max':>8} {'gap>1e-6':>8}  verdict")
    print(head)
    print("-" * len(head))
    for n in (1, 2, 3, 4):
        P = interconnection(n, seed=n)
        t_all, res = median_time(lambda: mu_frequency(P, GRID), args.repeat)
        Ms = np.moveaxis(P(np.exp(1j * GRID * TS), squeeze=False), -1, 0)
        t_up, _ = median_time(lambda: mu_upper(Ms), args.repeat)
        t_lo, _ = median_time(lambda: mu_lower(Ms), args.repeat)
        gap = (res.upper - res.lower) / res.upper
        verdict = res.summary().split(":")[0].split(" for")[0]
        print(f"{n:>6} {t_all * 1e3:>8.1f}ms {res.omega.size:>6} {t_all / res.omega.size * 1e6:>8.0f}us "
              f"{t_up / GRID.size * 1e6:>7.0f}us {t_lo / GRID.size * 1e6:>7.0f}us {res.peak_upper:>8.4f} "
              f"{res.peak_lower:>8.4f} {gap.max():>8.1e} {int(np.sum(gap > 1e-6)):>8}  {verdict}")


if __name__ == "__main__":
    main()
