"""Benchmark: reading canonical logs with link faults. Prints a table (wall time, rows/s, peak memory).

Run: python bench/ingest.py
"""

import tempfile
import time
import tracemalloc
from pathlib import Path

from sysid import ReadOptions, read_log
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, simulate


def main():
    print(f"{'seconds':>8} {'rows':>9} {'read s':>8} {'rows/s':>10} {'peak MB':>8}")
    with tempfile.TemporaryDirectory() as tmp:
        base = simulate(ExperimentConfig(seconds=60, link=SAMPLE_FAULTS), seed=1)
        for reps in (1, 10, 50):
            path = Path(tmp) / f"log{reps}.csv"
            head = base.header_lines()
            lines = base.lines
            # repeat the 60 s log with a continuing counter: reps * 60 s of data
            body = []
            for r in range(reps):
                for ln in lines:
                    f = ln.split(",", 1)
                    try:
                        f[0] = str((int(f[0]) + r * 12000) % 65536)
                    except ValueError:
                        pass
                    body.append(",".join(f))
            path.write_text("\n".join(head + body) + "\n")
            t0 = time.perf_counter()
            lg = read_log(path, options=ReadOptions())
            dt = time.perf_counter() - t0
            tracemalloc.start()  # a second run for memory: tracing slows Python down
            read_log(path, options=ReadOptions())
            peak = tracemalloc.get_traced_memory()[1] / 1e6
            tracemalloc.stop()
            rows = lg.report.rows
            print(f"{reps * 60:>8} {rows:>9} {dt:>8.2f} {rows / dt:>10.0f} {peak:>8.1f}")


if __name__ == "__main__":
    main()
