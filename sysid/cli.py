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
    return parser


def _run(parser, argv, out=None):
    out = out or sys.stdout
    args = parser.parse_args(argv)
    try:
        return args.func(args, out)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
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
