"""Console-script entry points (``identify``, ``sysid``): Ctrl-C at any moment is one line and exit 130.

The console-script wrapper imports this module before anything else of the workbench: it is
light (the package's ``__init__`` imports nothing heavy) and installs its SIGINT handler as soon
as it is imported (only the console scripts and ``python -m sysid`` import it).  The handler
acts by phase:

* while :mod:`sysid.cli` and its libraries (numpy, scipy, pandas, control, ...) are imported,
  nothing has been written: a Ctrl-C ends the process at once, one line and exit 130.  (Raised
  there, ``KeyboardInterrupt`` can be swallowed by a callback or turned into ``ImportError`` by
  an extension module's initialisation, which prints a traceback.)
* while the command runs, the first Ctrl-C raises ``KeyboardInterrupt``, so that staged results
  are cleaned up and :func:`sysid.cli._run` says in one line what was written; further ones are
  ignored while that unwinds, unless it has not ended within a second (the interrupt was lost,
  e.g. in a library that caught what it was turned into): then the process ends at once.  A
  ``KeyboardInterrupt`` lost in a callback (``Exception ignored in ...``) is not printed but
  delivered again.
* once the command has returned, a Ctrl-C ends the process at once, one line and exit 130.

These functions never return: they flush stdout and stderr and end the process with
``os._exit``, so that interpreter shutdown (atexit, module teardown), where a Ctrl-C would print
a traceback or kill the process by the signal, is not run.  For calls from Python use
:func:`sysid.cli.main` and :func:`sysid.cli.identify_main`.

What no code of the package can guard is the interpreter's own start-up before this module runs
(``site`` and the ``.pth`` files of the environment, some 15-20 ms on an idle machine): a Ctrl-C
there is reported by Python itself.
"""

import os
import signal
import sys
import time

__all__ = ["main", "identify_main"]

_IMPORT, _RUN, _STOPPING, _DONE = "import", "run", "stopping", "done"
_GRACE = 1.0  # seconds the first Ctrl-C has to unwind the command before a second one ends it
_state = {"phase": _IMPORT, "code": None, "sigint_at": None}


def interrupted():
    """Whether a Ctrl-C came while the command ran (whatever became of its KeyboardInterrupt)."""
    return _state["sigint_at"] is not None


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


def _cli():
    return sys.modules.get("sysid.cli")


def _interrupted_line():
    """The one line of a Ctrl-C: sysid.cli's, which knows whether the command wrote anything yet."""
    message = getattr(_cli(), "_interrupted_message", None)
    return message() if message is not None else "interrupted: nothing written"


def _discard_prestarted():
    """End the workers of :func:`_prestart` that no command took (see
    :func:`sysid.parallel.discard_prestarted`)."""
    parallel = sys.modules.get("sysid.parallel")
    if parallel is not None:
        try:
            parallel.discard_prestarted()
        except Exception:  # noqa: BLE001 - ending anyway: the workers die with this process
            pass


def _end_now():
    """One line (unless the command has said it) and exit 130, at once."""
    _discard_prestarted()
    _flush_stdout()
    if _state["code"] != 130 and not getattr(_cli(), "_INTERRUPT_REPORTED", False):
        _say(_interrupted_line())
    os._exit(130)


def _on_sigint(signum, frame):
    phase = _state["phase"]
    if phase == _RUN:
        _state["phase"] = _STOPPING
        if _state["sigint_at"] is None:
            _state["sigint_at"] = time.monotonic()
        raise KeyboardInterrupt
    if phase == _STOPPING:
        if time.monotonic() - _state["sigint_at"] < _GRACE:
            return  # the first Ctrl-C is being handled; this one adds nothing
    _end_now()  # importing, done, or the first Ctrl-C was lost


def _unraisable(unraisable, _default=sys.unraisablehook):
    """A KeyboardInterrupt raised in a callback or finaliser is lost (Python prints it and goes
    on): deliver it again, once the callback is over, instead of printing it."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        if _state["phase"] == _STOPPING:
            _state["phase"] = _RUN  # (a Ctrl-C of the user's raises it too)
            try:  # from another thread: a signal raised here would be handled here, in the callback
                import threading  # here, not at the top: 2.5 ms before the handler is installed

                timer = threading.Timer(0.01, os.kill, (os.getpid(), signal.SIGINT))
                timer.daemon = True
                timer.start()
            except Exception:  # noqa: BLE001 - no thread: the user's next Ctrl-C raises it
                pass
        return
    _default(unraisable)


def _install():
    try:
        signal.signal(signal.SIGINT, _on_sigint)
    except (ValueError, OSError):  # pragma: no cover - not the main thread
        return
    sys.unraisablehook = _unraisable


_install()  # as early as possible: before sysid.cli and its imports


def _exit(code):
    """Flush and end the process now (no interpreter shutdown, see the module docstring)."""
    _state["code"] = code
    _state["phase"] = _DONE
    _discard_prestarted()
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


def _prestart(name, argv):
    """identify's worker processes (``--jobs``, default auto), started before the workbench is
    imported, so that their imports overlap this process' (:func:`sysid.parallel.prestart`; the
    command takes them if its options want them, and ends them otherwise)."""
    args = sys.argv[1:] if argv is None else list(argv)
    if name == "main":
        if not args or args[0] != "identify":
            return
        args = args[1:]
    if any(a in ("-h", "--help", "--version") or a.startswith("--scheduler") for a in args):
        return
    jobs = "auto"
    for i, a in enumerate(args):
        if a == "--jobs" and i + 1 < len(args):
            jobs = args[i + 1]
        elif a.startswith("--jobs="):
            jobs = a.partition("=")[2]
    from . import parallel

    if jobs == "auto":
        jobs = parallel.auto_jobs()
    elif not jobs.isdigit() or not 2 <= int(jobs) <= 256:
        return  # 1, or not a number of processes (the command says so)
    parallel.prestart(int(jobs), preload=parallel.IDENTIFY_PRELOAD)


def _call(name, argv=None):
    _prestart(name, argv)
    from . import cli  # a Ctrl-C while importing ends the process (see the module docstring)

    try:
        _state["phase"] = _RUN
        try:
            code = getattr(cli, name)(argv)
        except SystemExit as exc:  # argparse: --help, --version, a usage error (already printed)
            code = _exit_code(exc)
        if interrupted() and code != 130:  # the command went on to its end: the interrupt was lost
            _state["code"] = code = 130
            _say(_interrupted_line())
    except KeyboardInterrupt:  # before or after the command's own handler
        _state["phase"] = _STOPPING
        _state["sigint_at"] = _state["sigint_at"] or time.monotonic()
        _state["code"] = code = 130
        if not getattr(cli, "_INTERRUPT_REPORTED", False):
            _say(_interrupted_line())
    _exit(code)


def main(argv=None):
    """Console script ``sysid`` (see :func:`sysid.cli.main`); ends the process."""
    _call("main", argv)


def identify_main(argv=None):
    """Console script ``identify`` (see :func:`sysid.cli.identify_main`); ends the process."""
    _call("identify_main", argv)
