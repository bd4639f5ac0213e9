"""Benchmark: reading canonical logs with link faults. Prints a table (wall time, rows/s, memory).

Each size is read in a fresh Python process, so that its peak resident memory is its own:
``peak RSS`` is the process's maximum resident set, ``above imports`` the part of it above the
interpreter with numpy, scipy and pandas loaded (what reading the log itself takes), both also
as multiples of the file size.  The largest case is a 200 MB log (3.1 million rows); the target
is a peak under 3 times the file size.

Run: python bench/ingest.py [--quick]
"""

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, simulate

_CHILD = r"""
import json, resource, sys, time
import numpy, pandas, scipy.signal  # noqa: F401  (the interpreter as the reader runs in it)
from sysid import read_log
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
lg = read_log(sys.argv[1])
dt = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": dt, "rows": lg.report.rows, "kept": lg.report.kept,
                  "base_kb": base, "peak_kb": peak}))
"""


def write_log(path, reps):
    """``reps`` copies of a 60 s log with link faults, the counter running on across them."""
    base = simulate(ExperimentConfig(seconds=60, link=SAMPLE_FAULTS), seed=1)
    with open(path, "w") as fh:
        fh.write("\n".join(base.header_lines()) + "\n")
        for r in range(reps):
            out = []
            for ln in base.lines:
                f = ln.split(",", 1)
                try:
                    f[0] = str((int(f[0]) + r * 12000) % 65536)
                except ValueError:
                    pass  # a corrupt line stays as it is
                out.append(",".join(f))
            fh.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the 200 MB case")
    args = ap.parse_args()
    reps_all = (1, 10, 50) if args.quick else (1, 10, 50, 260)
    print(f"{'seconds':>8} {'rows':>9} {'file MB':>8} {'read s':>7} {'rows/s':>9} "
          f"{'peak RSS MB':>11} {'x file':>6} {'above imports MB':>16} {'x file':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for reps in reps_all:
            path = Path(tmp) / f"log{reps}.csv"
            write_log(path, reps)
            size = path.stat().st_size / 1e6
            res = json.loads(subprocess.run([sys.executable, "-c", _CHILD, str(path)], check=True,
                                            capture_output=True, text=True).stdout)
            peak = res["peak_kb"] / 1e3
            above = (res["peak_kb"] - res["base_kb"]) / 1e3
            print(f"{reps * 60:>8} {res['rows']:>9} {size:>8.1f} {res['seconds']:>7.2f} "
                  f"{res['rows'] / res['seconds']:>9.0f} {peak:>11.0f} {peak / size:>6.2f} {above:>16.0f} "
                  f"{above / size:>6.2f}")
            path.unlink()


if __name__ == "__main__":
    main()
