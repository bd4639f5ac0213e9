"""Where the main job's time and memory go: ``identify data/*.csv`` stage by stage.

Two measurements:

1. The whole process, as a user runs it: ``python -m sysid identify data/*.csv --out TMP`` in a
   fresh interpreter (imports, figures and report included), wall time and peak RSS of the
   process and its worker processes, best and median of ``--repeat`` runs, for each ``--jobs``.
2. In this process, the same command through ``sysid.cli.main`` with a progress callback that
   records when each stage (ingest, identification, figures, uncertainty, design, analysis,
   rendering, report, writing) starts and ends (wall time, and this process' CPU time: what the
   stage costs here whatever else the machine runs), and a thread that samples this process's resident
   memory every 50 ms (at 10 ms the sampling itself cost a second of CPU): the time and the peak RSS per stage.  A stage that runs more than once
   (the figures, made part by part) is summed.

Run:  python bench/identify.py [--jobs 1 2] [--repeat 3]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _rss_mb():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def whole_process(logs, jobs, repeat):
    """Wall seconds of each run, and the peak RSS (MB) of the process and of its largest worker."""
    walls, peaks, workers = [], [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
                    f"r = subprocess.run([sys.executable, '-m', 'sysid', 'identify', *{logs!r}, '--out', "
                    f"{str(Path(d) / 'out')!r}, '--jobs', '{jobs}', '--quiet']); "
                    "w = time.perf_counter() - t; c = resource.getrusage(resource.RUSAGE_CHILDREN); "
                    "print(r.returncode, w, c.ru_maxrss)")
            # the child's children (the workers) are not ours: a wrapper reports the identify
            # process's own peak (ru_maxrss of RUSAGE_CHILDREN: the largest child, itself included)
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
            rc, wall, maxrss = out.stdout.split()
            if rc != "0":
                raise SystemExit(f"identify failed (exit {rc})")
            walls.append(float(wall))
            peaks.append(int(maxrss) / 1024)
    return walls, peaks


class Recorder:
    """Progress callback: the first and last event time of each stage, and the peak RSS sampled
    while it runs."""

    def __init__(self):
        self.spans, self.peaks, self.current = {}, {}, None
        self.t0 = time.perf_counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()

    def _sample(self):
        while not self._stop.wait(0.05):
            if self.current is not None:
                self.peaks[self.current] = max(self.peaks.get(self.current, 0.0), _rss_mb())

    def __call__(self, event):
        now, cpu = time.perf_counter(), time.process_time()
        if event.done == 0:  # a stage (or another part of it) starts
            self.current = event.stage
            self.spans.setdefault(event.stage, []).append([now, now, cpu, cpu])
        else:
            self.spans[event.stage][-1][1] = now
            self.spans[event.stage][-1][3] = cpu

    def close(self):
        self._stop.set()
        self._thread.join()

    def table(self):
        return [(stage, sum(b - a for a, b, _, _ in parts), sum(d - c for _, _, c, d in parts),
                 self.peaks.get(stage, float("nan"))) for stage, parts in self.spans.items()]


def per_stage(logs, jobs):
    import sysid.cli as cli

    rec = Recorder()
    real = cli.renderer
    cli.renderer = lambda mode, **kw: rec
    try:
        with tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
            t = time.perf_counter()
            code = cli.main(["identify", *logs, "--out", str(Path(d) / "out"), "--jobs", str(jobs)])
            total = time.perf_counter() - t
    finally:
        cli.renderer = real
        rec.close()
    if code != 0:
        raise SystemExit(f"identify failed (exit {code})")
    return rec.table(), total


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    logs = sorted(str(p) for p in (ROOT / "data").glob("*.csv"))
    print(f"whole process: python -m sysid identify data/*.csv ({len(logs)} logs), {args.repeat} runs each")
    print(f"{'jobs':>4}  {'best s':>7}  {'median s':>8}  {'peak RSS MB':>11}")
    for jobs in args.jobs:
        walls, peaks = whole_process(logs, jobs, args.repeat)
        print(f"{jobs:>4}  {min(walls):7.2f}  {statistics.median(walls):8.2f}  {max(peaks):11.0f}")
    for jobs in args.jobs:
        rows, total = per_stage(logs, jobs)
        print(f"\nper stage, in this process (imports done), --jobs {jobs}: {total:.2f} s in all")
        print(f"{'stage':<16}{'s':>7}{'CPU s':>7}{'peak RSS MB':>13}")
        for stage, seconds, cpu, peak in rows:
            print(f"{stage:<16}{seconds:7.2f}{cpu:7.2f}{peak:13.0f}")
    print(f"\nthis process's peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
