"""CLI contract: exit codes, one-line errors, no partial output, ingest.json layout."""

import json
import subprocess
import sys

import pytest

from sysid.cli import identify_main, main
from conftest import make_log, row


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


def test_identify_writes_ingest_json(tmp_path, faulty_log, capsys):
    out = tmp_path / "o"
    assert identify_main([str(faulty_log), "--out", str(out)]) == 0
    assert json.loads((out / "ingest.json").read_text())["files"][0]["path"] == str(faulty_log)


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
