"""Where the per-log work runs: in this process, in local worker processes, or on a Dask cluster.

One small interface, a *map*: a callable ``map(fn, items)`` that returns an iterator over
``fn(item)`` for every item, in the order of ``items``, as the builtin :func:`map` does (which is
the serial map).  The library's stage functions take it as a keyword-only ``map=`` argument
(:func:`sysid.io.read_logs`, :func:`sysid.weights.model_weights`); their work units are
top-level functions of one picklable argument, so every map computes the same numbers.

- :class:`ProcessMap`: ``N`` local processes, the caller and ``N - 1`` workers
  (:class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start method: a fresh
  interpreter, no state forked from threads), each worker with one BLAS thread (the work units are
  single-threaded fits), started when the map is opened so that their imports overlap the
  caller's own work.  Workers ignore Ctrl-C (the caller handles it) and are ended when the map is
  closed, also on an error or an interrupt.
- :class:`DaskMap`: the tasks go to the workers of an existing Dask distributed cluster through
  ``dask.distributed.Client`` (optional dependency: ``pip install sysid[dask]``); the workers must
  have sysid installed and see the logs at the same paths.

An exception raised by a work unit is raised again by the map, with its type and message, when
its result is reached (as the serial map raises it), also for exception types that do not pickle.
"""

from __future__ import annotations

import builtins
import collections
import contextlib
import importlib
import os
import pickle
import signal
import sys
import threading
import warnings

__all__ = ["serial", "ProcessMap", "DaskMap", "DASK_MISSING", "CONNECT_TIMEOUT", "prestart", "take_prestarted", "discard_prestarted", "IDENTIFY_PRELOAD",
           "AUTO_JOBS_MAX", "auto_jobs"]

serial = builtins.map
"""The serial map (this process, one item after the other): the builtin :func:`map`."""

CONNECT_TIMEOUT = 10.0
"""Seconds :class:`DaskMap` waits for the scheduler to answer, by default."""

DASK_MISSING = "Dask is not installed: pip install sysid[dask]"

_BLAS_THREADS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                 "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
_OK, _RAISED = "ok", "raised"


def _caller_filters():
    """The caller's warning filters (those that pickle), for its work units run elsewhere: a worker
    shows and hides the warnings the caller would (the CLI hides numpy's RuntimeWarning notes)."""
    out = []
    for f in warnings.filters:
        try:
            pickle.dumps(f)
        except Exception:  # noqa: BLE001, S112 - a category of a module the worker cannot import: left out
            continue
        out.append(f)
    return tuple(out)


def _guarded(fn, item, filters=None):
    """Run ``fn(item)`` in a worker (under the caller's warning ``filters`` when given); an exception
    comes back as data (see :func:`_unwrap`), so that one whose constructor does not take its
    message alone (it does not unpickle) arrives whole."""
    try:
        if filters is not None:
            with warnings.catch_warnings():
                warnings.filters[:] = list(filters)
                return _OK, fn(item)
        return _OK, fn(item)
    except Exception as exc:  # noqa: BLE001 - every failure of the unit is the caller's to raise
        state = (type(exc), exc.args, dict(vars(exc)))
        try:
            pickle.dumps(state)
        except Exception:  # noqa: BLE001 - an exception holding what cannot travel: its type and text
            state = (RuntimeError, (f"{type(exc).__name__}: {exc}",), {})
        return _RAISED, state


def _unwrap(outcome):
    kind, value = outcome
    if kind == _OK:
        return value
    cls, args, attrs = value
    exc = cls.__new__(cls)
    exc.args = args
    exc.__dict__.update(attrs)
    raise exc


def _noop():
    return None


def _init_worker(preload, parent):
    """A worker process: no Ctrl-C (the caller's), one BLAS thread, the work's modules imported."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # (POSIX)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # blocked while it was started
    _die_with_parent(parent)
    for var in _BLAS_THREADS:  # before numpy and scipy load their BLAS (nothing heavy is imported yet)
        os.environ[var] = "1"
    for name in preload:
        importlib.import_module(name)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # the BLAS libraries loaded anyway (belt and braces)


def _die_with_parent(parent):
    """Linux: the kernel ends the worker when the process that started it (pid ``parent``) ends
    (even by SIGKILL), so that no orphan is left waiting on a queue whose writing end it holds
    itself.  A parent that ended while the worker was starting, before the request, is caught by
    the check after it.  Elsewhere nothing is done."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        os._exit(0)


@contextlib.contextmanager
def _sigint_blocked():
    """Block SIGINT in this thread while worker processes are started: they inherit the mask and
    so can never be interrupted before their initializer ignores Ctrl-C; a Ctrl-C meanwhile waits
    and is delivered here when the block ends (none is lost)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class ProcessMap:
    """A map over ``jobs`` local processes: this one and ``jobs - 1`` workers (a context manager;
    :meth:`close` ends the workers).

    The items go to the workers in order; while this process waits for the next result in order,
    it takes the last item that no worker has started and runs it itself, so that ``jobs``
    processes work (as ``make -j``) and only ``jobs - 1`` are started.  A worker is handed its
    first item once it has started (imported its modules); until one has, this process runs the
    items in order.  The results are those of the serial map whoever computed them: the same
    function on the same item.

    Parameters
    ----------
    jobs : int
        Processes in all, >= 2 (1 is the serial map).
    preload : sequence of str
        Modules every worker imports when it starts (the work units' modules), while the caller
        goes on with its own work.

    Notes
    -----
    A spawned worker imports the caller's main script again, as :mod:`multiprocessing` does: a
    script that opens a ProcessMap (or calls ``sysid.cli.main`` with ``--jobs``) needs the
    ``if __name__ == "__main__":`` guard.  The console scripts have it.

    Examples
    --------
    >>> with ProcessMap(2) as pmap:                                      # doctest: +SKIP
    ...     list(pmap(abs, [-1, -2, 3]))
    [1, 2, 3]
    """

    def __init__(self, jobs, *, preload=()):
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        if not (isinstance(jobs, int) and jobs >= 2):
            raise ValueError(f"jobs must be an integer >= 2 (1 is the serial map), got {jobs!r}")
        self.jobs = jobs
        self.preload = tuple(preload)
        self._executor = ProcessPoolExecutor(max_workers=jobs - 1, mp_context=get_context("spawn"),
                                             initializer=_init_worker, initargs=(tuple(preload), os.getpid()))
        try:
            with _sigint_blocked():  # each submit starts a worker until there are ``jobs - 1``
                self._started = [self._executor.submit(_noop) for _ in range(jobs - 1)]
        except BaseException:
            self.close()
            raise

    def _ready(self):
        """Some worker has finished starting (its imports done)."""
        return any(f.done() for f in self._started)

    def __call__(self, fn, items):
        return _Shared(self._executor, self._started, fn, list(items)).results()

    def close(self):
        """End the workers, at once.  Whatever one still runs was given up by its map (a map's
        results are consumed, abandoned or interrupted before the map is closed), and waiting for
        idle workers to wind down took 0.3 s, a fixed cost of every command."""
        ex = self._executor
        for p in list((getattr(ex, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):
                p.terminate()
        ex.shutdown(wait=True, cancel_futures=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()


class _Shared:
    """One map's items shared between the workers and this process: each worker is handed the
    first item not yet taken, one at a time (the first once it has started, ``started``: its
    start-up future; the next when its last one is done, from the executor's thread), and this
    process, while it waits for the next result in order, takes the last one (as ``make -j``),
    or the next in order while no worker has started.  Only as many items as workers are ever
    queued: an item in the executor's queue can no longer be taken back, so a long one queued
    behind another, or to a worker still importing, would wait while this process could have
    run it."""

    def __init__(self, executor, started, fn, items):
        self._executor, self._fn, self._items = executor, fn, items
        self._filters = _caller_filters()  # the warnings the caller shows, as it maps
        self._pending = collections.deque(range(len(items)))  # not taken by anyone yet
        self._futures = {}
        self._lock = threading.Lock()
        self._closed = False
        for f in started:  # (at once for a worker that has started)
            f.add_done_callback(self._feed)

    def _feed(self, _done=None):
        with self._lock:
            if self._closed or not self._pending:
                return
            k = self._pending.popleft()
            try:
                f = self._executor.submit(_guarded, self._fn, self._items[k], self._filters)
            except RuntimeError:  # the executor is shutting down (an error or Ctrl-C elsewhere)
                self._pending.appendleft(k)
                return
            self._futures[k] = f
        f.add_done_callback(self._feed)  # (at once, in this thread, if it is already done)

    def _take(self, k):
        """What this process does while item ``k`` is not done: run ``k`` itself when no worker
        has it, else the last item nobody has; returns (index, outcome) or None to wait."""
        with self._lock:
            if k in self._futures:
                if not self._pending:
                    return None
                j = self._pending.pop()
            else:  # k is the first pending item
                j = self._pending.popleft()
        return j, _guarded(self._fn, self._items[j])

    def results(self):
        here = {}  # index -> outcome of the items run in this process
        try:
            for k in range(len(self._items)):
                while k not in here:
                    f = self._futures.get(k)
                    if f is not None and f.done():
                        break
                    taken = self._take(k)
                    if taken is None:
                        break  # k is a worker's and nothing is left to take: wait for it
                    here[taken[0]] = taken[1]
                yield _unwrap(here.pop(k) if k in here else self._futures[k].result())
        finally:  # consumed, abandoned or interrupted: what has not started is not run
            with self._lock:
                self._closed = True
                futures = list(self._futures.values())
            for f in futures:
                f.cancel()


AUTO_JOBS_MAX = 4
"""``--jobs auto`` (the default): this many processes at most (the per-log work of a few logs does not
spread over more)."""


def auto_jobs():
    """The processes of ``--jobs auto``: the CPUs this process may run on, at most
    :data:`AUTO_JOBS_MAX` (1 on a single CPU: everything in this process)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # (not Linux)
        cpus = os.cpu_count() or 1
    return max(1, min(cpus, AUTO_JOBS_MAX))


IDENTIFY_PRELOAD = ("sysid.io.logs", "sysid.identify", "sysid.weights", "sysid.report.render")
"""The modules of identify's work units, which its workers import when they start."""

_PRESTARTED = []  # the ProcessMap of prestart(), until take_prestarted() takes it


def prestart(jobs, *, preload=()):
    """Start a :class:`ProcessMap` now, for a command that will open one after its own imports
    (the console scripts call it before they import the workbench, so that the workers' imports
    overlap the caller's instead of following them); :func:`take_prestarted` hands it over."""
    if jobs >= 2 and not _PRESTARTED:
        _PRESTARTED.append(ProcessMap(jobs, preload=preload))


def discard_prestarted():
    """End the map of :func:`prestart` if no command took it (before the process exits: its
    queues' semaphores are released, which the resource tracker would otherwise report as leaked)."""
    while _PRESTARTED:
        _PRESTARTED.pop().close()


def take_prestarted(jobs, preload):
    """The map of :func:`prestart` if it has ``jobs`` processes and imports ``preload`` (then
    it is the caller's to close), else None; one that does not fit is closed."""
    if not _PRESTARTED:
        return None
    pmap = _PRESTARTED.pop()
    if pmap.jobs == jobs and pmap.preload == tuple(preload):
        return pmap
    pmap.close()
    return None


class DaskMap:
    """A map over the workers of a Dask distributed cluster (a context manager).

    Parameters
    ----------
    address : str
        The scheduler's address, e.g. ``tcp://10.0.0.5:8786`` (``host:port`` alone means tcp).
    timeout : float
        Seconds to wait for the scheduler when connecting.

    Raises
    ------
    InputError
        Dask is not installed (``pip install sysid[dask]``), the address is not one, or no
        scheduler answers there within ``timeout``.
    """

    def __init__(self, address, *, timeout=CONNECT_TIMEOUT):
        from .errors import InputError

        try:
            from distributed import Client
        except ImportError:
            raise InputError(DASK_MISSING) from None
        _check_address(address)  # before a Client exists: a failed one complains when it is collected
        self.address = address
        # connect in a thread bounded by the timeout: a peer that accepts but does not speak Dask's
        # protocol (an HTTP server) kept Client() waiting for ever, and one that answers with other
        # bytes made it read a length of exabytes (MemoryError)
        box = {}

        def connect():
            try:
                with _quiet_dask_logs():
                    box["client"] = Client(address, timeout=timeout, set_as_default=False)
            except BaseException as exc:  # noqa: BLE001 - every failure is reported to the caller below
                box["error"] = exc

        worker = threading.Thread(target=connect, name="sysid-dask-connect", daemon=True)
        worker.start()
        worker.join(timeout + 2.0)
        if worker.is_alive():
            raise InputError(f"no Dask scheduler answered at {address} within {timeout:g} s (something "
                             "accepts connections there but does not speak Dask's protocol)")
        exc = box.get("error")
        if isinstance(exc, (OSError, TimeoutError)):
            raise InputError(f"no Dask scheduler answered at {address} within {timeout:g} s "
                             f"({type(exc).__name__}: {exc})") from None
        if exc is not None:
            raise InputError(f"{address} is not a Dask scheduler ({type(exc).__name__} while connecting: "
                             f"{str(exc)[:120]})") from None
        self._client = box["client"]

    def __call__(self, fn, items):
        items = list(items)
        filters = _caller_filters()
        futures = self._client.map(_guarded, [fn] * len(items), items, [filters] * len(items), pure=False)
        return self._results(futures)

    def _results(self, futures):
        try:
            for f in futures:
                yield _unwrap(f.result())
        finally:
            self._client.cancel(futures)

    def close(self):
        """Disconnect (the cluster goes on)."""
        with _quiet_dask_logs(), contextlib.suppress(Exception):
            self._client.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        self.close()


def _check_address(address):
    """Refuse what is not a scheduler address (``scheme://host:port``, ``host:port``: tcp)."""
    from distributed.comm import parse_address
    from distributed.comm.registry import get_backend

    from .errors import InputError

    try:
        scheme, location = parse_address(address)
        backend = get_backend(scheme)
        try:
            _, port = backend.get_address_host_port(location)
        except NotImplementedError:  # (inproc://: no port)
            port = 1
        if not 0 < int(port) < 65536:
            raise ValueError(f"port {port} is not in 1-65535")
    except (ValueError, TypeError) as exc:
        raise InputError(f"{address!r} is not a scheduler address (expected tcp://HOST:PORT): {exc}") from None


@contextlib.contextmanager
def _quiet_dask_logs():
    """distributed logs its connection attempts and shutdown on stderr; the caller reports failures."""
    import logging

    loggers = [logging.getLogger(name) for name in ("distributed", "distributed.client", "distributed.comm")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)
