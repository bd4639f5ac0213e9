"""Property-based tests: random logs with random link faults are accounted for exactly.

The faults: lost, corrupt (six kinds), duplicated, conflicting and swapped packets, a break
character inside a line (\\v, \\f, \\x1c, \\x85, U+2028, a lone \\r: one corrupt line each), a single
corrupted counter between two plain neighbours (one corrupt line, its sample missing), and RFC 4180
quoted lines (read as plain ones).
"""

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from sysid import ReadOptions, read_log
from conftest import make_log, row

GARBAGE = [
    lambda s, k: f"{s},{k * 0.005:.6f},1,2",  # too few fields
    lambda s, k: row(s, k) + ",9",  # too many fields
    lambda s, k: row(s, k).replace(",", ",x", 1),  # letter
    lambda s, k: row(s, k).replace(",", ",nan,", 1).rsplit(",", 1)[0],  # NaN
    lambda s, k: row(s, k)[:-2] + "\x01\x02",  # stray bytes
    lambda s, k: row(s, k)[: len(row(s, k)) // 2],  # truncated line
]

BREAKS = ["\x0b", "\x0c", "\x1c", "\x85", "\u2028", "\r"]  # not line breaks: the line is corrupt

fates = st.sampled_from(["ok"] * 6 + ["lost", "corrupt", "dup", "conflict", "swap", "break", "counter", "quoted"])


def quoted(line):
    return ",".join(f'"{f}"' for f in line.split(","))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    start=st.integers(0, 65535),
    plan=st.lists(st.tuples(fates, st.integers(0, len(GARBAGE) - 1)), min_size=1, max_size=300),
    fill=st.booleans(),
)
def test_every_row_is_accounted_for(tmp_path, start, plan, fill):
    lines, kept_k = [], []
    n_dup = n_conf = n_corrupt = 0
    pending_swap = None
    for k, (fate, g) in enumerate(plan):
        s = (start + k) % 65536
        if fate == "lost":
            continue
        if fate == "corrupt":
            lines.append(GARBAGE[g](s, k))
            n_corrupt += 1
            continue
        if fate == "break":
            ln = row(s, k)
            lines.append(ln[:7] + BREAKS[g % len(BREAKS)] + ln[7:])
            n_corrupt += 1
            continue
        if fate == "counter":
            # one wrong digit in the counter, between two plain neighbours: a corrupt line
            if 0 < k < len(plan) - 1 and plan[k - 1][0] == "ok" and plan[k + 1][0] == "ok" and pending_swap is None:
                lines.append(row((s + 300 + 1000 * g) % 65536, k))
                n_corrupt += 1
                continue
            fate = "ok"
        if fate == "quoted":
            kept_k.append(k)
            lines.append(quoted(row(s, k)))
            if pending_swap is not None:
                lines.append(pending_swap)
                pending_swap = None
            continue
        kept_k.append(k)
        if fate == "swap" and pending_swap is None:
            pending_swap = row(s, k)  # emitted after the next line: out of order
            continue
        lines.append(row(s, k))
        if fate == "dup":
            lines.append(row(s, k))
            n_dup += 1
        elif fate == "conflict":
            lines.append(row(s, k, bump=0.5))
            n_conf += 1
        if pending_swap is not None:
            lines.append(pending_swap)
            pending_swap = None
    if pending_swap is not None:
        lines.append(pending_swap)
    assume(kept_k)
    path = make_log(tmp_path / "h.csv", lines)
    opts = ReadOptions(min_segment_s=0.0, fill_gaps="linear" if fill else "none", max_fill=2)
    r = read_log(path, options=opts).report
    assert r.rows == len(lines)
    assert r.rows == r.kept + r.duplicates + r.conflicts + r.corrupt + r.outside_window
    assert (r.kept, r.duplicates, r.conflicts, r.corrupt) == (len(kept_k), n_dup, n_conf, n_corrupt)
    assert r.missing_samples == (kept_k[-1] - kept_k[0] + 1) - len(kept_k)
    assert r.counter_restarts == ()
    # segments cover exactly the kept samples (plus filled ones), without overlap, in order
    assert sum(sg.length for sg in r.segments) == r.kept + r.filled_samples
    covered = np.concatenate([np.arange(sg.start, sg.start + sg.length) for sg in r.segments])
    assert np.all(np.diff(covered) > 0)
    expected = set(np.array(kept_k) - kept_k[0])
    assert expected <= set(covered.tolist())
    if not fill:
        assert set(covered.tolist()) == expected
