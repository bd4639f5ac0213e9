"""Command-line interface: argument parsing and exit codes only.

Exit codes: 0 success, 1 failure of the computation itself, 2 bad input
(a one-line message naming the file and line or column; nothing written).
"""

from __future__ import annotations

import argparse
import sys

from . import __version__
from .errors import InputError
from .io import ReadOptions, read_logs
from .io.output import write_results

__all__ = ["main", "identify_main"]


def _add_ingest_args(p):
    p.add_argument("logs", nargs="+", help="log files (canonical CSV, or foreign with --schema)")
    p.add_argument("--schema", metavar="FILE", help="TOML schema mapping a foreign log onto the canonical signals")
    p.add_argument("--Ts", type=float, default=0.005, help="target sampling interval in seconds (default 0.005)")
    p.add_argument("--min-segment", type=float, default=1.0, metavar="SECONDS",
                   help="segments shorter than this are reported and not used (default 1.0)")
    p.add_argument("--fill-gaps", choices=("none", "linear"), default="none",
                   help="fill short gaps by linear interpolation (default: none, never interpolate)")
    p.add_argument("--max-fill", type=int, default=2, metavar="N",
                   help="largest gap, in missing samples, that --fill-gaps linear fills (default 2)")


def _ingest(args):
    options = ReadOptions(Ts=args.Ts, min_segment_s=args.min_segment, fill_gaps=args.fill_gaps,
                          max_fill=args.max_fill)
    return read_logs(args.logs, schema=args.schema, options=options)


def _cmd_inspect(args, out):
    dataset = _ingest(args)
    print(dataset.report.table(), file=out)
    if args.out:
        for path in write_results(args.out, {"ingest.json": dataset.report.to_dict()}):
            print(f"wrote {path}", file=out)
    return 0


def _cmd_identify(args, out):
    dataset = _ingest(args)
    print(dataset.report.table(), file=out)
    for path in write_results(args.out, {"ingest.json": dataset.report.to_dict()}):
        print(f"wrote {path}", file=out)
    return 0


def _cmd_simulate(args, out):
    from pathlib import Path

    from .sim import SAMPLE_FAULTS, ExperimentConfig, simulate
    from .sim.link import NO_FAULTS

    config = ExperimentConfig(
        experiment=args.experiment, seconds=args.seconds, robot=args.robot, excitation=args.excitation,
        amplitude=args.amplitude, band=tuple(args.band), link=SAMPLE_FAULTS if args.faults else NO_FAULTS,
    )
    result = simulate(config, seed=args.seed)
    text = "\n".join(result.header_lines() + result.lines) + "\n"
    name = f"{args.robot}_{args.experiment}_seed{args.seed}.csv"
    path = write_results(args.out, {name: text})[0]
    t = result.truth
    print(
        f"wrote {path}: {len(result.t)} samples ({args.seconds:g} s) of a {args.experiment} experiment on "
        f"{args.robot}; link: {t.n_lines} lines, {t.missing_samples} lost, {t.duplicates} duplicated, "
        f"{len(t.conflict_lines)} conflicting, {len(t.corrupt_lines)} corrupt, {t.reordered} out of order; "
        f"max |tilt| {abs(result.states[:, 1]).max():.3f} rad",
        file=out,
    )
    return 0


def _identify_parser(p):
    _add_ingest_args(p)
    p.add_argument("--out", default="sysid-out", metavar="DIR", help="output folder (default sysid-out)")
    p.set_defaults(func=_cmd_identify)


def build_parser():
    parser = argparse.ArgumentParser(prog="sysid", description="System identification workbench for balancing robots")
    parser.add_argument("--version", action="version", version=f"sysid {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    _identify_parser(sub.add_parser("identify", help="ingest logs, identify, design (the main job)"))
    p = sub.add_parser("inspect", help="ingest logs and print the ingest report")
    _add_ingest_args(p)
    p.add_argument("--out", metavar="DIR", help="also write DIR/ingest.json")
    p.set_defaults(func=_cmd_inspect)
    p = sub.add_parser("simulate", help="write closed-loop logs of the simulated robot (the digital twin)")
    p.add_argument("--experiment", choices=("balance", "yaw"), default="balance")
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--robot", choices=("nxtway_gs", "mini_segway"), default="nxtway_gs")
    p.add_argument("--faults", action="store_true", help="Bluetooth link faults as in the sample logs")
    p.add_argument("--excitation", choices=("prbs", "multisine", "none"), default="prbs")
    p.add_argument("--amplitude", type=float, default=6.0, help="excitation amplitude, duty (default 6)")
    p.add_argument("--band", type=float, nargs=2, default=(0.0, 0.25), metavar=("LOW", "HIGH"),
                   help="excitation band as fractions of Nyquist (default 0 0.25)")
    p.add_argument("--out", default=".", metavar="DIR", help="output folder (default .)")
    p.set_defaults(func=_cmd_simulate)
    return parser


def _run(parser, argv, out=None):
    out = out or sys.stdout
    args = parser.parse_args(argv)
    try:
        return args.func(args, out)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. head
        sys.stderr.close()
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 1
    except Exception as exc:  # a failure of the computation itself
        print(f"error: {type(exc).__name__}: {exc} (computation failed; please report with the logs)",
              file=sys.stderr)
        return 1


def main(argv=None):
    """Entry point of ``sysid``."""
    return _run(build_parser(), argv)


def identify_main(argv=None):
    """Entry point of ``identify`` (= ``sysid identify``)."""
    parser = argparse.ArgumentParser(prog="identify", description="Ingest logs, identify models, design the controller")
    _identify_parser(parser)
    return _run(parser, argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
