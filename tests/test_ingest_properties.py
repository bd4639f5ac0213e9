"""Property-based tests: random logs with random link faults are accounted for exactly.

The faults: lost, corrupt (six kinds), duplicated, conflicting and swapped packets, a break
character inside a line (\\v, \\f, \\x1c, \\x85, U+2028, a lone \\r: one corrupt line each), a single
corrupted counter between two plain neighbours (one corrupt line, its sample missing), and RFC 4180
quoted lines (read as plain ones).  Combined with them, at a random place, a counter restart (the
robot reboots: the counter starts again at 0 or well back from where it was, and ``t`` restarts
at 0 or goes on), as the reader promises to find it (``sysid.io.logs._counter_breaks``): a backward
jump followed by at least 10 rows counting on, going back more than 1,000 packets, onto counters
seen before, or with ``t`` going on.
"""

import numpy as np
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from sysid import ReadOptions, read_log
from helpers import make_log, row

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


M = 65536
CONFIRM = 10  # rows after a restart that must count on from the new value
MISSED = {"lost", "corrupt", "break"}  # no row of that packet: the counter steps over it

# a restart: (place as a fraction of the log, "zero" or "back", how far back, t restarts at 0)
restarts = st.none() | st.tuples(st.floats(0, 1), st.sampled_from(["zero", "back"]), st.integers(1400, 32000),
                                 st.booleans())


def _place_restart(plan, restart):
    """The plan index of the restart row and the plan with the faults the reader's promise rules
    out there replaced by plain rows: the two rows before it and the restart row are plain, and the
    10 rows after it count on in steps of 1 to 3 (at most two packets in a row lost or corrupt;
    duplicated, conflicting, swapped or corrupted-counter rows become plain ones; plain rows are
    appended when the plan ends before)."""
    if restart is None:
        return None, plan
    # two plain rows before the restart: a reboot after a single packet cannot be told from a
    # corrupted first counter, which the reader takes it for
    plan = list(plan) + [("ok", 0)] * max(0, 3 - len(plan))
    r = 2 + int(restart[0] * (len(plan) - 2))
    plan[r - 2] = ("ok", plan[r - 2][1])
    plan[r - 1] = ("ok", plan[r - 1][1])
    if r == len(plan):
        plan.append(("ok", 0))
    plan[r] = ("ok", plan[r][1])
    rows_after, missed, k = 0, 0, r + 1
    while rows_after < CONFIRM:
        if k == len(plan):
            plan.append(("ok", 0))
        if plan[k][0] in MISSED and missed < 2:
            missed += 1
        else:
            if plan[k][0] not in ("ok", "quoted"):
                plan[k] = ("ok", plan[k][1])
            rows_after, missed = rows_after + 1, 0
        k += 1
    return r, plan


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    start=st.integers(0, 65535),
    plan=st.lists(st.tuples(fates, st.integers(0, len(GARBAGE) - 1)), min_size=1, max_size=300),
    fill=st.booleans(),
    restart=restarts,
)
def test_every_row_is_accounted_for(tmp_path, start, plan, fill, restart):
    r_at, plan = _place_restart(plan, restart)
    if r_at is not None:
        _, mode, back, t_resets = restart
        n0 = 0 if mode == "zero" else (start + r_at - 1 - back) % M

    def epoch(k):
        return 1 if r_at is not None and k >= r_at else 0

    def counter(k):
        return (n0 + k - r_at) % M if epoch(k) else (start + k) % M

    def line(s, k, bump=0.0):
        """row(s, k) with the epoch's time: after a restart with t_resets, t counts from 0 again."""
        text = row(s, k, bump=bump)
        if epoch(k) and t_resets:
            fields = text.split(",")
            fields[1] = f"{(k - r_at) * 0.005:.6f}"
            text = ",".join(fields)
        return text

    lines, kept_k = [], []
    n_dup = n_conf = n_corrupt = 0
    pending_swap = None
    restart_line = None  # index into lines of the restart row
    seq_before = []  # counters of the rows before the restart, in file order
    for k, (fate, g) in enumerate(plan):
        s = counter(k)
        if k == r_at:
            assert pending_swap is None  # the plain row before the restart has placed it
            restart_line = len(lines)
        if fate == "lost":
            continue
        if fate == "corrupt":
            lines.append(GARBAGE[g](s, k))
            n_corrupt += 1
            continue
        if fate == "break":
            ln = line(s, k)
            lines.append(ln[:7] + BREAKS[g % len(BREAKS)] + ln[7:])
            n_corrupt += 1
            continue
        if fate == "counter":
            # one wrong digit in the counter, between two plain neighbours of its epoch: a corrupt line
            if (0 < k < len(plan) - 1 and plan[k - 1][0] == "ok" and plan[k + 1][0] == "ok" and pending_swap is None
                    and epoch(k - 1) == epoch(k + 1)):
                lines.append(line((s + 300 + 1000 * g) % M, k))
                n_corrupt += 1
                continue
            fate = "ok"
        emitted = [(quoted(line(s, k)) if fate == "quoted" else line(s, k), s)]
        kept_k.append(k)
        if fate == "swap" and pending_swap is None:
            pending_swap = (line(s, k), s)  # emitted after the next line: out of order
            continue
        if fate == "dup":
            emitted.append((line(s, k), s))
            n_dup += 1
        elif fate == "conflict":
            emitted.append((line(s, k, bump=0.5), s))
            n_conf += 1
        if pending_swap is not None:
            emitted.append(pending_swap)
            pending_swap = None
        lines += [text for text, _ in emitted]
        if not epoch(k):
            seq_before += [sq for _, sq in emitted]
    if pending_swap is not None:
        lines.append(pending_swap[0])
    assume(kept_k)
    if r_at is not None:
        # the reader's promise (see the module docstring): a jump back beyond reordering, confirmed
        back_actual = (seq_before[-1] - n0) % M
        confirm = [counter(k) for k in kept_k if k >= r_at][:CONFIRM]
        collides = sum(sq in set(seq_before) for sq in confirm) >= CONFIRM // 2
        assume(8 < back_actual <= M // 2 and (back_actual > 1000 or not t_resets or collides))
    event("no restart" if r_at is None else f"restart {mode}, t {'restarts' if t_resets else 'goes on'}")
    path = make_log(tmp_path / "h.csv", lines)
    opts = ReadOptions(min_segment_s=0.0, fill_gaps="linear" if fill else "none", max_fill=2)
    r = read_log(path, options=opts).report
    assert r.rows == len(lines)
    assert r.rows == r.kept + r.duplicates + r.conflicts + r.corrupt + r.outside_window
    assert (r.kept, r.duplicates, r.conflicts, r.corrupt) == (len(kept_k), n_dup, n_conf, n_corrupt)
    # each epoch is placed on its own; the one after a restart follows the one before in file order
    epochs = [[k for k in kept_k if epoch(k) == e] for e in (0, 1)]
    epochs = [ks for ks in epochs if ks]
    spans = [ks[-1] - ks[0] + 1 for ks in epochs]
    assert r.missing_samples == sum(spans) - len(kept_k)
    expected = set()
    for ks, offset in zip(epochs, np.cumsum([0] + spans[:-1]).tolist()):
        expected |= {offset + k - ks[0] for k in ks}
    if r_at is None:
        assert r.counter_restarts == ()
    else:
        assert r.counter_restarts == (restart_line + 4,)  # 3 lines of metadata and header; 1-based
        assert spans[0] in {sg.start for sg in r.segments}  # a segment starts at the restart
    # segments cover exactly the kept samples (plus filled ones), without overlap, in order
    assert sum(sg.length for sg in r.segments) == r.kept + r.filled_samples
    covered = np.concatenate([np.arange(sg.start, sg.start + sg.length) for sg in r.segments])
    assert np.all(np.diff(covered) > 0)
    assert expected <= set(covered.tolist())
    if not fill:
        assert set(covered.tolist()) == expected
    if r_at is not None:  # no segment straddles the restart
        assert all(sg.start + sg.length <= spans[0] or sg.start >= spans[0] for sg in r.segments)
