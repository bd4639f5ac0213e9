"""Benchmark of the first-order process-model fit (``sysid.process_model``).

Prints one table: for synthetic data from known first-order systems
(:func:`sysid.sim.generators.closed_loop_first_order`, 6,000 samples, one or two inputs,
fixed delay or the delay grid search) and for the sample logs in ``data/`` (the motor model
``u -> theta_dot`` with its delay estimated, and the two-input yaw model), the median wall
time of the current implementation and, if git can still show it, of the implementation
before issue 10 (``processfit.py`` of commit ``21346eb``, run against today's engine: one
Levenberg-Marquardt search on ``[K, log T]`` per candidate delay, a Python loop over segments
and inputs in each residual evaluation).  ``speed-up`` is old / new.  On a busy machine the
times vary by a factor of two or more between runs; compare columns of one run.

``rms z`` is the RMS of (estimate - truth) / standard error over ``K`` and ``T`` (synthetic
cases only, from the result's own standard errors); ``delay`` the delay found (ms).

Run:  python bench/processfit.py [--repeat 7] [--old-repeat 3] [--no-old]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

import sysid
from sysid.estimate import PEMOptions
from sysid.sim.generators import closed_loop_first_order

ROOT = Path(__file__).resolve().parents[1]
OLD_COMMIT = "21346eb72aa8edead0648ed704da994e54a042b1"
TS = 0.005


def load_old():
    """``process_model`` as of ``OLD_COMMIT`` (None if git or that commit is not available)."""
    try:
        src = subprocess.run(["git", "-C", str(ROOT), "show", f"{OLD_COMMIT}:sysid/estimate/processfit.py"],
                             capture_output=True, text=True, check=True).stdout
        mod = types.ModuleType("sysid.estimate._processfit_old")
        mod.__package__ = "sysid.estimate"
        sys.modules[mod.__name__] = mod  # dataclasses look their module up there
        exec(compile(src, f"processfit.py@{OLD_COMMIT[:7]}", "exec"), mod.__dict__)  # noqa: S102
        return mod.process_model
    except Exception as exc:  # the comparison is optional
        print(f"(old implementation not available: {type(exc).__name__}: {exc})")
        return None


def median_time(fn, repeat):
    fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def rms_z(r, truth):
    if truth is None:
        return float("nan")
    z = np.r_[(np.array(r.K) - truth["K"]) / r.K_std, (np.array(r.T) - truth["T"]) / r.T_std]
    return float(np.sqrt(np.mean(z**2)))


def synthetic_cases():
    one = dict(K=8.5867, T=0.1328)
    two = dict(K=[-0.2004, 0.2009], T=[0.0119, 0.0119])
    yield ("SISO open loop", *closed_loop_first_order(**one, delay=0.01, noise_std=0.5, N=6000, seed=1),
           dict(delay=0.01))
    yield ("SISO closed loop", *closed_loop_first_order(**one, delay=0.01, controller=([0.0, 0.05], [1.0]),
                                                        noise_std=0.5, N=6000, seed=2), dict(delay="estimate"))
    yield ("SISO 3 segments", *closed_loop_first_order(**one, delay=0.015, noise_std=0.5, N=2000,
                                                       n_experiments=3, seed=3), dict(delay="estimate"))
    yield ("SISO zero IC", *closed_loop_first_order(**one, delay=0.01, noise_std=0.5, N=6000, seed=4),
           dict(delay="estimate", options=PEMOptions(initial="zero")))
    yield ("MISO 2 inputs", *closed_loop_first_order(**two, noise_std=0.01, N=6000, seed=5), dict(delay=0.0))
    yield ("MISO 2 segments", *closed_loop_first_order(**two, delay=0.01, noise_std=0.01, N=3000,
                                                       n_experiments=2, seed=6), dict(delay="estimate"))


def log_cases():
    paths = sorted((ROOT / "data").glob("*.csv"))
    if not paths:
        return
    ds = sysid.read_logs(paths)
    kinds = ds.experiments()
    if "balance" in kinds:
        d = ds.select(inputs="u", outputs="theta_dot", experiment="balance").detrend("constant")
        yield "logs: motor", d, None, dict(delay="estimate")
    if "yaw" in kinds:
        d = ds.select(inputs=["theta1_dot", "theta2_dot"], outputs="psi_dot", experiment="yaw").detrend("constant")
        yield "logs: yaw psi", d, None, dict(delay=0.0)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="timed runs of the current implementation")
    ap.add_argument("--old-repeat", type=int, default=3, help="timed runs of the old implementation")
    ap.add_argument("--no-old", action="store_true", help="do not time the implementation before issue 10")
    args = ap.parse_args(argv)
    old = None if args.no_old else load_old()
    print(f"{'case':<18} {'N':>6} {'segs':>4} {'inputs':>6} {'grid':>4} {'new ms':>8} {'old ms':>9} "
          f"{'speed-up':>8} {'delay':>6} {'rms z':>6} {'old z':>6}")
    for name, d, truth, kw in [*synthetic_cases(), *log_cases()]:
        r = sysid.process_model(d, **kw)
        t_new = median_time(lambda: sysid.process_model(d, **kw), args.repeat)
        t_old, z_old = float("nan"), float("nan")
        if old is not None:
            try:
                r_old = old(d, **kw)
                t_old = median_time(lambda: old(d, **kw), args.old_repeat)
                z_old = rms_z(r_old, truth)
            except Exception as exc:  # the old code may not run against a changed engine
                print(f"(old implementation failed on {name}: {type(exc).__name__}: {exc})")
        N = sum(len(y) for y in d.outputs)
        print(f"{name:<18} {N:>6} {len(d.outputs):>4} {d.nu:>6} {len(r.delay_grid):>4} {1e3 * t_new:>8.1f} "
              f"{1e3 * t_old:>9.1f} {t_old / t_new:>8.1f} {1e3 * r.delay[0]:>6.1f} {rms_z(r, truth):>6.2f} "
              f"{z_old:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
