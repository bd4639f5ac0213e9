"""Foreign logs through TOML schemas: mapping, units, windows, jitter, and the real Mini Segway logs."""

from pathlib import Path

import numpy as np
import pytest

from sysid import ReadOptions, SchemaError, load_schema, read_log, read_logs
from helpers import real_log

SCHEMAS = Path(__file__).resolve().parents[1] / "data" / "schemas"

SCHEMA = """
[schema]
name = "test"
[time]
column = "time_ms"
scale = 0.001
[metadata]
experiment = "yaw"
[signals.u1]
column = "vl"
unit = "V"
[signals.u2]
column = "vr"
unit = "V"
[signals.theta1_dot]
column = "wl_rps"
scale = 6.283185307179586
[signals.theta2_dot]
column = "wr_rps"
scale = 6.283185307179586
[signals.phi_dot]
column = "gx_dps"
scale = 0.017453292519943295
sign = -1
[signals.psi_dot]
column = "gz"
offset = 0.5
"""


def write_foreign(path, t_ms, f=1.0):
    t = t_ms / 1000
    with open(path, "w") as fh:
        fh.write("time_ms,vl,vr,wl_rps,wr_rps,gx_dps,gz,note\n")
        for ti, tm in zip(t, t_ms):
            s = np.sin(2 * np.pi * f * ti)
            fh.write(f"{tm:.4f},{s:.6f},{-s:.6f},{s:.6f},1.0,{90 * s:.6f},-0.5,7\n")
    return path


def test_schema_maps_scales_flips_and_resamples_jitter(tmp_path):
    rng = np.random.default_rng(0)
    dt = 1.0 + rng.uniform(-0.05, 0.05, 4000)  # 1 kHz with +-50 us jitter
    t_ms = np.concatenate(([0.0], np.cumsum(dt[:-1])))
    (tmp_path / "s.toml").write_text(SCHEMA)
    lg = read_log(write_foreign(tmp_path / "log.csv", t_ms), schema=tmp_path / "s.toml",
                  options=ReadOptions(min_segment_s=0))
    assert lg.experiment == "yaw"
    assert lg.units["u1"] == "V" and lg.units["theta1_dot"] == "rad/s"
    sig = lg.segments[0].signals
    t = np.arange(len(sig["u1"])) * 0.005
    ref = np.sin(2 * np.pi * t)
    inner = slice(40, -40)
    np.testing.assert_allclose(sig["u1"][inner], ref[inner], atol=3e-3)
    np.testing.assert_allclose(sig["theta1_dot"][inner], 2 * np.pi * ref[inner], atol=2e-2)
    np.testing.assert_allclose(sig["phi_dot"][inner], -np.pi / 2 * ref[inner], atol=1e-2)  # sign flip, deg->rad
    np.testing.assert_allclose(sig["psi_dot"], 0.0, atol=1e-9)  # offset
    np.testing.assert_allclose(sig["note"], 7.0)  # extra column kept
    assert "linear interpolation" in lg.report.resampling and "down=5" in lg.report.resampling


def test_time_gap_splits_a_foreign_log(tmp_path):
    t_ms = np.concatenate((np.arange(0, 2000.0), np.arange(2100.0, 4000.0)))  # 1999 -> 2100: 100 missing
    (tmp_path / "s.toml").write_text(SCHEMA)
    r = read_log(write_foreign(tmp_path / "log.csv", t_ms), schema=tmp_path / "s.toml",
                 options=ReadOptions(min_segment_s=0)).report
    assert len(r.segments) == 2 and r.missing_samples == 100
    assert r.segments[1].t_start == pytest.approx(2.1)


def test_windows_count_rows_outside(tmp_path):
    (tmp_path / "s.toml").write_text(SCHEMA + "\n[[windows]]\nstart = 1.0\nend = 2.0\n")
    r = read_log(write_foreign(tmp_path / "log.csv", np.arange(0, 4000.0)), schema=tmp_path / "s.toml").report
    assert r.kept == 1001 and r.outside_window == 2999
    assert r.rows == r.kept + r.outside_window


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda s: s.replace('[signals.psi_dot]\ncolumn = "gz"\noffset = 0.5\n', ""), "not mapped: psi_dot"),
        (lambda s: s.replace('scale = 0.001', 'scael = 0.001'), "unknown key.*scael"),
        (lambda s: s.replace('sign = -1', 'sign = 2'), "sign must be 1 or -1"),
        (lambda s: s.replace('experiment = "yaw"', 'experiment = "drive"'), "experiment must be one of"),
        (lambda s: s.replace('column = "time_ms"', ''), "exactly one of"),
        (lambda s: s + "\n[signals.foo]\ncolumn='x'\n", "unknown signal"),
        (lambda s: s.replace("[time]", "[time"), "not valid TOML"),
        (lambda s: 'metadata = "balance"\n' + s.replace('[metadata]\nexperiment = "yaw"\n', ""), "must be a table"),
        (lambda s: "windows = [1, 2]\n" + s, "windows #1 must be a \\[\\[windows\\]\\] table"),
        (lambda s: s.replace('column = "time_ms"', "column = 5"), "column must be a text"),
        (lambda s: s.replace('column = "vl"', "column = 7"), "column must be a text"),
        (lambda s: s.replace('column = "vl"', 'column = "vl"\nscale = nan'), r"\[signals.u1\] scale must be a finite"),
        (lambda s: s.replace('column = "vl"', 'column = "vl"\nscale = inf'), r"\[signals.u1\] scale must be a finite"),
        (lambda s: s.replace('offset = 0.5', 'offset = inf'), r"\[signals.psi_dot\] offset must be a finite"),
        (lambda s: s.replace('offset = 0.5', 'offset = nan'), r"\[signals.psi_dot\] offset must be a finite"),
        (lambda s: s.replace('column = "vl"', 'column = "vl"\nscale = 0'), r"\[signals.u1\] scale must not be 0"),
        (lambda s: s.replace('scale = 0.001', 'scale = nan'), r"\[time\] scale must be a finite"),
        (lambda s: s.replace('scale = 0.001', 'scale = inf'), r"\[time\] scale must be a finite"),
        (lambda s: s.replace('scale = 0.001', 'scale = -0.001'), r"\[time\] scale must be positive"),
        # issue 25 item 14: a column read by two signals, or a signal read from the time column
        (lambda s: s.replace('column = "vr"', 'column = "vl"'),
         r"\[signals.u1\] and \[signals.u2\] both read column 'vl': each signal needs a column of its own"),
        (lambda s: s.replace('column = "gz"', 'column = "time_ms"'),
         r"\[signals.psi_dot\] reads the time column 'time_ms'"),
        (lambda s: s.replace('unit = "V"', 'unit = 5', 1), r"\[signals.u1\] unit must be a text in quotes \(a unit"),
    ],
)
def test_bad_schemas(tmp_path, edit, match):
    p = tmp_path / "s.toml"
    p.write_text(edit(SCHEMA))
    with pytest.raises(SchemaError, match=match):
        load_schema(p)


def test_schema_column_missing_in_log(tmp_path):
    (tmp_path / "s.toml").write_text(SCHEMA.replace('column = "gz"', 'column = "gyro_z"'))
    write_foreign(tmp_path / "log.csv", np.arange(100.0))
    with pytest.raises(ValueError, match="required column.*gyro_z"):
        read_log(tmp_path / "log.csv", schema=tmp_path / "s.toml")


def test_real_balance_log_LOG278():
    p = real_log("LOG278.csv")
    ds = read_logs([p], schema=SCHEMAS / "minisegway_balance.toml")
    r = ds.report.files[0]
    assert r.rows == 20203 and r.corrupt == 0 and r.duplicates == 0
    assert r.rows == r.kept + r.outside_window
    assert ds.experiments() == ("balance",)
    d = ds.select(inputs="u", outputs="phi_dot", experiment="balance")
    assert d.n_experiments == 1 and abs(d.N - 5.5 / 0.005) <= 2
    assert d.input_units == ("V",)


def test_real_drive_log_LOG028():
    p = real_log("LOG028.csv")
    ds = read_logs([p], schema=SCHEMAS / "minisegway_drive.toml")
    assert ds.experiments() == ("yaw",)
    seg = ds.segments("yaw")[0]
    # kinematics of the drive: psi_dot ~ (r/b)(theta2_dot - theta1_dot) (r = 0.0415 m, b = 0.174 m)
    kin = 0.0415 / 0.174 * (seg.signals["theta2_dot"] - seg.signals["theta1_dot"])
    assert np.corrcoef(kin, seg.signals["psi_dot"])[0, 1] > 0.95
    assert len(seg) == pytest.approx(15.6 / 0.005, abs=2)


def test_a_corrupt_row_at_a_fixed_rate_is_a_missing_sample(tmp_path):
    """With [time] Ts the rows are the clock: a corrupt row leaves a gap (one missing sample, a new
    segment) and later samples keep their true times, so windows pick the right rows."""
    fixed = SCHEMA.replace('column = "time_ms"\nscale = 0.001', "Ts = 0.001") + \
        "\n[[windows]]\nstart = 0.5\nend = 1.5\n"
    (tmp_path / "s.toml").write_text(fixed)
    path = write_foreign(tmp_path / "log.csv", np.arange(0, 2000.0))
    lines = path.read_text().splitlines()
    lines[1 + 700] = "garbage,,"  # the row of t = 0.700 s
    path.write_text("\n".join(lines) + "\n")
    r = read_log(path, schema=tmp_path / "s.toml", options=ReadOptions(min_segment_s=0)).report
    assert r.missing_samples == 1 and len(r.segments) == 2 and [c.line for c in r.corrupt_lines] == [702]
    assert r.segments[1].t_start == pytest.approx(0.701)  # its true time, not 0.700
    assert r.kept == 1000 and r.outside_window == 999  # rows 500..1500 minus the corrupt one
    assert r.rows == r.kept + r.outside_window + r.corrupt


def test_a_schema_that_is_a_folder_or_not_utf8_is_a_schema_error(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(SchemaError, match="is a folder"):
        load_schema(tmp_path / "dir.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe[schema]\n")
    with pytest.raises(SchemaError, match="not UTF-8 text.*0xff"):
        load_schema(tmp_path / "bin.toml")


def test_a_time_column_in_milliseconds_without_scale_names_the_column(tmp_path):
    (tmp_path / "s.toml").write_text(SCHEMA.replace("scale = 0.001\n", "", 1))
    with pytest.raises(SchemaError.__mro__[1], match=r"log.csv: cannot resample from Ts=1 s.*median step of column time_ms: is it in seconds"):
        read_log(write_foreign(tmp_path / "log.csv", np.arange(0, 4000.0)), schema=tmp_path / "s.toml")


def test_one_corrupted_time_stamp_of_a_foreign_log_is_one_corrupt_line(tmp_path):
    """A bit error in one time stamp invented a 245 s gap, a reordered packet and a one-sample
    segment; it is one corrupt line with its reason, and the log stays one segment."""
    t_ms = np.arange(0, 5000.0)
    t_ms[2500] = 250000.0
    (tmp_path / "s.toml").write_text(SCHEMA)
    r = read_log(write_foreign(tmp_path / "log.csv", t_ms), schema=tmp_path / "s.toml",
                 options=ReadOptions(min_segment_s=0)).report
    assert [c.line for c in r.corrupt_lines] == [2502] and "corrupted time stamp" in r.corrupt_lines[0].reason
    assert (r.missing_samples, r.reordered, len(r.segments)) == (1, 0, 2)  # the lost sample splits it
    assert r.rows == r.kept + r.corrupt


def test_a_text_column_the_schema_does_not_map_is_not_read(tmp_path):
    """A status column ('OK', or a quoted text with a comma) made every row corrupt."""
    path = write_foreign(tmp_path / "log.csv", np.arange(0, 2000.0))
    lines = path.read_text().splitlines()
    lines = [lines[0] + ",status"] + [ln + (',"ok, fine"' if k % 2 else ",OK") for k, ln in enumerate(lines[1:])]
    path.write_text("\n".join(lines) + "\n")
    (tmp_path / "s.toml").write_text(SCHEMA)
    lg = read_log(path, schema=tmp_path / "s.toml", options=ReadOptions(min_segment_s=0))
    r = lg.report
    assert (r.kept, r.corrupt) == (2000, 0) and "status" not in lg.segments[0].signals
    assert any("'status' (from line 2) hold text" in w for w in r.warnings)
    np.testing.assert_allclose(lg.segments[0].signals["note"], 7.0)  # a numeric extra column is still kept


def test_an_extra_column_with_text_late_or_at_a_chunk_edge_is_set_aside(tmp_path, monkeypatch):
    """Text only after 300 numeric rows, and a header that ends a parsing chunk: the column is set
    aside wherever its first text is (a sniff of the first rows made 4,700 rows corrupt)."""
    from sysid.io import parse

    path = write_foreign(tmp_path / "log.csv", np.arange(0, 2000.0))
    lines = path.read_text().splitlines()
    lines = [lines[0] + ",status"] + [ln + (",1" if k < 300 else ",OK") for k, ln in enumerate(lines[1:])]
    path.write_text("\n".join(lines) + "\n")
    (tmp_path / "s.toml").write_text(SCHEMA)
    for chunk in (len(lines[0]) + 1, 1 << 20):
        monkeypatch.setattr(parse, "_CHUNK", chunk)
        r = read_log(path, schema=tmp_path / "s.toml", options=ReadOptions(min_segment_s=0)).report
        assert (r.kept, r.corrupt) == (2000, 0) and any("'status' (from line 302)" in w for w in r.warnings), chunk


def test_the_span_between_two_windows_is_left_out_not_lost(tmp_path):
    # issue 25 item 8 (LOG028, windows 1.6-8 s and 10-17.2 s: missing_samples 2000 beside outside_window 6241)
    (tmp_path / "s.toml").write_text(SCHEMA + "\n[[windows]]\nstart = 0.5\nend = 1.5\n"
                                              "\n[[windows]]\nstart = 2.5\nend = 3.5\n")
    for fill in ("none", "linear"):
        r = read_log(write_foreign(tmp_path / "log.csv", np.arange(0, 4000.0)), schema=tmp_path / "s.toml",
                     options=ReadOptions(min_segment_s=0, fill_gaps=fill, max_fill=5000)).report
        assert r.missing_samples == 0 and r.filled_samples == 0 and r.outside_window == 4000 - 2002
        assert len(r.segments) == 2 and [s.t_start for s in r.segments] == pytest.approx([0.5, 2.5])


def test_a_clock_jumping_back_starts_a_new_segment_and_says_so(tmp_path):
    # issue 25 item 9: the rows after a jump back of 0.5 s were interleaved by time into one segment
    t_ms = np.concatenate((np.arange(0, 2000.0), np.arange(1500.0, 3500.0)))
    (tmp_path / "s.toml").write_text(SCHEMA)
    r = read_log(write_foreign(tmp_path / "log.csv", t_ms), schema=tmp_path / "s.toml",
                 options=ReadOptions(min_segment_s=0)).report
    assert r.reordered == 0 and r.conflicts == 0 and r.duplicates == 0 and r.missing_samples == 0
    assert len(r.segments) == 2 and r.sampling["clock_jumps_back"] == 1
    assert any(w.startswith("column 'time_ms' goes back by 0.499 s at line 2002 (a jump of the clock)")
               for w in r.warnings), r.warnings
