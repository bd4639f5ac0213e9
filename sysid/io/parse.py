"""Line-level CSV parsing shared by canonical and foreign logs.

The parser never drops a line silently: every data line after the header is
either returned as a numeric row (with its 1-based line number) or listed as
a :class:`CorruptLine` with the reason.
"""

from __future__ import annotations

import codecs
import csv
import io
import itertools
import os
import re
import select
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import LogFormatError

__all__ = ["CorruptLine", "ParsedTable", "parse_csv", "merge_runs"]

_NUMBER = re.compile(r"^[+\-]?(\d+\.?\d*|\.\d+)([eE][+\-]?\d+)?$")  # a field that is a number, not a name
_META = re.compile(r"^#\s*([^:]+?)\s*:\s*(.*?)\s*$")
# characters allowed in a numeric data line
_CLEAN = re.compile(r"^[0-9eE+\-., \t]*$")  # only space and tab: \s would let \v, \f, \x1c, \x85 ... through
_CLEAN_BLOCK = re.compile(r"[0-9eE+\-., \t\n]*")  # a whole chunk of clean lines
_UTF8_MULTIBYTE = re.compile(rb"[\xc2-\xdf][\x80-\xbf]|[\xe0-\xef][\x80-\xbf]{2}|[\xf0-\xf4][\x80-\xbf]{3}")
_BLANK_BYTES = b" \t\r\n"  # a break character at the end of the last line makes it corrupt, as elsewhere
_CHUNK = 1 << 20  # bytes decoded and parsed at a time


@dataclass(frozen=True)
class CorruptLine:
    """A data line that was skipped, or a run of consecutive lines skipped for the same reason.

    Attributes
    ----------
    line : int
        1-based line number in the file (the first of the run).
    reason : str
        Why it was skipped.
    last : int, optional
        The run's last line (a million blank lines are one entry, not a million).
    """

    line: int
    reason: str
    last: int | None = None

    @property
    def count(self):
        """Lines in the entry."""
        return 1 if self.last is None else self.last - self.line + 1

    def to_dict(self):
        d = {"line": self.line, "reason": self.reason}
        if self.last is not None:
            d["through"] = self.last
        return d

    @classmethod
    def from_dict(cls, d):
        """The entry of :meth:`to_dict` (ingest.json's ``corrupt_lines``) back."""
        return cls(d["line"], d["reason"], d.get("through"))


def merge_runs(corrupt):
    """``corrupt`` sorted by line, consecutive lines with the same reason as one entry."""
    out = []
    for c in sorted(corrupt, key=lambda c: c.line):
        prev = out[-1] if out else None
        if prev is not None and prev.reason == c.reason and c.line == (prev.last or prev.line) + 1:
            out[-1] = CorruptLine(prev.line, prev.reason, c.last or c.line)
        else:
            out.append(c)
    return tuple(out)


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
        Parsed data rows, in file order (Fortran order: each column is contiguous).
    line_numbers : ndarray of int, shape (n_rows,)
        1-based line number of every row of ``values``.
    corrupt : tuple of CorruptLine
        Skipped data lines.
    n_data_lines : int
        Number of lines after the header (rows plus corrupt).
    skipped_columns : tuple of (str, int)
        Columns set aside because they hold text or gaps (``skip_text_columns=True``), each with
        the first line where it does.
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
    skipped_columns: tuple = ()

    def column(self, name):
        """Return the values of column ``name`` (1-D float array)."""
        return self.values[:, self.columns.index(name)]


@dataclass(frozen=True)
class _Scan:
    """What a first pass over the file's bytes tells: how to decode it and where its lines are."""

    encoding: str
    errors: str
    sep: bytes  # the line break: b"\n" (also for \r\n), or b"\r" in a file that uses it throughout
    end: int  # bytes up to the last one that is not blank (trailing blank lines end the file)
    breaks: int  # line breaks before ``end``


def _scan(path, fh):
    """Read the file once in chunks: binary or text, encoding, line break, trailing blanks.

    ASCII and valid UTF-8 decode strictly.  A file that is mostly UTF-8 (a byte-order mark, or
    valid multi-byte characters elsewhere) but holds a few bad bytes decodes with surrogates, so
    its UTF-8 metadata stay intact and only the lines holding a bad byte become corrupt; a file
    with no valid UTF-8 beyond ASCII is Latin-1.
    """
    head = fh.read(4096)
    if head.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise LogFormatError(path, "file is UTF-16 text; save it as UTF-8 (or Latin-1) CSV")
    control = sum(1 for b in head if b < 9 or 13 < b < 32 or b == 127)
    if control > 0.05 * len(head):  # a stray NUL or control byte is one corrupt line, not a binary file
        raise LogFormatError(
            path, "file is binary, not a CSV text log (found NUL or control bytes in the first 4 KiB)"
        )
    fh.seek(0)
    ascii_only, utf8, multibyte = True, True, head.startswith(b"\xef\xbb\xbf")
    decoder = codecs.getincrementaldecoder("utf-8")()
    n_lf = n_cr = n_crlf = 0
    prev_cr = False
    offset, end = 0, 0
    lf_end = cr_end = 0  # line breaks up to the last non-blank byte
    while True:
        block = fh.read(_CHUNK)
        if not block:
            break
        if ascii_only and not block.isascii():
            ascii_only = False
        if not ascii_only:
            if utf8:
                try:
                    decoder.decode(block)
                except UnicodeDecodeError:
                    utf8 = False
            multibyte = multibyte or _UTF8_MULTIBYTE.search(block) is not None
        n_lf += block.count(b"\n")
        n_cr += block.count(b"\r")
        n_crlf += block.count(b"\r\n") + (prev_cr and block.startswith(b"\n"))
        prev_cr = block.endswith(b"\r")
        content = len(block.rstrip(_BLANK_BYTES))
        if content:
            end = offset + content
            lf_end = n_lf - block.count(b"\n", content)
            cr_end = n_cr - block.count(b"\r", content)
        offset += len(block)
    if end == 0:
        raise LogFormatError(path, "file is empty")
    if utf8 and not ascii_only:
        try:
            decoder.decode(b"", final=True)
        except UnicodeDecodeError:
            utf8 = False
    if ascii_only or utf8:
        encoding, errors = "utf-8", "strict"
    elif multibyte:
        encoding, errors = "utf-8", "surrogateescape"
    else:
        encoding, errors = "latin-1", "strict"
    # a file that ends its lines with a lone CR (old Mac tools) may hold a stray LF: that is one
    # corrupt line, not the file's line break
    lone_cr = n_cr - n_crlf
    sep, breaks = (b"\r", cr_end) if lone_cr > n_lf else (b"\n", lf_end)
    return _Scan(encoding, errors, sep, end, breaks)


def _blocks(fh, end, sep, size=_CHUNK):
    """The file's bytes up to ``end`` in blocks of about ``size`` bytes, each cut after a ``sep``."""
    rest, left = b"", end
    while left > 0:
        data = fh.read(min(size, left))
        if not data:  # the file shrank since it was scanned
            raise FileChanged
        left -= len(data)
        data = rest + data if rest else data
        cut = data.rfind(sep) if left > 0 else len(data) - 1
        if cut < 0:
            rest = data
            continue
        rest = data[cut + 1 :]
        yield data[: cut + 1]
    if rest:
        yield rest


def _lines_of(block, *, sep, encoding, errors):
    """The editor lines of ``block`` (which ends after a line break or at the file's end)."""
    text = block.decode(encoding, errors)
    lines = text.split(sep)
    if text.endswith(sep):
        lines.pop()  # the break ends the last line; it does not start another one
    if sep == "\n" and "\r" in text:  # \r\n, also \r\r\n (a CRLF file converted twice)
        lines = [ln.rstrip("\r") for ln in lines]
    return lines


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


def _to_numbers(text, nrows, ncol, required=None):
    """Parse pre-screened lines (digits, signs, dots, exponents; right field count) in one C pass.

    ``text`` holds ``nrows`` lines joined by ``\n``.  Returns the (nrows, ncol) values and two
    row masks: a field that is not a number (NaN), and one beyond the floating-point range (inf);
    with ``required`` (a column mask) only those columns count.
    """
    frame = pd.read_csv(io.StringIO(text), header=None, names=range(ncol), skip_blank_lines=False,
                        skipinitialspace=True, engine="c", na_filter=True, keep_default_na=False, na_values=[""])
    if len(frame) != nrows:  # defensive: never silently lose a line
        raise RuntimeError(f"CSV engine returned {len(frame)} rows for {nrows} lines")
    values = np.column_stack([pd.to_numeric(frame[c], errors="coerce").to_numpy(dtype=float) for c in frame.columns])
    checked = values if required is None else values[:, required]  # only these make a row corrupt
    unparsable = np.isnan(checked).any(axis=1)
    infinite = np.isinf(checked).any(axis=1) & ~unparsable
    return values, unparsable, infinite


def _screen(line):
    """Why a data line is not a row of plain numbers (``None`` if it may be one), and the line
    with RFC 4180 quoting removed."""
    if not line.strip():
        return "empty line", line
    if '"' in line:  # RFC 4180 quoted fields, as spreadsheet exports write them
        line = _unquote(line)
    if _CLEAN.match(line):
        return None, line
    if line.lstrip().startswith("#"):
        return "comment line inside the data", line
    stray = next((ch for ch in line if not (ch.isascii() and ch.isprintable())), None)
    if stray is not None and 0xDC80 <= ord(stray) < 0xDD00:  # a byte that is not UTF-8
        return f"stray bytes (byte 0x{ord(stray) - 0xDC00:02x}, not UTF-8)", line
    if stray is not None:
        return f"stray bytes (character {stray!r})", line
    if "nan" in line.lower() or "inf" in line.lower():
        return "non-finite value (NaN or Inf)", line
    odd = next(ch for ch in line if not _CLEAN.match(ch))
    return f"unparsable number (character {odd!r})", line


def _dirty_lines(text):
    """Indices of the lines of ``text`` that hold a character other than a number's (the clean
    runs between them are skipped at the regular expression engine's speed)."""
    out, pos, line, n = [], 0, 0, len(text)
    while True:
        end = _CLEAN_BLOCK.match(text, pos).end()
        if end >= n:
            return out
        line += text.count("\n", pos, end)
        out.append(line)
        pos = text.find("\n", end) + 1
        if pos == 0:
            return out
        line += 1


class _Rows:
    """Numeric rows collected chunk by chunk into one preallocated array (a log has millions).

    ``required``: a mask of the columns every row must hold a number in.  With ``lenient``, a
    column that is not required and holds anything else somewhere (a status word, a quoted text,
    an empty field) does not make its rows corrupt: the column is set aside (``text_columns``:
    index -> first line number) and not read.
    """

    def __init__(self, capacity, ncol, required, lenient):
        self.values = np.empty((ncol, max(capacity, 1)))  # column after column: each column contiguous
        self.lines = np.empty(max(capacity, 1), dtype=np.int32)
        self.n = 0
        self.ncol = ncol
        self.required = np.asarray(required, dtype=bool)
        self.lenient = lenient and not self.required.all()
        self.text_columns = {}
        self.corrupt = []

    def _skip(self, lineno, reason):
        """Record a corrupt line, extending the last entry when it continues its run."""
        prev = self.corrupt[-1] if self.corrupt else None
        if prev is not None and prev.reason == reason and lineno == (prev.last or prev.line) + 1:
            self.corrupt[-1] = CorruptLine(prev.line, reason, lineno)
        else:
            self.corrupt.append(CorruptLine(lineno, reason))

    def _split(self, line, lineno):
        """A suspect line with lenient extra columns: (reason, the line with every extra field
        that is not a number emptied and its column noted)."""
        try:
            fields = _fields(line)
        except csv.Error:
            return "unbalanced quotes", line
        if len(fields) != self.ncol:
            return f"wrong field count: expected {self.ncol}, got {len(fields)}", line
        reason, _ = _screen(",".join(f for f, r in zip(fields, self.required) if r))
        if reason is not None:
            return reason, line
        out = []
        for j, (f, r) in enumerate(zip(fields, self.required)):
            f = f.strip()
            if not r and not _NUMBER.match(f):
                self.text_columns.setdefault(j, lineno)
                f = ""
            out.append(f)
        return None, ",".join(out)

    def add(self, lines, first_lineno):
        """Screen and parse the data lines ``lines`` (the first is line ``first_lineno``)."""
        ncol = self.ncol
        text = "\n".join(lines)
        linenos = np.arange(first_lineno, first_lineno + len(lines))
        # find the few suspect lines at C speed, screen only those
        suspects = [i for i, ln in enumerate(lines) if ln.count(",") != ncol - 1 or not ln]
        if text.count("\n") != len(lines) - 1:  # a stray LF inside a line of a CR file
            suspects += [i for i, ln in enumerate(lines) if "\n" in ln]
        if not _CLEAN_BLOCK.fullmatch(text):
            suspects += _dirty_lines(text)
        if not suspects:
            good, rows = linenos, text
        else:
            drop = np.zeros(len(lines), dtype=bool)
            lines = list(lines)
            for i in sorted(set(suspects)):
                line = lines[i]
                if self.lenient and line.strip() and not line.lstrip().startswith("#"):
                    reason, line = self._split(line, int(linenos[i]))
                else:
                    reason, line = _screen(line)
                    if reason is None and line.count(",") != ncol - 1:
                        reason = f"wrong field count: expected {ncol}, got {line.count(',') + 1}"
                if reason is None:
                    lines[i] = line
                else:
                    drop[i] = True
                    self._skip(int(linenos[i]), reason)
            if drop.all():
                return
            good = linenos[~drop]
            rows = "\n".join(itertools.compress(lines, (~drop).tolist()))
        values, unparsable, infinite = _to_numbers(rows, len(good), ncol, self.required if self.lenient else None)
        if self.lenient:  # an empty or unparsable extra field sets its column aside, not its row
            for j in np.flatnonzero(~self.required & np.isnan(values).any(axis=0)).tolist():
                self.text_columns.setdefault(j, int(good[np.argmax(np.isnan(values[:, j]))]))
        if unparsable.any() or infinite.any():
            self.corrupt += [CorruptLine(int(n), "unparsable number") for n in good[unparsable]]
            self.corrupt += [CorruptLine(int(n), "not finite (a number beyond the floating-point range)")
                             for n in good[infinite]]
            ok = ~(unparsable | infinite)
            values, good = values[ok], good[ok]
        k = len(good)
        self.values[:, self.n : self.n + k] = values.T
        self.lines[self.n : self.n + k] = good
        self.n += k


class FileChanged(Exception):
    """The file holds fewer bytes than when it was scanned (it is being rewritten)."""


PIPE_WAIT = 10.0
"""Seconds a pipe or FIFO given as a log may take to have a writer and its first bytes."""


class StreamLog(str):
    """The name of a log that is a pipe, a FIFO or a terminal (``/dev/stdin``, ``<(cmd)``), with the
    bytes read from it (:func:`read_stream`): such a file can be read only once, and only by the
    process that was given it, so the reader takes its content, not its name, to the work map."""

    content: bytes

    def __new__(cls, name, content):
        obj = super().__new__(cls, name)
        obj.content = content
        return obj

    def __reduce__(self):
        return StreamLog, (str(self), self.content)


def is_stream(path):
    """Whether ``path`` names something that is not a regular file, a folder or nothing (a pipe, a
    FIFO, a character device, a socket): it can be read once only."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def read_stream(path, *, wait=None):
    """The whole content of the pipe or FIFO ``path``, read once, as a :class:`StreamLog`.

    Raises
    ------
    LogFormatError
        No writer (or no byte) within ``wait`` seconds (default :data:`PIPE_WAIT`; a FIFO nobody
        writes to would block forever), or it cannot be read.
    """
    wait = PIPE_WAIT if wait is None else wait
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # opening a FIFO without a writer does not block
    except OSError as exc:
        raise LogFormatError(path, f"cannot be read ({exc.strerror})") from None
    try:
        poller = select.poll()
        poller.register(fd, select.POLLIN | select.POLLPRI)
        if not poller.poll(wait * 1000):
            raise LogFormatError(path, f"is a pipe or FIFO that nobody wrote to within {wait:g} s (is the command "
                                       "that should write the log running?)")
        os.set_blocking(fd, True)
        chunks = []
        while True:
            block = os.read(fd, _CHUNK)
            if not block:
                break
            chunks.append(block)
    except OSError as exc:
        raise LogFormatError(path, f"cannot be read ({exc.strerror})") from None
    finally:
        os.close(fd)
    return StreamLog(str(path), b"".join(chunks))


def parse_csv(path, *, required=(), numeric=(), skip_text_columns=False):
    """Parse a comma-separated log with optional ``# key: value`` metadata.

    The file is decoded and parsed in chunks of about 1 MiB, so that a log of millions of rows
    needs little more memory than the file and its numeric values.  Only ``\n`` and ``\r\n`` end
    a line (and ``\r`` in a file that uses it throughout, as old Mac tools write); every other
    character that ``str.splitlines`` breaks at (``\v``, ``\f``, ``\x1c``-``\x1e``, ``\x85``,
    U+2028, U+2029, a lone ``\r``) stays inside its line, which is then one corrupt line: line
    numbers are those a text editor shows.

    Parameters
    ----------
    path : str or Path
        The file.
    required : sequence of str
        Columns that must be in the header.
    numeric : sequence of str
        Optional columns that, when present, must hold a number in every row (as the required).
    skip_text_columns : bool
        A column that is not required and holds anything but numbers somewhere (a status word, a
        quoted text with a comma, empty fields) is set aside (listed in ``skipped_columns``; its
        values are not to be used) rather than making its rows corrupt.  Default: every column
        must be numeric.

    Returns
    -------
    ParsedTable

    Raises
    ------
    LogFormatError
        Missing or empty file, binary content, no header, duplicate or missing columns,
        metadata given twice with different values, or no parsable data row at all.
    """
    if isinstance(path, StreamLog):  # a pipe, read once already
        return _parse(Path(path), io.BytesIO(path.content), required, numeric, skip_text_columns)
    if is_stream(path):
        stream = read_stream(path)
        return _parse(Path(path), io.BytesIO(stream.content), required, numeric, skip_text_columns)
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            before = os.fstat(fh.fileno())
            try:
                table = _parse(path, fh, required, numeric, skip_text_columns)
            except FileChanged:
                table = None
            after = os.fstat(fh.fileno())
    except FileNotFoundError:
        raise LogFormatError(path, "no such file") from None
    except IsADirectoryError:
        raise LogFormatError(path, "is a directory, expected a CSV file") from None
    except OSError as exc:
        raise LogFormatError(path, f"cannot be read ({exc.strerror})") from None
    if table is None or (before.st_size, before.st_mtime_ns) != (after.st_size, after.st_mtime_ns):
        raise LogFormatError(path, f"changed while it was read ({before.st_size} bytes, then {after.st_size}): is the "
                                   "logger still writing it? Read it once it is complete")
    return table


def _parse(path, fh, required, numeric, skip_text_columns):
    scan = _scan(path, fh)
    fh.seek(0)
    sep = scan.sep.decode()
    metadata, meta_line = {}, {}
    columns = None
    lineno = 0
    rows = None
    for block in _blocks(fh, scan.end, scan.sep):
        lines = _lines_of(block, sep=sep, encoding=scan.encoding, errors=scan.errors)
        if columns is None:
            if lineno == 0 and lines and lines[0].startswith("\ufeff"):
                lines[0] = lines[0][1:]
            for j, line in enumerate(lines):
                lineno += 1
                stripped = line.strip()
                if not stripped:
                    continue
                if stripped.startswith("#"):
                    m = _META.match(stripped)
                    if m:
                        key, value = m.group(1), m.group(2)
                        if key in metadata and not _same_value(metadata[key], value):
                            raise LogFormatError(
                                path, f"metadata '{key}' is given twice with different values "
                                      f"({metadata[key]!r} on line {meta_line[key]}, {value!r})", line=lineno)
                        metadata[key], meta_line[key] = value, lineno
                    continue
                columns = _header(path, line, lineno, required)
                header_line = lineno
                rows = _Rows(scan.breaks + 1 - (lineno - 1), len(columns),  # the lines after the header, at most
                             [c in required or c in numeric for c in columns], skip_text_columns)
                lines = lines[j + 1 :]
                break
            if columns is None:
                continue
        if lines:
            rows.add(lines, lineno + 1)
            lineno += len(lines)
    if columns is None:
        raise LogFormatError(path, "no header row (only metadata or blank lines)")
    if rows.n == 0:
        if rows.corrupt:
            first = min(rows.corrupt, key=lambda c: c.line)
            raise LogFormatError(
                path, f"every data row is corrupt ({sum(c.count for c in rows.corrupt)} lines; first: line "
                      f"{first.line}, {first.reason})"
            )
        raise LogFormatError(path, "no data rows after the header", line=header_line)
    values, numbers = rows.values[:, : rows.n], rows.lines[: rows.n]
    if rows.n < 0.9 * len(rows.lines):  # many corrupt lines: do not keep the unused rows
        values, numbers = values.copy(), numbers.copy()
    values = values.T  # (rows, columns), each column contiguous
    return ParsedTable(
        path=str(path),
        encoding="latin-1" if scan.encoding == "latin-1" else "utf-8",
        metadata=metadata,
        columns=columns,
        header_line=header_line,
        values=values,
        line_numbers=numbers,
        corrupt=merge_runs(rows.corrupt),
        n_data_lines=lineno - header_line,
        skipped_columns=tuple((columns[j], line) for j, line in sorted(rows.text_columns.items())),
    )


def _same_value(a, b):
    """Two metadata values that say the same (``0.005`` and ``0.0050`` are one number)."""
    if a == b:
        return True
    try:
        return float(a) == float(b)
    except ValueError:
        return False


def _header(path, line, lineno, required):
    """The column names of the header line, checked."""
    odd = next((ch for ch in line if not ch.isprintable() and ch != "\t"), None)
    if odd is not None:
        raise LogFormatError(path, f"the header row holds the character {odd!r}; expected column names", line=lineno)
    columns = tuple(c.strip() for c in _fields(line))
    for j, c in enumerate(columns, start=1):
        if not c or _NUMBER.match(c) or not c.isprintable():
            what = "an empty name" if not c else f"{c[:40]!r}"
            raise LogFormatError(path, f"expected a header row of column names; column {j} is {what} "
                                       f"(a data row before the header?)", line=lineno, column=j)
    dup = sorted({c for c in columns if columns.count(c) > 1})
    if dup:
        raise LogFormatError(path, f"duplicate column name(s) {', '.join(dup)}", line=lineno)
    missing = [c for c in required if c not in columns]
    if missing:
        raise LogFormatError(
            path,
            f"required column(s) missing: {', '.join(missing)}; the header has {', '.join(columns)}",
            line=lineno,
            column=missing[0],
        )
    return columns
