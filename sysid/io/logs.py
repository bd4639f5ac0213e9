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
import os
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..data import Dataset, LogData, Segment
from ..errors import InputError, LogFormatError, OptionError, check_choice
from ..signals import CANONICAL_SIGNALS, DEFAULT_UNITS, EXPERIMENTS, TS_RANGE, derive
from .parse import CorruptLine, parse_csv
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
    """

    Ts: float = 0.005
    min_segment_s: float = 1.0
    fill_gaps: str = "none"
    max_fill: int = 2

    def __post_init__(self):
        check_choice("fill_gaps", self.fill_gaps, FILL_METHODS)
        if not (isinstance(self.Ts, (int, float)) and self.Ts > 0):
            raise OptionError(f"Ts must be positive seconds, got {self.Ts!r}")
        if not self.min_segment_s >= 0:
            raise OptionError(f"min_segment_s must be >= 0, got {self.min_segment_s!r}")
        if not (isinstance(self.max_fill, int) and self.max_fill >= 1):
            raise OptionError(f"max_fill must be a positive integer, got {self.max_fill!r}")


def _counter_restarts(seq, *, t=None, confirm=10, far=1000):
    """Row indices (file order) where the packet counter restarted.

    A restart is a backward jump that the following rows confirm: at least ``confirm`` rows
    after it count on from the new value (steps of 1 to 3, for lost packets), and either the
    jump goes back more than ``far`` packets (no link delays a packet by seconds), or it lands
    on counters already seen since the last restart (a reboot counting 0, 1, ... again), or the
    time column goes on forward across it (a block of late packets carries its old, earlier,
    time stamps).
    """
    s = np.asarray(seq, dtype=np.int64)
    out = []
    start = 0
    half = SEQ_MODULUS // 2
    steps_all = (s[1:] - s[:-1]) % SEQ_MODULUS
    backward = np.flatnonzero((steps_all >= half) & (SEQ_MODULUS - steps_all > 8)) + 1  # beyond out-of-order
    for i in backward.tolist():
        if i >= len(s) - confirm:
            break
        back = SEQ_MODULUS - int(steps_all[i - 1])
        steps = (s[i + 1 : i + 1 + confirm] - s[i : i + confirm]) % SEQ_MODULUS
        if not np.all((steps >= 1) & (steps <= 3)):
            continue
        seen = set(s[start:i].tolist())
        collides = sum(int(k) in seen for k in s[i : i + confirm]) >= confirm // 2
        time_on = t is not None and t[i] > t[i - 1]
        if back > far or collides or time_on:
            out.append(i)
            start = i
    return out


def _lone_counters(seq, *, t=None, far=8):
    """Rows whose counter disagrees with both neighbours, which agree with each other.

    A row between counters ``k`` and ``k + 2`` whose own counter is more than ``far`` away from
    both (in the modular sense) holds a corrupted counter (one wrong digit: 1000 -> 1300): the
    packet ``k + 1`` it stands in place of is missing, and taking its counter at face value would
    invent a gap, reorder hundreds of packets or drop a real packet as a conflict.  A packet that
    merely arrived early or late leaves its neighbours consecutive (``k``, ``k + 1``) and is not
    flagged.  With a time column the row's own time stamp must also put it between its
    neighbours (an early packet carries its own, later, time), and the neighbours may then be
    up to four apart (a lost or swapped packet next to the corrupted one).
    """
    s = np.asarray(seq, dtype=np.int64)
    out = np.zeros(len(s), dtype=bool)
    if len(s) < 3:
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

    # first pass vectorised (a log has millions of rows), then each suspect on its own
    near = (dist(s[1:-1] - s[:-2]) > far) & (dist(s[2:] - s[1:-1]) > far)
    suspects = [i for i in (np.flatnonzero(near) + 1).tolist() if lone(i, i - 1, i + 1)]
    # a real row between two corrupted counters looks lone too: judge every suspect against its
    # nearest neighbours that are not suspects
    marked = set(suspects)
    for i in suspects:
        a, b = i - 1, i + 1
        while a in marked:
            a -= 1
        while b in marked:
            b += 1
        if a >= 0 and b < len(s) and lone(i, a, b):
            out[i] = True
    return out


def _order(keys, values, lines, *, unwrap):
    """Place rows by packet counter (``unwrap=True``) or time stamp.

    Returns the sorted keys, their rows, the duplicate count, the line
    numbers of conflicting copies and the number of packets out of place.
    """
    half = SEQ_MODULUS // 2
    seen = {}
    dup = 0
    conflicts = []
    ref = None
    for i, k in enumerate(keys):
        if unwrap:
            if ref is None:
                key = int(k)
            else:
                d = (int(k) - ref) % SEQ_MODULUS
                key = ref + (d - SEQ_MODULUS if d >= half else d)
        else:
            key = float(k)
        j = seen.get(key)
        if j is not None:
            if np.array_equal(values[j], values[i]):
                dup += 1
            else:
                conflicts.append(int(lines[i]))
            continue
        seen[key] = i
        ref = key if ref is None else max(ref, key)
    order = sorted(seen)
    rows = np.fromiter((seen[k] for k in order), dtype=np.int64, count=len(order))
    reordered = _out_of_place(list(seen))
    return np.asarray(order), rows, dup, conflicts, reordered


def _out_of_place(arrival):
    """The number of packets that arrived out of place: how many must be moved to sort the
    arrival order, i.e. the count less the longest increasing subsequence (one packet that
    arrives 100 rows early is one packet out of place, not 100)."""
    tails = []
    for k in arrival:
        j = bisect.bisect_left(tails, k)
        if j == len(tails):
            tails.append(k)
        else:
            tails[j] = k
    return len(arrival) - len(tails)


def _gap_index(steps, options):
    """From sample-index steps between kept samples, return (missing, filled, breaks).

    ``steps[i]`` is the number of sample periods between kept sample ``i``
    and ``i + 1`` (1 = consecutive).  ``breaks`` are the indices ``i`` after
    which a segment ends.
    """
    gaps = steps - 1
    missing = int(gaps.sum())
    if options.fill_gaps == "linear":
        fill = (gaps >= 1) & (gaps <= options.max_fill)
    else:
        fill = np.zeros_like(gaps, dtype=bool)
    filled = int(gaps[fill].sum())
    breaks = np.flatnonzero((gaps >= 1) & ~fill)
    return missing, filled, breaks


def _fill(pos, X):
    """Linear interpolation of rows X at integer sample positions ``pos`` onto every integer."""
    full = np.arange(pos[0], pos[-1] + 1)
    if len(full) == len(pos):
        return full, X
    Xf = np.column_stack([np.interp(full, pos, X[:, j]) for j in range(X.shape[1])])
    return full, Xf


def _build(path, fmt, table, keep_rows, lines_outside, *, order_keys, unwrap, Ts_in, jitter,
           signal_cols, transforms, units, experiment, metadata, options, sampling, warnings, corrupt, epochs=()):
    """Shared back end: order, split, fill, resample, derive, and report.

    ``epochs``: indices into the kept rows where the packet counter restarted; each epoch is
    ordered on its own, follows the previous one in file order and starts a new segment.
    """
    values = table.values[keep_rows]
    lines = table.line_numbers[keep_rows]
    cuts = [0, *epochs, len(order_keys)]
    parts = [_order(order_keys[a:b], values[a:b], lines[a:b], unwrap=unwrap) for a, b in zip(cuts[:-1], cuts[1:])]
    key_parts, row_parts, forced = [], [], []
    next_key, n_rows = None, 0
    for (k, r, _, _, _), a in zip(parts, cuts[:-1]):
        if next_key is not None:
            k = k - k[0] + next_key  # this epoch follows the previous one in file order
            forced.append(n_rows - 1)
        key_parts.append(k)
        row_parts.append(r + a)
        next_key = k[-1] + 1
        n_rows += len(r)
    keys, rows = np.concatenate(key_parts), np.concatenate(row_parts)
    dup = sum(p[2] for p in parts)
    conflicts = [c for p in parts for c in p[3]]
    reordered = sum(p[4] for p in parts)
    values = values[rows]
    kept = len(rows)
    if unwrap:
        pos = keys - keys[0]
        times = pos * Ts_in
    else:
        times = keys  # seconds from the file's first row
        dts = np.diff(times)
        pos = np.concatenate(([0], np.cumsum(np.maximum(np.rint(dts / Ts_in), 1)))).astype(np.int64)
    steps = np.diff(pos)
    missing, filled, breaks = _gap_index(steps, options)
    if forced:
        breaks = np.union1d(breaks, np.asarray(forced, dtype=np.int64))
    plan = plan_rate(Ts_in, options.Ts, jitter_std=jitter)
    bounds = np.concatenate(([0], breaks + 1, [kept]))
    cols = [table.columns.index(c) for c in signal_cols]
    names = list(transforms)
    extra = [c for c in table.columns if c not in signal_cols and c not in names and c not in ("seq",)]
    extra_idx = [table.columns.index(c) for c in extra]
    infos, segments = [], []
    min_len = options.min_segment_s / options.Ts
    for a, b in zip(bounds[:-1], bounds[1:]):
        p = pos[a:b]
        X = np.column_stack([f(values[a:b, c]) for f, c in zip(transforms.values(), cols)] +
                            [values[a:b, c] for c in extra_idx]) if b > a else np.empty((0, 0))
        if unwrap or plan.interpolate is False:
            full, Xf = _fill(p, X)
            tt = full * Ts_in if unwrap else np.interp(full, p, times[a:b])
        else:
            # time-stamped log: interpolation onto the grid fills small gaps itself
            full = np.arange(p[0], p[-1] + 1)
            Xf, tt = X, times[a:b]
        Y = to_target_rate(tt, Xf, plan)
        n_out = Y.shape[0]
        used = n_out >= min_len and n_out >= 2
        info = SegmentInfo(int(p[0]), int(len(full)), bool(used), int(n_out), float(tt[0]))
        infos.append(info)
        sig = {n: Y[:, i] for i, n in enumerate(names + extra)}
        sig.update(derive(sig, options.Ts))
        for arr in sig.values():
            arr.setflags(write=False)
        segments.append(
            Segment(str(path), len(segments), info.t_start, options.Ts, MappingProxyType(sig), bool(used))
        )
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
        corrupt_lines=tuple(sorted(corrupt, key=lambda c: c.line)),
        counter_restarts=tuple(int(lines[i]) for i in epochs),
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


def _sampling_from_time(path, t, what):
    dt = np.diff(t)
    if len(dt) == 0:
        raise LogFormatError(path, f"one sample only: cannot infer Ts from {what}")
    if np.any(dt <= 0) and np.median(dt) <= 0:
        raise LogFormatError(path, f"{what} does not increase")
    pos = dt[dt > 0]
    med = float(np.median(pos))
    normal = pos[pos < 1.5 * med]
    return med, float(normal.std()) if len(normal) > 1 else 0.0


def _read_canonical(path, options):
    table = parse_csv(path, required=("seq",) + CANONICAL_SIGNALS)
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
    keep = np.flatnonzero(~bad_seq)
    if len(keep) == 0:
        raise LogFormatError(path, "every data row is corrupt (no valid seq)")
    lone = _lone_counters(seq[keep], t=table.column("t")[keep] if "t" in table.columns else None)
    for i in np.flatnonzero(lone):
        corrupt.append(CorruptLine(int(table.line_numbers[keep[i]]),
                                   f"seq {int(seq[keep[i]])} disagrees with both neighbours ({int(seq[keep[i - 1]])}, "
                                   f"{int(seq[keep[i + 1]])}): a corrupted counter"))
    keep = keep[~lone]
    restarts = _counter_restarts(seq[keep], t=table.column("t")[keep] if "t" in table.columns else None)
    warnings = []
    if restarts:
        warnings.append(f"the packet counter restarted at line(s) {', '.join(str(int(table.line_numbers[keep[i]])) for i in restarts)} "
                        "(a reboot of the robot?): the packets after each restart follow in file order as a new segment")
    sampling = {}
    has_t = "t" in table.columns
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
        s, t = seq[keep], table.column("t")[keep]
        ds = np.diff(s) % SEQ_MODULUS
        ok = ds > 0
        if not np.any(ok):
            raise LogFormatError(path, "cannot infer Ts: no two rows with distinct seq")
        Ts_in = float(np.median(np.diff(t)[ok] / ds[ok]))
        if not Ts_in > 0:
            raise LogFormatError(path, "column 't' does not increase", column="t")
        if not TS_RANGE[0] <= Ts_in <= TS_RANGE[1]:
            raise LogFormatError(path, f"column 't' gives a sampling interval of {Ts_in:g} s, outside "
                                       f"{TS_RANGE[0]:g} to {TS_RANGE[1]:g} s (is it in seconds?)", column="t")
        sampling["source"] = "median of column t"
    else:
        raise LogFormatError(path, "no Ts: give a '# Ts: <seconds>' metadata line or a 't' column")
    sampling["Ts_in"] = Ts_in
    if has_t:
        s, t = seq[keep], table.column("t")[keep]
        ds = np.diff(s) % SEQ_MODULUS
        ok = (ds > 0) & (ds < SEQ_MODULUS // 2)
        if np.any(ok):
            per = np.diff(t)[ok] / ds[ok]
            sampling["t_median_dt"] = float(np.median(per))
            sampling["t_jitter_std"] = float(per.std())
            rel = abs(sampling["t_median_dt"] - Ts_in) / Ts_in
            sampling["ok"] = bool(rel < 0.01)
            if rel >= 0.01:
                warnings.append(
                    f"time column gives a median step of {sampling['t_median_dt']:g} s but Ts is {Ts_in:g} s"
                )
    meta_out = {k: v for k, v in meta.items()}
    ident = {s: (lambda x: x) for s in CANONICAL_SIGNALS}
    units = {}
    for s in CANONICAL_SIGNALS:
        if f"unit_{s}" in meta:
            units[s] = meta[f"unit_{s}"]
    return _build(
        path, "canonical", table, keep, 0,
        order_keys=seq[keep], unwrap=True, Ts_in=Ts_in, jitter=0.0,
        signal_cols=list(CANONICAL_SIGNALS), transforms=ident, units=units,
        experiment=experiment, metadata=meta_out, options=options, sampling=sampling,
        warnings=warnings, corrupt=corrupt, epochs=restarts,
    )


def _read_foreign(path, schema, options):
    table = parse_csv(path, required=schema.required_columns())
    corrupt = list(table.corrupt)
    warnings = []
    if schema.time_column:
        t = table.column(schema.time_column) * schema.time_scale
        Ts_in, jitter = _sampling_from_time(path, t, f"time column '{schema.time_column}'")
        sampling = {"source": f"median step of column {schema.time_column}", "Ts_in": Ts_in, "t_jitter_std": jitter}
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
    keep = np.flatnonzero(inside)
    if len(keep) == 0:
        raise LogFormatError(path, f"no rows inside the schema's time windows {list(schema.windows)}")
    transforms = {s: m.apply for s, m in schema.signals.items()}
    meta = {"schema": schema.name, **{k: str(v) for k, v in schema.metadata.items()}}
    meta.update({k: v for k, v in table.metadata.items()})
    return _build(
        path, f"schema {schema.name}", table, keep, int((~inside).sum()),
        order_keys=t[keep] - t[0], unwrap=False, Ts_in=Ts_in, jitter=jitter,
        signal_cols=[m.column for m in schema.signals.values()], transforms=transforms,
        units=schema.units(), experiment=schema.experiment, metadata=meta, options=options,
        sampling=sampling, warnings=warnings, corrupt=corrupt,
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


def read_logs(paths, *, schema=None, options=None):
    """Read several logs into one :class:`~sysid.data.Dataset`.

    Parameters
    ----------
    paths : sequence of str or Path
    schema : str, Path or Schema, optional
        Applied to every file.
    options : ReadOptions, optional

    Returns
    -------
    Dataset
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    paths = list(paths)
    if not paths:
        raise InputError("no log files given")
    seen = {}
    for p in paths:  # the same file twice would count its samples twice (and shrink every std by sqrt 2)
        key = os.path.realpath(p)
        if key in seen:
            raise InputError(f"{p}: given twice (also as {seen[key]}); each log may be read once")
        seen[key] = p
    options = options or ReadOptions()
    if isinstance(schema, (str, Path)):
        schema = load_schema(schema)
    logs = tuple(read_log(p, schema=schema, options=options) for p in paths)
    return Dataset(logs=logs, Ts=options.Ts, report=IngestReport(tuple(lg.report for lg in logs)))
