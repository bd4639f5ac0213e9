"""--jobs N and --scheduler ADDRESS: the per-log work (ingest, the refits of the uncertainty stage)
in local worker processes or on a Dask cluster gives the results of --jobs 1 bit for bit; errors
of a work unit arrive whole; Dask missing or unreachable is one line and exit 2; Ctrl-C during
--jobs 2 is one line, exit 130, and leaves no worker behind.

Expensive things are made once: the logs, one process pool, the --jobs 1 run the others are
compared with, and (conftest) one LocalCluster on the loopback address, torn down at the end.
"""

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import sysid.parallel as parallel
from helpers import make_log, row
from sysid.cli import identify_main, main
from sysid.errors import LogFormatError
from sysid.io import read_logs
from sysid.parallel import DaskMap, ProcessMap
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, simulate


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """Two short balance logs with link faults (a refit on each)."""
    d = tmp_path_factory.mktemp("logs")
    return [str(simulate(ExperimentConfig(experiment="balance", seconds=12, link=SAMPLE_FAULTS), seed=s).write(
        d / f"bal{s}.csv")) for s in (21, 22)]


@pytest.fixture(scope="module")
def pool():
    with ProcessMap(2, preload=("sysid.io.logs",)) as pmap:
        yield pmap


@pytest.fixture(scope="module")
def cluster(dask_cluster):  # (conftest: one LocalCluster on 127.0.0.1 for the session, closed at its end)
    return dask_cluster


FAST = ["--armax", "4", "4", "4", "3", "--bj", "2", "2", "2", "3", "1", "--no-design", "-q"]  # smaller fits


def _identify(argv, out):
    """identify ``argv --out out`` with smaller orders and no design: the exit code."""
    return identify_main([*map(str, argv), "--out", str(out), *FAST])


def _files(folder):
    """Every result file's bytes (the .mat files by their content: savemat stamps the time)."""
    from scipy.io import loadmat

    out = {}
    for p in sorted(Path(folder).rglob("*")):
        if p.is_file():
            rel = p.relative_to(folder).as_posix()
            if p.suffix == ".mat":
                m = loadmat(p, squeeze_me=False)
                out[rel] = repr({k: v for k, v in m.items() if not k.startswith("__")})
            else:
                out[rel] = p.read_bytes()
    return out


@pytest.fixture(scope="module")
def serial_run(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("jobs1") / "out"
    assert _identify(logs, out) == 0
    return _files(out)


def test_identify_with_two_processes_is_bit_identical(logs, serial_run, tmp_path):
    assert _identify([*logs, "--jobs", "2"], tmp_path / "o") == 0
    got = _files(tmp_path / "o")
    assert "uncertainty.json" in got and "figures/uncertainty_tilt.png" in got
    assert got == serial_run
    weights = json.loads(got["uncertainty.json"])["models"]
    assert weights["tilt"]["models"]["refits"] == 2  # one refit per balance log: the refits ran


def test_identify_on_a_dask_cluster_is_bit_identical(logs, serial_run, cluster, tmp_path):
    assert _identify([*logs, "--scheduler", cluster.scheduler_address], tmp_path / "o") == 0
    assert _files(tmp_path / "o") == serial_run


def test_read_logs_in_worker_processes_is_the_serial_dataset(logs, pool, cluster):
    serial = read_logs(logs)
    with DaskMap(cluster.scheduler_address) as dmap:
        for mapped in (read_logs(logs, map=pool), read_logs(logs, map=dmap)):
            assert mapped.report.to_dict() == serial.report.to_dict()
            for a, b in zip(serial.logs, mapped.logs):
                assert len(a.segments) == len(b.segments)
                for s, t in zip(a.segments, b.segments):
                    assert (s.index, s.t_start, s.used) == (t.index, t.t_start, t.used)
                    assert list(s.signals) == list(t.signals)
                    for name in s.signals:
                        assert np.array_equal(s.signals[name], t.signals[name])
                        assert not t.signals[name].flags.writeable  # as read: immutable
                    with pytest.raises(TypeError):
                        t.signals["u"] = None


def test_a_work_units_error_arrives_whole(tmp_path, pool, cluster):
    """LogFormatError does not unpickle by itself (its constructor takes the path and the message):
    through either map it is raised with its type, message and attributes, as serially."""
    good = make_log(tmp_path / "good.csv", [row(k, k) for k in range(400)])
    bad = make_log(tmp_path / "bad.csv", [row(k, k) for k in range(10)], experiment=None)
    with pytest.raises(LogFormatError) as serial:
        read_logs([good, bad])
    with DaskMap(cluster.scheduler_address) as dmap:
        for m in (pool, dmap):
            with pytest.raises(LogFormatError) as mapped:
                read_logs([good, bad], map=m)
            assert str(mapped.value) == str(serial.value) and mapped.value.path == serial.value.path


def test_a_failure_that_cannot_travel_is_named(pool):
    assert list(pool(abs, [-1, 2])) == [1, 2]
    with pytest.raises(RuntimeError, match="Unpicklable: "):
        list(pool(_raises_unpicklable, [1]))


class Unpicklable(Exception):
    def __init__(self, what):
        super().__init__(what)
        self.handle = lambda: None  # a lambda does not pickle


def _raises_unpicklable(x):
    raise Unpicklable(f"lambda {x}")


def _blas_threads(_):
    from threadpoolctl import threadpool_info

    return sorted({i["num_threads"] for i in threadpool_info()}), os.environ.get("OPENBLAS_NUM_THREADS")


def test_workers_have_one_blas_thread_and_ignore_ctrl_c(pool):
    worker = pool._executor  # (the map itself may run an item here: ask the worker directly)
    threads, env = worker.submit(_blas_threads, None).result()
    assert threads == [1] and env == "1"
    assert worker.submit(_sigint_handler, None).result() == "ignored"


def test_this_process_works_too(pool):
    """--jobs 2 is this process and one worker: both run items, the results come in order."""
    _wait_ready(pool)
    pids = list(pool(_slow_pid, range(6)))
    assert [i for i, _ in pids] == list(range(6))
    ran = {p for _, p in pids}
    assert len(ran) == 2 and os.getpid() in ran
    with pytest.raises(ValueError, match="jobs must be an integer >= 2"):
        ProcessMap(1)


def _slow_pid(i):
    time.sleep(0.2)
    return i, os.getpid()


def _wait_ready(pmap, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not pmap._ready():
        assert time.monotonic() < deadline, "the worker did not start"
        time.sleep(0.05)


def test_items_run_here_until_a_worker_has_started():
    """A worker still importing its modules takes no item (one queued to it could neither run here
    nor be taken back): the first items run in this process, in order, the rest go to the worker
    once it is ready."""
    with ProcessMap(2, preload=("sysid.identify", "sysid.weights", "sysid.report.model_figures")) as pmap:
        assert not pmap._ready()  # those imports take seconds
        first = pmap(_slow_pid, range(2))
        assert not pmap._ready() and next(first) == (0, os.getpid())
        _wait_ready(pmap)
        rest = list(first)  # item 1: the worker's now, or this process' while it waits
        assert rest[0][0] == 1
        pids = list(pmap(_slow_pid, range(6)))
        assert [i for i, _ in pids] == list(range(6)) and len({p for _, p in pids}) == 2


def _sigint_handler(_):
    return "ignored" if signal.getsignal(signal.SIGINT) is signal.SIG_IGN else "not ignored"


def _closed_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed once the socket is: nothing listens there


def test_an_unreachable_scheduler_is_bad_input_within_the_timeout(logs, tmp_path, capsys):
    out = tmp_path / "o"
    address = f"tcp://127.0.0.1:{_closed_port()}"
    t0 = time.monotonic()
    assert _identify([*logs, "--scheduler", address, "--scheduler-timeout", "1"], out) == 2
    assert time.monotonic() - t0 < 15
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: --scheduler {address}: no Dask scheduler answered")
    assert not out.exists()
    for bad, says in (("127.0.0.1", "missing port"), ("udp://127.0.0.1:1", "unknown address scheme"),
                      ("tcp://127.0.0.1:70000", "port 70000")):
        assert _identify([*logs, "--scheduler", bad], out) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "is not a scheduler address" in err and says in err, err
    assert _identify([*logs, "--scheduler", address, "--jobs", "2"], out) == 2
    assert "exclude each other" in capsys.readouterr().err and not out.exists()


def _serve(reply):
    """A loopback TCP server that accepts and answers every connection with ``reply`` (None: says
    nothing and keeps it open): (port, stop)."""
    import socket

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    stop, held = threading.Event(), []

    def loop():
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                continue
            held.append(conn)
            if reply is not None:
                with contextlib.suppress(OSError):
                    conn.sendall(reply)

    threading.Thread(target=loop, daemon=True).start()

    def close():
        stop.set()
        for c in held:
            c.close()
        srv.close()

    return srv.getsockname()[1], close


@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 400 Bad Request\r\n\r\n" * 4],
                         ids=["silent", "http"])
def test_a_server_that_is_not_dask_is_bad_input_within_the_timeout(logs, tmp_path, capsys, reply):
    """Found by the hostile tester: an HTTP server there made identify hang past the timeout, and
    another reply made Dask read an exabyte length (MemoryError, exit 1 'please report')."""
    port, close = _serve(reply)
    try:
        out = tmp_path / "o"
        t0 = time.monotonic()
        assert _identify([*logs, "--scheduler", f"tcp://127.0.0.1:{port}", "--scheduler-timeout", "2"], out) == 2
        assert time.monotonic() - t0 < 20
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and ("Dask" in err) and "Traceback" not in err, err
        assert not out.exists()
    finally:
        close()


def test_without_dask_the_scheduler_says_how_to_install_it(logs, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    out = tmp_path / "o"
    assert _identify([*logs, "--scheduler", "tcp://127.0.0.1:8786"], out) == 2
    assert capsys.readouterr().err == ("error: --scheduler tcp://127.0.0.1:8786: Dask is not installed: "
                                       "pip install sysid[dask]\n")
    assert not out.exists()
    assert _identify([*logs, "--no-uncertainty"], out) == 0  # nothing else needs it


def test_jobs_must_be_a_number_of_processes(logs, capsys):
    for bad in ("0", "-1", "two", "1000"):
        with pytest.raises(SystemExit) as exit_:
            main(["inspect", logs[0], "--jobs", bad])
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and err.count("\n") == 1 and "--jobs" in err


def _children(pid):
    kids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError, IndexError):
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    kids.append(int(d.name))
    return kids


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_ctrl_c_during_jobs_2_is_one_line_and_ends_the_workers(logs, tmp_path):
    """A terminal's Ctrl-C goes to the whole process group (the workers too): while the workers fit
    the refits, it is one line, exit 130, nothing written, no traceback from any worker, and no
    worker left."""
    out = tmp_path / "res"
    cmd = [sys.executable, "-m", "sysid", "identify", *logs, "--jobs", "2", "--out", str(out), "--no-design"]  # paper orders: slower refits
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
                         env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        for line in p.stdout:  # the models' table: the refits run
            if line.startswith("tilt "):
                break
        time.sleep(0.3)
        workers = _children(p.pid)
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert len(workers) >= 2  # the worker and the multiprocessing resource tracker
    assert p.returncode == 130 and err == "interrupted: nothing written\n", err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    deadline = time.monotonic() + 10
    while any(map(_running, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [k for k in workers if _running(k)]


def _running(pid):
    """The process exists and is not a zombie (ended, waiting for its new parent to reap it)."""
    try:
        return (Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]) != "Z"
    except OSError:
        return False


def test_a_prestarted_map_is_taken_when_it_fits_and_ended_otherwise():
    """The console scripts start identify's workers before their own imports (parallel.prestart):
    the command takes that map when its jobs and preload are the ones it wants; another is ended."""
    parallel.prestart(2, preload=("sysid.io.logs",))
    pmap = parallel.take_prestarted(2, ("sysid.io.logs",))
    try:
        assert isinstance(pmap, ProcessMap) and parallel.take_prestarted(2, ("sysid.io.logs",)) is None
        assert list(pmap(abs, [-1, -2])) == [1, 2]
    finally:
        pmap.close()
    parallel.prestart(2, preload=("sysid.io.logs",))
    workers = list(parallel._PRESTARTED[0]._executor._processes.values())
    assert parallel.take_prestarted(3, ("sysid.io.logs",)) is None  # not the map wanted: ended
    parallel.prestart(2, preload=())
    parallel.discard_prestarted()
    assert parallel._PRESTARTED == []
    for w in workers:
        w.join(10)
        assert not w.is_alive()


def test_a_worker_whose_caller_ended_while_it_started_exits():
    """PR_SET_PDEATHSIG asked for after the caller has gone would never fire: the worker checks."""
    code = ("import os, sys; from sysid import parallel; "
            "parallel._die_with_parent(os.getppid() + 1); print('still here')")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "still here" not in res.stdout
