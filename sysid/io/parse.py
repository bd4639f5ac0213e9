"""Line-level CSV parsing shared by canonical and foreign logs.

The parser never drops a line silently: every data line after the header is
either returned as a numeric row (with its 1-based line number) or listed as
a :class:`CorruptLine` with the reason.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import LogFormatError

__all__ = ["CorruptLine", "ParsedTable", "parse_csv"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-\[\]/ ]*$")
_META = re.compile(r"^#\s*([^:]+?)\s*:\s*(.*?)\s*$")
# characters allowed in a numeric data line
_CLEAN = re.compile(r"^[0-9eE+\-., \t]*$")  # only space and tab: \s would let \v, \f, \x1c, \x85 ... through


@dataclass(frozen=True)
class CorruptLine:
    """A data line that was skipped.

    Attributes
    ----------
    line : int
        1-based line number in the file.
    reason : str
        Why it was skipped.
    """

    line: int
    reason: str

    def to_dict(self):
        return {"line": self.line, "reason": self.reason}


@dataclass(frozen=True)
class ParsedTable:
    """The numeric content of a CSV log.

    Attributes
    ----------
    path : str
    encoding : str
        ``"utf-8"`` or ``"latin-1"``.
    metadata : dict
        ``# key: value`` lines before the header, values as strings.
    columns : tuple of str
        Header names.
    header_line : int
        1-based line number of the header.
    values : ndarray, shape (n_rows, n_columns)
        Parsed data rows, in file order.
    line_numbers : ndarray of int, shape (n_rows,)
        1-based line number of every row of ``values``.
    corrupt : tuple of CorruptLine
        Skipped data lines.
    n_data_lines : int
        Number of lines after the header (rows plus corrupt).
    """

    path: str
    encoding: str
    metadata: dict
    columns: tuple
    header_line: int
    values: np.ndarray
    line_numbers: np.ndarray
    corrupt: tuple = field(default_factory=tuple)
    n_data_lines: int = 0

    def column(self, name):
        """Return the values of column ``name`` (1-D float array)."""
        return self.values[:, self.columns.index(name)]


def _decode(path, raw):
    if not raw.strip():
        raise LogFormatError(path, "file is empty")
    head = raw[:4096]
    control = sum(1 for b in head if b < 9 or 13 < b < 32 or b == 127)
    if b"\x00" in head or control > 0.05 * len(head):
        raise LogFormatError(
            path, "file is binary, not a CSV text log (found NUL or control bytes in the first 4 KiB)"
        )
    try:
        return raw.decode("utf-8"), "utf-8"
    except UnicodeDecodeError:
        pass
    # mostly UTF-8 (a byte-order mark, or other lines with valid multi-byte characters) but a few
    # bad bytes: decode per byte with surrogates, so the UTF-8 metadata stay intact and only the
    # lines holding a bad byte become corrupt; a file with no valid UTF-8 beyond ASCII is Latin-1
    valid_utf8 = False
    for ln in raw.split(b"\n"):
        if any(b >= 0x80 for b in ln):
            try:
                ln.decode("utf-8")
                valid_utf8 = True
                break
            except UnicodeDecodeError:
                continue
    if raw.startswith(b"\xef\xbb\xbf") or valid_utf8:
        return raw.decode("utf-8", errors="surrogateescape"), "utf-8"
    return raw.decode("latin-1"), "latin-1"


def _fields(line):
    """The comma-separated fields of one line, RFC 4180 quoting understood."""
    return next(csv.reader([line], skipinitialspace=True)) if '"' in line else line.split(",")


def _unquote(line):
    """A data line with quoted fields as the plain line it stands for (quotes removed).

    A quoted field that holds a comma stays one field (its comma is not a number), so that line
    is reported as corrupt, never split into two numbers.
    """
    try:
        fields = _fields(line)
    except csv.Error:
        return line  # unbalanced quotes: the raw line is reported as corrupt
    return ",".join(f.strip().replace(",", ";") for f in fields)


def split_lines(text):
    """The lines of ``text`` as a text editor shows them.

    Only ``\n`` and ``\r\n`` end a line (and ``\r`` in a file that uses it throughout, as old
    Mac tools write); every other character that ``str.splitlines`` would break at (``\v``,
    ``\f``, ``\x1c``-``\x1e``, ``\x85``, U+2028, U+2029, a lone ``\r``) stays inside its line,
    which is then one corrupt line, so that no line is split in two and every later line number
    stays right.
    """
    if "\n" not in text and "\r" in text:
        return text.split("\r")
    return [ln[:-1] if ln.endswith("\r") else ln for ln in text.split("\n")]


def _to_numbers(lines, ncol):
    """Parse pre-screened lines (digits, signs, dots, exponents; right field count) in one C pass.

    Returns the (n, ncol) values and a mask of rows with an unparsable field.
    """
    if not lines:
        return np.empty((0, ncol)), np.zeros(0, dtype=bool)
    frame = pd.read_csv(io.StringIO("\n".join(lines)), header=None, names=range(ncol), skip_blank_lines=False,
                        skipinitialspace=True, engine="c", na_filter=True, keep_default_na=False, na_values=[""])
    if len(frame) != len(lines):  # defensive: never silently lose a line
        raise RuntimeError(f"CSV engine returned {len(frame)} rows for {len(lines)} lines")
    cols = [pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float) for c in frame.columns]
    values = np.column_stack(cols)
    bad = ~np.isfinite(values).all(axis=1)
    return values, bad


def parse_csv(path, *, required=()):
    """Parse a comma-separated log with optional ``# key: value`` metadata.

    Parameters
    ----------
    path : str or Path
        The file.
    required : sequence of str
        Columns that must be in the header.

    Returns
    -------
    ParsedTable

    Raises
    ------
    LogFormatError
        Missing or empty file, binary content, no header, duplicate or
        missing columns, or no parsable data row at all.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise LogFormatError(path, "no such file") from None
    except IsADirectoryError:
        raise LogFormatError(path, "is a directory, expected a CSV file") from None
    except OSError as exc:
        raise LogFormatError(path, f"cannot be read ({exc.strerror})") from None
    text, encoding = _decode(path, raw)
    lines = split_lines(text)
    if text.startswith("\ufeff"):
        lines[0] = lines[0][1:]

    metadata = {}
    header_idx = None
    for i, line in enumerate(lines):
        stripped = line.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            m = _META.match(stripped)
            if m:
                metadata[m.group(1)] = m.group(2)
            continue
        header_idx = i
        break
    if header_idx is None:
        raise LogFormatError(path, "no header row (only metadata or blank lines)")
    columns = tuple(c.strip() for c in _fields(lines[header_idx]))
    bad = [c for c in columns if not _NAME.match(c)]
    if bad:
        raise LogFormatError(
            path,
            f"expected a header row of column names, got {lines[header_idx][:60]!r}",
            line=header_idx + 1,
        )
    dup = sorted({c for c in columns if columns.count(c) > 1})
    if dup:
        raise LogFormatError(path, f"duplicate column name(s) {', '.join(dup)}", line=header_idx + 1)
    missing = [c for c in required if c not in columns]
    if missing:
        raise LogFormatError(
            path,
            f"required column(s) missing: {', '.join(missing)}; the header has {', '.join(columns)}",
            line=header_idx + 1,
            column=missing[0],
        )

    ncol = len(columns)
    rows = []
    numbers = []
    corrupt = []
    body = lines[header_idx + 1 :]
    # a final empty line is the file's terminator, not a data line
    while body and not body[-1].strip():
        body.pop()
    for offset, line in enumerate(body):
        lineno = header_idx + 2 + offset
        if not line.strip():
            corrupt.append(CorruptLine(lineno, "empty line"))
            continue
        if '"' in line:  # RFC 4180 quoted fields, as spreadsheet exports write them
            line = _unquote(line)
        if not _CLEAN.match(line):
            if line.lstrip().startswith("#"):
                corrupt.append(CorruptLine(lineno, "comment line inside the data"))
                continue
            stray = next((ch for ch in line if not (ch.isascii() and ch.isprintable())), None)
            if stray is not None and 0xDC80 <= ord(stray) < 0xDD00:  # a byte that is not UTF-8
                reason = f"stray bytes (byte 0x{ord(stray) - 0xDC00:02x}, not UTF-8)"
            elif stray is not None:
                reason = f"stray bytes (character {stray!r})"
            elif "nan" in line.lower() or "inf" in line.lower():
                reason = "non-finite value (NaN or Inf)"
            else:
                odd = next(ch for ch in line if not _CLEAN.match(ch))
                reason = f"unparsable number (character {odd!r})"
            corrupt.append(CorruptLine(lineno, reason))
            continue
        if line.count(",") != ncol - 1:
            corrupt.append(CorruptLine(lineno, f"wrong field count: expected {ncol}, got {line.count(',') + 1}"))
            continue
        rows.append(line)
        numbers.append(lineno)
    values, bad = _to_numbers(rows, ncol)
    if bad.any():
        corrupt += [CorruptLine(int(n), "unparsable number") for n in np.asarray(numbers)[bad]]
        values = values[~bad]
        numbers = list(np.asarray(numbers)[~bad])
        rows = [None] * len(numbers)
    if not rows:
        if corrupt:
            raise LogFormatError(
                path, f"every data row is corrupt ({len(corrupt)} lines; first: line {corrupt[0].line}, {corrupt[0].reason})"
            )
        raise LogFormatError(path, "no data rows after the header", line=header_idx + 1)
    return ParsedTable(
        path=str(path),
        encoding=encoding,
        metadata=metadata,
        columns=columns,
        header_line=header_idx + 1,
        values=values,
        line_numbers=np.asarray(numbers, dtype=np.int64),
        corrupt=tuple(sorted(corrupt, key=lambda c: c.line)),
        n_data_lines=len(body),
    )
