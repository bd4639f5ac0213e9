"""CLI contract: exit codes, one-line errors, no partial output, ingest.json layout."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sysid.cli as cli
from helpers import make_log, row
from sysid.cli import identify_main, main
from sysid.io.report import FileReport

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture
def faulty_log(tmp_path):
    lines = [row((65530 + k) % 65536, k) for k in range(400)]
    del lines[100:103]  # 3 lost
    lines.insert(50, lines[49])  # duplicate
    lines[200] = "garbage\x00"  # corrupts k = 202 (one more lost sample)
    return make_log(tmp_path / "f.csv", lines)


def test_inspect_prints_table_and_writes_json(tmp_path, faulty_log, capsys):
    out = tmp_path / "out"
    assert main(["inspect", str(faulty_log), "--out", str(out), "--min-segment", "0.1"]) == 0
    text = capsys.readouterr().out
    assert "missing" in text and "corrupt lines skipped: line" in text
    doc = json.loads((out / "ingest.json").read_text())
    f = doc["files"][0]
    assert (f["kept"], f["missing_samples"], f["duplicates"], f["conflicts"]) == (396, 4, 1, 0)
    assert f["corrupt_lines"] == [{"line": 204, "reason": "stray bytes (character '\\x00')"}]
    assert [(s["start"], s["length"]) for s in f["segments"]] == [(0, 100), (103, 99), (203, 197)]
    assert FileReport.from_dict(f).to_dict() == f  # ingest.json reads back


def test_identify_writes_ingest_json(tmp_path, faulty_log, capsys):
    out = tmp_path / "o"
    assert identify_main([str(faulty_log), "--min-segment", "0.1", "--out", str(out), "--no-uncertainty",
                          "--no-design"]) == 0
    assert main(["inspect", str(faulty_log), "--min-segment", "0.1", "--out", str(tmp_path / "i")]) == 0
    ingest = json.loads((out / "ingest.json").read_text())
    assert ingest == json.loads((tmp_path / "i" / "ingest.json").read_text())  # identify's is inspect's
    assert ingest["files"][0]["path"] == str(faulty_log) and ingest["files"][0]["used_samples"] == 396
    doc = json.loads((out / "models.json").read_text())
    assert set(doc["models"]) == {"tilt", "wheel", "motor"} and doc["skipped"] == [{"model": "yaw",
                                                                                      "reason": "no yaw logs"}]
    # the signal levels: standard deviations of each segment's deviations from its mean, pooled
    k = np.delete(np.arange(400), [100, 101, 102, 202])  # lost: 100-102 and the corrupt line's sample
    segments = (k[k < 100], k[(k > 102) & (k < 202)], k[k > 202])

    def level(signal):
        return np.std(np.concatenate([signal(s) - np.mean(signal(s)) for s in segments]))

    levels = doc["signal_levels"]
    assert levels["u"] == pytest.approx(level(lambda k: (np.sin(0.1 * k) + np.cos(0.1 * k)) / 2), rel=1e-4)
    assert levels["phi_dot"] == pytest.approx(level(lambda k: np.sin(0.05 * k)), rel=1e-4)
    assert levels["theta_dot"] == pytest.approx(level(lambda k: (0.01 * k + 0.02 * k) / 2), rel=1e-4)
    assert {f.name for f in tmp_path.iterdir()} == {"f.csv", "o", "i"}
    assert sorted(p.name for p in out.iterdir()) == [".sysid-results", "figures", "ingest.json", "models.json", "models.mat",
                                                       "report.html"]


@pytest.mark.parametrize("content", [b"", b"\x00\x01\x02" * 100, b"# Ts: 0.005\n# experiment: balance\na,b\n1,2\n"])
def test_bad_input_exit_2_no_output(tmp_path, content, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_bytes(content)
    out = tmp_path / "out"
    assert main(["identify", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and str(bad) in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_one_bad_file_among_good_writes_nothing(tmp_path, faulty_log, capsys):
    out = tmp_path / "out"
    assert main(["identify", str(faulty_log), str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    assert "missing.csv: no such file" in capsys.readouterr().err
    assert not out.exists()


def test_console_script_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("")
    res = subprocess.run([sys.executable, "-m", "sysid.cli", "inspect", str(bad)], capture_output=True, text=True)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and "empty" in res.stderr


def test_unusable_out_is_a_usage_error_before_any_work(tmp_path, faulty_log, capsys, monkeypatch):
    def no_work(args):  # the logs must not even be read
        raise AssertionError("ingest ran before --out was checked")

    monkeypatch.setattr(cli, "_ingest", no_work)
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep me")
    for out in (a_file, user):
        assert identify_main([str(faulty_log), "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"error: --out {out}") and "Traceback" not in err
    assert a_file.read_text() == "x" and [p.name for p in user.iterdir()] == ["notes.txt"]


def test_ctrl_c_ends_with_one_line_and_exit_130(tmp_path, faulty_log, capsys, monkeypatch):
    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_ingest", interrupted)
    assert main(["inspect", str(faulty_log), "--out", str(tmp_path / "o")]) == 130
    err = capsys.readouterr().err
    assert err == "interrupted: nothing written\n" and not (tmp_path / "o").exists()


def test_the_same_log_given_twice_is_refused(tmp_path, faulty_log, capsys):
    """Read twice it would double N and shrink every standard error by sqrt(2): exit 2, the file named."""
    os.symlink(faulty_log, tmp_path / "alias.csv")
    for second in (str(faulty_log), str(tmp_path / "alias.csv")):
        assert main(["inspect", str(faulty_log), second]) == 2
        err = capsys.readouterr().err
        assert "given twice" in err and err.count("\n") == 1


@pytest.mark.parametrize("ts", ["inf", "1e-300", "nan", "-0.005", "1e9"])
def test_a_sampling_interval_out_of_range_is_bad_input(tmp_path, ts, capsys):
    lines = [row(k, k) for k in range(400)]
    log = make_log(tmp_path / "t.csv", lines, Ts=ts)
    assert main(["inspect", str(log)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "metadata Ts must be a sampling interval" in err and str(log) in err
    with pytest.raises(SystemExit) as exit_:  # argparse's own usage error
        identify_main([str(make_log(tmp_path / "ok.csv", lines)), "--Ts", ts, "--out", str(tmp_path / "o")])
    assert exit_.value.code == 2
    assert "--Ts" in capsys.readouterr().err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("flag,value", [("--u-limit", "-3"), ("--u-limit", "inf"), ("--min-segment", "nan"),
                                        ("--min-segment", "-1"), ("--armax", "700 7 7 3"), ("--bj", "3 3 3 -7 1"),
                                        ("--max-iter", "100000000"), ("--max-fill", "0"), ("--confidence", "7"),
                                        ("--tol", "nan"), ("--motor-delay", "inf"), ("--yaw-delay", "1e6"),
                                        ("--scheduler-timeout", "1e11")])
def test_numeric_options_are_checked_before_any_work(tmp_path, faulty_log, capsys, flag, value):
    with pytest.raises(SystemExit) as exit_:
        identify_main([str(faulty_log), flag, *value.split(), "--out", str(tmp_path / "o")])
    assert exit_.value.code == 2
    assert flag in capsys.readouterr().err and not (tmp_path / "o").exists()


def test_logs_without_a_usable_segment_are_bad_input(tmp_path, faulty_log, capsys):
    out = tmp_path / "o"
    assert identify_main([str(faulty_log), "--min-segment", "100", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--min-segment 100" in err and "nothing to identify" in err and not out.exists()
    assert err.startswith("error: balance log too short: no segment of ") and err.count("\n") == 1


def test_a_too_short_log_is_named_in_the_users_terms(tmp_path, capsys):
    short = make_log(tmp_path / "short.csv", [row(k, k) for k in range(43)])
    out = tmp_path / "o"
    assert identify_main([str(short), "--out", str(out)]) == 2
    assert capsys.readouterr().err == (f"error: balance log too short: no segment of {short} is at least --min-segment "
                                       "1 s long (the longest has 0.215 s): nothing to identify\n")
    assert not out.exists()
    yaw = make_log(tmp_path / "y.csv", [row(k, k) for k in range(60)], experiment="yaw")
    assert identify_main([str(short), str(yaw), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: balance and yaw logs too short: no segment of {short}, {yaw} is at least")
    assert "(the longest has 0.3 s)" in err and err.count("\n") == 1 and not out.exists()


def test_validate_on_too_short_logs_is_bad_input(tmp_path, capsys):
    models = tmp_path / "models.json"
    models.write_text('{"Ts": 0.005, "models": {}}')
    short = make_log(tmp_path / "short.csv", [row(k, k) for k in range(43)])
    assert main(["validate", str(models), str(short), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: balance log too short") and err.endswith("nothing to validate\n")
    assert not (tmp_path / "o").exists()


def test_a_stuck_counter_is_bad_input_and_says_so(tmp_path, capsys):
    stuck = make_log(tmp_path / "stuck.csv", [row(7, k) for k in range(400)])
    out = tmp_path / "o"
    assert identify_main([str(stuck), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {stuck}: the packet counter (seq) is stuck: all 400 rows have the same seq")
    assert err.count("\n") == 1 and not out.exists()
    # also next to a good log: a log of one packet is broken, not merely short
    good = make_log(tmp_path / "good.csv", [row(k, k) for k in range(400)])
    assert identify_main([str(good), str(stuck), "--out", str(out)]) == 2
    assert "stuck" in capsys.readouterr().err and not out.exists()
    # without '# Ts' the reader already refuses it (no two rows to infer Ts from)
    no_ts = make_log(tmp_path / "stuck_no_ts.csv", [row(7, k) for k in range(400)], Ts=None)
    assert identify_main([str(no_ts), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(no_ts) in err and "seq" in err and err.count("\n") == 1 and not out.exists()


@pytest.mark.parametrize("detrend", ["none", "constant", "linear"])
def test_a_constant_output_is_reported_with_its_logged_value(tmp_path, capsys, detrend):
    lines = []
    for k in range(400):
        fields = row(k, k).split(",")
        fields[6] = "0.250000"  # phi_dot
        lines.append(",".join(fields))
    log = make_log(tmp_path / "c.csv", lines)
    assert identify_main([str(log), "--detrend", detrend, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "signal 'phi_dot' is constant (0.25)" in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def _not_a_models_json(tmp_path):
    """(argument, what the one line must say) for models arguments that are not a models.json."""
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    result_dir = tmp_path / "run"
    result_dir.mkdir()
    (result_dir / "models.json").write_text('{"models": {}}')
    (tmp_path / "notes.txt").write_text("hello\n")
    (tmp_path / "ingest.json").write_text('{"files": []}')
    (tmp_path / "list.json").write_text('{"models": [1, 2]}')
    (tmp_path / "latin1.json").write_bytes(b'{"models": "\xe9"}')
    return [
        (empty_dir, f"{empty_dir}: is a folder, expected a models.json written by identify\n"),
        (result_dir, f"{result_dir}: is a folder, expected a models.json written by identify; "
                     f"did you mean {result_dir / 'models.json'}?\n"),
        (tmp_path / "missing.json", f"{tmp_path / 'missing.json'}: no such file"),
        (tmp_path / "notes.txt", f"{tmp_path / 'notes.txt'}: not valid JSON"),
        (tmp_path / "ingest.json", f"{tmp_path / 'ingest.json'}: expected a models.json"),
        (tmp_path / "list.json", f"{tmp_path / 'list.json'}: not a models.json written by identify"),
        (tmp_path / "latin1.json", f"{tmp_path / 'latin1.json'}: not UTF-8 text"),
    ]


@pytest.mark.parametrize("command", ["validate", "design"])
def test_a_models_argument_that_is_not_a_models_json_is_bad_input(tmp_path, faulty_log, capsys, monkeypatch,
                                                                  command):
    def no_work(*args):
        raise AssertionError("work started before the models argument was checked")

    monkeypatch.setattr(cli, "_ingest", no_work)
    monkeypatch.setattr(cli, "_design_into", no_work)
    out = tmp_path / "o"
    for models, says in _not_a_models_json(tmp_path):
        argv = [command, str(models)] + ([str(faulty_log)] if command == "validate" else []) + ["--out", str(out)]
        assert main(argv) == 2, models
        err = capsys.readouterr().err
        assert err.startswith(f"error: {says}") and err.count("\n") == 1 and "please report" not in err, err
        assert not out.exists()


@pytest.mark.parametrize("argv", [["inspect", "x.csv", "--Ts", "inf"], ["design"], ["inspect", "x.csv", "--bogus"]])
def test_a_usage_error_is_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and err.startswith("sysid") and "--help" in err


@pytest.mark.parametrize("factor", [1e200, 1e-300])
def test_a_log_of_implausible_magnitude_is_bad_input(tmp_path, capsys, factor):
    """Every value times 1e200 (or 1e-300): LinAlgError or IndexError 'please report' after 50
    lines of RuntimeWarnings; now exit 2 naming the model, the file and the signal."""
    lines = []
    for k in range(1200):
        f = row(k, k).split(",")
        lines.append(",".join(f[:2] + [repr(float(v) * factor) for v in f[2:]]))
    log = make_log(tmp_path / "m.csv", lines)
    assert identify_main([str(log), "--out", str(tmp_path / "o"), "--min-segment", "0.5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"tilt model from {log}" in err and "not a plausible magnitude" in err, err
    assert not (tmp_path / "o").exists()


def test_too_short_logs_of_one_experiment_are_named_beside_good_ones(tmp_path, capsys):
    """A too-short balance log next to a good yaw log was skipped as 'no balance logs'."""
    yaw = DATA / "nxtway_gs_yaw_seed3.csv"
    short = make_log(tmp_path / "s.csv", [row(k, k) for k in range(50)])
    out = tmp_path / "o"
    # the design was asked for and is not possible without a tilt model: written, then exit 1
    assert identify_main([str(yaw), str(short), "--out", str(out), "--no-uncertainty"]) == 1
    assert "identify: design failed: no tilt model" in capsys.readouterr().err
    doc = json.loads((out / "models.json").read_text())
    assert {s["model"]: s["reason"] for s in doc["skipped"]}["tilt"].startswith(f"balance log too short ({short}")


@pytest.mark.parametrize("flag, value, says", [
    ("--seconds", "0.001", "expected a finite number >= 1 and <= 3600"),
    ("--seconds", "1e6", "expected a finite number >= 1 and <= 3600"),
    ("--seed", "-1", "expected a whole number from 0 to"),
    ("--seed", "1.5", "expected a whole number"),
    ("--band", "0 3", "expected a finite number >= 0 and <= 1"),
])
def test_simulate_sizes_are_bounded_before_any_work(tmp_path, capsys, flag, value, says):
    argv = ["simulate", flag, *value.split(), "--out", str(tmp_path / "o")]
    with pytest.raises(SystemExit) as exit_:
        main(argv + ["-q"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1 and not (tmp_path / "o").exists(), err


def test_the_simulators_library_bounds_are_its_own():
    from sysid.errors import InputError
    from sysid.sim import ExperimentConfig, simulate

    for seconds in (0.001, 1e6, float("nan")):
        with pytest.raises(InputError, match="seconds must be from 0.01 "):
            ExperimentConfig(seconds=seconds)
    with pytest.raises(InputError, match="seed must be a whole number from 0"):
        simulate(ExperimentConfig(seconds=1.0), seed=-1)


def test_a_delay_longer_than_a_models_json_holds_is_refused(tmp_path, faulty_log, capsys):
    # identify must not write a models.json its own loader refuses (at most 200 samples of delay)
    out = tmp_path / "o"
    assert identify_main([str(faulty_log), "--Ts", "0.001", "--min-segment", "0.1", "--motor-delay", "0.5",
                          "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --motor-delay 0.5 is more than 200 samples at --Ts 0.001") and not out.exists()


def test_a_min_segment_shorter_than_the_orders_need_is_refused(tmp_path, faulty_log, capsys):
    # issue 25 item 14: --min-segment 0.05 was accepted and refused only after the work
    out = tmp_path / "o"
    assert identify_main([str(faulty_log), "--min-segment", "0.05", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --min-segment 0.05 is shorter than the 11 samples (0.055 s at --Ts 0.005) the model "
                          "orders need per segment") and not out.exists(), err
