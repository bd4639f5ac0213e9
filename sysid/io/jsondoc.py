"""Reading the workbench's JSON documents (models.json, controller.json, uncertainty.json) and
checking their values where they are read.

:func:`read_json` reads a file once (a pipe too) and refuses, as :class:`~sysid.errors.InputError`
naming the file: a missing or unreadable file, text that is not UTF-8, JSON that does not parse
(with its line and column), a key given twice in one object (JSON leaves that open; Python's
reader would keep the last one silently) and nesting deeper than any of the documents has
(:data:`MAX_DEPTH`; Python's reader would fail with a RecursionError).

The checkers (:func:`number`, :func:`integer`, :func:`text`, :func:`numbers`, :func:`matrix`)
take a value and its JSON path (``models.tilt.A[3]``) and return it converted, or raise
:class:`DocumentError` naming the file, the path and what was expected: numbers are JSON numbers
(not strings, not ``true``), finite, and in the range the caller gives.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = [
    "MAX_DEPTH",
    "DocumentError",
    "describe",
    "integer",
    "mapping",
    "matrix",
    "number",
    "numbers",
    "read_json",
    "text",
]

MAX_DEPTH = 64
"""Deepest nesting of objects and arrays accepted (the workbench's documents have at most 6)."""


class DocumentError(InputError):
    """A JSON document's value is not what its schema expects: ``file: 'json.path' message``."""

    def __init__(self, path, where, message):
        self.path = None if path is None else str(path)
        self.where = where
        lead = "" if path is None else f"{path}: "
        super().__init__(f"{lead}'{where}' {message}" if where else f"{lead}{message}")


def describe(value):
    """A short description of a JSON value for messages: ``the string '0.19'``, ``true``, ``null``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        shown = value if len(value) <= 40 else value[:37] + "..."
        return f"the string {shown!r}"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return f"an array of {len(value)}"
    if isinstance(value, (int, float)):
        return repr(value)
    return type(value).__name__


def _pairs(pairs):
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        seen = set()
        twice = next(k for k in keys if k in seen or seen.add(k))
        raise _Duplicate(twice)
    return dict(pairs)


class _Duplicate(Exception):
    pass


def _depth(doc):
    """The nesting depth of ``doc`` (iterative: no recursion limit)."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, (dict, list)):
            deepest = max(deepest, d)
            if d > MAX_DEPTH:
                return d
            stack.extend((v, d + 1) for v in (node.values() if isinstance(node, dict) else node))
    return deepest


def read_text(path, *, expected, encoding="utf-8"):
    """The text of the file ``path``, read once (a pipe or a FIFO is read once as well).

    Raises
    ------
    InputError
        The file is missing, a folder, unreadable or not UTF-8 text; the message names the file and
        ``expected`` (what it should be).
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a folder, expected {expected}")
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise InputError(f"{p}: no such file (expected {expected})") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot be read ({exc.strerror or exc}; expected {expected})") from None
    try:
        return raw.decode(encoding)
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not UTF-8 text (byte {exc.start}); expected {expected}") from None


def read_json(path, *, what):
    """The JSON document of the file ``path`` (``what``: what it should be, e.g. "a models.json
    written by identify", named in the messages).

    Raises
    ------
    InputError
        The file is missing, a folder, unreadable, not UTF-8, not JSON (line and column), has a key
        twice in one object, or is nested deeper than :data:`MAX_DEPTH`.
    """
    p = Path(path)
    text = read_text(p, expected=what)
    try:
        doc = json.loads(text, object_pairs_hook=_pairs)
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: not valid JSON at line {exc.lineno}, column {exc.colno} ({exc.msg}); expected "
                         f"{what}") from None
    except _Duplicate as exc:
        raise InputError(f"{p}: the key {exc.args[0]!r} is given twice in one object; expected {what}") from None
    except RecursionError:
        raise InputError(f"{p}: nested deeper than {MAX_DEPTH} levels; expected {what}") from None
    if _depth(doc) > MAX_DEPTH:
        raise InputError(f"{p}: nested deeper than {MAX_DEPTH} levels; expected {what}")
    return doc


def _range_text(low, high, low_open, high_open):
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {high:g}")
    return " and ".join(parts)


def _in_range(v, low, high, low_open, high_open):
    if low is not None and not (v > low if low_open else v >= low):
        return False
    return high is None or (v < high if high_open else v <= high)


def number(value, where, *, path=None, low=None, high=None, low_open=False, high_open=False, allow_nan=False):
    """``value`` as a float: a finite JSON number (``allow_nan``: NaN too, e.g. an unknown standard
    error) in the range given."""
    rng = _range_text(low, high, low_open, high_open)
    expected = f"a finite number{' ' + rng if rng else ''}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise DocumentError(path, where, f"must be {expected}, got {describe(value)}")
    v = float(value)
    if allow_nan and math.isnan(v):
        return v
    if not math.isfinite(v) or not _in_range(v, low, high, low_open, high_open):
        raise DocumentError(path, where, f"must be {expected}, got {describe(value)}")
    return v


def integer(value, where, *, path=None, low=None, high=None):
    """``value`` as an int: a whole JSON number (``3``, not ``3.5``, ``"3"`` or ``true``) in the range."""
    rng = _range_text(low, high, False, False)
    expected = f"a whole number{' ' + rng if rng else ''}"
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or float(value) != int(value) or not _in_range(value, low, high, False, False):
        raise DocumentError(path, where, f"must be {expected}, got {describe(value)}")
    return int(value)


def text(value, where, *, path=None, choices=None):
    """``value``: a JSON string (one of ``choices`` if given)."""
    if not isinstance(value, str):
        raise DocumentError(path, where, f"must be a string, got {describe(value)}")
    if choices is not None and value not in choices:
        raise DocumentError(path, where, f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}")
    return value


def mapping(value, where, *, path=None):
    """``value``: a JSON object."""
    if not isinstance(value, dict):
        raise DocumentError(path, where, f"must be an object, got {describe(value)}")
    return value


def numbers(value, where, *, path=None, min_len=1, max_len=None, low=None, high=None):
    """``value`` as a 1-D float array: a JSON array of finite numbers, ``min_len`` to ``max_len`` long."""
    if not isinstance(value, list):
        raise DocumentError(path, where, f"must be an array of numbers, got {describe(value)}")
    if len(value) < min_len or (max_len is not None and len(value) > max_len):
        size = f"{min_len} to {max_len}" if max_len is not None else f"at least {min_len}"
        raise DocumentError(path, where, f"must hold {size} numbers, got {len(value)}")
    return np.array([number(v, f"{where}[{i}]", path=path, low=low, high=high) for i, v in enumerate(value)], float)


def matrix(value, where, *, path=None, shape):
    """``value`` as a 2-D float array of ``shape`` (None in it: any size): an array of rows of finite
    numbers."""
    if not isinstance(value, list) or not all(isinstance(r, list) for r in value):
        raise DocumentError(path, where, f"must be an array of rows of numbers, got {describe(value)}")
    rows = [numbers(r, f"{where}[{i}]", path=path, min_len=0) for i, r in enumerate(value)]
    if len({len(r) for r in rows}) > 1:
        raise DocumentError(path, where, f"has rows of different lengths ({sorted({len(r) for r in rows})})")
    a = np.array(rows, float).reshape(len(rows), len(rows[0]) if rows else 0)
    if any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "x".join("n" if s is None else str(s) for s in shape)
        raise DocumentError(path, where, f"must be {want}, got {a.shape[0]}x{a.shape[1]}")
    return a
