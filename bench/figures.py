"""What the figures of ``identify data/*.csv`` cost: per figure, the time to build it and to render
it to PNG, and the PNG's size.

The job runs as the CLI runs it (``sysid.cli.main(["identify", ...])``, ``--jobs 1``, in this
process), with the plotting functions and ``figure_png`` timed where the CLI calls them: the first
pass is the CLI's own (cold caches: the first figure pays for matplotlib's font and mathtext set-up).
With ``--repeat N`` the figures are built and rendered N - 1 more times from the same inputs
(``sysid.cli._figures`` called again as the job called it) and each figure's best time is kept.

Times are CPU seconds of this process (``time.process_time``): other work on the machine slows
the wall clock, not them.  Build: the plotting call that made the figure (for a model's figures,
its share of :func:`sysid.report.model_figures.model_figures`, the residuals and sampled models
included).  Render: :func:`sysid.io.output.figure_png` (``savefig`` and PNG encoding).

Run:  python bench/figures.py [--repeat 3] [--save DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# (module, function): the calls that each return one figure (or, for plot_time_responses'
# plot_response, one per call); patched on their module, where their caller looks them up
_BUILDERS = (("sysid.report.model_figures", "plot_residuals"), ("sysid.report.model_figures", "plot_bode"),
             ("sysid.report.model_figures", "plot_pzmap"), ("sysid.cli", "plot_uncertainty"),
             ("sysid.analysis.figures", "plot_singular_values"), ("sysid.analysis.figures", "plot_sensitivity"),
             ("sysid.analysis.figures", "plot_margins"), ("sysid.analysis.figures", "plot_mu"),
             ("sysid.analysis.time", "plot_response"))


class Timings:
    """Build and render CPU seconds per figure object, and the PNG sizes, of one pass."""

    def __init__(self):
        self.build, self.render, self.size, self.names, self.png = {}, {}, {}, {}, {}
        self.t = time.process_time()

    def mark(self):
        self.t = time.process_time()

    def built(self, fig):
        now = time.process_time()
        self.build[id(fig)] = now - self.t  # since the previous figure: the caller's work for it included
        self.t = now

    def name(self, made):
        for name, fig in made.items():
            self.names[id(fig)] = name

    def pngs(self):
        """name -> PNG bytes."""
        return {self.names[k]: png for k, png in self.png.items()}

    def rows(self):
        """name -> (build s, render s, PNG bytes)."""
        return {self.names[k]: (self.build.get(k, float("nan")), self.render[k], self.size[k]) for k in self.render}


def _patched(timings):
    """Context: the builders and the renderer timed into ``timings[0]`` (a list, to swap passes)."""
    import sysid.cli as cli
    from sysid.io import output

    stack = contextlib.ExitStack()
    for mod_name, fn_name in _BUILDERS:
        mod = importlib.import_module(mod_name)
        real = getattr(mod, fn_name, None)
        if real is None:
            continue

        def timed(*a, _real=real, **k):
            fig = _real(*a, **k)
            timings[0].built(fig)
            return fig

        stack.enter_context(_setattr(mod, fn_name, timed))

    def figure_png(fig, **kw):
        t = time.process_time()
        png = output.figure_png(fig, **kw)
        timings[0].render[id(fig)] = time.process_time() - t
        timings[0].size[id(fig)] = len(png)
        timings[0].png[id(fig)] = png
        return png

    real_figures = cli._figures
    calls = []

    def figures(args, **kw):
        calls.append((args, kw))
        timings[0].mark()
        made = real_figures(args, **kw)
        timings[0].name(made)
        return made

    stack.enter_context(_setattr(cli, "figure_png", figure_png))
    stack.enter_context(_setattr(cli, "_figures", figures))
    return stack, calls, real_figures, figure_png


@contextlib.contextmanager
def _setattr(obj, name, value):
    old = getattr(obj, name)
    setattr(obj, name, value)
    try:
        yield
    finally:
        setattr(obj, name, old)


def measure(repeat, save=None):
    """Per figure name: the first (CLI) pass's and the best pass's (build, render, size); the
    first pass's PNGs written under ``save`` (a folder) when given."""
    import sysid.cli as cli

    logs = sorted(str(p) for p in (ROOT / "data").glob("*.csv"))
    holder = [Timings()]
    stack, calls, real_figures, render = _patched(holder)
    with stack, tempfile.TemporaryDirectory() as d, contextlib.redirect_stdout(io.StringIO()):
        code = cli.main(["identify", *logs, "--out", str(Path(d) / "out"), "--jobs", "1", "--quiet"])
        if code != 0:
            raise SystemExit(f"identify failed (exit {code})")
        passes = [holder[0].rows()]
        if save is not None:
            for name, png in holder[0].pngs().items():
                (Path(save) / Path(name).name).parent.mkdir(parents=True, exist_ok=True)
                (Path(save) / Path(name).name).write_bytes(png)
        for _ in range(repeat - 1):
            holder[0] = Timings()
            for args, kw in list(calls):
                holder[0].mark()
                made = real_figures(args, **kw)
                holder[0].name(made)
                for fig in made.values():
                    render(fig)
            passes.append(holder[0].rows())
    best = {n: tuple(min(p[n][i] for p in passes) for i in range(2)) + (passes[0][n][2],) for n in passes[0]}
    return passes[0], best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="passes; the best time per figure is kept (default 1)")
    ap.add_argument("--save", metavar="DIR", help="write the first pass's PNGs into DIR (to look at them)")
    args = ap.parse_args(argv)
    first, best = measure(max(1, args.repeat), args.save)
    shown = best if args.repeat > 1 else first
    what = f"best of {args.repeat} passes" if args.repeat > 1 else "one pass, as the CLI"
    print(f"figures of identify data/*.csv: CPU s per figure ({what}), PNG kB")
    print(f"{'figure':<44}{'build s':>9}{'render s':>10}{'PNG kB':>9}")
    for name, (b, r, size) in shown.items():
        print(f"{Path(name).stem:<44}{b:9.3f}{r:10.3f}{size / 1024:9.1f}")
    tot = [sum(v[i] for v in shown.values()) for i in range(3)]
    print(f"{f'total ({len(shown)} figures)':<44}{tot[0]:9.2f}{tot[1]:10.2f}{tot[2] / 1024:9.1f}")
    if args.repeat > 1:
        cold = [sum(v[i] for v in first.values()) for i in range(2)]
        print(f"{'first pass (the CLI, cold caches)':<44}{cold[0]:9.2f}{cold[1]:10.2f}")


if __name__ == "__main__":
    main()
