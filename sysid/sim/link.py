"""Bluetooth link model: what happens to the DSP's packets on their way to the log.

Each packet is one log row ``seq, t, u1, u2, theta1_dot, theta2_dot, phi_dot, psi_dot``
with a 16-bit counter ``seq``.  The link may

- lose packets in bursts (a Gilbert-Elliott two-state channel: from the
  good state a burst starts with probability ``burst_prob``; a burst lasts
  a geometric number of packets with mean ``burst_mean``),
- duplicate a packet (the same line twice),
- deliver a conflicting copy (same ``seq``, other content, after the original),
- corrupt a line (truncated, stray bytes, NaN, a missing field),
- swap a packet with the next one (out-of-order delivery).

The counter starts at ``seq_start`` and wraps modulo 65536.  :func:`transmit`
returns the delivered lines together with a :class:`LinkTruth` that states
exactly what the reader must report.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..io.writer import format_row

__all__ = ["LinkParams", "LinkTruth", "transmit", "NO_FAULTS", "SAMPLE_FAULTS"]


@dataclass(frozen=True)
class LinkParams:
    """Fault probabilities per packet (all 0: a perfect link)."""

    burst_prob: float = 0.0
    burst_mean: float = 5.0
    dup_prob: float = 0.0
    conflict_prob: float = 0.0
    corrupt_prob: float = 0.0
    swap_prob: float = 0.0
    seq_start: int = 0

    def to_dict(self):
        return asdict(self)


NO_FAULTS = LinkParams()
SAMPLE_FAULTS = LinkParams(burst_prob=0.0005, burst_mean=4.0, dup_prob=0.002, conflict_prob=0.0003,
                           corrupt_prob=0.0005, swap_prob=0.001, seq_start=65536 - 4000)


@dataclass(frozen=True)
class LinkTruth:
    """What the link did, in the reader's terms.

    ``corrupt_lines`` and ``conflict_lines`` are 0-based indices into the
    delivered data lines (add the header length for file line numbers).
    ``segments`` are (start, length) in samples from the first delivered
    packet, as the reader reports them without gap filling.
    """

    n_lines: int
    kept: int
    missing_samples: int
    duplicates: int
    conflict_lines: tuple
    corrupt_lines: tuple
    reordered: int
    segments: tuple = field(default_factory=tuple)

    def to_dict(self):
        return asdict(self)


def _garble(line, rng):
    kind = rng.integers(4)
    fields = line.split(",")
    if kind == 0:  # truncated before the last field
        cut = len(",".join(fields[:-1]))
        return line[: int(rng.integers(1, cut))]
    if kind == 1:  # stray bytes
        pos = int(rng.integers(0, len(line)))
        return line[:pos] + "\x1b\x7f" + line[pos:]
    if kind == 2:  # a NaN value
        j = int(rng.integers(2, len(fields)))
        fields[j] = "nan"
        return ",".join(fields)
    fields.pop(int(rng.integers(1, len(fields))))  # a field missing
    return ",".join(fields)


def transmit(rows, params, rng, *, digits=7):
    """Send packet rows over the link.

    Parameters
    ----------
    rows : sequence of sequences
        Packet contents without ``seq`` (``t, u1, ..., psi_dot``), in order.
    params : LinkParams
    rng : numpy.random.Generator
    digits : int
        Significant digits written.

    Returns
    -------
    lines : list of str
    truth : LinkTruth
    """
    lines = []
    corrupt, conflicts = [], []
    kept_k = []
    dup = reordered = 0
    bad = False
    held = None  # (k, line) waiting to be delivered after the next packet
    for k, r in enumerate(rows):
        if bad:
            bad = rng.random() >= 1.0 / params.burst_mean
        elif rng.random() < params.burst_prob:
            bad = True
        if bad:
            continue
        seq = (params.seq_start + k) % 65536
        line = format_row([seq, *r], digits=digits)
        if rng.random() < params.corrupt_prob:
            corrupt.append(len(lines))
            lines.append(_garble(line, rng))
            continue
        kept_k.append(k)
        if held is None and rng.random() < params.swap_prob:
            held = line
            reordered += 1
            continue
        lines.append(line)
        if rng.random() < params.dup_prob:
            lines.append(line)
            dup += 1
        elif rng.random() < params.conflict_prob:
            other = list(r)
            other[1] = float(other[1]) + 1.0  # a stale or mixed-up buffer: u1 differs
            conflicts.append(len(lines))
            lines.append(format_row([seq, *other], digits=digits))
        if held is not None and held is not line:
            lines.append(held)
            held = None
    if held is not None:
        lines.append(held)
        reordered -= 1  # nothing came after it: it is in order after all
    kept = np.asarray(kept_k)
    if len(kept):
        pos = kept - kept[0]
        breaks = np.flatnonzero(np.diff(pos) > 1)
        starts = np.concatenate(([0], breaks + 1))
        ends = np.concatenate((breaks + 1, [len(pos)]))
        segments = tuple((int(pos[a]), int(b - a)) for a, b in zip(starts, ends))
        missing = int(pos[-1] + 1 - len(pos))
    else:
        segments, missing = (), 0
    truth = LinkTruth(
        n_lines=len(lines), kept=len(kept_k), missing_samples=missing, duplicates=dup,
        conflict_lines=tuple(conflicts), corrupt_lines=tuple(corrupt), reordered=reordered,
        segments=segments,
    )
    return lines, truth
