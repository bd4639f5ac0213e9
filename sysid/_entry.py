"""Console-script entry points (``identify``, ``sysid``): Ctrl-C at any moment is one line and exit 130.

The console-script wrapper imports this module before anything else of the workbench: it is
light (the package's ``__init__`` imports nothing heavy), installs its SIGINT handler as soon as
it is imported, and only then imports :mod:`sysid.cli` (numpy, scipy, pandas, control, ...).
The handler turns the first Ctrl-C while the command runs into ``KeyboardInterrupt`` (the
command's own handler in :func:`sysid.cli._run`, or this module's, says in one line what was
written) and ignores further ones while that unwinds; once the command has returned, a Ctrl-C
ends the process at once, one line and exit 130.  These functions never return: they flush
stdout and stderr and end the process with ``os._exit``, so that interpreter shutdown (atexit,
module teardown), where a Ctrl-C would print a traceback or kill the process by the signal, is
not run.  For calls from Python use :func:`sysid.cli.main` and :func:`sysid.cli.identify_main`.
"""

import os
import signal
import sys

__all__ = ["main", "identify_main"]

_RUN, _STOPPING, _DONE = "run", "stopping", "done"
_state = {"phase": _RUN, "code": None}


def _say(line):
    """Write one line on stderr, also from a signal handler (no reentrant buffered write)."""
    try:
        sys.stderr.flush()
    except Exception:  # noqa: BLE001 - closed (broken pipe), or the handler interrupted a flush
        pass
    try:
        os.write(2, (line + "\n").encode("utf-8", "replace"))
    except OSError:
        pass


def _flush_stdout():
    try:
        sys.stdout.flush()
    except Exception:  # noqa: BLE001 - a closed pipe (``| head``), or a reentrant flush
        pass


def _interrupted_line():
    """The one line of a Ctrl-C: sysid.cli's, which knows whether the command wrote anything yet."""
    message = getattr(sys.modules.get("sysid.cli"), "_interrupted_message", None)
    return message() if message is not None else "interrupted: nothing written"


def _on_sigint(signum, frame):
    phase = _state["phase"]
    if phase == _RUN:
        _state["phase"] = _STOPPING
        raise KeyboardInterrupt
    if phase == _DONE:
        _flush_stdout()
        if _state["code"] != 130:  # an interruption already reported is not reported twice
            _say(_interrupted_line())
        os._exit(130)
    # _STOPPING: the first Ctrl-C is being handled; this one adds nothing


def _install():
    try:
        signal.signal(signal.SIGINT, _on_sigint)
    except (ValueError, OSError):  # pragma: no cover - not the main thread
        pass


_install()  # as early as possible: before sysid.cli and its imports


def _exit(code):
    """Flush and end the process now (no interpreter shutdown, see the module docstring)."""
    _state["code"] = code
    _state["phase"] = _DONE
    _flush_stdout()
    try:
        sys.stderr.flush()
    except Exception:  # noqa: BLE001
        pass
    os._exit(code)


def _exit_code(exc):
    """The exit status of a SystemExit (argparse: --help, --version, usage errors)."""
    code = exc.code
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    _say(str(code))
    return 1


def _call(name, argv=None):
    try:
        try:
            from . import cli

            code = getattr(cli, name)(argv)
        except SystemExit as exc:  # argparse: --help, --version, a usage error (already printed)
            code = _exit_code(exc)
        _state["phase"] = _DONE
    except KeyboardInterrupt:  # while importing, parsing, or before the command's own handler
        _state["phase"] = _STOPPING
        _say(_interrupted_line())
        code = 130
    _exit(code)


def main(argv=None):
    """Console script ``sysid`` (see :func:`sysid.cli.main`); ends the process."""
    _call("main", argv)


def identify_main(argv=None):
    """Console script ``identify`` (see :func:`sysid.cli.identify_main`); ends the process."""
    _call("identify_main", argv)
