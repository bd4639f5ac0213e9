"""Canonical log reader: every link fault on hand-made logs, counted exactly."""

from dataclasses import replace

import numpy as np
import pytest

from sysid import InputError, LogFormatError, OptionError, ReadOptions, read_log, read_logs
from helpers import HEADER, make_log, row

OPT = ReadOptions(min_segment_s=0.0)


def check_accounting(rep):
    assert rep.rows == rep.kept + rep.duplicates + rep.conflicts + rep.corrupt + rep.outside_window
    assert sum(s.length for s in rep.segments) == rep.kept + rep.filled_samples


def test_clean_log_is_one_segment(tmp_path):
    p = make_log(tmp_path / "a.csv", [row(k, k) for k in range(100)])
    lg = read_log(p, options=OPT)
    r = lg.report
    assert (r.rows, r.kept, r.missing_samples, r.duplicates, r.conflicts, r.corrupt) == (100, 100, 0, 0, 0, 0)
    assert [(s.start, s.length) for s in r.segments] == [(0, 100)]
    seg = lg.segments[0]
    k = np.arange(100)
    np.testing.assert_allclose(seg.signals["u1"], np.round(np.sin(0.1 * k), 6))
    check_accounting(r)


def test_counter_wrap_without_loss_is_continuous(tmp_path):
    seqs = [(65530 + k) % 65536 for k in range(20)]
    lg = read_log(make_log(tmp_path / "a.csv", [row(s, k) for k, s in enumerate(seqs)]), options=OPT)
    assert lg.report.missing_samples == 0
    assert [(s.start, s.length) for s in lg.report.segments] == [(0, 20)]


def test_lost_packets_across_wrap_are_counted_and_split(tmp_path):
    # seq 65533, 65534, then 65535, 0, 1 lost, then 2..9
    ks = [0, 1] + list(range(5, 13))
    lines = [row((65533 + k) % 65536, k) for k in ks]
    r = read_log(make_log(tmp_path / "a.csv", lines), options=OPT).report
    assert r.missing_samples == 3
    assert [(s.start, s.length) for s in r.segments] == [(0, 2), (5, 8)]
    check_accounting(r)


def test_duplicates_dropped_and_conflicts_reported(tmp_path):
    lines = [row(k, k) for k in range(10)]
    lines.insert(4, row(3, 3))  # exact copy of seq 3 -> duplicate (line 8)
    lines.insert(7, row(5, 5, bump=1.0))  # seq 5 again with other content -> conflict
    p = make_log(tmp_path / "a.csv", lines)
    lg = read_log(p, options=OPT)
    r = lg.report
    assert r.duplicates == 1
    assert r.conflicts == 1
    assert r.conflict_lines == (3 + 7 + 1,)  # 2 metadata lines + header, then 1-based position
    assert r.kept == 10 and r.missing_samples == 0
    # the first copy is kept
    np.testing.assert_allclose(lg.segments[0].signals["u1"][5], round(np.sin(0.5), 6))
    check_accounting(r)


def test_corrupt_lines_have_line_numbers_and_reasons(tmp_path):
    lines = [row(k, k) for k in range(12)]
    lines[2] = "2,0.01,1.0,1.0,0.1"  # wrong field count (line 6)
    lines[4] = "4,0.02,abc,1,1,1,1,1"  # unparsable
    lines[6] = "6,0.03,1,1,1,\x07\x1b1,1,1"  # stray bytes
    lines[8] = "8,0.04,1,1,nan,1,1,1"  # NaN
    lines[10] = "10,0.05,1,1,1,inf,1,1"  # Inf
    r = read_log(make_log(tmp_path / "a.csv", lines), options=OPT).report
    got = {c.line: c.reason for c in r.corrupt_lines}
    assert set(got) == {6, 8, 10, 12, 14}
    assert "field count" in got[6]
    assert "unparsable" in got[8]
    assert "stray bytes" in got[10]
    assert "non-finite" in got[12] and "non-finite" in got[14]
    assert r.kept == 7 and r.missing_samples == 5 and len(r.segments) == 6
    check_accounting(r)


def test_out_of_order_packet_is_put_in_place(tmp_path):
    lines = [row(k, k) for k in range(10)]
    lines[4], lines[5] = lines[5], lines[4]
    lg = read_log(make_log(tmp_path / "a.csv", lines), options=OPT)
    assert lg.report.reordered == 1 and lg.report.missing_samples == 0
    np.testing.assert_allclose(lg.segments[0].signals["theta1_dot"], 0.01 * np.arange(10), atol=1e-9)


def test_short_segments_are_reported_and_not_used(tmp_path):
    ks = list(range(0, 100)) + list(range(110, 130)) + list(range(140, 400))
    lg = read_log(make_log(tmp_path / "a.csv", [row(k, k) for k in ks]), options=ReadOptions(min_segment_s=0.25))
    used = [s.used for s in lg.report.segments]
    assert used == [True, False, True]  # 20 samples = 0.1 s < 0.25 s
    assert lg.report.used_samples == 100 + 260
    ds = read_logs([lg.path], options=ReadOptions(min_segment_s=0.25))
    assert ds.select(inputs="u", outputs="phi_dot").n_samples == (100, 260)


def test_fill_gaps_linear_is_explicit_and_counted(tmp_path):
    ks = [0, 1, 2, 4, 5, 6, 10, 11]  # gap of 1 (filled), gap of 3 (too long for max_fill=2)
    p = make_log(tmp_path / "a.csv", [row(k, k) for k in ks])
    r0 = read_log(p, options=OPT).report
    assert r0.filled_samples == 0 and len(r0.segments) == 3
    lg = read_log(p, options=ReadOptions(min_segment_s=0, fill_gaps="linear", max_fill=2))
    r = lg.report
    assert r.filled_samples == 1 and r.missing_samples == 4
    assert [(s.start, s.length) for s in r.segments] == [(0, 7), (10, 2)]
    th = lg.segments[0].signals["theta1_dot"]
    np.testing.assert_allclose(th, 0.01 * np.arange(7), atol=1e-9)  # the filled sample is interpolated
    check_accounting(r)


def test_derived_signals(tmp_path):
    lg = read_log(make_log(tmp_path / "a.csv", [row(k, k) for k in range(50)]), options=OPT)
    s = lg.segments[0].signals
    np.testing.assert_allclose(s["u"], 0.5 * (s["u1"] + s["u2"]))
    np.testing.assert_allclose(s["theta_dot"], 0.015 * np.arange(50), atol=1e-9)
    # theta[k] = Ts * sum_{j<k} theta_dot[j] = Ts * 0.015 * k(k-1)/2
    k = np.arange(50)
    np.testing.assert_allclose(s["theta"], 0.005 * 0.015 * k * (k - 1) / 2, atol=1e-9)


def test_metadata_and_extra_columns_are_kept(tmp_path):
    header = "seq,t,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot,battery"
    lines = [row(k, k) + ",11.1" for k in range(10)]
    lg = read_log(make_log(tmp_path / "a.csv", lines, header=header, extra_meta=[("robot", "nxt")]), options=OPT)
    assert lg.metadata["robot"] == "nxt"
    np.testing.assert_allclose(lg.segments[0].signals["battery"], 11.1)


def test_latin1_file_is_read(tmp_path):
    lines = [row(k, k) for k in range(10)]
    p = make_log(tmp_path / "a.csv", lines, extra_meta=[("operator", "Jos\u00e9 M\u00fcller")], encoding="latin-1")
    lg = read_log(p, options=OPT)
    assert lg.report.encoding == "latin-1"
    assert lg.metadata["operator"] == "Jos\u00e9 M\u00fcller"


def test_Ts_from_time_column(tmp_path):
    lg = read_log(make_log(tmp_path / "a.csv", [row(k, k) for k in range(30)], Ts=None), options=OPT)
    assert lg.report.sampling["Ts_in"] == pytest.approx(0.005)
    assert lg.report.resampling is None


def test_time_column_disagreeing_with_Ts_warns(tmp_path):
    lines = [row(k, k, Ts=0.01) for k in range(30)]
    r = read_log(make_log(tmp_path / "a.csv", lines), options=OPT).report
    assert r.sampling["ok"] is False and r.warnings


def test_canonical_log_at_1kHz_is_resampled(tmp_path):
    n = 5000
    k = np.arange(n)
    f = 2.0
    lines = [f"{j % 65536},{j * 0.001:.6f},{np.sin(2 * np.pi * f * j * 0.001):.6f},0,0,0,0,0" for j in k]
    lg = read_log(make_log(tmp_path / "a.csv", lines, Ts="0.001"), options=OPT)
    s = lg.segments[0].signals["u1"]
    assert len(s) == n // 5
    t = np.arange(len(s)) * 0.005
    # away from the ends the resampled sine matches the analytic one (the FIR's passband error)
    np.testing.assert_allclose(s[50:-50], np.sin(2 * np.pi * f * t)[50:-50], atol=2e-3)
    assert "resample_poly(up=1, down=5)" in lg.report.resampling


def test_options_are_checked():
    with pytest.raises(OptionError, match="fill_gaps must be one of 'none', 'linear'"):
        ReadOptions(fill_gaps="spline")


@pytest.mark.parametrize(
    "content, match",
    [
        (b"", "empty"),
        (b"# Ts: 0.005\n# experiment: balance\n", "no header"),
        (bytes(range(256)) * 20, "binary"),
        (b"# Ts: 0.005\n# experiment: balance\n1,2,3\n", "header row of column names"),
        (b"# Ts: 0.005\n# experiment: balance\nseq,u1,u2,theta1_dot,theta2_dot,phi_dot\n1,1,1,1,1,1\n",
         "required column.*psi_dot"),
        (b"# experiment: balance\nseq,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot\n1,1,1,1,1,1,1\n", "no Ts"),
        (b"# Ts: 0.005\nseq,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot\n1,1,1,1,1,1,1\n", "experiment"),
        (b"# Ts: 0.005\n# experiment: balance\nseq,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot\n1,a,1\n2,nan,1,1,1,1,1\n",
         "every data row is corrupt"),
    ],
)
def test_bad_files_raise_with_the_file_name(tmp_path, content, match):
    p = tmp_path / "bad.csv"
    p.write_bytes(content)
    with pytest.raises(LogFormatError, match=match) as ei:
        read_log(p)
    assert str(p) in str(ei.value)


def test_missing_file(tmp_path):
    with pytest.raises(LogFormatError, match="no such file"):
        read_log(tmp_path / "nope.csv")


def test_required_column_error_names_line_and_column(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("# Ts: 0.005\n# experiment: yaw\nseq,u1,u2,theta1_dot,theta2_dot,psi_dot\n1,1,1,1,1,1\n")
    with pytest.raises(LogFormatError) as ei:
        read_log(p)
    assert ei.value.line == 3 and ei.value.column == "phi_dot"


@pytest.mark.parametrize("move", ["early", "late"])
def test_reordering_counts_the_packets_out_of_place_not_the_rows_they_pass(tmp_path, move):
    """One packet moved 100 rows (ahead of its time or behind it) is one packet out of place:
    the count is the rows less the longest run in order; the data are put back exactly."""
    lines = [row(k, k) for k in range(400)]
    moved = lines.pop(250)
    lines.insert(150 if move == "early" else 350, moved)
    lg = read_log(make_log(tmp_path / "r.csv", lines), options=ReadOptions(min_segment_s=0.1))
    assert lg.report.reordered == 1 and lg.report.missing_samples == 0 and lg.report.kept == 400
    ref = read_log(make_log(tmp_path / "s.csv", [row(k, k) for k in range(400)]), options=ReadOptions(min_segment_s=0.1))
    for name in ("u1", "theta1_dot", "phi_dot"):
        np.testing.assert_array_equal(lg.segments[0].signals[name], ref.segments[0].signals[name])


@pytest.mark.parametrize("odd", ["\x0b", "\x0c", "\x1c", "\x1e", "\x85", "\u2028", "\u2029", "\r"])
def test_characters_that_are_not_line_breaks_make_one_corrupt_line(tmp_path, odd):
    """Only \\n and \\r\\n end a line: any other break character inside a data line makes that one
    line corrupt, and every later line number is the one an editor shows."""
    lines = [row(k, k) for k in range(300)]
    lines[100] = lines[100][:12] + odd + lines[100][12:]
    path = make_log(tmp_path / "b.csv", lines)
    lg = read_log(path, options=ReadOptions(min_segment_s=0.1))
    corrupt = lg.report.corrupt_lines
    header_line = 3  # two metadata lines, then the header
    assert [c.line for c in corrupt] == [header_line + 101] and "stray bytes" in corrupt[0].reason
    assert lg.report.rows == 300 and lg.report.kept == 299 and lg.report.missing_samples == 1
    crlf = tmp_path / "crlf.csv"
    crlf.write_bytes(path.read_bytes().replace(b"\n", b"\r\n"))
    assert [c.line for c in read_log(crlf, options=ReadOptions(min_segment_s=0.1)).report.corrupt_lines] == \
        [header_line + 101]


def test_a_file_that_ends_its_lines_with_cr_throughout_is_read(tmp_path):
    path = make_log(tmp_path / "mac.csv", [row(k, k) for k in range(300)])
    path.write_bytes(path.read_bytes().replace(b"\n", b"\r"))
    lg = read_log(path, options=ReadOptions(min_segment_s=0.1))
    assert lg.report.kept == 300 and not lg.report.corrupt_lines


def test_rfc4180_quoted_fields_are_read_as_the_plain_log(tmp_path):
    """Spreadsheet exports quote every field (header included): the same numbers as unquoted; a
    quoted field holding a comma is one corrupt line, not two numbers."""
    plain = [row(k, k) for k in range(300)]
    quoted = [",".join(f'"{f}"' for f in ln.split(",")) for ln in plain]
    quoted[40] = '"4,0"' + quoted[40][len('"40"'):]  # the counter field with a comma inside its quotes
    header = ",".join(f'"{c}"' for c in HEADER.split(","))
    a = read_log(make_log(tmp_path / "q.csv", quoted, header=header), options=ReadOptions(min_segment_s=0.1))
    b = read_log(make_log(tmp_path / "p.csv", plain), options=ReadOptions(min_segment_s=0.1))
    assert [c.line for c in a.report.corrupt_lines] == [3 + 41] and a.report.kept == 299
    keep = np.r_[0:40, 41:300]
    for name in ("u1", "phi_dot", "psi_dot"):
        got = np.concatenate([s.signals[name] for s in a.segments])
        np.testing.assert_array_equal(got, np.concatenate([s.signals[name] for s in b.segments])[keep])


def test_a_bad_byte_in_a_utf8_file_costs_its_line_only(tmp_path):
    """BOM + UTF-8 metadata + one byte that is not UTF-8 in one data line: that line is corrupt,
    the metadata keep their characters; a file with no UTF-8 beyond ASCII is still Latin-1."""
    path = make_log(tmp_path / "u.csv", [row(k, k) for k in range(300)], extra_meta=[("operator", "José")])
    raw = path.read_bytes()
    lines = raw.split(b"\n")
    lines[3 + 50] = lines[3 + 50][:5] + b"\xe9" + lines[3 + 50][5:]  # data line 54 (3 metadata, header)
    path.write_bytes(b"\xef\xbb\xbf" + b"\n".join(lines))
    lg = read_log(path, options=ReadOptions(min_segment_s=0.1))
    assert [c.line for c in lg.report.corrupt_lines] == [4 + 50]
    assert "0xe9" in lg.report.corrupt_lines[0].reason and lg.report.kept == 299
    assert lg.metadata["operator"] == "José"
    latin = make_log(tmp_path / "l.csv", [row(k, k) for k in range(300)], extra_meta=[("operator", "José")],
                     encoding="latin-1")
    lg = read_log(latin, options=ReadOptions(min_segment_s=0.1))
    assert lg.metadata["operator"] == "José" and not lg.report.corrupt_lines


@pytest.mark.parametrize("wrong", [1300, 9000, 40000])
def test_a_single_corrupted_counter_is_one_corrupt_line(tmp_path, wrong):
    """One wrong digit in one seq (1000 -> 1300 collides with a real packet, 1000 -> 9000 would
    invent 5,001 missing samples): that line is corrupt with its reason; nothing is reordered,
    no real packet is dropped, and only its own sample is missing."""
    lines = [row(k, k) for k in range(2000)]
    lines[1000] = row(wrong, 1000)
    lg = read_log(make_log(tmp_path / "c.csv", lines), options=ReadOptions(min_segment_s=0.1))
    r = lg.report
    assert [c.line for c in r.corrupt_lines] == [3 + 1001] and "corrupted counter" in r.corrupt_lines[0].reason
    assert (r.kept, r.reordered, r.missing_samples, len(r.conflict_lines)) == (1999, 0, 1, 0)
    check_accounting(r)


def test_an_early_packet_next_to_a_lost_one_is_kept_when_its_time_stamp_says_so(tmp_path):
    """seq k, k + 20, k + 2 (k + 1 lost, k + 20 early): by the counters alone this looks like a
    corrupted counter; its own time stamp (20 periods on) shows it is a real packet out of place."""
    lines = [row(k, k) for k in range(400)]
    early = lines.pop(220)
    lines.insert(201, early)  # between 200 and 201 ...
    del lines[202]  # ... and 201 lost: 200, 220, 202
    lg = read_log(make_log(tmp_path / "e.csv", lines), options=ReadOptions(min_segment_s=0.1))
    r = lg.report
    assert not r.corrupt_lines and r.kept == 399 and r.missing_samples == 1 and r.reordered == 1


@pytest.mark.parametrize("case", ["reboot_high", "reboot_low", "reset_with_time"])
def test_a_counter_restart_keeps_every_packet_in_file_order(tmp_path, case):
    """seq 10000..11999 then 0..1999 (read before as 8,000 missing samples with the halves
    swapped), or 0..2999 then 0..999 (1,000 real packets dropped as conflicts): a restart, counted
    in counter_restarts with its line, a new segment, every packet kept in file order."""
    if case == "reboot_high":
        first, second = range(10000, 12000), range(0, 2000)
    elif case == "reboot_low":
        first, second = range(0, 3000), range(0, 1000)
    else:  # the counter falls back 300 while the time stamps go on: not a late block
        first, second = range(5000, 6000), range(4700, 5700)
    lines = [row(s, k) for k, s in enumerate(first)] + [row(s, len(first) + k) for k, s in enumerate(second)]
    lg = read_log(make_log(tmp_path / "r.csv", lines), options=ReadOptions(min_segment_s=0.1))
    r = lg.report
    assert r.counter_restarts == (3 + len(first) + 1,)
    assert (r.kept, r.missing_samples, len(r.conflict_lines), r.reordered) == (len(lines), 0, 0, 0)
    assert [len(s) for s in lg.segments] == [len(first), len(second)]
    got = np.concatenate([s.signals["theta1_dot"] for s in lg.segments])
    np.testing.assert_allclose(got, 0.01 * np.arange(len(lines)), atol=1e-9)  # file order kept
    assert any("restarted" in w for w in r.warnings)
    check_accounting(r)


def test_a_block_of_late_packets_is_not_a_restart(tmp_path):
    """20 packets arriving 30 rows late carry their old time stamps: put back in place."""
    lines = [row(k, k) for k in range(600)]
    block = lines[200:220]
    del lines[200:220]
    lines[230:230] = block
    lg = read_log(make_log(tmp_path / "l.csv", lines), options=ReadOptions(min_segment_s=0.1))
    assert lg.report.counter_restarts == () and lg.report.missing_samples == 0 and len(lg.segments) == 1


@pytest.mark.parametrize("lost", [33000, 70000, 140000])
def test_a_gap_beyond_half_the_counter_range_is_measured_by_the_time_column(tmp_path, lost):
    """A 33,000-sample gap moves the 16-bit counter back by 32,536 (and 70,000 forward by only
    4,464): the half-range rule alone reads a restart or 4,463 lost samples.  The time column
    tells the true gap: every lost sample counted, no restart, the second half placed in time."""
    ks = list(range(1000)) + [1000 + lost + k for k in range(1000)]
    lines = [row(k % 65536, k) for k in ks]
    lg = read_log(make_log(tmp_path / "g.csv", lines), options=ReadOptions(min_segment_s=0.1))
    r = lg.report
    assert (r.missing_samples, r.counter_restarts, r.ambiguous_jumps, r.kept) == (lost, (), (), 2000)
    assert [(s.start, s.length) for s in r.segments] == [(0, 1000), (1000 + lost, 1000)]
    np.testing.assert_allclose(lg.segments[1].t_start, (1000 + lost) * 0.005, atol=1e-9)
    assert any(f"a gap of {lost} lost samples" in w for w in r.warnings)
    check_accounting(r)


def test_without_a_time_column_a_long_backward_jump_is_reported_ambiguous(tmp_path):
    """Without t, a jump back of 32,535 may be a restart or a gap of 33,000 samples: read as a
    restart (a new segment, nothing invented), and the report says it was ambiguous."""
    ks = list(range(1000)) + [34000 + k for k in range(1000)]
    header = "seq,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot"
    lines = [",".join(f for i, f in enumerate(row(k % 65536, k).split(",")) if i != 1) for k in ks]
    lg = read_log(make_log(tmp_path / "a.csv", lines, header=header), options=ReadOptions(min_segment_s=0.1))
    r = lg.report
    restart_line = 3 + 1000 + 1
    assert (r.counter_restarts, r.ambiguous_jumps, r.missing_samples, r.kept) == ((restart_line,), (restart_line,), 0, 2000)
    assert [s.length for s in r.segments] == [1000, 1000]
    assert any("ambiguous" in w and "33000 lost samples" in w for w in r.warnings)
    assert read_log(make_log(tmp_path / "b.csv", [row(k % 65536, k) for k in ks]),
                    options=ReadOptions(min_segment_s=0.1)).report.ambiguous_jumps == ()  # t tells
    check_accounting(r)


def test_metadata_given_twice_with_another_value_is_an_error(tmp_path):
    lines = [row(k, k) for k in range(50)]
    p = make_log(tmp_path / "a.csv", lines, extra_meta=[("Ts", "0.01")])
    with pytest.raises(LogFormatError, match=r"metadata 'Ts' is given twice with different values \('0.005' on line 1, '0.01'\)"):
        read_log(p, options=OPT)
    same = make_log(tmp_path / "b.csv", lines, extra_meta=[("Ts", "0.005")])  # the same value again is fine
    assert read_log(same, options=OPT).report.kept == 50


def test_a_number_beyond_the_float_range_is_not_finite_rather_than_unparsable(tmp_path):
    lines = [row(k, k) for k in range(50)]
    f = lines[20].split(",")
    f[4] = "1e309"
    lines[20] = ",".join(f)
    f = lines[30].split(",")
    f[4] = "1.2.3"
    lines[30] = ",".join(f)
    r = read_log(make_log(tmp_path / "a.csv", lines), options=OPT).report
    assert [(c.line, c.reason.split(" (")[0]) for c in r.corrupt_lines] == [(24, "not finite"), (34, "unparsable number")]
    check_accounting(r)


def _hostile_variants(tmp_path):
    """A sample log with link faults, and the same bytes as other tools write them."""
    from pathlib import Path

    raw = (Path(__file__).parents[1] / "data" / "nxtway_gs_balance_seed1.csv").read_bytes()
    lines = raw.split(b"\n")
    lines[40] = lines[40][:10] + b"\xe9" + lines[40][10:]  # a Latin-1 byte in a data line
    lines[2] = b"# robot: Jos\xc3\xa9"  # UTF-8 metadata
    variants = {
        "lf": b"\n".join(lines),
        "crlf_bom": b"\xef\xbb\xbf" + b"\r\n".join(lines),
        "cr": b"\r".join(lines),
        "no_final_break": b"\n".join(lines).rstrip(b"\n"),
        "blank_tail": b"\n".join(lines) + b"\n\n \n\t\n",
    }
    out = {}
    for name, data in variants.items():
        p = tmp_path / f"{name}.csv"
        p.write_bytes(data)
        out[name] = p
    return out


def test_chunked_parsing_gives_the_same_log_at_any_chunk_size(tmp_path, monkeypatch):
    """The reader decodes and parses a file in chunks (a log has millions of rows); where the
    chunks end must not change a single count, line number or value."""
    from sysid.io import parse

    for name, path in _hostile_variants(tmp_path).items():
        ref = read_log(path)
        for size in (61, 4096):
            monkeypatch.setattr(parse, "_CHUNK", size)
            got = read_log(path)
            monkeypatch.undo()
            assert got.report.to_dict() == ref.report.to_dict(), (name, size)
            for a, b in zip(ref.segments, got.segments):
                for key in a.signals:
                    np.testing.assert_array_equal(a.signals[key], b.signals[key])
        r = ref.report
        assert r.metadata["robot"] == "José" and r.encoding == "utf-8", name
        assert any(c.line == 41 and "0xe9" in c.reason for c in r.corrupt_lines), name


def test_line_variants_of_one_log_read_the_same(tmp_path):
    """LF, CRLF with a byte-order mark, CR only, no final line break, trailing blank lines: the
    same rows, line numbers and counts."""
    logs = {name: read_log(p).report.to_dict() for name, p in _hostile_variants(tmp_path).items()}
    ref = {k: v for k, v in logs.pop("lf").items() if k != "path"}
    for name, rep in logs.items():
        assert {k: v for k, v in rep.items() if k != "path"} == ref, name


def _unwrap_reference(seq):
    """The ordering rule row by row: unwrap against the highest key so far."""
    out, ref = [], None
    for k in seq:
        key = k if ref is None else ref + ((k - ref + 32768) % 65536 - 32768)
        out.append(key)
        ref = key if ref is None else max(ref, key)
    return out


def _lis(values):
    import bisect

    tails = []
    for v in values:
        j = bisect.bisect_left(tails, v)
        tails[j:j + 1] = [v]
    return len(tails)


def test_vectorised_ordering_matches_the_rule_row_by_row():
    """_unwrap against the sequential rule, _out_of_place against n - LIS, on random counter
    sequences with wraps, late and early packets, duplicates and jumps of half the range."""
    from sysid.io.logs import _out_of_place, _unwrap

    rng = np.random.default_rng(7)
    for trial in range(300):
        n = int(rng.integers(2, 400))
        k = np.arange(n) + int(rng.integers(0, 65536))
        for _ in range(int(rng.integers(0, 6))):  # packets out of place
            i, j = rng.integers(0, n, size=2)
            k[[i, j]] = k[[j, i]] if rng.random() < 0.5 else k[[i, i]]
        if rng.random() < 0.3:  # a jump of about half the range
            k[int(rng.integers(0, n)):] += int(rng.integers(30000, 36000))
        seq = k % 65536
        assert _unwrap(seq).tolist() == _unwrap_reference(seq.tolist()), trial
        arrival = np.asarray(list(dict.fromkeys(_unwrap_reference(seq.tolist()))))
        assert _out_of_place(arrival) == len(arrival) - _lis(arrival.tolist()), trial
        perm = rng.permutation(n)
        assert _out_of_place(perm) == n - _lis(perm.tolist())


def _log_of(tmp_path, name, seqs, ts=None, *, t=True):
    """A log of the given counters (rows k = 0, 1, ...); t per row from ``ts`` (default k * Ts)."""
    lines = []
    for k, s in enumerate(seqs):
        f = row(s, k).split(",")
        if ts is not None:
            f[1] = f"{ts[k]:.6f}"
        lines.append(",".join(f if t else f[:1] + f[2:]))
    header = None if t else "seq,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot"
    return make_log(tmp_path / name, lines, **({} if t else {"header": header}))


OPT01 = ReadOptions(min_segment_s=0.1)


@pytest.mark.parametrize("with_t", [True, False])
def test_a_retransmitted_block_is_duplicates_not_a_reboot(tmp_path, with_t):
    """300 packets sent again (same bytes) were read as a reboot: a used segment of copies fed to
    identification twice, and 100 invented missing samples."""
    lines = [row(k, k) for k in range(3000)]
    lines = lines[:1200] + lines[800:1100] + lines[1200:]
    if not with_t:
        lines = [",".join(ln.split(",")[:1] + ln.split(",")[2:]) for ln in lines]
    p = make_log(tmp_path / "d.csv", lines, **({} if with_t else {"header": "seq,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot"}))
    r = read_log(p, options=OPT01).report
    assert (r.duplicates, r.kept, r.missing_samples, r.counter_restarts, len(r.segments)) == (300, 3000, 0, (), 1)
    check_accounting(r)


def test_one_corrupted_time_stamp_does_not_move_the_log(tmp_path):
    """A bit error in one t value (counters fine) was read as a 65,536-sample gap with the counter
    wrapped; the clock must agree with the counter on both sides of a jump before it is trusted."""
    for bad in (335.0, 1e5, -1e6):
        ts = [k * 0.005 for k in range(3000)]
        ts[1500] = bad
        r = read_log(_log_of(tmp_path, "g.csv", list(range(3000)), ts), options=OPT01).report
        assert (r.missing_samples, r.counter_restarts, len(r.segments)) == (0, (), 1), bad


@pytest.mark.parametrize("lost, tail", [(33000, 5), (70000, 4)])
def test_a_long_gap_near_the_end_is_measured_with_few_rows_after_it(tmp_path, lost, tail):
    ks = list(range(1000, 3000)) + [3000 + lost + k for k in range(tail)]
    r = read_log(_log_of(tmp_path, "g.csv", [k % 65536 for k in ks], [k * 0.005 for k in ks]), options=ReadOptions(min_segment_s=0)).report
    assert (r.missing_samples, r.reordered, [s.length for s in r.segments]) == (lost, 0, [2000, tail])
    assert r.segments[1].start == 2000 + lost


@pytest.mark.parametrize("with_t", [True, False])
def test_two_adjacent_corrupted_counters_are_two_corrupt_lines(tmp_path, with_t):
    s = list(range(3000))
    s[1000], s[1001] = 9000, 17000
    r = read_log(_log_of(tmp_path, "c.csv", s, t=with_t), options=OPT01).report
    assert [c.line for c in r.corrupt_lines] == [1004, 1005] and all("corrupted counter" in c.reason for c in r.corrupt_lines)
    assert (r.missing_samples, r.counter_restarts, len(r.segments)) == (2, (), 2)
    check_accounting(r)


@pytest.mark.parametrize("with_t", [True, False])
@pytest.mark.parametrize("where", ["first", "last"])
def test_a_corrupted_counter_on_the_first_or_last_row_is_a_corrupt_line(tmp_path, with_t, where):
    s = list(range(1, 3001))
    s[0 if where == "first" else -1] = 9000
    r = read_log(_log_of(tmp_path, "c.csv", s, t=with_t), options=OPT01).report
    assert [c.line for c in r.corrupt_lines] == [4 if where == "first" else 3003]
    assert (r.missing_samples, r.counter_restarts, len(r.segments)) == (0, (), 1)


def test_reboots_the_time_column_reveals(tmp_path):
    """A reboot onto a higher counter while t restarts (read as 2,000 lost samples); two sessions
    where both counter and clock went back by different amounts (read as one segment with the
    new rows dropped as conflicts); a reboot with only 6 rows after it at the end of the file."""
    cases = {
        "higher": (list(range(3000)) + list(range(5000, 6000)), [k * 0.005 for k in range(3000)] + [k * 0.005 for k in range(1000)]),
        "spliced": (list(range(20, 400)) + list(range(0, 400)), [k * 0.005 for k in range(380)] + [k * 0.005 for k in range(400)]),
        "short_tail": (list(range(3000)) + list(range(6)), [k * 0.005 for k in range(3000)] + [k * 0.005 for k in range(6)]),
    }
    for name, (seqs, ts) in cases.items():
        r = read_log(_log_of(tmp_path, f"{name}.csv", seqs, ts), options=ReadOptions(min_segment_s=0)).report
        n_first = len(seqs) - (1000 if name == "higher" else 400 if name == "spliced" else 6)
        assert r.counter_restarts == (3 + n_first + 1,), name
        assert (r.kept, r.missing_samples, r.conflicts) == (len(seqs), 0, 0), name
        check_accounting(r)


def test_the_same_log_through_a_hard_link_or_as_a_copy_is_refused(tmp_path):
    import os
    import shutil

    a = make_log(tmp_path / "a.csv", [row(k, k) for k in range(300)])
    os.link(a, tmp_path / "h.csv")
    shutil.copy(a, tmp_path / "c.csv")
    with pytest.raises(InputError, match="given twice"):
        read_logs([a, tmp_path / "h.csv"])
    with pytest.raises(InputError, match="c.csv: has the same content as"):
        read_logs([a, tmp_path / "c.csv"])


def test_odd_bytes_and_headers(tmp_path):
    """One NUL byte near the top is one corrupt line, not a 'binary file'; a header may name a
    column 'temp (C)' or 'Temperatur_°C'; a header that is a data row names the column; a CR
    file with one stray LF is one corrupt line; a break character ending the last line makes it
    corrupt as elsewhere; the same Ts written twice in two spellings is one Ts."""
    lines = [row(k, k) for k in range(300)]
    nul = lines.copy()
    nul[3] = nul[3][:5] + "\x00" + nul[3][5:]
    r = read_log(make_log(tmp_path / "n.csv", nul), options=OPT).report
    assert [c.line for c in r.corrupt_lines] == [7] and r.kept == 299
    for extra in ("temp (C)", "Temperatur_°C"):
        lg = read_log(make_log(tmp_path / "x.csv", [ln + ",21.5" for ln in lines], header=HEADER + "," + extra), options=OPT)
        assert lg.report.kept == 300 and extra in lg.segments[0].signals
    with pytest.raises(LogFormatError, match=r"column 1 is '0'"):
        read_log(make_log(tmp_path / "d.csv", lines, header=lines[0]), options=OPT)
    cr = ("# Ts: 0.005\r# experiment: balance\r" + HEADER + "\r" + "\r".join(lines) + "\r").replace(lines[100], lines[100][:8] + "\n" + lines[100][8:])
    (tmp_path / "cr.csv").write_bytes(cr.encode())
    r = read_log(tmp_path / "cr.csv", options=OPT).report
    assert [c.line for c in r.corrupt_lines] == [104] and r.kept == 299
    (tmp_path / "v.csv").write_bytes(make_log(tmp_path / "v0.csv", lines).read_bytes().rstrip(b"\n") + b"\x0b\n")
    assert [c.line for c in read_log(tmp_path / "v.csv", options=OPT).report.corrupt_lines] == [303]
    p = make_log(tmp_path / "ts.csv", lines, extra_meta=[("Ts", "0.0050")])
    assert read_log(p, options=OPT).report.kept == 300


def test_an_empty_or_text_extra_column_of_a_canonical_log_is_set_aside(tmp_path):
    """A trailing empty column (a spreadsheet's), or a note column, made every row corrupt; the
    canonical columns (t included) stay strict."""
    lines = [row(k, k) for k in range(300)]
    for extra, cell in (("note", ""), ("note", "ok")):
        lg = read_log(make_log(tmp_path / "e.csv", [ln + "," + cell for ln in lines], header=HEADER + "," + extra),
                      options=OPT)
        r = lg.report
        assert (r.kept, r.corrupt) == (300, 0) and "note" not in lg.segments[0].signals
        assert any("'note' (from line 4)" in w for w in r.warnings)
    bad_t = lines.copy()
    bad_t[10] = bad_t[10].replace(",0.050000,", ",x,")
    r = read_log(make_log(tmp_path / "t.csv", bad_t), options=OPT).report
    assert [c.line for c in r.corrupt_lines] == [14] and not r.warnings


def test_duplicates_stay_duplicates_beside_a_text_column(tmp_path):
    """A column set aside (text) reads as NaN, and NaN never equals NaN: every retransmitted packet
    was counted as a conflicting copy (found on the yaw sample log with a 'status' column)."""
    lines = [row(k, k) for k in range(300)]
    lines = lines[:100] + [lines[99], lines[99]] + lines[100:200] + lines[150:160] + lines[200:]
    for cell in ("ok", "", "3.5"):
        r = read_log(make_log(tmp_path / "d.csv", [ln + "," + cell for ln in lines], header=HEADER + ",status"),
                     options=OPT).report
        assert (r.kept, r.duplicates, r.conflicts) == (300, 12, 0), cell
        check_accounting(r)


@pytest.mark.parametrize("with_t", [True, False])
@pytest.mark.parametrize("fault", ["dup", "swap"])
def test_a_restart_or_long_gap_with_a_duplicate_or_swap_right_after_it(tmp_path, with_t, fault):
    """One duplicate or swapped pair within the 10 rows that confirm a reboot (or a 33,000-sample
    gap) broke the confirmation: the sessions were swapped and thousands of samples invented."""
    def disturb(seqs, ts, at):
        seqs, ts = list(seqs), list(ts)
        if fault == "dup":
            seqs.insert(at + 1, seqs[at])
            ts.insert(at + 1, ts[at])
        else:
            seqs[at + 2], seqs[at + 3] = seqs[at + 3], seqs[at + 2]
            ts[at + 2], ts[at + 3] = ts[at + 3], ts[at + 2]
        return seqs, ts

    seqs, ts = disturb(list(range(10000, 12000)) + list(range(2000)), [k * 0.005 for k in range(4000)], 2000)
    r = read_log(_log_of(tmp_path, "r.csv", seqs, ts, t=with_t), options=OPT01).report
    assert (r.counter_restarts, r.missing_samples) == ((2004,), 0)
    assert r.kept == 4000 and r.reordered == (fault == "swap")
    if with_t:
        ks = list(range(1000)) + [34000 + k for k in range(1000)]
        seqs, ts = disturb([k % 65536 for k in ks], [k * 0.005 for k in ks], 1000)
        r = read_log(_log_of(tmp_path, "g.csv", seqs, ts), options=OPT01).report
        assert (r.missing_samples, r.counter_restarts, [s.length for s in r.segments]) == (33000, (), [1000, 1000])


def test_a_long_gap_with_a_swap_just_before_it_is_measured(tmp_path):
    ks = list(range(1000)) + [34000 + k for k in range(1000)]
    ks[994], ks[995] = ks[995], ks[994]
    r = read_log(_log_of(tmp_path, "g.csv", [k % 65536 for k in ks], [k * 0.005 for k in ks]), options=OPT01).report
    assert (r.missing_samples, r.counter_restarts, r.reordered) == (33000, (), 1)


@pytest.mark.parametrize("with_t", [True, False])
def test_two_corrupted_counters_at_either_end_are_corrupt_lines(tmp_path, with_t):
    s = list(range(1, 3001))
    s[0], s[1], s[-2], s[-1] = 9000, 17000, 40000, 123
    r = read_log(_log_of(tmp_path, "c.csv", s, t=with_t), options=OPT01).report
    assert [c.line for c in r.corrupt_lines] == [4, 5, 3002, 3003]
    assert (r.missing_samples, r.counter_restarts, len(r.segments)) == (0, (), 1)


def test_a_reboot_of_an_idle_robot_is_not_a_retransmission(tmp_path):
    """Both sessions start with 50 identical rows of zeros (the robot idle, t restarting): not a
    retransmitted block; the 950 rows after them differ, so it is a reboot (before: 950 real
    packets dropped as conflicts)."""
    lines = []
    for session, bump in ((3000, 0.0), (1000, 1.0)):
        for k in range(session):
            f = row(k, k, bump=bump).split(",")
            if k < 50:
                f[2:] = ["0"] * 6
            lines.append(",".join(f))
    r = read_log(make_log(tmp_path / "i.csv", lines), options=OPT01).report
    assert (r.counter_restarts, r.conflicts, r.duplicates, r.kept) == ((3004,), 0, 0, 4000)


@pytest.mark.parametrize("seqs, ts", [
    (list(range(3000)) + [(27536 + k) % 65536 for k in range(1000)], [k * 0.005 for k in range(4000)]),
    ([40000, 40001] + list(range(11)), [0.0, 0.005] + [k * 0.005 for k in range(11)]),
])
def test_a_counter_jump_the_clock_does_not_follow_is_a_restart(tmp_path, seqs, ts):
    """The counter jumps on by 24,535 (or from 40001 to 0, 'ahead' modulo the range) while the
    clock moves one period or goes back one: a counter reset, not thousands of lost samples."""
    r = read_log(_log_of(tmp_path, "j.csv", seqs, ts), options=ReadOptions(min_segment_s=0)).report
    first = 3000 if len(seqs) > 100 else 2
    assert (r.counter_restarts, r.missing_samples, r.kept) == ((3 + first + 1,), 0, len(seqs))


def test_the_same_samples_in_another_file_are_refused_and_crcrlf_is_a_line_break(tmp_path):
    """A copy with CRLF line breaks, or with an extra trailing line, holds the same samples (it
    was counted again); a CRLF file converted twice ends its lines with \\r\\r\\n (2,999 of 3,000
    lines were corrupt and the last one was kept)."""
    a = make_log(tmp_path / "a.csv", [row(k, k) for k in range(300)])
    (tmp_path / "b.csv").write_bytes(a.read_bytes().replace(b"\n", b"\r\n"))
    (tmp_path / "c.csv").write_bytes(a.read_bytes() + b"\n")
    for other in ("b.csv", "c.csv"):
        with pytest.raises(InputError, match=f"{other}: holds the same samples as"):
            read_logs([a, tmp_path / other])
    (tmp_path / "d.csv").write_bytes(a.read_bytes().replace(b"\n", b"\r\r\n"))
    r = read_log(tmp_path / "d.csv", options=OPT).report
    assert (r.kept, r.corrupt) == (300, 0)


def test_a_header_with_a_break_character_is_an_error(tmp_path):
    with pytest.raises(LogFormatError, match=r"header row holds the character '\\x0b'"):
        read_log(make_log(tmp_path / "h.csv", [row(k, k) for k in range(30)], header=HEADER + "\v"), options=OPT)


def test_a_run_of_blank_lines_is_one_entry_of_the_report(tmp_path):
    """1.6 million blank lines took 45 s, 2 GB and a 128 MB ingest.json listing each; a run of
    consecutive lines skipped for the same reason is one entry with its first and last line."""
    from sysid.io.report import FileReport

    lines = [row(k, k) for k in range(300)]
    lines[100:100] = [""] * 50000
    lines[50] = "x"
    r = read_log(make_log(tmp_path / "b.csv", lines), options=OPT).report
    assert [(c.line, c.last, c.reason) for c in r.corrupt_lines][:2] == [
        (54, None, "unparsable number (character 'x')"), (104, 50103, "empty line")]
    assert r.corrupt == 50001 and r.rows == r.kept + r.corrupt
    d = r.to_dict()
    assert d["corrupt_lines"][1] == {"line": 104, "reason": "empty line", "through": 50103}
    assert FileReport.from_dict(d).corrupt == 50001
    check_accounting(r)


@pytest.mark.parametrize("meta_a, meta_b, ts_b, what", [
    ((("robot", "nxtway_gs"),), (("robot", "mini_segway"),), "0.005", "robots"),
    ((), (), "0.01", "sampling intervals"),
    ((("unit_u1", "duty"),), (("unit_u1", "V"),), "0.005", "units of u1"),
])
def test_logs_of_different_robots_rates_or_units_are_not_pooled_silently(tmp_path, meta_a, meta_b, ts_b, what):
    a = make_log(tmp_path / "a.csv", [row(k, k) for k in range(400)], extra_meta=meta_a)
    b = make_log(tmp_path / "b.csv", [row(k, k, Ts=float(ts_b), bump=0.1) for k in range(400)], Ts=ts_b,
                 extra_meta=meta_b)
    with pytest.raises(InputError) as exc:
        read_logs([a, b], options=OPT)
    says = str(exc.value)
    assert says.startswith(f"logs of different {what} in one run (") and str(a) in says and str(b) in says, says
    assert "--allow-mixed" in says
    assert len(read_logs([a, b], options=replace(OPT, allow_mixed=True)).logs) == 2
    # a log that does not say (no '# robot:') is not counted as another robot
    c = make_log(tmp_path / "c.csv", [row(k, k, bump=0.2) for k in range(400)])
    assert len(read_logs([a, c], options=OPT).logs) == 2


def test_identify_refuses_two_robots_naming_the_files(tmp_path, capsys):
    from sysid.cli import identify_main

    a = make_log(tmp_path / "a.csv", [row(k, k) for k in range(400)], extra_meta=(("robot", "nxtway_gs"),))
    b = make_log(tmp_path / "b.csv", [row(k, k, bump=0.1) for k in range(400)], extra_meta=(("robot", "mini_segway"),))
    assert identify_main([str(a), str(b), "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: logs of different robots in one run (nxtway_gs: {a}; mini_segway: {b})")
    assert not (tmp_path / "o").exists()


def _with_times(path, t, *, Ts="0.005"):
    lines = []
    for k, tk in enumerate(t):
        fields = row(k % 65536, k).split(",")
        fields[1] = f"{tk:.6f}"
        lines.append(",".join(fields))
    return make_log(path, lines, Ts=Ts)


def test_a_jittery_time_column_without_ts_is_refused_not_turned_into_samples(tmp_path):
    # issue 25 item 7: consecutive counters, time steps of 1-12 periods: the median (35 ms) made
    # 6,000 packets 42,000 samples
    t = np.cumsum(np.random.default_rng(0).integers(1, 13, 6000)) * 0.005
    p = _with_times(tmp_path / "j.csv", t, Ts=None)
    with pytest.raises(LogFormatError) as exc:
        read_log(p, options=OPT)
    says = str(exc.value)
    assert says.startswith(f"{p}: column 't': gives no one sampling interval: its steps per packet range from 0.005 "
                           "to 0.06 s") and "give the sampling interval as a '# Ts: <seconds>'" in says, says


def test_clock_jumps_and_freezes_are_reported_and_the_counter_believed(tmp_path):
    # issue 25 item 9: t goes back 1 s once, and stands still for 500 rows
    t = np.arange(6000) * 0.005
    t[3000:] -= 1.0
    t[4000:4500] = t[4000]
    lg = read_log(_with_times(tmp_path / "c.csv", t), options=OPT)
    s = lg.report.sampling
    assert s["ok"] is False and s["t_backward_steps"] == 1 and s["t_frozen_steps"] == 499
    w = "\n".join(lg.report.warnings)
    assert "column 't' goes back against the packet counter (1 step(s), first at line 3004, by up to 0.995 s)" in w
    assert "column 't' stands still against the packet counter (499 step(s), first at line 4005; the longest " \
           "for 500 rows from line 4004)" in w
    # the samples are the counter's: 6000 in one segment, nothing lost or moved
    assert lg.report.kept == 6000 and lg.report.missing_samples == 0 and len(lg.segments) == 1
    # a sound time column says nothing
    sound = read_log(_with_times(tmp_path / "s.csv", np.arange(6000) * 0.005), options=OPT).report
    assert sound.sampling["ok"] is True and not sound.warnings


def test_a_fifo_is_read_once_and_one_without_a_writer_is_refused(tmp_path, monkeypatch):
    # issue 25 item 13: "cannot be read (None)" (a seek on a pipe), and a FIFO without a writer hung
    import os
    import threading

    from sysid.io import parse

    src = make_log(tmp_path / "a.csv", [row(k, k) for k in range(400)])
    fifo = tmp_path / "log.fifo"
    os.mkfifo(fifo)

    def write():
        with open(fifo, "wb") as fh:
            fh.write(src.read_bytes())

    writer = threading.Thread(target=write)
    writer.start()
    ds = read_logs([fifo], options=OPT)
    writer.join()
    assert ds.report.files[0].kept == 400 and ds.logs[0].path == str(fifo)
    monkeypatch.setattr(parse, "PIPE_WAIT", 0.3)
    with pytest.raises(LogFormatError, match=r"log\.fifo: is a pipe or FIFO that nobody wrote to within 0\.3 s"):
        read_logs([fifo], options=OPT)


def test_a_log_piped_into_dev_stdin_is_read(tmp_path):
    import subprocess
    import sys

    src = make_log(tmp_path / "a.csv", [row(k, k) for k in range(400)])
    done = subprocess.run([sys.executable, "-m", "sysid", "inspect", "/dev/stdin", "--jobs", "2"],
                          input=src.read_bytes(), capture_output=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert b"/dev/stdin" in done.stdout and b"400" in done.stdout and not done.stderr


@pytest.mark.parametrize("change", ["append", "truncate"])
def test_a_log_changed_while_it_is_read_is_refused(tmp_path, monkeypatch, change):
    # issue 25 item 9: a log changed or truncated while it was read was taken as it was
    import os

    from sysid.io import parse

    p = make_log(tmp_path / "a.csv", [row(k, k) for k in range(400)])
    real_scan = parse._scan

    def scan_then_change(path, fh):
        out = real_scan(path, fh)
        if change == "append":
            with open(p, "a") as other:
                other.write(row(400, 400) + "\n")
        else:
            os.truncate(p, p.stat().st_size // 2)
        return out

    monkeypatch.setattr(parse, "_scan", scan_then_change)
    with pytest.raises(LogFormatError, match=r"a\.csv: changed while it was read \(\d+ bytes, then \d+\): is the "
                                             r"logger still writing it"):
        read_log(p, options=OPT)


def test_a_saturated_duty_is_reported(tmp_path):
    # issue 25 item 12: a balance log saturated at +-100 gave a "pass" tilt model without a word
    lines = []
    for k in range(2000):
        u = float(np.clip(300 * np.sin(0.05 * k), -100, 100))
        lines.append(f"{k},{k * 0.005:.6f},{u:.6f},{u:.6f},{0.01 * k:.6f},{0.02 * k:.6f},{np.sin(0.05 * k):.6f},0.0")
    w = read_log(make_log(tmp_path / "s.csv", lines), options=OPT).report.warnings
    assert any(x.startswith("u1 is at +-100 in 78.6% of the samples (788 at +100, 785 at -100): a saturated input")
               for x in w), w
    # a duty that reaches its largest value now and then is not saturated
    assert not read_log(make_log(tmp_path / "f.csv", [row(k, k) for k in range(2000)]), options=OPT).report.warnings


def test_native_rates_within_two_percent_are_one_rate(tmp_path):
    # a jittery time column's median step differs a little from log to log
    from test_schema import SCHEMA, write_foreign

    (tmp_path / "s.toml").write_text(SCHEMA)
    a = write_foreign(tmp_path / "a.csv", np.arange(0, 3000.0))
    b = write_foreign(tmp_path / "b.csv", np.arange(0, 3000.0) * 1.004, f=1.3)
    assert len(read_logs([a, b], schema=tmp_path / "s.toml", options=OPT).logs) == 2
    c = write_foreign(tmp_path / "c.csv", np.arange(0, 3000.0) * 2.0, f=1.7)
    with pytest.raises(InputError, match="logs of different sampling intervals in one run"):
        read_logs([a, c], schema=tmp_path / "s.toml", options=OPT)
