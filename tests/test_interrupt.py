"""Ctrl-C at any moment of the console scripts (importing, ingesting, fitting, at the end): one line
on stderr and exit 130 (0 if the run had already finished), never a traceback; an interrupted run
leaves no --out folder and no staging sibling."""

import signal
import subprocess
import sys
import time
from importlib.metadata import entry_points
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_LOGS = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "data").glob("*.csv"))


def console(name):
    """The installed console script (next to this python), else pip's wrapper of its entry point."""
    script = Path(sys.executable).with_name(name)
    if script.exists():
        return [str(script)]
    (ep,) = entry_points(group="console_scripts", name=name)
    return [sys.executable, "-c", f"import sys; from {ep.module} import {ep.attr}; sys.exit({ep.attr}())"]


def interrupt(cmd, *, delay=None, after_line=None):
    """Run ``cmd`` from the repository root and send SIGINT after ``delay`` seconds or as soon as a
    line of stdout starts with ``after_line``; return (returncode, stdout, stderr)."""
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen = []
        if delay is not None:
            time.sleep(delay)
            p.send_signal(signal.SIGINT)
        else:
            for line in p.stdout:
                seen.append(line)
                if line.startswith(after_line):
                    p.send_signal(signal.SIGINT)
                    break
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, "".join(seen) + out, err


@pytest.mark.parametrize("delay", [0.05, 0.15, 0.3, 0.6, 3.0])  # importing (numpy, scipy, ...), ingest, the fit
def test_ctrl_c_while_identify_runs(tmp_path, delay):
    assert len(SAMPLE_LOGS) == 3
    out = tmp_path / "res"
    code, stdout, err = interrupt(console("identify") + SAMPLE_LOGS + ["--out", str(out)], delay=delay)
    assert "Traceback" not in err, err
    assert err == "interrupted: nothing written\n", err
    assert code == 130  # identify data/*.csv takes ~11 s: it cannot have finished
    assert not out.exists() and list(tmp_path.iterdir()) == []  # no result folder, no .tmp sibling
    if delay >= 3:  # the signal came during the fit, after the ingest table
        assert "nxtway_gs_yaw_seed3.csv" in stdout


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
    assert (out / "ingest.json").is_file() and [p.name for p in tmp_path.iterdir()] == ["res"]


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
        from sysid.identify import load_signal_levels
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
    import sysid.cli as cli
    from conftest import make_log, row

    real = cli.write_results

    def interrupted_after_the_move(*args, **kwargs):
        real(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "write_results", interrupted_after_the_move)
    log = make_log(tmp_path / "l.csv", [row(k, k) for k in range(400)])
    out = tmp_path / "o"
    assert cli.main(["inspect", str(log), "--out", str(out)]) == 130
    assert capsys.readouterr().err == f"interrupted: 1 file(s) had already been written (to {out})\n"
    assert (out / "ingest.json").is_file()
    monkeypatch.setattr(cli, "write_results", real)
    assert cli.main(["inspect", str(log), "--out", str(out)]) == 0  # the record is per command
    assert capsys.readouterr().err == ""
