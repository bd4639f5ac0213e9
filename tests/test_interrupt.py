"""Ctrl-C at any moment of the console scripts (importing, ingesting, fitting, at the end): one line
on stderr and exit 130 (0 if the run had already finished), never a traceback; an interrupted run
leaves no --out folder and no staging sibling."""

import json
import os
import signal
import subprocess
import sys
import time
import types
from importlib.metadata import entry_points
from pathlib import Path

import pytest

import sysid.cli as cli
from helpers import make_log, row

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_LOGS = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "data").glob("*.csv"))


def console(name):
    """The installed console script (next to this python), else pip's wrapper of its entry point."""
    script = Path(sys.executable).with_name(name)
    if script.exists():
        return [str(script)]
    (ep,) = entry_points(group="console_scripts", name=name)
    return [sys.executable, "-c", f"import sys; from {ep.module} import {ep.attr}; sys.exit({ep.attr}())"]


def _importing(pid):
    """Whether the process has mapped numpy's extension: it is importing sysid.cli, past the
    interpreter's own start-up (site), where no code of the package runs yet; None without /proc."""
    try:
        return "numpy" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return None


def interrupt(cmd, *, delay=0.0, after_import=False, after_line=None, unbuffered=False):
    """Run ``cmd`` from the repository root and send SIGINT ``delay`` seconds after the start, after
    the import of numpy began (``after_import``), or after a line of stdout starting with
    ``after_line``; return (returncode, stdout, stderr)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1") if unbuffered else None
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        seen = []
        if after_import:  # under load the interpreter's start-up alone can take longer than a delay
            deadline = time.monotonic() + 60
            while _importing(p.pid) is False and p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.002)
        if after_line is not None:
            for line in p.stdout:
                seen.append(line)
                if line.startswith(after_line):
                    break
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, "".join(seen) + out, err


@pytest.mark.parametrize("when", [0.0, 0.1, 0.25, 0.55, "fit"])  # importing numpy, scipy, ... (~1 s); the fit
def test_ctrl_c_while_identify_runs(tmp_path, when):
    assert len(SAMPLE_LOGS) == 3
    out = tmp_path / "res"
    cmd = console("identify") + SAMPLE_LOGS + ["--out", str(out)]
    if when == "fit":  # 1 s after the ingest table: the fit takes ~8 s
        code, stdout, err = interrupt(cmd, after_line=SAMPLE_LOGS[-1], delay=1.0, unbuffered=True)
        assert "ARMAX" not in stdout  # the identification table comes after the fit
    else:
        code, stdout, err = interrupt(cmd, after_import=True, delay=when)
    assert "Traceback" not in err, err
    assert err == "interrupted: nothing written\n", err
    assert code == 130  # identify data/*.csv takes ~11 s: it cannot have finished
    assert not out.exists() and list(tmp_path.iterdir()) == []  # no result folder, no .tmp sibling


def test_ctrl_c_once_the_results_are_written(tmp_path):
    out = tmp_path / "res"
    code, stdout, err = interrupt(console("sysid") + ["inspect", *SAMPLE_LOGS, "--out", str(out)],
                                  after_line="wrote ")
    assert "Traceback" not in err, err
    if code == 0:  # the run had finished before the signal came
        assert err == ""
    else:
        assert code == 130
        assert err.count("\n") == 1 and err.startswith("interrupted: ") and "already been written" in err, err
        assert "nothing written" not in err
    assert [f["path"] for f in json.loads((out / "ingest.json").read_text())["files"]] == SAMPLE_LOGS
    assert [p.name for p in tmp_path.iterdir()] == ["res"]


def test_console_scripts_pass_exit_codes_through(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("")
    res = subprocess.run(console("identify") + [str(bad), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "empty" in res.stderr
    res = subprocess.run([sys.executable, "-m", "sysid", "--version"], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.strip() == "sysid 0.1.0"


def test_importing_sysid_is_light():
    """The console scripts install their Ctrl-C handler before numpy & co. are imported."""
    code = ("import sys; import sysid._entry, signal; "
            "assert signal.getsignal(signal.SIGINT) is sysid._entry._on_sigint; "
            "print(sorted(m for m in ('numpy', 'scipy', 'pandas', 'control', 'sysid.cli') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def test_the_lazy_package_exports_every_name():
    """sysid's names load on first use; ``identify`` stays the function when the submodule of the same
    name is imported first (as ``from sysid.identify import ...`` does)."""
    code = """if True:
        import sys
        from sysid.identify import IdentifyOptions
        import sysid
        assert 'numpy' in sys.modules
        assert callable(sysid.identify) and sysid.identify.__module__ == 'sysid.identify'
        from sysid import identify
        assert identify is sys.modules['sysid.identify'].identify
        for name in sysid.__all__:
            exec(f'from sysid import {name}')
            assert getattr(sysid, name) is not None
        assert set(sysid.__all__) <= set(dir(sysid)) and sysid.__version__ == '0.1.0'
        from sysid import validate  # a submodule, not an exported name
        assert validate.__name__ == 'sysid.validate'
        try:
            sysid.no_such_name
        except AttributeError as exc:
            assert 'no_such_name' in str(exc)
        else:
            raise AssertionError('no AttributeError')
        print('ok')
    """
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_an_interruption_after_the_move_into_place_says_the_results_are_written(tmp_path, capsys, monkeypatch):
    """write_results defers Ctrl-C while it moves the folder into place; surfacing right after, the
    interruption must not claim that nothing was written."""
    real = cli.write_results

    def interrupted_after_the_move(*args, **kwargs):
        real(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "write_results", interrupted_after_the_move)
    log = make_log(tmp_path / "l.csv", [row(k, k) for k in range(400)])
    out = tmp_path / "o"
    assert cli.main(["inspect", str(log), "--out", str(out)]) == 130
    assert capsys.readouterr().err == f"interrupted: 1 file(s) had already been written (to {out})\n"
    (written,) = json.loads((out / "ingest.json").read_text())["files"]
    assert written["path"] == str(log) and written["kept"] == 400
    monkeypatch.setattr(cli, "write_results", real)
    assert cli.main(["inspect", str(log), "--out", str(out)]) == 0  # the record is per command
    assert capsys.readouterr().err == ""


FAKE_CLI = """if True:
    import signal, sys, time, types

    cli = types.ModuleType("sysid.cli")  # a stand-in for sysid.cli: no numpy & co. to import
    cli._INTERRUPT_REPORTED = False
    cli._interrupted_message = lambda: "interrupted: nothing written"

    def report():
        print("caught", flush=True)
        print("interrupted: nothing written", file=sys.stderr)
        cli._INTERRUPT_REPORTED = True
        return 130

    class Finaliser:
        def __del__(self):  # Ctrl-C while a finaliser runs: its KeyboardInterrupt would be lost
            signal.raise_signal(signal.SIGINT)
            for _ in range(1000):
                pass

    def lost_in_a_finaliser(argv):
        try:
            Finaliser()
            time.sleep(2)
            return 0
        except KeyboardInterrupt:
            return report()

    def swallowed(argv):  # a library that catches what the interrupt was turned into
        t0, ready = time.monotonic(), False
        while time.monotonic() - t0 < 5:
            try:  # "ready" inside: the first Ctrl-C, sent after it, is raised in here
                if not ready:
                    ready = True
                    print("ready", flush=True)
                while time.monotonic() - t0 < 5:
                    time.sleep(0.01)
            except KeyboardInterrupt:
                pass
        return 0

    cli.main = {COMMAND}
    sys.modules["sysid.cli"] = cli
    import sysid._entry
    sysid._entry.main()
"""


def test_a_ctrl_c_lost_in_a_finaliser_is_delivered_again():
    res = subprocess.run([sys.executable, "-c", FAKE_CLI.replace("{COMMAND}", "lost_in_a_finaliser")],
                         capture_output=True, text=True, timeout=60)
    assert res.stderr == "interrupted: nothing written\n"  # no 'Exception ignored in ...'
    assert res.returncode == 130 and res.stdout == "caught\n"


def test_a_second_ctrl_c_ends_a_command_that_lost_the_first():
    p = subprocess.Popen([sys.executable, "-c", FAKE_CLI.replace("{COMMAND}", "swallowed")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline() == "ready\n"
        p.send_signal(signal.SIGINT)
        time.sleep(0.05)
        p.send_signal(signal.SIGINT)  # while the first unwinds: ignored (0.95 s to spare under load)
        time.sleep(0.3)
        assert p.poll() is None
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)  # more than a second later: the first was lost
        out, err = p.communicate(timeout=3)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130 and err == "interrupted: nothing written\n"


def test_a_ctrl_c_turned_into_another_error_is_an_interruption(tmp_path, capsys, monkeypatch):
    """An extension module interrupted while it is imported raises ImportError, not KeyboardInterrupt."""
    def interrupted_import(args):
        raise ImportError("PyCapsule_Import could not import module 'datetime'")

    monkeypatch.setattr(cli, "_ingest", interrupted_import)
    monkeypatch.setitem(sys.modules, "sysid._entry", types.SimpleNamespace(interrupted=lambda: True))
    log = make_log(tmp_path / "l.csv", [row(k, k) for k in range(400)])
    assert cli.main(["inspect", str(log)]) == 130
    assert capsys.readouterr().err == "interrupted: nothing written\n"
    monkeypatch.setitem(sys.modules, "sysid._entry", types.SimpleNamespace(interrupted=lambda: False))
    assert cli.main(["inspect", str(log)]) == 1  # without a Ctrl-C it is a failure to report
    assert "ImportError" in capsys.readouterr().err
