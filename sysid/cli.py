"""Command-line interface: argument parsing and exit codes only.

Exit codes: 0 success, 1 failure of the computation itself (``fleet``: also a robot that failed
or got no controller), 2 bad input (a one-line message naming the file and line or column, or the
configuration key; nothing written), 130 interrupted.

Every sub-command takes ``--config FILE`` (a TOML file of its options, :mod:`sysid.config`; the
command line overrides it) and ``--quiet`` (nothing on stdout, no progress: only errors, on
stderr).  The commands that read logs take ``--jobs N`` / ``--scheduler ADDRESS`` (the per-log
work in local processes or on a Dask cluster, :mod:`sysid.parallel`) and ``--progress`` (the
stages on stderr, :mod:`sysid.cli_progress`).
"""

from __future__ import annotations

import argparse
import contextlib
import inspect
import json
import os
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from . import __version__
from . import config as _config
from .analysis import (analysis_document, analysis_loop, family_robustness, frequency_analysis, robust_stability,
                       time_responses)
from .analysis.time import plot_time_responses
from .cli_progress import MODES as PROGRESS_MODES
from .cli_progress import renderer
from .design import PRESETS, CascadeOptions, design_cascade
from .design.options import YAW_STRUCTURES
from .sim.robot import get_robot
from .synthesis import ALLOWANCE_FORMS, PerformanceRule, SynthesizedController, plot_windup, windup_demonstration
from .synthesis import METHODS as SYNTHESIS_METHODS
from .synthesis.plant import TRACKING
from .errors import InputError, NumericalError
from .export.command import add_export_parser
from .estimate.spec import FOCUS, INITIAL, OFFSETS
from .identify import DETREND, IdentifyOptions, identify, validate_models
from .io import ReadOptions, read_logs
from .io.logs import FILL_METHODS
from .io.models_json import MAX_DELAY_SAMPLES, load_models_from_identification, read_models_document
from .models.checks import design_blockers
from .io.jsondoc import read_json
from .io.weights_json import load_weights
from .io.output import MARKER, check_out_dir, figure_png, to_jsonable, write_results
from .parallel import AUTO_JOBS_MAX, CONNECT_TIMEOUT, IDENTIFY_PRELOAD, DaskMap, ProcessMap, auto_jobs, take_prestarted
from .progress import Stage
from .report import render, render_report
from .report.model_figures import FIGURE_KINDS, model_figure_task
from .synthesis import synthesize
from .report.html import ANTI_WINDUP_FIGURE, DOCUMENTS, report_from_folder
from .signals import EXPERIMENTS
from .sim import ROBOTS, SAMPLE_FAULTS, ExperimentConfig, simulate
from .sim.experiment import MAX_SECONDS, MAX_SEED
from .sim.excitation import KINDS as EXCITATIONS
from .sim.link import NO_FAULTS
from .uncertainty import DOMAINS as WEIGHT_DOMAINS
from .uncertainty import KINDS as WEIGHT_KINDS
from .weights import UncertaintyOptions, model_weights

__all__ = ["main", "identify_main"]

# the files the running command has moved into place (what an interruption leaves behind)
_WRITTEN = []
_INTERRUPT_REPORTED = False  # the command's Ctrl-C line is out (the console scripts add none)


class _Parser(argparse.ArgumentParser):
    """argparse with a usage error on one line (exit 2), as every other bad input.  ``sysid``'s
    parser has ``commands``: the sub-commands' parsers by name."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


_PATH = _config.path  # the type of path options: in a --config file they are relative to its folder


def _add_common_args(p):
    """--config and --quiet: every sub-command."""
    p.add_argument("--config", metavar="FILE",
                   help="TOML file of this command's options (keys: the long options without '--'; paths "
                        "relative to its folder); the command line overrides it")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="print nothing but errors (no summary, no progress); the results are written as usual")


def _jobs(text):
    """argparse type of --jobs: ``auto`` or a whole number of processes, 1 to 256."""
    if text == "auto":
        return text
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected 'auto' or a whole number of processes, got {text!r}") from None
    if not 1 <= n <= 256:
        raise argparse.ArgumentTypeError(f"expected a number of processes from 1 to 256, got {text!r}")
    return n


def _add_work_args(p, what):
    """--jobs, --scheduler, --scheduler-timeout and --progress: the commands with per-log work."""
    p.add_argument("--jobs", type=_jobs, default="auto", metavar="N",
                   help=f"{what} in N local processes (1: in this one; default auto: one per CPU, at most "
                        f"{AUTO_JOBS_MAX}, here {auto_jobs()}); the results are the same")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help=f"{what} on the Dask cluster of this scheduler (tcp://HOST:PORT; needs pip install "
                        "sysid[dask], and the workers must see the logs at the same paths)")
    p.add_argument("--scheduler-timeout", type=_number(low=0.0, high=600.0, low_open=True), default=CONNECT_TIMEOUT,
                   metavar="SECONDS",
                   help=f"how long to wait for the scheduler to answer (default {CONNECT_TIMEOUT:g})")
    p.add_argument("--progress", dest="progress_mode", choices=PROGRESS_MODES, default="auto",
                   help="the stages' progress on stderr: auto (default) a bar when stderr is a terminal and "
                        "nothing otherwise; bar; lines (a plain line per finished item, for CI logs); none")


def _work_map(args, *preload):
    """The map of --jobs / --scheduler for the per-log work (a context manager; None: serial).  An
    unreachable scheduler is bad input, reported before any work.  A map the console script
    started before its imports (:func:`sysid.parallel.prestart`) is taken if it fits, else closed."""
    jobs, scheduler = getattr(args, "jobs", 1), getattr(args, "scheduler", None)
    if scheduler is not None and jobs not in (1, "auto"):
        raise InputError(f"--jobs {jobs} and --scheduler exclude each other (the cluster's workers do the work); "
                         "give one of them")
    jobs = auto_jobs() if jobs == "auto" else jobs
    prestarted = take_prestarted(jobs if scheduler is None else 0, preload)
    if scheduler is not None:
        try:
            return DaskMap(scheduler, timeout=args.scheduler_timeout)
        except InputError as exc:
            raise InputError(f"--scheduler {scheduler}: {exc}") from None
    if jobs > 1:
        return prestarted or ProcessMap(jobs, preload=preload)
    return contextlib.nullcontext()


def _add_ingest_args(p, *, ts_of_models=False):
    """The logs and the reader's options (``ts_of_models``: --Ts defaults to the models', validate)."""
    d = ReadOptions()
    p.add_argument("logs", nargs="*", type=_PATH, metavar="LOGS",
                   help="log files (canonical CSV, or foreign with --schema); required, here or as logs = [...] "
                        "in the --config file")
    p.add_argument("--schema", type=_PATH, metavar="FILE",
                   help="TOML schema mapping a foreign log onto the canonical signals")
    if ts_of_models:
        p.add_argument("--Ts", type=_TS, default=None,
                       help="sampling interval the logs are read at, seconds (default and only value: the models' Ts)")
    else:
        p.add_argument("--Ts", type=_TS, default=d.Ts, help=f"target sampling interval in seconds (default {d.Ts:g})")
    p.add_argument("--min-segment", type=_SECONDS, default=d.min_segment_s, metavar="SECONDS",
                   help=f"segments shorter than this are reported and not used (default {d.min_segment_s})")
    p.add_argument("--fill-gaps", choices=FILL_METHODS, default=d.fill_gaps,
                   help=f"fill short gaps by linear interpolation (default: {d.fill_gaps}, never interpolate)")
    p.add_argument("--max-fill", type=_whole(low=1, high=MAX_FILL), default=d.max_fill, metavar="N",
                   help=f"largest gap, in missing samples, that --fill-gaps linear fills (default {d.max_fill})")
    p.add_argument("--allow-mixed", action="store_true",
                   help="pool logs of different robots ('# robot:'), sampling intervals or units in one run (by "
                        "default they are refused, naming the files)")


def _ingest(args):
    options = ReadOptions(Ts=args.Ts, min_segment_s=args.min_segment, fill_gaps=args.fill_gaps,
                          max_fill=args.max_fill, allow_mixed=args.allow_mixed)
    return read_logs(args.logs, schema=args.schema, options=options, map=getattr(args, "work_map", None),
                     progress=getattr(args, "on_progress", None))


def _stuck_counter(report):
    """True when every row of a log that is neither corrupt nor outside the window has the same
    packet counter: one packet kept, every other row a duplicate or conflicting copy of it."""
    valid = report.rows - report.corrupt - report.outside_window
    return report.kept == 1 and valid > 1 and report.duplicates + report.conflicts == valid - 1


def _usable(dataset, args, *, job="identify"):
    """Refuse logs that cannot be used (exit 2, in the user's terms): a log whose packet counter
    is stuck, or logs of which no segment reaches --min-segment."""
    for lg in dataset.logs:
        r = lg.report
        if _stuck_counter(r):
            raise InputError(f"{lg.path}: the packet counter (seq) is stuck: all {r.rows - r.corrupt - r.outside_window} "
                             f"rows have the same seq, so only one packet is kept ({r.duplicates + r.conflicts} "
                             f"dropped as copies of it): nothing to {job}")
    if not any(s.used for lg in dataset.logs for s in lg.segments):
        kinds = list(dict.fromkeys(lg.experiment for lg in dataset.logs))
        what = f"{' and '.join(kinds)} log{'s' if len(dataset.logs) > 1 else ''} too short"
        longest = max((s.output_length * dataset.Ts for lg in dataset.logs for s in lg.report.segments), default=0.0)
        raise InputError(f"{what}: no segment of {', '.join(str(lg.path) for lg in dataset.logs)} is at least "
                         f"--min-segment {args.min_segment:g} s long (the longest has {longest:.3g} s): "
                         f"nothing to {job}")
    return dataset


def _stamp(out_dir, names):
    """What identifies the files ``names`` (and the result marker) in ``out_dir`` now."""
    stamps = []
    for name in (MARKER, *names):
        try:
            st = os.stat(Path(out_dir) / name)
        except OSError:
            stamps.append(None)
        else:
            stamps.append((st.st_ino, st.st_mtime_ns, st.st_size))
    return stamps


def _write(out_dir, files, out, *, mode="replace", progress=None, listed=None):
    """write_results (stage "writing" for ``progress``), printing the written files on ``out``
    (unless None; ``listed``: these lines instead), and recording them for an interruption's
    message."""
    before = _stamp(out_dir, files)
    step = Stage(progress, "writing", 1)
    try:
        paths = write_results(out_dir, files, mode=mode)
    except KeyboardInterrupt:
        # write_results defers Ctrl-C while it moves the files into place: arriving then, it
        # surfaces once they are there
        if _stamp(out_dir, files) != before:
            _WRITTEN.extend(Path(out_dir) / name for name in files)
        raise
    step(str(out_dir))
    _WRITTEN.extend(paths)
    for line in (listed if listed is not None else [f"wrote {path}" for path in paths]) if out is not None else ():
        print(line, file=out)
    return paths


def _interrupt_came():
    """Whether the console scripts' handler saw a Ctrl-C (sysid._entry), whatever became of its
    KeyboardInterrupt: an extension module interrupted while it is imported raises ImportError."""
    entry = sys.modules.get("sysid._entry")
    return entry is not None and entry.interrupted()


def _report_interrupted():
    global _INTERRUPT_REPORTED
    print(_interrupted_message(), file=sys.stderr)
    _INTERRUPT_REPORTED = True
    return 130


def _interrupted_message():
    """The one line of a Ctrl-C: whether the command had written anything yet."""
    if not _WRITTEN:
        return "interrupted: nothing written"
    folders = list(dict.fromkeys(str(p.parent) for p in _WRITTEN))
    return f"interrupted: {len(_WRITTEN)} file(s) had already been written (to {', '.join(folders)})"


def _models_file(path):
    """Refuse a models.json argument that is not a readable file, before any work (exit 2)."""
    p = Path(path)
    expected = "expected a models.json written by identify"
    if p.is_dir():
        hint = f"; did you mean {p / 'models.json'}?" if (p / "models.json").is_file() else ""
        raise InputError(f"{p}: is a folder, {expected}{hint}")
    if not p.exists():
        raise InputError(f"{p}: no such file ({expected})")
    if not p.is_file():  # a pipe or a FIFO: the file is read by more than one command (design, analyze)
        raise InputError(f"{p}: is not a regular file (a pipe, FIFO or device); {expected}")
    try:
        with open(p, "rb"):
            pass
    except OSError as exc:
        raise InputError(f"{p}: cannot be read ({exc.strerror}; {expected})") from None
    return p


def _load_models(path):
    """The models and signal levels of a models.json, every value checked as it is read
    (:func:`sysid.io.models_json.read_models_document`); anything else is bad input (exit 2)."""
    p = _models_file(path)
    models, levels, _ = read_models_document(p)
    return models, levels


def _cmd_inspect(args, out):
    if args.out:
        check_out_dir(args.out)
    with _work_map(args, "sysid.io.logs") as args.work_map:
        dataset = _ingest(args)
    print(dataset.report.summary(), file=out)
    if args.out:
        _write(args.out, {"ingest.json": dataset.report.to_dict()}, out)
    return 0


def _number(*, low, high, low_open=False, high_open=False):
    """argparse type: a finite number in [low, high] (``low`` excluded with ``low_open``, ``high``
    with ``high_open``)."""
    def convert(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        ok = np.isfinite(v) and (v > low if low_open else v >= low) and (v < high if high_open else v <= high)
        if not ok:
            raise argparse.ArgumentTypeError(f"expected a finite number {'>' if low_open else '>='} {low:g} and "
                                             f"{'<' if high_open else '<='} {high:g}, got {text!r}")
        return v
    return convert


_SECONDS = _number(low=0.0, high=1e6)
_POSITIVE = _number(low=0.0, high=1e12, low_open=True)
_TS = _number(low=1e-6, high=10.0)  # 1 MHz to 0.1 Hz: what a robot's DSP streams
_GAIN_ALLOWANCE = _number(low=0.0, high=1.0, high_open=True)  # a relative gain spread, below 1


def _whole(*, low, high):
    """argparse type: a whole number in [low, high]."""
    def convert(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"expected a whole number from {low} to {high}, got {text!r}")
        return v
    return convert


MAX_ORDER = 30  # of a polynomial of --armax / --bj (the defaults are at most 7; the fits' cost grows as its cube)
MAX_ITER = 10_000  # --max-iter (the default is 50)
MAX_FILL = 1_000  # --max-fill, samples (the default is 2)
_ORDER = _whole(low=0, high=MAX_ORDER)


MAX_DELAY = 1.0  # seconds of a delay option: an actuation delay of a balancing robot (and at most
# MAX_DELAY_SAMPLES samples at --Ts, as a models.json holds: see _identify_options)


def _delay(text):
    """argparse type of a delay option: seconds from 0 to MAX_DELAY, or 'estimate'."""
    if text == "estimate":
        return text
    expected = f"expected seconds from 0 to {MAX_DELAY:g} or 'estimate', got {text!r}"
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(expected) from None
    if not 0 <= v <= MAX_DELAY:  # (NaN and inf too: each sample of delay is a coefficient of the model)
        raise argparse.ArgumentTypeError(expected)
    return v


def _check_min_segment(args):
    """A --min-segment shorter than the samples the model orders need per segment is bad input: such a
    segment would be read as used and then left out of every fit (the fits need more samples than the
    longest lag of their regressors)."""
    na, nb, nc, nk = args.armax
    tilt = max(na, nb + nk - 1 + (1 if args.tilt_zero_at_one else 0), nc, 1)  # the known zero adds a lag
    bnb, bnc, bnd, bnf, bnk = args.bj
    wheel = max(bnb + bnk - 1, bnc, bnd, bnf, 1)
    need = max(tilt, wheel) + 1
    if args.min_segment < need * args.Ts * (1 - 1e-9):
        raise InputError(f"--min-segment {args.min_segment:g} is shorter than the {need} samples ({need * args.Ts:g} s "
                         f"at --Ts {args.Ts:g}) the model orders need per segment (--armax {na} {nb} {nc} {nk}, --bj "
                         f"{bnb} {bnc} {bnd} {bnf} {bnk}): such a segment would be read and then left out of every "
                         f"fit; give --min-segment {need * args.Ts:g} or more")


def _check_identify_options(args):
    """The identification options that are sizes, checked before any work (also by _identify_options)."""
    _check_min_segment(args)
    for option, delay in (("--yaw-delay", args.yaw_delay), ("--motor-delay", args.motor_delay)):
        if delay != "estimate" and delay > MAX_DELAY_SAMPLES * args.Ts * (1 + 1e-9):
            raise InputError(f"{option} {delay:g} is more than {MAX_DELAY_SAMPLES} samples at --Ts {args.Ts:g} "
                             f"(at most {MAX_DELAY_SAMPLES * args.Ts:g} s: each sample of delay is a coefficient of "
                             "the model and a state of the design)")


def _identify_options(args):
    d = IdentifyOptions()
    display = None
    if args.verbose:
        bar = getattr(args, "on_progress", None)

        def display(msg):
            if bar is not None:
                bar.close()  # a progress bar drawn in place ends before the search's lines
            print(f"  {msg}", file=sys.stderr)
    _check_identify_options(args)
    pem = replace(d.pem, max_iter=args.max_iter, tol=args.tol, initial=args.initial, focus=args.focus,
                  offsets=args.offsets, display=display)
    return replace(d, armax=tuple(args.armax), bj=tuple(args.bj), yaw_delay=args.yaw_delay,
                   tilt_zero_at_one=args.tilt_zero_at_one, motor_delay=args.motor_delay, detrend=args.detrend,
                   pem=pem)


def _uncertainty_options(args):
    return replace(UncertaintyOptions(), order=args.weight_order, domain=args.weight_domain, kind=args.uncertainty,
                   confidence=args.confidence)


_TIME_FIGURES = "figures/time responses"  # the time-response figures, made by one call


def _figures(args, analysis):
    """The analysis figures of ``analysis`` (see :func:`_analysis_into`; stage "figures"):
    name -> Figure.  (Their objects do not pickle: they are drawn here, and rendered by the work
    map.)"""
    from .analysis import figures  # the analysis figures (each imports matplotlib.pyplot itself)

    fa, rs, ta, aw = analysis
    todo = [(f"figures/analysis_{name}.png", plot, (fa,))
            for name, plot in (("singular_values", figures.plot_singular_values),
                               ("sensitivity", figures.plot_sensitivity), ("margins", figures.plot_margins))]
    if rs is not None:
        todo.append(("figures/analysis_mu.png", figures.plot_mu, (rs,)))
    todo.append((_TIME_FIGURES, plot_time_responses, (ta,)))
    if aw is not None:
        todo.append((ANTI_WINDUP_FIGURE, plot_windup, (aw,)))
    _select_backend()
    step = Stage(getattr(args, "on_progress", None), "figures", len(todo))
    made = {}
    for name, plot, plot_args in todo:
        fig = plot(*plot_args)
        if name == _TIME_FIGURES:  # one figure per time response
            made.update({f"figures/time_{key}.png": f for key, f in fig.items()})
        else:
            made[name] = fig
        step(Path(name).stem)
    return made


def _model_figure_tasks(args, ident, dataset):
    """The models' residual, Bode and pole-zero figures as work units (stage "figures": queued
    here, drawn and rendered by the work map, :mod:`sysid.report.render`)."""
    step = Stage(getattr(args, "on_progress", None), "figures", 1)
    tasks = [model_figure_task(f, dataset, ident.options.detrend) for f in ident.fitted]
    step("models")
    return render.model_pngs, tasks, len(FIGURE_KINDS) * len(tasks)


def _uncertainty_figure_tasks(args, weights):
    """The uncertainty plots ``figures/uncertainty_<key>.png`` as work units (as
    :func:`_model_figure_tasks`)."""
    step = Stage(getattr(args, "on_progress", None), "figures", len(weights))
    tasks = []
    for key, w in weights.items():
        tasks.append((f"figures/uncertainty_{key}.png", w, f"{key}: {w.kind} uncertainty"))
        step(f"uncertainty_{key}")
    return render.uncertainty_pngs, tasks, len(tasks)


class _Rendering:
    """The figures' PNG rendering, started part by part as the job makes them: with the work map
    of --jobs the workers render a part (the models' and the weights' figures: draw it too) while
    this process goes on with the next stage (and, once it waits, renders what no worker has
    started); serially each part is rendered when collected.  The bytes are the same either way."""

    def __init__(self, args):
        self.render = getattr(args, "work_map", None) or map
        self.progress = getattr(args, "on_progress", None)
        self.parts = []  # (number of figures, iterator of {name: PNG bytes})

    def add(self, figures):
        """Figures drawn here (name -> Figure)."""
        if figures:
            names = list(figures)
            pngs = self.render(figure_png, list(figures.values()))
            self.parts.append((len(names), ({n: png} for n, png in zip(names, pngs))))

    def add_units(self, unit, tasks, n_figures):
        """Figures drawn where they are rendered: ``unit(task)`` -> {name: PNG bytes} (a work unit
        of :mod:`sysid.report.render`), ``n_figures`` in all."""
        if tasks:
            self.parts.append((n_figures, self.render(unit, tasks)))

    def collect(self):
        """name -> PNG bytes of every figure added."""
        step = Stage(self.progress, "rendering", sum(n for n, _ in self.parts))
        out = {}
        for _, pngs in self.parts:
            for part in pngs:
                for name, png in part.items():
                    out[name] = png
                    step(Path(name).stem)
        return out


def _cmd_identify(args, out):
    check_out_dir(args.out)
    _check_design_options(args)
    _check_identify_options(args)  # before the logs are read
    notes = []
    with _work_map(args, *IDENTIFY_PRELOAD) as args.work_map:
        files = _identify_files(args, out, notes=notes)
    _write(args.out, files, out, progress=getattr(args, "on_progress", None))
    return _stage_failures(notes, "identify")


def _stage_failures(notes, command):
    """Exit status of a command whose stages asked for did not all run: one line on stderr per stage
    that failed (its note, ``"stage: why"``), and 1; 0 when every stage ran.  The documents of the
    stages that ran are written before (the report says which stage failed and why)."""
    for note in notes:
        stage, _, why = note.partition(": ")
        if why.startswith("skipped (") and why.endswith(")"):
            why = why[len("skipped ("):-1] + "; --no-design identifies without designing"
        print(f"{command}: {stage} failed: {why}", file=sys.stderr)
    return 1 if notes else 0


def _identify_files(args, out, *, notes=None):
    """The job of identify (ingest, identification, uncertainty weights, design, analysis, figures)
    on the parsed options ``args``, printing its summaries on ``out``: the result files, name ->
    content (as :func:`sysid.io.output.write_results` takes them).  The design's and the analysis'
    notes (why there is none) are appended to ``notes`` (a list) too."""
    notes = [] if notes is None else notes  # the report says why a stage did not run
    dataset = _ingest(args)
    print(dataset.report.summary(), file=out)
    _usable(dataset, args)
    progress = getattr(args, "on_progress", None)
    ident = identify(dataset, options=_identify_options(args), progress=progress, map=getattr(args, "work_map", None))
    print("", file=out)
    print(ident.summary(), file=out)
    doc = ident.to_dict()
    files = {"ingest.json": dataset.report.to_dict(), "models.json": doc, "models.mat": doc}
    rendering = _Rendering(args)
    if ident.fitted:
        rendering.add_units(*_model_figure_tasks(args, ident, dataset))
    weights = None
    if ident.fitted and not args.no_uncertainty:
        try:
            weights = model_weights(ident, dataset, options=_uncertainty_options(args),
                                    map=getattr(args, "work_map", None), progress=progress)
        except (ArithmeticError, np.linalg.LinAlgError) as exc:  # reported; the design goes on without weights
            note = f"uncertainty: not possible with these models ({type(exc).__name__}: {exc})"
            print(f"\n{note}", file=out)
            notes.append(note)
        else:
            print("", file=out)
            print(weights.summary(), file=out)
            files["uncertainty.json"] = weights.to_dict()
            rendering.add_units(*_uncertainty_figure_tasks(args, weights))
    comparison = None
    if not args.no_design:
        models = load_models_from_identification(ident)
        no_tilt = next((sk.get("reason") for sk in doc.get("skipped") or () if sk.get("model") == "tilt"), None)
        cas = _design_into(models, ident.levels, args, files, out, notes=notes, weights=weights,
                           no_tilt_reason=no_tilt)
        if cas is not None and not args.no_analysis:
            analysis = _analysis_into(cas, weights, args, files, out, notes=notes)
            if analysis is not None:
                rendering.add(_figures(args, analysis))
                if args.synthesis:
                    comparison = _comparison(models, ident.levels, args, weights, cas, analysis)
    files.update(rendering.collect())
    step = Stage(getattr(args, "on_progress", None), "report", 1)
    files["report.html"] = render_report({n: files[n] for n in DOCUMENTS if n in files},
                                         {n: c for n, c in files.items() if n.endswith(".png")},
                                         stages=_report_stages(args, files, notes), comparison=comparison)
    step("report.html")
    return files


def _comparison_row(name, design, robust, time):
    """A row of the report's comparison table (render_report's ``comparison``)."""
    step = time.response("theta_profile").metrics
    return {"controller": name, "mu_upper": None if robust is None else robust.mu_peak,
            "mu_lower": None if robust is None else robust.mu_lower_peak,
            "robust_margin": None if robust is None else robust.robust_margin, "overshoot": step.overshoot,
            "settling_time": step.settling_time, "peak_u": step.peak_u, "order": design.to_control().nstates}


def _comparison(models, levels, args, weights, design, analysis):
    """The synthesised controller beside the derived cascade on the same models (both analysed as
    the analysis stage does, without figures): rows of the report's comparison table."""
    rows = [_comparison_row(args.synthesis, design, analysis[1], analysis[2])]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            cas = design_cascade(models, levels=levels, u_limit=args.u_limit)
            rs = robust_stability(analysis_loop(cas), weights) if weights is not None else None
            rows.insert(0, _comparison_row("cascade (derived)", cas, rs, time_responses(cas)))
    except (InputError, ArithmeticError, np.linalg.LinAlgError) as exc:
        rows.insert(0, {"controller": "cascade (derived)", "note": f"not designable ({exc})"})
    return rows


def _report_stages(args, files, notes):
    """Why a stage of the report did not run: the options that skipped it, or the notes of the
    design and the analysis (``"design: ..."``)."""
    stages = {}
    for note in notes or ():
        stage, _, why = note.partition(": ")
        if stage in ("uncertainty", "design", "analysis"):
            stages[stage] = why
    if args.no_uncertainty:
        stages["uncertainty"] = "skipped (--no-uncertainty)"
    if args.no_design:
        stages["design"] = "skipped (--no-design)"
    if args.no_analysis and "controller.json" in files:
        stages["analysis"] = "skipped (--no-analysis)"
    return stages


def _analysis_into(cas, weights, args, files, out, *, notes=None):
    """The analysis stage: frequency domain, robust stability (with weights), time responses
    (on the identified models, and on the twin with ``--robot``); ``analysis.json``.  Returns what
    the figures show, (frequency, robust or None, time), or None when the analysis is not possible."""
    step = Stage(getattr(args, "on_progress", None), "analysis", 1)
    try:
        with warnings.catch_warnings():  # numpy's notes on infinities at a pole on the unit circle are not for the user
            warnings.simplefilter("ignore", RuntimeWarning)
            loop = analysis_loop(cas)
            fa = frequency_analysis(loop)
            rs = robust_stability(loop, weights) if weights is not None else None
            robot = getattr(args, "robot", None)
            ta = time_responses(cas, robot=robot)
            forward = rs is not None and any(g.name == "forward-backward loop" for g in rs.groups)
            fam = family_robustness(cas, robot, robust=rs if forward else None, loop=loop) if robot else None
            # the synthesised controller's anti-windup shown under saturation (the cascade's held
            # integrators are in its time responses already)
            aw = windup_demonstration(cas) if isinstance(cas, SynthesizedController) else None
    except (InputError, ArithmeticError, np.linalg.LinAlgError) as exc:  # reported; identify then exits 1
        note = f"analysis: not possible for this design ({type(exc).__name__}: {exc})"
        print(f"\n{note}", file=out)
        if notes is not None:
            notes.append(note)
        return None
    step("analysis")
    for part in (fa, rs, ta, fam, aw):
        if part is not None:
            print("", file=out)
            print(part.summary(), file=out)
    files["analysis.json"] = analysis_document(fa, rs, ta, family=fam.to_dict() if fam else None,
                                               anti_windup=aw.to_dict() if aw else None)
    return fa, rs, ta, aw


def _select_backend():
    import matplotlib  # here, not at the top: matplotlib costs ~0.4 s and only the figures need it

    matplotlib.use("Agg")  # the CLI writes files and opens no window; the library leaves the backend alone


def _controller_document(path):
    """A controller.json read and checked as export-c checks it: its keys and shapes, and its state space
    the one its gains and realisations make (:func:`sysid.export.c.check_controller_document`)."""
    from .export.c import check_controller_document

    doc = read_json(path, what="a controller.json written by identify or sysid design")
    try:
        check_controller_document(doc)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return doc


def _first_difference(saved, again, where=""):
    """Where the document ``saved`` differs from ``again`` (the controller rebuilt from the models), in
    its numbers and flags (the text of notes is not compared): ``"'K_phidot[0][1]' is 1.5, the rebuilt
    controller's 1.2"``, or None."""
    if isinstance(saved, dict) and isinstance(again, dict):
        for key in saved.keys() | again.keys():
            sub = f"{where}.{key}" if where else key
            if key not in saved or key not in again:
                if isinstance(saved.get(key, again.get(key)), str):
                    continue
                return f"'{sub}' is {'missing' if key not in saved else 'not in the rebuilt controller'}"
            found = _first_difference(saved[key], again[key], sub)
            if found is not None:
                return found
        return None
    if isinstance(saved, list) and isinstance(again, list):
        if len(saved) != len(again):
            return f"'{where}' has {len(saved)} entries, the rebuilt controller {len(again)}"
        for i, (a, b) in enumerate(zip(saved, again)):
            found = _first_difference(a, b, f"{where}[{i}]")
            if found is not None:
                return found
        return None
    if isinstance(saved, str) and isinstance(again, str):
        return None
    numeric = (int, float)
    if isinstance(saved, bool) or isinstance(again, bool) or not (isinstance(saved, numeric)
                                                                   and isinstance(again, numeric)):
        return None if saved == again else f"'{where}' is {saved!r}, the rebuilt controller's {again!r}"
    if saved == again or np.isclose(saved, again, rtol=1e-9, atol=1e-12):
        return None
    return f"'{where}' is {saved:.6g}, the rebuilt controller's {again:.6g}"


def _cmd_analyze(args, out):
    """``sysid analyze DIR``: the analysis of a result folder's design (its controller.json,
    models.json and, when present, uncertainty.json)."""
    folder = Path(args.folder)
    if not folder.is_dir() or not (folder / "controller.json").is_file():
        raise InputError(f"{folder}: expected a result folder of identify holding controller.json and models.json")
    target = args.out or str(folder)
    check_out_dir(target, mode="update")
    models, levels = _load_models(str(folder / "models.json"))
    doc = _controller_document(folder / "controller.json")
    preset, u_limit = doc["preset"], doc["options"]["u_limit"]
    if preset not in PRESETS + SYNTHESIS_METHODS:
        raise InputError(f"{folder / 'controller.json'}: a '{preset}' design cannot be rebuilt from the models; "
                         f"analyze takes designs of the presets {', '.join(PRESETS + SYNTHESIS_METHODS)}")
    weights = None
    if (folder / "uncertainty.json").is_file():
        weights = load_weights(folder / "uncertainty.json")
    if preset in SYNTHESIS_METHODS:
        args.synthesis, args.u_limit = preset, u_limit
        _check_design_options(args)
        cas = _design(models, levels, args, weights, synthesis=preset)
    else:
        o = doc["options"]
        cas = design_cascade(models, preset=preset, levels=levels, u_limit=u_limit,
                             yaw_structure=o.get("yaw_structure"), wheel_radius=o.get("wheel_radius"),
                             track_width=o.get("track_width"))
    differs = _first_difference(doc, json.loads(json.dumps(to_jsonable(cas.to_dict()))))
    if differs is not None:
        raise InputError(f"{folder / 'controller.json'}: its controller is not the one these models and the "
                         f"'{preset}' preset give ({differs}; was it edited, or designed from other models?)")
    files = {}
    analysis = _analysis_into(cas, weights, args, files, out)
    if analysis is None:
        return 1
    rendering = _Rendering(args)
    rendering.add(_figures(args, analysis))
    files.update(rendering.collect())
    _write(target, files, out, mode="update")
    if Path(target).resolve() == folder.resolve() and (folder / "report.html").is_file():
        # the folder's report shows the new analysis (it described the one identify wrote)
        _write(target, {"report.html": report_from_folder(folder)}, out, mode="update")
    return 0


def _odometry(args):
    """``(wheel_radius, track_width)`` for the odometry KF_psi: the options, else --robot's."""
    r, b = getattr(args, "wheel_radius", None), getattr(args, "track_width", None)
    robot = getattr(args, "robot", None)
    if getattr(args, "yaw_structure", "paper") == "odometry" and (r is None or b is None):
        if robot is None:
            raise InputError("--yaw-structure odometry needs the wheel radius and the track width: give "
                             "--wheel-radius and --track-width (or --robot NAME for a twin robot's)")
        params = get_robot(robot)
        r, b = (params.R if r is None else r), (params.W if b is None else b)
    return r, b


_SYNTHESIS_TUNING = ("delay_allowance", "gain_allowance", "allowance_form", "tracking")
"""The options (args attributes) that tune a --synthesis design (None: synthesize's default)."""


def _check_design_options(args):
    """The design's options that cannot work, as usage errors before any work: the odometry
    without its geometry, --synthesis without slycot, the weights or the design."""
    synthesis = getattr(args, "synthesis", None)
    tuning = [f"--{k.replace('_', '-')}" for k in _SYNTHESIS_TUNING if getattr(args, k, None) is not None]
    if tuning and not synthesis:
        verb, pronoun = ("tunes", "it goes") if len(tuning) == 1 else ("tune", "they go")
        raise InputError(f"{' and '.join(tuning)} {verb} the --synthesis design: {pronoun} with --synthesis hinf|mu")
    if synthesis and getattr(args, "no_design", False):
        raise InputError(f"--synthesis {synthesis} designs the controller: it cannot go with --no-design")
    if synthesis and getattr(args, "no_uncertainty", False):
        raise InputError(f"--synthesis {synthesis} needs the uncertainty weights: it cannot go with "
                         "--no-uncertainty")
    if getattr(args, "no_design", False):
        return
    given = [o for o, v in (("--wheel-radius", getattr(args, "wheel_radius", None)),
                            ("--track-width", getattr(args, "track_width", None))) if v is not None]
    if given and getattr(args, "yaw_structure", "paper") != "odometry":
        raise InputError(f"{' and '.join(given)} are the odometry's geometry: they go with --yaw-structure odometry "
                         "(the paper's KF_psi does not use them)")
    _odometry(args)
    if synthesis:
        try:
            import slycot  # noqa: F401 - python-control's H-infinity routines call SLICOT through it
        except ImportError:
            raise InputError(f"--synthesis {args.synthesis} needs slycot: pip install sysid[synthesis] "
                             "(or pip install slycot)") from None


def _design(models, levels, args, weights, *, synthesis=None):
    """The design the options ask for: the cascade, or with ``synthesis`` an H-infinity or mu
    controller (which needs the uncertainty weights)."""
    if synthesis:
        if weights is None:
            raise InputError(f"--synthesis {synthesis} needs the uncertainty weights (do not give "
                             "--no-uncertainty; sysid design reads DIR/uncertainty.json)")
        tuning = {k: getattr(args, k) for k in _SYNTHESIS_TUNING if getattr(args, k, None) is not None}
        tracking = tuning.pop("tracking", None)
        rule = None if tracking is None else PerformanceRule(tracking=tracking)
        return synthesize(models, weights, method=synthesis, levels=levels, u_limit=args.u_limit, rule=rule,
                          **tuning)
    r, b = _odometry(args)
    return design_cascade(models, preset=args.preset, levels=levels, u_limit=args.u_limit,
                          yaw_structure=getattr(args, "yaw_structure", None), wheel_radius=r, track_width=b)


def _models_designed_on(models, args):
    """The models the asked design uses (sysid.models.checks.design_blockers judges those): the tilt
    model, the wheel BJ for the paper preset or else the motor model, and the yaw models."""
    used = {"tilt", "psi", "theta1_u1", "theta2_u2",
            "wheel" if getattr(args, "preset", "derived") == "paper" and not getattr(args, "synthesis", None)
            else "motor"}
    return {k: m for k, m in models.items() if k in used}


def _design_into(models, levels, args, files, out, *, notes=None, weights=None, no_tilt_reason=None):
    """Run the design (the cascade, or the --synthesis controller); a design that cannot be made is
    reported (also in ``notes``, a list): identify writes what the other stages made, then exits 1."""
    print("", file=out)
    note = None
    synthesis = getattr(args, "synthesis", None)
    blockers = design_blockers(_models_designed_on(models, args))
    if "tilt" not in models:
        why = ("the cascade needs balance logs" if no_tilt_reason in (None, "no balance logs")
               else f"the cascade needs balance logs, and the tilt model was not fitted: {no_tilt_reason}")
        note = f"design: skipped (no tilt model: {why})"
    elif blockers:
        note = (f"design: not possible with these models (the logs do not determine them: {'; '.join(blockers)}; "
                "record longer or better excited logs)")
    else:
        step = Stage(getattr(args, "on_progress", None), "design", 1)
        try:
            cas = _design(models, levels, args, weights, synthesis=synthesis)
        except (InputError, ArithmeticError, np.linalg.LinAlgError) as exc:
            note = f"design: not possible with these models ({exc})"
        else:
            step(synthesis or "cascade")
    if note is None:
        rho = cas.nominal_loop.spectral_radius
        if not rho < 1:  # a controller that does not balance even the identified models is no result
            print(cas.summary(), file=out)
            note = (f"design: the designed controller does not stabilise the identified models (largest pole modulus "
                    f"of the forward-backward loop {rho:.6g} >= 1); no controller.json is written")
    if note is not None:
        print(note, file=out)
        if notes is not None:
            notes.append(note)
        return None
    print(cas.summary(), file=out)
    files["controller.json"] = files["controller.mat"] = cas.to_dict()
    return cas


def _cmd_design(args, out):
    check_out_dir(args.out, mode="update")
    _check_design_options(args)
    models, levels = _load_models(args.models)
    if "tilt" not in models:
        raise InputError(f"{args.models}: no tilt model (it comes from balance logs): no design")
    weights = None
    if args.synthesis:
        path = Path(args.models).parent / "uncertainty.json"
        if not path.is_file():
            raise InputError(f"{path}: no such file: --synthesis needs the uncertainty weights identify wrote "
                             "beside models.json")
        weights = load_weights(path)  # checked against its schema (an InputError names the key)
    files, notes = {}, []
    _design_into(models, levels, args, files, out, weights=weights, notes=notes)
    if not files:
        return _stage_failures(notes, "sysid design")
    _write(args.out, files, out, mode="update")
    return 0


def _models_ts(args, models):
    """The sampling interval validate reads the logs at: the models' (one Ts, checked when they are
    loaded); a --Ts that differs from it is bad input (the models' fit would be scored on another
    time scale)."""
    if not models:
        return ReadOptions().Ts if args.Ts is None else args.Ts
    Ts = next(iter(models.values())).Ts
    if args.Ts is not None and abs(args.Ts - Ts) > 1e-9 * Ts:
        raise InputError(f"--Ts {args.Ts:g} differs from the sampling interval of the models in {args.models} "
                         f"(Ts = {Ts:g} s): they are validated on logs read at their own Ts (leave --Ts out)")
    return Ts


def _cmd_validate(args, out):
    if args.out:
        check_out_dir(args.out, mode="update")
    models, _ = _load_models(args.models)
    args.Ts = _models_ts(args, models)
    with _work_map(args, "sysid.io.logs") as args.work_map:
        dataset = _ingest(args)
    print(dataset.report.summary(), file=out)
    _usable(dataset, args, job="validate")
    validation = validate_models(models, dataset)
    print("", file=out)
    print(validation.summary(), file=out)
    if args.out:
        _write(args.out, {"validation.json": {"models": str(args.models), **validation.to_dict()}}, out,
               mode="update")
    return 0


def _add_design_args(p):
    preset = inspect.signature(design_cascade).parameters["preset"].default
    u_limit = CascadeOptions().u_limit
    p.add_argument("--preset", choices=PRESETS, default=preset,
                   help=f"weights of the cascade design: derived from the models and logs, or the paper's "
                        f"(default {preset})")
    p.add_argument("--u-limit", type=_POSITIVE, default=u_limit, metavar="U",
                   help=f"saturation of u1, u2 in the logs' units (default {u_limit:g}, PWM duty; e.g. the battery "
                        "voltage for logs in volts)")
    p.add_argument("--yaw-structure", choices=YAW_STRUCTURES, default=CascadeOptions().yaw_structure,
                   help="KF_psi: the paper's gyro-bias filter, or with the wheel odometry as a second yaw "
                        "measurement (needs --wheel-radius and --track-width, or --robot) (default paper)")
    p.add_argument("--wheel-radius", type=_POSITIVE, metavar="METRES", help="wheel radius r of the odometry")
    p.add_argument("--track-width", type=_POSITIVE, metavar="METRES",
                   help="distance b between the wheels of the odometry")
    p.add_argument("--synthesis", choices=SYNTHESIS_METHODS,
                   help="design an H-infinity or mu (D-K iteration) controller instead of the cascade, from the "
                        "models and their uncertainty weights (needs slycot: pip install sysid[synthesis])")
    s = inspect.signature(synthesize).parameters
    p.add_argument("--delay-allowance", type=_number(low=0.0, high=100.0), metavar="SAMPLES",
                   help="with --synthesis: unmodelled actuation delay the forward part is designed robust to, in "
                        f"samples (default {s['delay_allowance'].default:g})")
    p.add_argument("--gain-allowance", type=_GAIN_ALLOWANCE, metavar="R",
                   help="with --synthesis: relative actuation gain spread allowed with it, 0 <= R < 1 (default "
                        f"{s['gain_allowance'].default:g})")
    p.add_argument("--allowance-form", choices=ALLOWANCE_FORMS,
                   help="with --synthesis: the allowance max-ed into the tilt and motor weights, or as its own "
                        f"actuator channel (default {s['allowance_form'].default})")
    p.add_argument("--tracking", choices=TRACKING,
                   help="with --synthesis: the tracking weight on the measured or the true wheel angle (default "
                        f"{PerformanceRule().tracking})")


def _add_fit_args(p):
    d, w = IdentifyOptions(), UncertaintyOptions()
    p.add_argument("--armax", type=_ORDER, nargs=4, default=d.armax, metavar=("NA", "NB", "NC", "NK"),
                   help=f"orders of the tilt ARMAX u -> phi_dot (default {' '.join(map(str, d.armax))})")
    p.add_argument("--bj", type=_ORDER, nargs=5, default=d.bj, metavar=("NB", "NC", "ND", "NF", "NK"),
                   help=f"orders of the wheel BJ phi_dot -> theta_dot (default {' '.join(map(str, d.bj))})")
    p.add_argument("--no-tilt-zero", action="store_false", dest="tilt_zero_at_one", default=d.tilt_zero_at_one,
                   help="fit the tilt ARMAX without its known zero at z = 1 (default: the zero is held fixed)")
    p.add_argument("--yaw-delay", type=_delay, default=d.yaw_delay, metavar="SECONDS|estimate",
                   help=f"input delay of the first-order yaw models (default {d.yaw_delay:g}; 'estimate' searches "
                        "a grid)")
    p.add_argument("--motor-delay", type=_delay, default=d.motor_delay, metavar="SECONDS|estimate",
                   help=f"input delay of the u -> theta_dot motor model (default {d.motor_delay}: whole samples up "
                        "to 50 ms)")
    p.add_argument("--detrend", choices=DETREND, default=d.detrend,
                   help=f"removed from every segment's signals before fitting (default {d.detrend}: offsets are "
                        "estimated with the models, see --offsets; constant: the mean, as MATLAB's detrend)")
    p.add_argument("--offsets", choices=OFFSETS, default=d.pem.offsets,
                   help=f"a constant offset per segment estimated jointly with every model (default {d.pem.offsets})")
    p.add_argument("--max-iter", type=_whole(low=0, high=MAX_ITER), default=d.pem.max_iter,
                   help=f"maximum PEM iterations (default {d.pem.max_iter})")
    p.add_argument("--tol", type=_number(low=0.0, high=1.0), default=d.pem.tol,
                   help="relative loss decrease that stops the search (default: 0.01/N, the remaining "
                        "step below 0.1 standard deviations)")
    p.add_argument("--initial", choices=INITIAL, default=d.pem.initial,
                   help=f"initial conditions of every segment (default {d.pem.initial})")
    p.add_argument("--focus", choices=FOCUS, default=d.pem.focus, help=f"(default {d.pem.focus})")
    p.add_argument("--verbose", action="store_true", help="print the search progress on stderr")
    p.add_argument("--no-uncertainty", action="store_true", help="skip the uncertainty weights")
    p.add_argument("--no-design", action="store_true", help="skip the controller design (and the analysis)")
    p.add_argument("--no-analysis", action="store_true", help="skip the analysis of the design")
    p.add_argument("--robot", choices=tuple(ROBOTS), help="also simulate the design on this twin robot")
    _add_design_args(p)
    p.add_argument("--uncertainty", choices=WEIGHT_KINDS, default=w.kind,
                   help=f"form of the uncertainty weights (default {w.kind})")
    p.add_argument("--weight-order", type=int, choices=(1, 2, 3), default=w.order,
                   help=f"order of the weights (default {w.order})")
    p.add_argument("--weight-domain", choices=WEIGHT_DOMAINS, default=w.domain, help=f"(default {w.domain})")
    p.add_argument("--confidence", type=_number(low=0.0, high=1.0, low_open=True, high_open=True), default=w.confidence,
                   help=f"quantile of the sampled model errors the envelope keeps (default {w.confidence:g})")


def _cmd_simulate(args, out):
    check_out_dir(args.out, mode="update")
    config = ExperimentConfig(
        experiment=args.experiment, seconds=args.seconds, robot=args.robot, excitation=args.excitation,
        amplitude=args.amplitude, band=tuple(args.band), link=SAMPLE_FAULTS if args.faults else NO_FAULTS,
    )
    result = simulate(config, seed=args.seed)
    name = f"{args.robot}_{args.experiment}_seed{args.seed}.csv"
    path = _write(args.out, {name: result.text()}, None, mode="update")[0]
    t = result.truth
    print(
        f"wrote {path}: {len(result.t)} samples ({args.seconds:g} s) of a {args.experiment} experiment on "
        f"{args.robot}; link: {t.n_lines} lines, {t.missing_samples} lost, {t.duplicates} duplicated, "
        f"{len(t.conflict_lines)} conflicting, {len(t.corrupt_lines)} corrupt, {t.reordered} out of order; "
        f"max |tilt| {abs(result.states[:, 1]).max():.3f} rad",
        file=out,
    )
    return 0


def _add_simulate_args(p):
    d = ExperimentConfig()
    p.add_argument("--experiment", choices=EXPERIMENTS, default=d.experiment)
    shortest = ReadOptions().min_segment_s  # a log shorter than the reader's default segment has nothing to identify
    p.add_argument("--seconds", type=_number(low=shortest, high=MAX_SECONDS), default=d.seconds,
                   help=f"length of the experiment, {shortest:g} to {MAX_SECONDS:g} s (default {d.seconds:g})")
    p.add_argument("--seed", type=_whole(low=0, high=MAX_SEED), default=1,
                   help="seed of the sensors, the excitation and the link (a whole number >= 0; default 1)")
    p.add_argument("--robot", choices=tuple(ROBOTS), default=d.robot)
    p.add_argument("--faults", action="store_true", help="Bluetooth link faults as in the sample logs")
    p.add_argument("--excitation", choices=EXCITATIONS, default=d.excitation)
    p.add_argument("--amplitude", type=_number(low=0.0, high=1e6), default=d.amplitude,
                   help=f"excitation amplitude, duty (default {d.amplitude:g})")
    p.add_argument("--band", type=_number(low=0.0, high=1.0), nargs=2, default=d.band, metavar=("LOW", "HIGH"),
                   help=f"excitation band as fractions of Nyquist (default {' '.join(f'{b:g}' for b in d.band)})")
    p.add_argument("--out", type=_PATH, default=".", metavar="DIR", help="output folder (default .)")


RESULTS_DIR = "sysid-out"  # the default --out of identify and design
FLEET_DIR = "sysid-fleet"  # the default --out of fleet


def _add_results_out(p, default=RESULTS_DIR):
    p.add_argument("--out", type=_PATH, default=default, metavar="DIR", help=f"output folder (default {default})")


def _identify_parser(p):
    _add_ingest_args(p)
    _add_fit_args(p)
    _add_results_out(p)
    _add_work_args(p, "read the logs and fit the refits on single logs (uncertainty)")
    _add_common_args(p)
    p.set_defaults(func=_cmd_identify)
    return p


def _robot_parser():
    """A fresh parser of identify's options (a fleet manifest's keys and types)."""
    return _identify_parser(_Parser(prog="identify"))


def _robot_job(args, out, *, notes):
    """One robot of a fleet: identify's job (:func:`_identify_files`) on its options.  A Ctrl-C that
    an extension module turned into another error stays an interruption (not a failed robot)."""
    try:
        return _identify_files(args, out, notes=notes)
    except Exception:
        if _interrupt_came():
            raise KeyboardInterrupt from None
        raise


def _cmd_fleet(args, out):
    from . import fleet  # here: jinja2 and the fleet's table only for this command

    robots = fleet.read_manifest(args.manifest, _robot_parser)
    check_out_dir(args.out)
    with _work_map(args, "sysid.cli", "sysid.fleet") as pmap:
        results = fleet.run_fleet(robots, job=_robot_job, map=pmap, progress=getattr(args, "on_progress", None))
    print(fleet.summary(results), file=out)
    files = fleet.fleet_files(results, manifest=args.manifest)
    folder = Path(args.out)
    listed = [f"wrote {folder / 'fleet.json'}", f"wrote {folder / 'fleet.html'}"] + [
        f"wrote {folder / r.name}{os.sep} ({len(r.files)} files)" for r in results if r.files]
    _write(args.out, files, out, progress=getattr(args, "on_progress", None), listed=listed)
    return 0 if all(r.status == "ok" for r in results) else 1


def build_parser():
    parser = _Parser(prog="sysid", description="System identification workbench for balancing robots")
    parser.add_argument("--version", action="version", version=f"sysid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    commands = {"identify": _identify_parser(sub.add_parser("identify", help="ingest logs, identify, design "
                                                                           "(the main job)"))}
    commands["inspect"] = p = sub.add_parser("inspect", help="ingest logs and print the ingest report")
    _add_ingest_args(p)
    p.add_argument("--out", type=_PATH, metavar="DIR", help="also write DIR/ingest.json")
    _add_work_args(p, "read the logs")
    p.set_defaults(func=_cmd_inspect)
    commands["analyze"] = p = sub.add_parser("analyze", help="analyse the design of a result folder: margins, "
                                                             "S/T, mu, time responses")
    p.add_argument("folder", help="result folder of identify (controller.json, models.json, uncertainty.json)")
    p.add_argument("--robot", choices=tuple(ROBOTS), help="also simulate the design on this twin robot")
    p.add_argument("--out", type=_PATH, metavar="DIR",
                   help="write analysis.json and the figures here (default: the folder)")
    p.set_defaults(func=_cmd_analyze)
    commands["design"] = p = sub.add_parser("design", help="design the cascade controller from a models.json")
    p.add_argument("models", help="models.json written by identify")
    _add_design_args(p)
    _add_results_out(p)
    p.set_defaults(func=_cmd_design)
    commands["validate"] = p = sub.add_parser("validate", help="fit %% and residual tests of saved models on "
                                                               "(new) logs")
    p.add_argument("models", help="models.json written by identify")
    _add_ingest_args(p, ts_of_models=True)
    p.add_argument("--out", type=_PATH, metavar="DIR", help="also write DIR/validation.json")
    _add_work_args(p, "read the logs")
    p.set_defaults(func=_cmd_validate)
    commands["simulate"] = p = sub.add_parser("simulate", help="write closed-loop logs of the simulated robot "
                                                               "(the digital twin)")
    _add_simulate_args(p)
    p.set_defaults(func=_cmd_simulate)
    commands["fleet"] = p = sub.add_parser("fleet", help="identify and design many robots of a TOML manifest, "
                                                         "with one table across them")
    p.add_argument("manifest", help="TOML manifest: optional [defaults] (identify's options) and a [[robot]] "
                                    "table per robot (name, logs, optional schema and options)")
    _add_results_out(p, FLEET_DIR)
    _add_work_args(p, "identify the robots, one a task,")
    p.set_defaults(func=_cmd_fleet)
    commands["export-c"] = add_export_parser(sub, path_type=_PATH)
    for name, p in commands.items():
        if name != "identify":  # (identify's parser has them already)
            _add_common_args(p)
    parser.commands = commands
    return parser


class _Discard:
    """A stdout for --quiet: takes everything, keeps nothing."""

    def write(self, text):
        return len(text)

    def flush(self):
        pass


def _parse(parser, argv):
    """Parse ``argv``; with --config, again with the file's options as the command's defaults (so the
    command line overrides them).  Logs missing from both are a usage error (exit 2)."""
    args = parser.parse_args(argv)
    command = getattr(parser, "commands", {}).get(getattr(args, "command", None), parser)
    if args.config is not None:
        command.set_defaults(**_config.config_values(command, args.config))
        args = parser.parse_args(argv)
    if getattr(args, "logs", None) == []:
        command.error("the following arguments are required: LOGS (on the command line or as logs = [...] in "
                      "the --config file)")
    if args.quiet:  # nothing but errors
        args.verbose = False
    return args


def _run(parser, argv, out=None):
    global _INTERRUPT_REPORTED
    out = out or sys.stdout
    _WRITTEN.clear()
    _INTERRUPT_REPORTED = False
    try:
        args = _parse(parser, argv)
        out = _Discard() if args.quiet else out
        progress = None if args.quiet else renderer(getattr(args, "progress_mode", "none"))
        args.on_progress = progress
        try:
            # one BLAS thread, as in the workers of --jobs and a fleet's tasks: BLAS's threads sum in
            # another order, and the results must be the same bit for bit wherever they are computed
            # numpy's floating-point notes (an overflow in a diverging trial step of a search, a
            # division at a pole on the unit circle) are not for the user: the summaries say what
            # failed and why
            with threadpool_limits(limits=1, user_api="blas"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                return args.func(args, out)
        finally:
            if progress is not None:
                progress.close()  # a bar cut short by an error or Ctrl-C ends before the message
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. head
        sys.stderr.close()
        return 1
    except KeyboardInterrupt:
        return _report_interrupted()
    except NumericalError as exc:  # a numerical problem the models pose: its message names the model and the mode
        if _interrupt_came():
            return _report_interrupted()
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a failure of the computation itself
        if _interrupt_came():  # Ctrl-C, turned into another error
            return _report_interrupted()
        print(f"error: {type(exc).__name__}: {exc} (computation failed; please report with the logs)",
              file=sys.stderr)
        return 1


def main(argv=None):
    """Entry point of ``sysid``."""
    return _run(build_parser(), argv)


def identify_main(argv=None):
    """Entry point of ``identify`` (= ``sysid identify``)."""
    parser = _Parser(prog="identify", description="Ingest logs, identify models, design the controller")
    _identify_parser(parser)
    return _run(parser, argv)


if __name__ == "__main__":  # pragma: no cover - python -m sysid.cli: as the console script
    from sysid._entry import main as _console_main

    _console_main()
