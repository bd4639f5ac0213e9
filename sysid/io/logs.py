"""Reading closed-loop DAQ logs: canonical CSV logs and foreign logs through a schema.

Canonical format (see the README for the full description)::

    # Ts: 0.005
    # experiment: balance
    seq,t,u1,u2,theta1_dot,theta2_dot,phi_dot,psi_dot
    65534,0.000,1.2,1.1,0.01,0.02,-0.003,0.0001
    ...

Link faults are handled in three stages, each of which counts what it does:

1. :func:`sysid.io.parse.parse_csv` skips corrupt lines (line number, reason).
2. Ordering: the 16-bit packet counter ``seq`` is unwrapped against the
   highest counter seen so far, so wraps 65535 -> 0 and late (out-of-order)
   packets are placed correctly.  A second packet with a counter already seen
   is a duplicate (same content: dropped and counted) or a conflict (other
   content: the first copy is kept, the later one reported).  Foreign logs
   without a counter are ordered by their time stamps in the same way.
3. Gaps in the counter (or time) split the log into segments.  Optionally,
   short gaps are filled by linear interpolation (``fill_gaps="linear"``);
   by default nothing is interpolated.  Segments shorter than
   ``min_segment_s`` are reported and not used.
"""

from __future__ import annotations

import bisect
import builtins
import hashlib
import os
import stat
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..data import Dataset, LogData, Segment
from ..errors import InputError, LogFormatError, OptionError, check_choice
from ..progress import Stage
from ..signals import CANONICAL_SIGNALS, DEFAULT_UNITS, EXPERIMENTS, TS_RANGE, derive
from .parse import CorruptLine, is_stream, merge_runs, parse_csv, read_stream
from .report import FileReport, IngestReport, SegmentInfo
from .resample import plan_rate, to_target_rate
from .schema import load_schema

__all__ = ["ReadOptions", "read_log", "read_logs", "SEQ_MODULUS"]

SEQ_MODULUS = 65536
FILL_METHODS = ("none", "linear")


@dataclass(frozen=True)
class ReadOptions:
    """Options of the log reader.

    Parameters
    ----------
    Ts : float
        Target sampling interval, seconds (default 0.005 s = 200 Hz).  Logs at
        another rate are resampled to it.
    min_segment_s : float
        Segments shorter than this (seconds) are reported and not used.
    fill_gaps : {"none", "linear"}
        ``"linear"`` fills gaps of at most ``max_fill`` missing samples by
        linear interpolation between the neighbouring samples.
    max_fill : int
        Largest gap (missing samples) that ``fill_gaps="linear"`` fills.
    allow_mixed : bool
        Pool logs of different robots (``# robot:``), sampling intervals (before resampling) or
        signal units in one dataset; by default :func:`read_logs` refuses them, naming the files.
    """

    Ts: float = 0.005
    min_segment_s: float = 1.0
    fill_gaps: str = "none"
    max_fill: int = 2
    allow_mixed: bool = False

    def __post_init__(self):
        check_choice("fill_gaps", self.fill_gaps, FILL_METHODS)
        if not (isinstance(self.Ts, (int, float)) and self.Ts > 0):
            raise OptionError(f"Ts must be positive seconds, got {self.Ts!r}")
        if not self.min_segment_s >= 0:
            raise OptionError(f"min_segment_s must be >= 0, got {self.min_segment_s!r}")
        if not (isinstance(self.max_fill, int) and self.max_fill >= 1):
            raise OptionError(f"max_fill must be a positive integer, got {self.max_fill!r}")


@dataclass(frozen=True)
class _Break:
    """A place (row index, file order) where the packet counter does not count on.

    ``step`` is the number of sample periods from the row before to this one when the time
    column tells it (a gap of more than half the counter range), or ``None`` for a restart (the
    rows from here on follow the earlier ones in file order, as a new segment).  ``ambiguous``:
    without a time column, a restart and a gap of ``alternative`` lost samples look the same.
    """

    index: int
    step: int | None
    ambiguous: bool = False
    alternative: int = 0
    kind: str = "restart"  # "restart" (of the counter) or "clock" (a foreign log's time column jumps back)


def _counter_breaks(seq, *, t=None, Ts=None, same=None, confirm=10, far=1000, long_run=500):
    """Counter restarts and gaps beyond half the counter range, in file order.

    A restart is a backward jump that the following rows confirm: the next ``confirm`` rows (all
    the rows left, if at least 2, at the end of a file) count on from the new value (steps of 1
    to 3, for lost packets), and either the jump goes back more than ``far`` packets (no link
    delays a packet by seconds), or it lands on counters seen in the last half counter range
    with other content (a reboot counting 0, 1, ... again; ``same(i, j)`` tells whether rows
    ``i`` and ``j`` hold the same values: a retransmitted block of copies is duplicates, not a
    restart), or the time column goes on forward across it (a block of late packets carries its
    old, earlier, time stamps).

    With a time column (``t`` in seconds, sampling interval ``Ts``) whose steps agree with the
    counter's on both sides of the jump (so that one corrupted time stamp cannot move a whole
    log), a jump (backward, or forward by any amount) whose time step is a whole number of
    periods agreeing with the counter modulo its range is a gap of that many periods: the
    counter wrapped during it (a 33,000-sample gap reads as a jump back of 32,536); and a clock
    that goes back while the counter jumps on, or by another amount than the counter (late
    packets carry the time stamps of their counters), is a restart too.  Without a time column, a
    restart could as well be a gap; it is read as a restart and flagged ``ambiguous``.
    """
    s = np.asarray(seq)
    n = len(s)
    half = SEQ_MODULUS // 2
    if n < 4:
        return []
    fwd = np.diff(s)
    fwd %= SEQ_MODULUS  # fwd[i - 1]: counter step from row i - 1 to row i
    cand = np.flatnonzero((fwd >= half) & (fwd < SEQ_MODULUS - 8))  # back further than a late packet goes
    if t is not None:
        t = np.asarray(t, dtype=float)
        # the clock disagrees with the counter by more than a few periods
        off = np.diff(t)
        off /= Ts
        off -= fwd
        np.abs(off, out=off)
        cand = np.union1d(cand, np.flatnonzero(off > 8))
        del off

    signed = (fwd + half) % SEQ_MODULUS - half  # counter steps in [-half, half): a swap is -1

    def clock_agrees(a, b):
        """Rows a..b: every time step is the counter's (to half a period and 1 % drift; a swapped
        pair carries its own time stamps, so it agrees)."""
        if b - a < 1:
            return False
        dt = np.diff(t[a : b + 1]) / Ts
        c = signed[a:b]
        return bool(np.all(np.abs(dt - c) <= 0.5 + 0.01 * np.abs(c)))

    def counts_on(i, w):
        """The rows i..i+w count on from row i: close above it and mostly in steps of 1 to 3 (a
        duplicate or a swapped pair among them does not break the run)."""
        rel = signed_from(s[i : i + w + 1], s[i])
        steps = signed[i : i + w]
        return bool(np.all((rel >= -8) & (rel <= 3 * w + 8)) and np.sum((steps >= 1) & (steps <= 3)) >= w - 3)

    def retransmitted(i, start):
        """Rows from i on land on counters read since ``start`` (within half a range): (copies,
        hits) over the run of them, up to ``long_run`` rows (a retransmission repeats content; a
        reboot of an idle robot may repeat a few rows of zeros, but not a whole run)."""
        lo = max(start, i - half)
        recent = s[lo:i]
        if len(recent) == 0:
            return 0, 0
        order = np.argsort(recent, kind="stable")
        srt = recent[order]
        q = s[i : min(n, i + long_run)]
        pos = np.searchsorted(srt, q, side="right") - 1
        hit = (pos >= 0) & (srt[np.maximum(pos, 0)] == q)
        if same is None:
            return 0, int(hit.sum())
        copies = sum(same(lo + int(order[p]), i + j) for j, p in zip(np.flatnonzero(hit).tolist(), pos[hit].tolist()))
        return copies, int(hit.sum())

    out = []
    start = 0
    for i in (cand + 1).tolist():
        w = min(confirm, n - 1 - i)  # rows after the jump that must count on
        if w < 2 or not counts_on(i, w):
            continue
        d = int(fwd[i - 1])
        backward = half <= d < SEQ_MODULUS - 8
        clock = t is not None and clock_agrees(i, i + w) and clock_agrees(max(0, i - 1 - w), i - 1)
        if clock:
            periods = (t[i] - t[i - 1]) / Ts
            k = round((periods - d) / SEQ_MODULUS)
            step = d + k * SEQ_MODULUS
            if k >= 0 and step >= half and abs(periods - step) <= max(2.0, 0.02 * abs(periods)):
                out.append(_Break(i, step))  # a long gap the time stamps measure
                continue
            if d < half and d > 3 and abs(periods - d) > 2 + 0.02 * d:
                out.append(_Break(i, None))  # the counter jumped on but the clock did not follow: reset
                start = i
                continue
            late = d - SEQ_MODULUS  # a block of late packets carries the time stamps of its counters
            if backward and abs(periods - late) > 2 + 0.02 * abs(late):
                copies, hits = retransmitted(i, start)
                if hits and copies >= 0.9 * hits:
                    continue  # a retransmitted block, stamped with its old times
                out.append(_Break(i, None))  # both went back, by different amounts: a reboot
                start = i
                continue
        if not backward:
            continue
        back = SEQ_MODULUS - d
        copies, hits = retransmitted(i, start)
        if hits and copies >= 0.9 * hits:
            continue  # a retransmitted block: duplicates of packets already read
        collides = hits - copies > w // 2
        time_on = t is not None and t[i] > t[i - 1]
        if back > far or collides or time_on:
            out.append(_Break(i, None, ambiguous=t is None, alternative=d - 1))
            start = i
    return out


def signed_from(x, ref):
    """Counters ``x`` as steps from ``ref`` in [-8, 65528) (a little back, or forward)."""
    return (np.asarray(x, dtype=np.int64) - int(ref) + 8) % SEQ_MODULUS - 8


def _break_warnings(breaks, seq, lines):
    """The report's warnings for counter restarts and long gaps."""
    out = []
    restarts = [br for br in breaks if br.step is None]
    if restarts:
        out.append(f"the packet counter restarted at line(s) {', '.join(str(int(lines[br.index])) for br in restarts)} "
                   "(a reboot of the robot?): the packets after each restart follow in file order as a new segment")
    for br in breaks:
        i = br.index
        if br.step is not None:
            out.append(f"line {int(lines[i])}: the counter jumps from {int(seq[i - 1])} to {int(seq[i])} and the time "
                       f"column by {br.step} periods: a gap of {br.step - 1} lost samples (the counter wrapped)")
        elif br.ambiguous:
            out.append(f"line {int(lines[i])}: the counter jumps back from {int(seq[i - 1])} to {int(seq[i])}; read "
                       f"as a restart, but it may be a gap of {br.alternative} lost samples (ambiguous: the log "
                       "has no t column to tell)")
    return out


def _lone_counters(seq, *, t=None, far=8, run=3):
    """Rows whose counter disagrees with both neighbours, which agree with each other.

    A row between counters ``k`` and ``k + 2`` whose own counter is more than ``far`` away from
    both (in the modular sense) holds a corrupted counter (one wrong digit: 1000 -> 1300): the
    packet ``k + 1`` it stands in place of is missing, and taking its counter at face value would
    invent a gap, reorder hundreds of packets or drop a real packet as a conflict.  A packet that
    merely arrived early or late leaves its neighbours consecutive (``k``, ``k + 1``) and is not
    flagged.  With a time column the row's own time stamp must also put it between its
    neighbours (an early packet carries its own, later, time), and the neighbours may then be
    up to four apart (a lost or swapped packet next to the corrupted one).

    Up to ``run`` corrupted counters in a row are judged against the nearest rows that are not
    suspect (so two adjacent bad digits are two corrupt lines, while a real row between two
    corrupted counters stays); the first and the last row are judged against the two rows
    next to them.
    """
    s = np.asarray(seq)
    n = len(s)
    out = np.zeros(n, dtype=bool)
    if n < 3:
        return out

    def dist(d):
        d = d % SEQ_MODULUS
        return np.minimum(d, SEQ_MODULUS - d)

    t = None if t is None else np.asarray(t, float)

    def lone(i, a, b):
        """Row i against its neighbours a < i < b (b - a - 2 other suspects between them)."""
        skip = (s[b] - s[a]) % SEQ_MODULUS
        ok = dist(s[i] - s[a]) > far and dist(s[b] - s[i]) > far
        if t is None:
            return ok and skip == b - a
        # the time stamp confirms the row's place, so a lost or swapped neighbour may be next to it
        return ok and b - a <= skip <= b - a + 2 and t[a] < t[i] < t[b]

    def lone_end(i, a, b):
        """Row i at an end of the log, against the pair a, b (the next two sound rows, b one
        further from the end than a), which count on: far from them, and with a time column a
        time stamp that continues the pair's by |i - a| periods."""
        if dist(s[i] - s[a]) <= far or (s[b] - s[a]) % SEQ_MODULUS != (1 if b > a else SEQ_MODULUS - 1):
            return False
        if t is None:
            return True
        step = t[b] - t[a]  # one period, signed
        return abs(t[i] - t[a] + abs(i - a) * step) <= abs(step) * 0.5 + 1e-12

    # first pass vectorised (a log has millions of rows), then each suspect on its own
    jump = np.diff(s)
    jump %= SEQ_MODULUS
    np.minimum(jump, SEQ_MODULUS - jump, out=jump)
    jump = jump > far  # the counter moves further than reordering does between these two rows
    near = jump[:-1] & jump[1:]
    del jump
    suspects = (np.flatnonzero(near) + 1).tolist()
    marked = set(suspects)
    for i in suspects:
        a, b = i - 1, i + 1
        while a in marked and i - a <= run:
            a -= 1
        while b in marked and b - i <= run:
            b += 1
        if a >= 0 and b < n and a not in marked and b not in marked and lone(i, a, b):
            out[i] = True
    def scattered(a, b):
        """Rows a..b-1 do not count on among themselves (corrupted counters are not a session)."""
        steps = (s[a + 1 : b] - s[a : b - 1]) % SEQ_MODULUS
        return not np.any((steps >= 1) & (steps <= 3))

    for p in range(1, min(run, n - 3) + 1):  # up to ``run`` corrupted counters at the start ...
        if scattered(0, p) and all(lone_end(i, p, p + 1) for i in range(p)):
            out[:p] = True
            break
    for p in range(1, min(run, n - 3) + 1):  # ... and at the end
        if scattered(n - p, n) and all(lone_end(n - 1 - i, n - 1 - p, n - 2 - p) for i in range(p)):
            out[n - p:] = True
            break
    return out


def _unwrap(seq):
    """Unwrap 16-bit counters against the highest counter seen so far.

    Counter ``k`` arriving after the highest key ``ref`` becomes ``ref + d`` with ``d`` the
    step ``k - ref`` wrapped into ``[-half, half)``: wraps 65535 -> 0 count on and late packets
    fall back into place.  Computed by unwrapping against the previous row, then correcting
    against the running maximum until the two agree (they do at once unless a packet is more
    than half the range out of place).
    """
    s = np.asarray(seq, dtype=np.int64)
    half = SEQ_MODULUS // 2

    def wrap(d):  # in place, into [-half, half)
        d += half
        d %= SEQ_MODULUS
        d -= half
        return d

    keys = np.empty(len(s), dtype=np.int64)
    keys[0] = s[0]
    np.cumsum(wrap(np.diff(s)), out=keys[1:])
    keys[1:] += s[0]
    for _ in range(50):
        ref = np.maximum.accumulate(keys[:-1])
        step = wrap(s[1:] - ref)
        step += ref
        del ref
        if np.array_equal(step, keys[1:]):
            return keys
        keys[1:] = step
    out, ref = [int(s[0])], int(s[0])  # pathological orderings: the rule row by row
    for k in s[1:].tolist():
        key = ref + ((k - ref + half) % SEQ_MODULUS - half)
        out.append(key)
        ref = max(ref, key)
    return np.asarray(out, dtype=np.int64)


def _order(keys, values, rows, lines, *, unwrap):
    """Place rows by packet counter (``unwrap=True``) or time stamp.

    ``keys[i]`` belongs to table row ``rows[i]`` (of ``values``; ``lines``: the table's line numbers).  A second
    row with a key already seen is a duplicate (same values as the first copy: dropped and
    counted) or a conflict (other values: the first copy is kept, the later one reported).

    Returns the sorted keys, the positions (into ``keys``) of their rows, the duplicate count,
    the line numbers of conflicting copies, the number of packets out of place and the
    (unwrapped) key of the last row.
    """
    k = _unwrap(keys) if unwrap else np.asarray(keys, dtype=float)
    perm = np.argsort(k, kind="stable")  # equal keys stay in file order: the first copy first
    ks = k[perm]
    first = np.ones(len(k), dtype=bool)
    np.not_equal(ks[1:], ks[:-1], out=first[1:])
    dup, conflicts = 0, []
    if not first.all():
        later_pos = np.flatnonzero(~first)
        starts = np.flatnonzero(first)
        owner_pos = starts[np.searchsorted(starts, later_pos, side="right") - 1]  # the first copy of each key
        del starts
        later, own = perm[later_pos], perm[owner_pos]
        a, b = values[rows[later]], values[rows[own]]
        same = np.all((a == b) | (np.isnan(a) & np.isnan(b)), axis=1)  # NaN: a column set aside (text)
        del a, b
        dup, conflicts = int(same.sum()), np.sort(lines[rows[later[~same]]]).tolist()
    if first.all():  # no second copies: nothing to select (a log has millions of rows)
        kept, sorted_keys, arrival = perm, ks, k
    else:
        kept, sorted_keys = perm[first], ks[first]
        del perm, ks
        in_file = np.zeros(len(k), dtype=bool)
        in_file[kept] = True
        arrival = k[in_file]  # the kept packets' keys in arrival order
    return sorted_keys, kept, dup, conflicts, _out_of_place(arrival), k[-1]


def _out_of_place(arrival):
    """The number of packets that arrived out of place: how many must be moved to sort the
    arrival order, i.e. the count less the longest increasing subsequence (one packet that
    arrives 100 rows early is one packet out of place, not 100).

    The arrival order splits into blocks wherever everything before is smaller than everything
    after; the longest increasing subsequence is the sum over the blocks, and only the few
    blocks longer than one packet need the O(n log n) search.
    """
    a = np.asarray(arrival)
    n = len(a)
    if n < 2 or np.all(a[1:] > a[:-1]):
        return 0
    low = np.minimum.accumulate(a[::-1])[::-1]  # the smallest key from here on
    cut = np.ones(n + 1, dtype=bool)  # cut[j]: everything before row j is below everything after
    np.less(np.maximum.accumulate(a)[:-1], low[1:], out=cut[1:-1])
    del low
    lis = int(np.count_nonzero(cut[:-1] & cut[1:]))  # blocks of one packet
    for s0 in np.flatnonzero(cut[:-1] & ~cut[1:]).tolist():  # the few longer blocks
        m = int(np.argmax(cut[s0 + 1 :])) + 1
        tails = []
        for v in a[s0 : s0 + m].tolist():
            j = bisect.bisect_left(tails, v)
            if j == len(tails):
                tails.append(v)
            else:
                tails[j] = v
        lis += len(tails)
    return n - lis


def _gap_index(steps, options, *, cuts=()):
    """From sample-index steps between kept samples, return (missing, filled, breaks).

    ``steps[i]`` is the number of sample periods between kept sample ``i``
    and ``i + 1`` (1 = consecutive).  ``breaks`` are the indices ``i`` after
    which a segment ends.  ``cuts``: indices ``i`` where a segment ends whatever the step, and
    the span is not lost samples (between two schema windows: left out, not lost).
    """
    gaps = steps - 1
    cut = np.zeros(len(gaps), dtype=bool)
    cut[np.asarray(cuts, dtype=np.int64)] = True
    missing = int(gaps[~cut].sum())
    if options.fill_gaps == "linear":
        fill = (gaps >= 1) & (gaps <= options.max_fill) & ~cut
    else:
        fill = np.zeros_like(gaps, dtype=bool)
    filled = int(gaps[fill].sum())
    breaks = np.flatnonzero(((gaps >= 1) & ~fill) | cut)
    return missing, filled, breaks


def _fill(pos, X):
    """Linear interpolation of rows X at integer sample positions ``pos`` onto every integer."""
    full = np.arange(pos[0], pos[-1] + 1)
    if len(full) == len(pos):
        return full, X
    Xf = np.column_stack([np.interp(full, pos, X[:, j]) for j in range(X.shape[1])])
    return full, Xf


def _build(path, fmt, table, keep_rows, lines_outside, *, order_keys, unwrap, Ts_in, jitter,
           signal_cols, transforms, units, experiment, metadata, options, sampling, warnings, corrupt, breaks=(),
           windows=None):
    """Shared back end: order, split, fill, resample, derive, and report.

    ``breaks``: the :class:`_Break` es of the packet counter (indices into the kept rows); each
    epoch between them is ordered on its own and starts a new segment, after a gap the time
    stamps measured or, after a restart, right after the previous epoch in file order (the next
    counter value, or with time keys one period on).  ``windows``: the schema window of every
    kept row; where it changes a segment ends, and the span between the windows is left out, not
    lost samples.
    """
    values = table.values  # never copied whole: a log has millions of rows
    lines = table.line_numbers
    cuts = [0, *(br.index for br in breaks), len(order_keys)]
    steps_at = [None, *(br.step for br in breaks)]
    key_parts, row_parts, forced = [], [], []
    dup, conflicts, reordered = 0, [], 0
    last, top, n_rows = None, None, 0
    for a, b, step in zip(cuts[:-1], cuts[1:], steps_at):
        k, r, d, c, moved, k_last = _order(order_keys[a:b], values, keep_rows[a:b], lines, unwrap=unwrap)
        shift = 0
        if top is not None:
            first_key = int(order_keys[a])  # the epoch's first row, in its own unwrapped keys
            if step is not None and last + step - first_key + k[0] > top:
                shift = last + step - first_key  # after a gap the time stamps measured
            else:  # a restart: right after the previous epoch, in file order
                shift = top + (1 if unwrap else Ts_in) - k[0]
                forced.append(n_rows - 1)
        key_parts.append(k + shift)
        row_parts.append(r + a)
        last, top = k_last + shift, k[-1] + shift
        n_rows += len(r)
        dup, conflicts, reordered = dup + d, conflicts + c, reordered + moved
    keys, rows = np.concatenate(key_parts), np.concatenate(row_parts)
    del key_parts, row_parts
    restart_lines = tuple(int(lines[keep_rows[br.index]]) for br in breaks if br.step is None and br.kind == "restart")
    window_cuts = np.flatnonzero(np.diff(windows[rows])) if windows is not None else ()
    ambiguous_lines = tuple(int(lines[keep_rows[br.index]]) for br in breaks if br.ambiguous)
    idx = keep_rows[rows]  # table rows, in sample order
    del rows
    kept = len(idx)
    cols = [table.columns.index(c) for c in signal_cols]
    names = list(transforms)
    skipped = {c for c, _ in table.skipped_columns}
    extra = [c for c in table.columns if c not in signal_cols and c not in names and c != "seq" and c not in skipped]
    extra_idx = [table.columns.index(c) for c in extra]
    for c in sorted(set(cols + extra_idx)):  # in place: the table's columns in sample order (a log has millions of rows)
        values[:kept, c] = values[idx, c]
    del idx
    if unwrap:
        pos = keys - keys[0]
        times = None
    else:
        times = keys  # seconds from the file's first row
        dts = np.diff(times)
        pos = np.concatenate(([0], np.cumsum(np.maximum(np.rint(dts / Ts_in), 1)))).astype(np.int64)
        del dts
    del keys
    missing, filled, gaps = _gap_index(np.diff(pos), options, cuts=window_cuts)
    if forced:
        gaps = np.union1d(gaps, np.asarray(forced, dtype=np.int64))
    try:
        plan = plan_rate(Ts_in, options.Ts, jitter_std=jitter)
    except InputError as exc:
        raise LogFormatError(path, f"{exc} (Ts_in from the {sampling['source']}: is it in seconds?)") from None
    bounds = np.concatenate(([0], gaps + 1, [kept]))
    funcs = list(transforms.values()) + [None] * len(extra)  # None: the logged values as they are
    infos, segments = [], []
    min_len = options.min_segment_s / options.Ts
    for a, b in zip(bounds[:-1], bounds[1:]):
        p = pos[a:b]
        if plan.identity and p[-1] - p[0] == b - a - 1:
            # a gap-free segment at the target rate: its signals are (views of) the table's columns
            sig = {n: values[a:b, c] if f is None else f(values[a:b, c])
                   for n, f, c in zip(names + extra, funcs, cols + extra_idx)}
            full, tt0, n_out = p, float(times[a] if times is not None else p[0] * Ts_in), b - a
        else:
            X = np.empty((b - a, len(funcs)))
            for j, (f, c) in enumerate(zip(funcs, cols + extra_idx)):
                col = values[a:b, c]
                X[:, j] = col if f is None else f(col)
            if unwrap or plan.interpolate is False:
                full, Xf = _fill(p, X)
                tt = full * Ts_in if unwrap else np.interp(full, p, times[a:b])
            else:
                # time-stamped log: interpolation onto the grid fills small gaps itself
                full = np.arange(p[0], p[-1] + 1)
                Xf, tt = X, times[a:b]
            Y = to_target_rate(tt, Xf, plan)
            sig = {n: Y[:, i] for i, n in enumerate(names + extra)}
            tt0, n_out = float(tt[0]), Y.shape[0]
        used = n_out >= min_len and n_out >= 2
        info = SegmentInfo(int(p[0]), int(len(full)), bool(used), int(n_out), tt0)
        infos.append(info)
        sig.update(derive(sig, options.Ts))
        for arr in sig.values():
            arr.setflags(write=False)
        segments.append(
            Segment(str(path), len(segments), info.t_start, options.Ts, MappingProxyType(sig), bool(used))
        )
    warnings = list(warnings) + _saturation_warnings(segments)
    report = FileReport(
        path=str(path),
        format=fmt,
        encoding=table.encoding,
        experiment=experiment,
        Ts=options.Ts,
        rows=table.n_data_lines,
        kept=kept,
        missing_samples=missing,
        duplicates=dup,
        conflict_lines=tuple(conflicts),
        reordered=reordered,
        corrupt_lines=merge_runs(corrupt),
        counter_restarts=restart_lines,
        ambiguous_jumps=ambiguous_lines,
        outside_window=lines_outside,
        filled_samples=filled,
        segments=tuple(infos),
        sampling=sampling,
        resampling=plan.describe(),
        fill_method=options.fill_gaps,
        min_segment_s=options.min_segment_s,
        warnings=tuple(warnings),
        metadata=metadata,
    )
    all_units = dict(DEFAULT_UNITS)
    all_units.update(units)
    all_units["u"] = all_units["u1"]
    all_units["theta_dot"] = all_units["theta1_dot"]
    return LogData(str(path), experiment, options.Ts, metadata, all_units, tuple(segments), report)


SATURATED_FRACTION = 0.01
"""A duty at its extreme value (both signs alike) in more than this fraction of the samples is
reported as saturated: the models would be fitted to a clipped input."""


def _saturation_warnings(segments):
    """A warning for each duty (u1, u2) that sits at its largest magnitude, the same on both signs
    (a limit), in more than :data:`SATURATED_FRACTION` of the samples of the used segments."""
    out = []
    for name in ("u1", "u2"):
        parts = [np.asarray(s.signals[name]) for s in segments if s.used and name in s.signals]
        if not parts:
            continue
        u = np.concatenate(parts)
        top = float(np.max(np.abs(u))) if len(u) else 0.0
        if top == 0.0:
            continue
        at = np.abs(np.abs(u) - top) <= 1e-9 * top
        hi, lo = int(np.sum(at & (u > 0))), int(np.sum(at & (u < 0)))
        if (hi + lo) > SATURATED_FRACTION * len(u) and hi and lo:
            out.append(f"{name} is at +-{top:g} in {(hi + lo) / len(u):.1%} of the samples ({hi} at +{top:g}, {lo} "
                       f"at -{top:g}): a saturated input (the models are fitted to the clipped duty; a design "
                       f"needs --u-limit at most {top:g})")
    return out


def _sampling_from_time(path, t, column):
    """Median sampling interval and jitter of a foreign log's time column (seconds)."""
    dt = np.diff(t)
    if len(dt) == 0:
        raise LogFormatError(path, f"one sample only: cannot infer Ts from time column '{column}'", column=column)
    if np.any(dt <= 0) and np.median(dt) <= 0:
        raise LogFormatError(path, f"time column '{column}' does not increase", column=column)
    pos = dt[dt > 0]
    med = float(np.median(pos))
    if not TS_RANGE[0] <= med <= TS_RANGE[1]:
        raise LogFormatError(path, f"time column '{column}' gives a sampling interval of {med:g} s, outside "
                                   f"{TS_RANGE[0]:g} to {TS_RANGE[1]:g} s (is it in seconds? the schema's "
                                   "[time] scale converts it)", column=column)
    normal = pos[pos < 1.5 * med]
    return med, float(normal.std()) if len(normal) > 1 else 0.0


def _lone_times(t, Ts, far=8):
    """Rows whose time stamp is more than ``far`` periods from both neighbours, which are
    themselves about two periods apart (one corrupted time stamp in a foreign log, which would
    otherwise invent a long gap and a one-sample segment); the first and last row against the
    next two."""
    n = len(t)
    out = np.zeros(n, dtype=bool)
    if n < 4:
        return out
    jump = np.abs(np.diff(t)) > far * Ts
    out[1:-1] = jump[:-1] & jump[1:] & (np.abs(t[2:] - t[:-2] - 2 * Ts) <= Ts)
    out[0] = jump[0] and abs(t[2] - t[1] - Ts) <= 0.5 * Ts
    out[-1] = jump[-1] and abs(t[-2] - t[-3] - Ts) <= 0.5 * Ts
    return out


def _time_per_period(counters, t):
    """The time column's step per counter step, over consecutive rows that count forward, and the
    index of the later row of each step."""
    ds = np.diff(counters)
    ds %= SEQ_MODULUS
    ok = (ds > 0) & (ds < SEQ_MODULUS // 2)
    return np.diff(t)[ok] / ds[ok], np.flatnonzero(ok) + 1


CLOCK_JUMP_PERIODS = 50
"""A foreign log's time column going back by more than this many sampling intervals is a jump of
the clock (a late row comes a few periods late), not rows to interleave by their time stamps."""
TIME_STEP_TOLERANCE = 0.25
"""A time step per counter step that differs from the sampling interval by more than this fraction
disagrees with the counter (jitter of a DSP's time stamps is far below it)."""
MAX_DISAGREEING_STEPS = 0.05
"""Without a '# Ts' line, the time column gives Ts only if at most this fraction of its steps
disagree with their median."""


def _runs(mask):
    """``(start, length)`` of every run of True in ``mask``."""
    if not mask.any():
        return np.zeros(0, int), np.zeros(0, int)
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    start, stop = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return start, stop - start


def _time_disagreements(per, rows, lines, Ts):
    """What the time column says against the counter, step by step (``per``: seconds per counter
    step; ``rows``: the row of each step; ``lines``: the file line of each row): counts for the
    sampling report and one warning per kind (back, standing still, ahead), with the first line."""
    tol = TIME_STEP_TOLERANCE * Ts
    kinds = (("t_backward_steps", per < -tol, "goes back"),
             ("t_frozen_steps", np.abs(per) <= tol, "stands still"),
             ("t_early_steps", (per > tol) & (per < Ts - tol), "steps less than one period"),
             ("t_ahead_steps", per > Ts + tol, "jumps ahead"))
    counts, warnings = {}, []
    for key, mask, what in kinds:
        n = int(mask.sum())
        counts[key] = n
        if not n:
            continue
        first = int(lines[rows[np.flatnonzero(mask)[0]]])
        start, length = _runs(mask)
        detail = f"{n} step(s), first at line {first}"
        if key == "t_frozen_steps":
            longest = int(np.argmax(length))
            detail += (f"; the longest for {int(length[longest]) + 1} rows from line "
                       f"{int(lines[rows[start[longest]] - 1])}")
        elif key == "t_backward_steps":
            detail += f", by up to {float(-per[mask].min()):.6g} s"
        elif key == "t_ahead_steps":
            detail += f", by up to {float(per[mask].max() - Ts):.6g} s more than the counter says"
        warnings.append(f"column 't' {what} against the packet counter ({detail}): the time stamps are not "
                        f"believed there (the counter places the samples at Ts = {Ts:g} s)")
    return counts, warnings


def _read_canonical(path, options):
    table = parse_csv(path, required=("seq",) + CANONICAL_SIGNALS, numeric=("t",), skip_text_columns=True)
    meta = dict(table.metadata)
    experiment = meta.get("experiment")
    if experiment is None:
        raise LogFormatError(
            path, f"no '# experiment: ...' metadata line before the header (expected one of {', '.join(EXPERIMENTS)})"
        )
    if experiment not in EXPERIMENTS:
        raise LogFormatError(path, f"experiment must be one of {', '.join(EXPERIMENTS)}, got {experiment!r}")
    seq = table.column("seq")
    bad_seq = (seq != np.floor(seq)) | (seq < 0) | (seq >= SEQ_MODULUS)
    corrupt = list(table.corrupt)
    corrupt += [CorruptLine(int(n), "seq is not an integer in 0..65535") for n in table.line_numbers[bad_seq]]
    keep = np.flatnonzero(~bad_seq).astype(np.int32)
    del bad_seq
    if len(keep) == 0:
        raise LogFormatError(path, "every data row is corrupt (no valid seq)")
    has_t = "t" in table.columns
    counters = seq[keep].astype(np.int32)  # 0..65535; narrow arrays: a log has millions of rows
    lone = _lone_counters(counters, t=table.column("t")[keep] if has_t else None)
    if lone.any():
        n = len(counters)
        for i in np.flatnonzero(lone):
            why = (f"disagrees with both neighbours ({int(counters[i - 1])}, {int(counters[i + 1])})" if 0 < i < n - 1
                   else f"is far from the {'next' if i == 0 else 'previous'} two "
                        f"({', '.join(str(int(c)) for c in (counters[1:3] if i == 0 else counters[-3:-1]))})")
            corrupt.append(CorruptLine(int(table.line_numbers[keep[i]]), f"seq {int(counters[i])} {why}: a corrupted counter"))
        keep, counters = keep[~lone], counters[~lone]
    del lone
    warnings = _skipped_warnings(table)
    sampling = {}
    t = table.column("t")[keep] if has_t else None
    per, per_rows = _time_per_period(counters, t) if has_t else (None, None)  # seconds per counter step
    if "Ts" in meta:
        try:
            Ts_in = float(meta["Ts"])
        except ValueError:
            raise LogFormatError(path, f"metadata Ts must be a number of seconds, got {meta['Ts']!r}") from None
        if not TS_RANGE[0] <= Ts_in <= TS_RANGE[1]:
            raise LogFormatError(path, f"metadata Ts must be a sampling interval from {TS_RANGE[0]:g} to "
                                       f"{TS_RANGE[1]:g} s, got {meta['Ts']!r}")
        sampling["source"] = "metadata Ts"
    elif has_t:
        if len(per) == 0:
            raise LogFormatError(path, "cannot infer Ts: no two rows with distinct seq")
        Ts_in = float(np.median(per))
        if not Ts_in > 0:
            raise LogFormatError(path, "column 't' does not increase", column="t")
        if not TS_RANGE[0] <= Ts_in <= TS_RANGE[1]:
            raise LogFormatError(path, f"column 't' gives a sampling interval of {Ts_in:g} s, outside "
                                       f"{TS_RANGE[0]:g} to {TS_RANGE[1]:g} s (is it in seconds?)", column="t")
        off = np.abs(per - Ts_in) > TIME_STEP_TOLERANCE * Ts_in
        if off.mean() > MAX_DISAGREEING_STEPS:
            raise LogFormatError(path, f"gives no one sampling interval: its steps per packet range from "
                                       f"{float(per.min()):.6g} to {float(per.max()):.6g} s, and {off.mean():.0%} of "
                                       f"them differ from their median {Ts_in:.6g} s by more than "
                                       f"{TIME_STEP_TOLERANCE:.0%}; give the sampling interval as a '# Ts: <seconds>' "
                                       "metadata line", column="t")
        sampling["source"] = "median of column t"
    else:
        raise LogFormatError(path, "no Ts: give a '# Ts: <seconds>' metadata line or a 't' column")
    sampling["Ts_in"] = Ts_in
    if has_t and len(per):
        sampling["t_median_dt"] = float(np.median(per))
        sampling["t_jitter_std"] = float(per.std())
        rel = abs(sampling["t_median_dt"] - Ts_in) / Ts_in
        counts, disagree = _time_disagreements(per, per_rows, table.line_numbers[keep], Ts_in)
        sampling.update(counts)
        sampling["ok"] = bool(rel < 0.01) and not disagree
        if rel >= 0.01:
            warnings.append(f"time column gives a median step of {sampling['t_median_dt']:g} s but Ts is {Ts_in:g} s")
        warnings += disagree
    del per
    def same(i, j):
        return bool(np.array_equal(table.values[keep[i]], table.values[keep[j]], equal_nan=True))

    breaks = _counter_breaks(counters, t=t, Ts=sampling.get("t_median_dt", Ts_in), same=same)
    del t
    warnings += _break_warnings(breaks, counters, table.line_numbers[keep])
    meta_out = {k: v for k, v in meta.items()}
    ident = {s: None for s in CANONICAL_SIGNALS}
    units = {}
    for s in CANONICAL_SIGNALS:
        if f"unit_{s}" in meta:
            units[s] = meta[f"unit_{s}"]
    return _build(
        path, "canonical", table, keep, 0,
        order_keys=counters, unwrap=True, Ts_in=Ts_in, jitter=0.0,
        signal_cols=list(CANONICAL_SIGNALS), transforms=ident, units=units,
        experiment=experiment, metadata=meta_out, options=options, sampling=sampling,
        warnings=warnings, corrupt=corrupt, breaks=breaks,
    )


def _skipped_warnings(table):
    """The warning for extra columns set aside because they hold text or gaps."""
    if not table.skipped_columns:
        return []
    cols = ", ".join(f"{c!r} (from line {line})" for c, line in table.skipped_columns)
    return [f"column(s) {cols} hold text or empty fields and are not read (an extra column, not a signal "
            "the models need)"]


def _read_foreign(path, schema, options):
    table = parse_csv(path, required=schema.required_columns(), skip_text_columns=True)
    corrupt = list(table.corrupt)
    warnings = _skipped_warnings(table)
    lone = np.zeros(len(table.line_numbers), dtype=bool)
    if schema.time_column:
        t = table.column(schema.time_column) * schema.time_scale
        Ts_in, jitter = _sampling_from_time(path, t, schema.time_column)
        sampling = {"source": f"median step of column {schema.time_column}", "Ts_in": Ts_in, "t_jitter_std": jitter}
        lone = _lone_times(t, Ts_in)
        corrupt += [CorruptLine(int(table.line_numbers[i]), f"time stamp {t[i]:g} s disagrees with both "
                                f"neighbours ({t[i - 1]:g}, {t[i + 1]:g} s): a corrupted time stamp")
                    if 0 < i < len(t) - 1 else
                    CorruptLine(int(table.line_numbers[i]), f"time stamp {t[i]:g} s is far from the next two "
                                "rows': a corrupted time stamp") for i in np.flatnonzero(lone)]
    else:
        Ts_in, jitter = schema.Ts, 0.0
        # a row's time is its place among the data lines: a corrupt line at a fixed rate is a
        # missing sample (a gap), not a reason to move every later sample one period earlier
        t = (table.line_numbers - table.header_line - 1) * Ts_in
        sampling = {"source": "schema Ts", "Ts_in": Ts_in}
    inside = np.ones(len(t), dtype=bool)
    if schema.windows:
        inside[:] = False
        for a, b in schema.windows:
            inside |= (t >= a) & (t <= b)
    inside[lone] = True  # a corrupt line is counted as corrupt, not as outside the windows
    keep = np.flatnonzero(inside & ~lone)
    if len(keep) == 0:
        raise LogFormatError(path, f"no rows inside the schema's time windows {list(schema.windows)}")
    windows = None
    if schema.windows:
        windows = np.zeros(len(keep), dtype=np.int32)
        for w, (a, b) in enumerate(schema.windows):
            windows[(t[keep] >= a) & (t[keep] <= b)] = w
    breaks = []
    if schema.time_column:
        # the clock going back by more than a late row would (a reset or a jump of the logger's
        # clock): the rows after it are a new segment in file order, not interleaved with the rows
        # before by their time stamps
        back = np.flatnonzero(np.diff(t[keep]) < -CLOCK_JUMP_PERIODS * Ts_in) + 1
        for i in back:
            breaks.append(_Break(int(i), None, kind="clock"))
            warnings.append(f"column '{schema.time_column}' goes back by {float(t[keep][i - 1] - t[keep][i]):.6g} s "
                            f"at line {int(table.line_numbers[keep[i]])} (a jump of the clock): the rows from there "
                            "on are a new segment, after the ones before in file order")
        sampling["clock_jumps_back"] = len(back)
    transforms = {s: m.apply for s, m in schema.signals.items()}
    meta = {"schema": schema.name, **{k: str(v) for k, v in schema.metadata.items()}}
    meta.update({k: v for k, v in table.metadata.items()})
    return _build(
        path, f"schema {schema.name}", table, keep, int((~inside).sum()),
        order_keys=t[keep] - t[np.argmin(lone)], unwrap=False, Ts_in=Ts_in, jitter=jitter,  # from the first sound row
        signal_cols=[m.column for m in schema.signals.values()], transforms=transforms,
        units=schema.units(), experiment=schema.experiment, metadata=meta, options=options,
        sampling=sampling, warnings=warnings, corrupt=corrupt, breaks=breaks, windows=windows,
    )


def read_log(path, *, schema=None, options=None):
    """Read one log file.

    Parameters
    ----------
    path : str or Path
    schema : str, Path or Schema, optional
        Schema for a foreign log; None for the canonical format.
    options : ReadOptions, optional

    Returns
    -------
    LogData

    Raises
    ------
    LogFormatError, SchemaError
        Bad input, with the file and line or column.
    """
    options = options or ReadOptions()
    if schema is None:
        return _read_canonical(path, options)
    if isinstance(schema, (str, Path)):
        schema = load_schema(schema)
    return _read_foreign(path, schema, options)


def _refuse_repeats(paths):
    """The same log twice (by name, link, hard link or an identical copy) would count its samples
    twice and shrink every standard error by sqrt(2): refuse it."""
    by_inode, by_content = {}, {}
    for p in paths:
        try:
            st = os.stat(p)
        except OSError:
            continue  # the reader says what is wrong with it
        key = (st.st_dev, st.st_ino)
        if key in by_inode:
            raise InputError(f"{p}: given twice (also as {by_inode[key]}); each log may be read once")
        by_inode[key] = p
        if stat.S_ISREG(st.st_mode):
            by_content.setdefault(st.st_size, []).append(p)
    for same_size in by_content.values():
        if len(same_size) < 2:
            continue
        digests = {}
        for p in same_size:
            h = hashlib.blake2b(digest_size=16)
            with open(p, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
            d = h.digest()
            if d in digests:
                raise InputError(f"{p}: has the same content as {digests[d]}; each log may be read once")
            digests[d] = p


def _refuse_same_samples(logs):
    """Two files that hold the same samples (one with CRLF line breaks, or another trailing line)
    are one log read twice."""
    seen = {}
    for lg in logs:
        h = hashlib.blake2b(digest_size=16)
        for seg in lg.segments:
            h.update(np.int64(seg.index).tobytes())
            for name in sorted(seg.signals):
                h.update(name.encode())
                h.update(np.ascontiguousarray(seg.signals[name]).tobytes())
        d = h.digest()
        if d in seen:
            raise InputError(f"{lg.path}: holds the same samples as {seen[d]}; each log may be read once")
        seen[d] = lg.path


def _read_unit(task):
    """Read one log (the work unit of :func:`read_logs`'s ``map``): ``(path, schema, options)`` ->
    a picklable :class:`~sysid.data.LogData` (its segments' signals in a plain dict)."""
    path, schema, options = task
    log = read_log(path, schema=schema, options=options)
    return replace(log, segments=tuple(replace(s, signals=dict(s.signals)) for s in log.segments))


def _sealed(log):
    """A log come back from :func:`_read_unit` as the reader makes it: read-only signals behind a
    read-only mapping (unpickled arrays are writeable)."""
    segments = []
    for s in log.segments:
        for arr in s.signals.values():
            arr.setflags(write=False)
        segments.append(replace(s, signals=MappingProxyType(dict(s.signals))))
    return replace(log, segments=tuple(segments))


MIXED_TS_TOLERANCE = 0.02
"""Native sampling intervals within this fraction of each other are one rate (a jittery time
column's median step differs a little from log to log)."""


def _refuse_mixed(logs):
    """Refuse logs of different robots, native sampling intervals or signal units in one dataset
    (models fitted on them would describe no robot): one message naming the files of each value."""
    def groups(value):
        out = {}
        for lg in logs:
            v = value(lg)
            if v is not None:
                out.setdefault(v, []).append(str(lg.path))
        return out

    rates = sorted(float(lg.report.sampling["Ts_in"]) for lg in logs)
    clusters = [rates[0]] if rates else []  # the first of each run of rates within MIXED_TS_TOLERANCE
    for r in rates[1:]:
        if r > clusters[-1] * (1 + MIXED_TS_TOLERANCE):
            clusters.append(r)

    def ts(lg):  # a time column's median step varies a little from log to log: one rate within 2 %
        r = float(lg.report.sampling["Ts_in"])
        return f"{max(c for c in clusters if c <= r):.6g} s" if len(clusters) > 1 else "one"

    def unit(signal):
        return lambda lg: lg.units.get(signal)

    checks = (("robots", lambda lg: lg.metadata.get("robot") or None), ("sampling intervals", ts),
              *((f"units of {s}", unit(s)) for s in CANONICAL_SIGNALS))
    for what, value in checks:
        found = groups(value)
        if len(found) > 1:
            listed = "; ".join(f"{v}: {', '.join(files)}" for v, files in found.items())
            raise InputError(f"logs of different {what} in one run ({listed}): models fitted on them describe no "
                            "one robot; read them in separate runs (or give --allow-mixed to pool them anyway)")


def read_logs(paths, *, schema=None, options=None, map=None, progress=None):  # noqa: A002 - map: see sysid.parallel
    """Read several logs into one :class:`~sysid.data.Dataset`.

    Parameters
    ----------
    paths : sequence of str or Path
    schema : str, Path or Schema, optional
        Applied to every file.
    options : ReadOptions, optional
    map : callable, optional
        Where the files are read: ``map(fn, items)`` -> results in order (see
        :mod:`sysid.parallel`); default: one after the other in this process.  The dataset is
        the same whatever the map.
    progress : callable, optional
        Called with a :class:`~sysid.progress.ProgressEvent` of the stage ``"ingest"`` when it
        begins and after each file (:mod:`sysid.progress`).

    Returns
    -------
    Dataset
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    paths = list(paths)
    if not paths:
        raise InputError("no log files given")
    _refuse_repeats(paths)
    # a pipe or FIFO is read once, here: the work map's processes could not read it (another stdin)
    paths = [read_stream(p) if is_stream(p) else p for p in paths]
    options = options or ReadOptions()
    if isinstance(schema, (str, Path)):
        schema = load_schema(schema)
    step = Stage(progress, "ingest", len(paths))
    logs = []
    for p, log in zip(paths, (map or builtins.map)(_read_unit, [(p, schema, options) for p in paths])):
        logs.append(_sealed(log))
        step(p)
    logs = tuple(logs)
    _refuse_same_samples(logs)
    if not options.allow_mixed:
        _refuse_mixed(logs)
    return Dataset(logs=logs, Ts=options.Ts, report=IngestReport(tuple(lg.report for lg in logs)))
