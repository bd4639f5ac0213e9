"""The ingest report: what the reader kept, skipped and changed, per file."""

from __future__ import annotations

import os
from dataclasses import MISSING, dataclass, field, fields

from .parse import CorruptLine

__all__ = ["SegmentInfo", "FileReport", "IngestReport"]


@dataclass(frozen=True)
class SegmentInfo:
    """A run of consecutive samples without a gap.

    Attributes
    ----------
    start : int
        Index of the first sample, counted in input samples from the file's
        first kept sample (for canonical logs: unwrapped ``seq`` minus the first
        kept ``seq``).
    length : int
        Number of input samples (kept plus gap-filled ones).
    used : bool
        False when the segment is shorter than the minimum length.
    output_length : int
        Number of samples at the target sampling time (differs from
        ``length`` when the log was resampled).
    t_start : float
        Time of the first sample in seconds from the file's first sample.
    """

    start: int
    length: int
    used: bool
    output_length: int
    t_start: float

    def to_dict(self):
        return {
            "start": self.start,
            "length": self.length,
            "used": self.used,
            "output_length": self.output_length,
            "t_start": round(self.t_start, 9),
        }


@dataclass(frozen=True)
class FileReport:
    """Exact accounting of one log file.

    Every data line after the header is counted once:
    ``rows == kept + duplicates + conflicts + corrupt + outside_window``.
    The segments cover exactly the kept samples plus ``filled_samples``.
    """

    path: str
    format: str
    encoding: str
    experiment: str
    Ts: float
    rows: int
    kept: int
    missing_samples: int
    duplicates: int
    conflict_lines: tuple
    reordered: int
    corrupt_lines: tuple
    outside_window: int
    filled_samples: int
    segments: tuple
    sampling: dict
    resampling: str | None = None
    fill_method: str = "none"
    min_segment_s: float = 0.0
    warnings: tuple = field(default_factory=tuple)
    metadata: dict = field(default_factory=dict)
    counter_restarts: tuple = field(default_factory=tuple)  # line numbers where the counter restarted
    ambiguous_jumps: tuple = field(default_factory=tuple)  # restarts that may be gaps (no t column to tell)

    @property
    def conflicts(self):
        return len(self.conflict_lines)

    @property
    def corrupt(self):
        return sum(c.count for c in self.corrupt_lines)

    @property
    def used_samples(self):
        """Output samples in segments long enough to be used."""
        return sum(s.output_length for s in self.segments if s.used)

    @property
    def unused_segments(self):
        return sum(1 for s in self.segments if not s.used)

    def to_dict(self):
        return {
            "path": self.path,
            "format": self.format,
            "encoding": self.encoding,
            "experiment": self.experiment,
            "Ts": self.Ts,
            "rows": self.rows,
            "kept": self.kept,
            "missing_samples": self.missing_samples,
            "duplicates": self.duplicates,
            "conflicts": self.conflicts,
            "conflict_lines": list(self.conflict_lines),
            "reordered": self.reordered,
            "counter_restarts": list(self.counter_restarts),
            "ambiguous_jumps": list(self.ambiguous_jumps),
            "corrupt_lines": [c.to_dict() for c in self.corrupt_lines],
            "outside_window": self.outside_window,
            "filled_samples": self.filled_samples,
            "fill_method": self.fill_method,
            "min_segment_s": self.min_segment_s,
            "segments": [s.to_dict() for s in self.segments],
            "used_samples": self.used_samples,
            "sampling": dict(self.sampling),
            "resampling": self.resampling,
            "warnings": list(self.warnings),
            "metadata": dict(self.metadata),
        }

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict` (an ``ingest.json`` entry); the counts it derives
        (``conflicts``, ``used_samples``) are not read, and a field with a default may be missing."""
        values = {}
        for f in fields(cls):
            if f.name not in d and (f.default is not MISSING or f.default_factory is not MISSING):
                continue
            v = d[f.name]
            if f.name in _ENTRIES:
                v = tuple(_ENTRIES[f.name](x) for x in v)
            elif isinstance(v, list):
                v = tuple(v)
            values[f.name] = v
        return cls(**values)


_ENTRIES = {  # the lists of FileReport.to_dict whose entries are objects
    "corrupt_lines": CorruptLine.from_dict,
    "segments": lambda s: SegmentInfo(**{f.name: s[f.name] for f in fields(SegmentInfo)}),
}


@dataclass(frozen=True)
class IngestReport:
    """The reports of all files of a dataset."""

    files: tuple

    def to_dict(self):
        return {"files": [f.to_dict() for f in self.files]}

    def summary(self):
        """The report as a fixed-width text table plus the details."""
        head = ("file", "exp", "rows", "kept", "missing", "dup", "confl", "corrupt", "segments", "used s")
        body = []
        for f in self.files:
            name = f.path if len(f.path) <= 32 else os.path.basename(f.path)
            segs = f"{len(f.segments)}" + (f" ({f.unused_segments} short)" if f.unused_segments else "")
            body.append(
                (
                    name,
                    f.experiment,
                    str(f.rows),
                    str(f.kept),
                    str(f.missing_samples),
                    str(f.duplicates),
                    str(f.conflicts),
                    str(f.corrupt),
                    segs,
                    f"{f.used_samples * f.Ts:.2f}",
                )
            )
        widths = [max(len(r[i]) for r in [head, *body]) for i in range(len(head))]
        fmt = "  ".join(f"{{:<{w}}}" if i < 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
        out = [fmt.format(*head), fmt.format(*("-" * w for w in widths))]
        out += [fmt.format(*r) for r in body]
        for f in self.files:
            notes = []
            if f.corrupt_lines:
                head = f.corrupt_lines[:5]
                shown = ", ".join(f"line {c.line}: {c.reason}" if c.last is None else
                                  f"lines {c.line}-{c.last}: {c.reason}" for c in head)
                rest = f.corrupt - sum(c.count for c in head)
                more = f" (+{rest} more in ingest.json)" if rest else ""
                notes.append(f"corrupt lines skipped: {shown}{more}")
            if f.conflict_lines:
                shown = ", ".join(str(x) for x in f.conflict_lines[:5])
                notes.append(f"conflicting copies (same seq, other content) skipped at lines {shown}")
            if f.reordered:
                notes.append(f"{f.reordered} out-of-order packets put back in place")
            if f.filled_samples:
                notes.append(f"{f.filled_samples} missing samples filled ({f.fill_method})")
            if f.outside_window:
                notes.append(f"{f.outside_window} rows outside the schema's time windows")
            short = [s for s in f.segments if not s.used]
            if short:
                notes.append(
                    f"{len(short)} segment(s) shorter than {f.min_segment_s:g} s not used "
                    f"({sum(s.length for s in short)} samples)"
                )
            if f.resampling:
                notes.append(f.resampling)
            notes.extend(f.warnings)
            if notes:
                out.append(f"{f.path}:")
                out.extend(f"  - {n}" for n in notes)
        return "\n".join(out)
