"""TOML schemas that map foreign logs onto the canonical signals.

A schema file looks like::

    [schema]
    name = "minisegway_balance"
    description = "Mini Segway OpenLager log, balancing window"

    [time]
    column = "t_s"        # time stamps in seconds (or: Ts = 0.001 for a fixed rate)
    scale = 1.0           # multiplies the time column to give seconds

    [metadata]
    experiment = "balance"

    [signals.u1]
    column = "voltage_left_v"
    scale = 1.0           # canonical = sign * scale * (raw + offset)
    unit = "V"
    [signals.theta1_dot]
    column = "motor_speed_left_rps"
    scale = 6.283185307179586    # rev/s -> rad/s
    sign = 1              # -1 flips the sign

    [[windows]]           # optional: the time spans to use, seconds
    start = 14.7
    end = 20.2

Every canonical signal (``u1 u2 theta1_dot theta2_dot phi_dot psi_dot``)
must be mapped.  Columns that are not mapped are kept as extra signals.
"""

from __future__ import annotations

import math

import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import SchemaError
from ..signals import CANONICAL_SIGNALS, DEFAULT_UNITS, EXPERIMENTS, TS_RANGE

__all__ = ["SignalMap", "Schema", "load_schema"]


@dataclass(frozen=True)
class SignalMap:
    """How one canonical signal is computed from a column."""

    column: str
    scale: float = 1.0
    offset: float = 0.0
    sign: float = 1.0
    unit: str = ""

    def apply(self, raw):
        return self.sign * self.scale * (raw + self.offset)


@dataclass(frozen=True)
class Schema:
    """A parsed schema file.

    Attributes
    ----------
    name : str
    path : str
    time_column : str or None
        Column with time stamps; None when ``Ts`` is fixed.
    time_scale : float
        Factor from the time column to seconds.
    Ts : float or None
        Fixed sampling interval when there is no time column.
    signals : dict of str -> SignalMap
    metadata : dict
        Includes ``experiment``.
    windows : tuple of (float, float)
        Time spans to use, seconds (empty: all).
    """

    name: str
    path: str
    time_column: str | None
    time_scale: float
    Ts: float | None
    signals: dict
    metadata: dict
    windows: tuple

    @property
    def experiment(self):
        return self.metadata["experiment"]

    def units(self):
        return {k: (m.unit or DEFAULT_UNITS[k]) for k, m in self.signals.items()}

    def required_columns(self):
        cols = [m.column for m in self.signals.values()]
        if self.time_column:
            cols.append(self.time_column)
        return tuple(dict.fromkeys(cols))


def _number(path, where, value, *, finite=True):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SchemaError(path, f"{where} must be a number, got {value!r}")
    if finite and not math.isfinite(value):
        raise SchemaError(path, f"{where} must be a finite number, got {value!r}")
    return float(value)


def _table(path, where, value):
    """``value`` must be a TOML table (``[where]``)."""
    if not isinstance(value, dict):
        raise SchemaError(path, f"[{where}] must be a table of keys, got {value!r}")
    return value


def _text(path, where, value, *, what="a column name"):
    if not isinstance(value, str):
        raise SchemaError(path, f"{where} must be a text in quotes ({what}), got {value!r}")
    return value


def _check_keys(path, where, table, allowed):
    _table(path, where, table)
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise SchemaError(
            path, f"unknown key(s) {', '.join(extra)} in [{where}]; valid keys: {', '.join(allowed)}"
        )


def load_schema(path):
    """Read and validate a schema file.

    Raises
    ------
    SchemaError
        Not TOML, unknown keys, unmapped canonical signals, bad numbers.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise SchemaError(path, "no such schema file") from None
    except IsADirectoryError:
        raise SchemaError(path, "is a folder, expected a TOML schema file") from None
    except PermissionError:
        raise SchemaError(path, "cannot be read (permission denied)") from None
    except UnicodeDecodeError as exc:
        raise SchemaError(path, f"is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
                                "TOML files are UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise SchemaError(path, f"not valid TOML: {exc}") from None
    _check_keys(path, "top level", doc, ("schema", "time", "metadata", "signals", "windows"))
    head = doc.get("schema", {})
    _check_keys(path, "schema", head, ("name", "description"))
    name = str(head.get("name", path.stem))

    time = doc.get("time")
    if not isinstance(time, dict):
        raise SchemaError(path, "missing [time] table: give column = \"...\" or Ts = <seconds>")
    _check_keys(path, "time", time, ("column", "scale", "Ts"))
    time_column = time.get("column")
    if time_column is not None:
        _text(path, "[time] column", time_column)
    Ts = time.get("Ts")
    if (time_column is None) == (Ts is None):
        raise SchemaError(path, "[time] needs exactly one of column = \"...\" or Ts = <seconds>")
    if Ts is not None:
        Ts = _number(path, "[time] Ts", Ts)
        if not TS_RANGE[0] <= Ts <= TS_RANGE[1]:
            raise SchemaError(path, f"[time] Ts must be a sampling interval from {TS_RANGE[0]:g} to {TS_RANGE[1]:g} s, "
                                    f"got {Ts}")
    time_scale = _number(path, "[time] scale", time.get("scale", 1.0))
    if not time_scale > 0:
        raise SchemaError(path, f"[time] scale must be positive (seconds per unit of the time column), got {time_scale:g}")

    metadata = {str(k): v for k, v in _table(path, "metadata", doc.get("metadata", {})).items()}
    if metadata.get("experiment") not in EXPERIMENTS:
        raise SchemaError(
            path,
            f"[metadata] experiment must be one of {', '.join(EXPERIMENTS)}; got {metadata.get('experiment')!r}",
        )

    raw_signals = _table(path, "signals", doc.get("signals", {}))
    unknown = sorted(set(raw_signals) - set(CANONICAL_SIGNALS))
    if unknown:
        raise SchemaError(
            path, f"unknown signal(s) {', '.join(unknown)}; canonical signals: {', '.join(CANONICAL_SIGNALS)}"
        )
    missing = [s for s in CANONICAL_SIGNALS if s not in raw_signals]
    if missing:
        raise SchemaError(path, f"signal(s) not mapped: {', '.join(missing)} (add [signals.NAME] column = ...)")
    signals = {}
    for sig in CANONICAL_SIGNALS:
        spec = raw_signals[sig]
        where = f"signals.{sig}"
        if not isinstance(spec, dict) or "column" not in spec:
            raise SchemaError(path, f"[{where}] needs column = \"...\"")
        _check_keys(path, where, spec, ("column", "scale", "offset", "sign", "unit"))
        sign = _number(path, f"[{where}] sign", spec.get("sign", 1))
        if sign not in (1.0, -1.0):
            raise SchemaError(path, f"[{where}] sign must be 1 or -1, got {sign:g}")
        scale = _number(path, f"[{where}] scale", spec.get("scale", 1.0))
        if scale == 0:
            raise SchemaError(path, f"[{where}] scale must not be 0 (it would erase the signal)")
        signals[sig] = SignalMap(
            column=_text(path, f"[{where}] column", spec["column"]),
            scale=scale,
            offset=_number(path, f"[{where}] offset", spec.get("offset", 0.0)),
            sign=sign,
            unit=_text(path, f"[{where}] unit", spec.get("unit", ""), what="a unit, e.g. \"V\""),
        )
    readers = {}
    for sig, m in signals.items():
        if time_column is not None and m.column == time_column:
            raise SchemaError(path, f"[signals.{sig}] reads the time column {m.column!r}: a signal needs a column "
                                    "of its own")
        if m.column in readers:
            raise SchemaError(path, f"[signals.{readers[m.column]}] and [signals.{sig}] both read column {m.column!r}: "
                                    "each signal needs a column of its own (a copy would hide a mapping mistake)")
        readers[m.column] = sig

    windows = []
    raw_windows = doc.get("windows", [])
    if not isinstance(raw_windows, list):
        raise SchemaError(path, f"windows must be [[windows]] tables with start and end (s), got {raw_windows!r}")
    for i, w in enumerate(raw_windows):
        if not isinstance(w, dict):
            raise SchemaError(path, f"windows #{i + 1} must be a [[windows]] table with start and end (s), got {w!r}")
        _check_keys(path, f"windows #{i + 1}", w, ("start", "end"))
        start = _number(path, f"windows #{i + 1} start", w.get("start", float("-inf")), finite=False)
        end = _number(path, f"windows #{i + 1} end", w.get("end", float("inf")), finite=False)
        if not end > start:
            raise SchemaError(path, f"windows #{i + 1}: end ({end}) must be after start ({start})")
        windows.append((start, end))
    return Schema(
        name=name,
        path=str(path),
        time_column=time_column,
        time_scale=time_scale,
        Ts=Ts,
        signals=signals,
        metadata=metadata,
        windows=tuple(windows),
    )
