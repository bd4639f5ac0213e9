"""The main job under several OpenBLAS kernels: does every kernel give the same controller?

Runs ``identify data/*.csv`` in a subprocess per ``OPENBLAS_CORETYPE`` (set for that command
alone; the machine's own setting, if any, is the reference run) and compares what each wrote:

- the controller's frequency response from ``controller.json``'s ``state_space`` (every input to
  every output on a log grid up to Nyquist): largest difference relative to the largest gain;
- the tilt model's parameters (``models.json``): largest relative difference;
- which Riccati solver solved each loop (``conditioning``) and the exit status.

A kernel the CPU cannot run is reported by OpenBLAS falling back; the table shows the kernel
threadpoolctl saw.  Exits 1 when a run fails or a controller differs by more than 1e-6.

    python bench/kernels.py [--kernels Prescott Sandybridge Haswell Zen] [--logs data/*.csv] [--keep DIR]
                            [--tests tests/test_cascade.py ...]

``--tests`` also runs those test files under each kernel (pytest in a subprocess with the kernel
set for it alone): a test that asserts a design exists must pass on every kernel.

Issue 22: on an AMD EPYC with numpy 2.4.6 / OpenBLAS 0.3.31 the scipy Schur solver failed on
Haswell and Zen and solved on Prescott and Sandybridge; see the README ("Reproducible across machines").
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
KERNELS = ("Prescott", "Sandybridge", "Haswell", "Zen")
TOL = 1e-6


def _env(kernel):
    env = dict(os.environ)
    if kernel is not None:
        env["OPENBLAS_CORETYPE"] = kernel
    return env


def _architecture(kernel):
    code = ("import numpy, threadpoolctl; "
            "print(','.join(i.get('architecture') or '?' for i in threadpoolctl.threadpool_info() "
            "if i.get('internal_api') == 'openblas'))")
    r = subprocess.run([sys.executable, "-c", code], env=_env(kernel), capture_output=True, text=True, check=False)
    return r.stdout.strip() or "?"


def _response(ss, n=200):
    A, B, C, D = (np.atleast_2d(np.array(ss[k], float)) for k in "ABCD")
    dt = float(ss["dt"])
    w = np.geomspace(1e-3, np.pi / dt, n)
    eye = np.eye(A.shape[0])
    return np.array([C @ np.linalg.solve(np.exp(1j * wk * dt) * eye - A, B) + D for wk in w])


def _tilt_parameters(models):
    m = models["models"].get("tilt") or {}
    return np.concatenate([np.ravel(np.array(m.get(k, []), float)) for k in ("A", "B", "C")])


def run(kernel, logs, out):
    cmd = [sys.executable, "-c", "import sys; from sysid.cli import identify_main; sys.exit(identify_main(sys.argv[1:]))",
           *logs, "--out", str(out), "-q"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=_env(kernel), capture_output=True, text=True, check=False, cwd=ROOT)
    seconds = time.perf_counter() - t0
    row = {"kernel": kernel or "machine default", "arch": _architecture(kernel), "exit": r.returncode,
           "seconds": seconds, "stderr": r.stderr.strip().splitlines()[-1:] if r.stderr.strip() else []}
    ctl_path = Path(out) / "controller.json"
    if ctl_path.exists():
        ctl = json.loads(ctl_path.read_text())
        row["response"] = _response(ctl["state_space"])
        row["K_phidot"] = float(np.abs(np.array(ctl["K_phidot"], float)).max())
        cond = ctl.get("conditioning") or {}
        row["solvers"] = "/".join(f"{(cond.get(loop) or {}).get('lqr', {}).get('solver', '?')}"
                                  for loop in ("phidot_loop", "thetadot_loop"))
    models_path = Path(out) / "models.json"
    if models_path.exists():
        row["tilt"] = _tilt_parameters(json.loads(models_path.read_text()))
    return row


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--kernels", nargs="+", default=list(KERNELS))
    p.add_argument("--logs", nargs="+", default=sorted(glob.glob(str(ROOT / "data" / "*.csv"))))
    p.add_argument("--keep", help="keep the result folders here (default: a temporary folder)")
    p.add_argument("--tests", nargs="*", default=[], help="test files to run under each kernel too")
    a = p.parse_args(argv)
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="sysid-kernels-"))
    rows = [run(None, a.logs, base / "default")]
    rows += [run(k, a.logs, base / k) for k in a.kernels]
    ref = rows[0]
    bad = False
    print(f"{'OPENBLAS_CORETYPE':<18} {'kernel used':<12} {'exit':>4} {'s':>6} {'|K_phidot|':>12} "
          f"{'ctl resp rel diff':>18} {'tilt par rel diff':>18}  LQR solvers (phidot/thetadot)")
    for r in rows:
        d_ctl = d_par = float("nan")
        if "response" in r and "response" in ref:
            d_ctl = float(np.abs(r["response"] - ref["response"]).max() / np.abs(ref["response"]).max())
        if "tilt" in r and "tilt" in ref and r["tilt"].shape == ref["tilt"].shape:
            d_par = float(np.abs(r["tilt"] - ref["tilt"]).max() / np.abs(ref["tilt"]).max())
        ok = r["exit"] == 0 and "response" in r and (np.isnan(d_ctl) or d_ctl <= TOL)
        bad |= not ok
        k = f"{r['K_phidot']:.6f}" if "K_phidot" in r else "-"
        print(f"{r['kernel']:<18} {r['arch']:<12} {r['exit']:>4} {r['seconds']:>6.1f} {k:>12} {d_ctl:>18.2e} "
              f"{d_par:>18.2e}  {r.get('solvers', '-')}" + ("" if ok else f"   FAILED {' '.join(r['stderr'])}"))
    if a.tests:
        print(f"\n{'OPENBLAS_CORETYPE':<18} {'exit':>4} {'s':>6}  pytest's summary line")
        for k in [None, *a.kernels]:
            t0 = time.perf_counter()
            r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *a.tests],
                               env=_env(k), capture_output=True, text=True, check=False, cwd=ROOT)
            last = (r.stdout.strip().splitlines() or ["(no output)"])[-1]
            bad |= r.returncode != 0
            print(f"{k or 'machine default':<18} {r.returncode:>4} {time.perf_counter() - t0:>6.0f}  {last}")
    print(f"\nreference: the machine's own OpenBLAS setting; pass: every run designs and its controller's "
          f"frequency response is within {TOL:g} (relative) of the reference. Result folders: {base}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
