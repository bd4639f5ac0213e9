"""``sysid export-c CONTROLLER_JSON --out DIR [--double]``: the designed cascade as C99.

Wired into :mod:`sysid.cli` by :func:`add_export_parser` (the sub-command and its arguments) and
:func:`run_export_c` (what it does; ``args.func``).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError

__all__ = ["add_export_parser", "run_export_c"]


def add_export_parser(subparsers, *, path_type=str):
    """Add the ``export-c`` sub-command to ``subparsers`` (of :meth:`argparse.ArgumentParser.add_subparsers`).

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
    path_type : callable
        The argparse ``type`` of the two path arguments (the controller.json and ``--out``), e.g. one
        that resolves a path given in a configuration file against that file's folder.

    Returns
    -------
    argparse.ArgumentParser
        The sub-command's parser (``func`` defaults to :func:`run_export_c`).
    """
    p = subparsers.add_parser("export-c", help="write the designed cascade as C99 (sysid_controller.h/.c)",
                              description="Write the cascade of a controller.json as portable C99: "
                                          "sysid_controller.h and sysid_controller.c (float32 unless --double).")
    p.add_argument("controller", type=path_type, help="controller.json written by identify or sysid design")
    # required, but checked by run_export_c: argparse's required= would refuse a value that comes from
    # a configuration file applied after a first parse
    p.add_argument("--out", type=path_type, metavar="DIR",
                   help="folder for sysid_controller.h and sysid_controller.c, required (created if needed; "
                        "other files stay)")
    p.add_argument("--double", action="store_true", help="float64 (double) instead of float32 (float)")
    p.set_defaults(func=run_export_c)
    return p


def run_export_c(args, out) -> int:
    """Run ``sysid export-c``: read ``args.controller``, write the two C files into ``args.out``.

    Parameters
    ----------
    args : argparse.Namespace
        ``controller`` (path of a controller.json), ``out`` (folder), ``double`` (bool).
    out : file-like
        Where the written files are reported (one ``wrote PATH`` line each).

    Returns
    -------
    int
        0.

    Raises
    ------
    InputError
        No ``--out``; the file cannot be read, is not JSON or not a controller document the export
        knows; or ``--out`` cannot take the files.  The message names the file (and the key).
    """
    from ..io.jsondoc import read_json
    from ..io.output import check_out_dir
    from .c import write_c

    if getattr(args, "out", None) is None:
        raise InputError("export-c needs --out DIR, the folder for sysid_controller.h and sysid_controller.c")
    path = Path(args.controller)
    check_out_dir(args.out, mode="update")
    doc = read_json(path, what="a controller.json written by identify or sysid design")
    paths = write_c(doc, args.out, precision="float64" if args.double else "float32", source_name=str(path))
    for p in paths:
        print(f"wrote {p}", file=out)
    return 0
