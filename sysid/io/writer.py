"""Writing logs in the canonical format."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["format_header", "format_row", "write_log"]


def format_header(metadata, columns):
    """Metadata lines ``# key: value`` and the header row, as a list of lines."""
    lines = [f"# {k}: {v}" for k, v in metadata.items()]
    lines.append(",".join(columns))
    return lines


def format_row(values, *, digits=7):
    """One data line; integers are written without a decimal point."""
    out = []
    for v in values:
        if isinstance(v, (int, np.integer)):
            out.append(str(int(v)))
        else:
            out.append(f"{float(v):.{digits}g}")
    return ",".join(out)


def write_log(path, metadata, columns, rows, *, digits=7):
    """Write a canonical log.

    Parameters
    ----------
    path : str or Path
    metadata : dict
        Must contain ``Ts`` and ``experiment``.
    columns : sequence of str
        Header, normally ``seq, t, u1, u2, theta1_dot, theta2_dot, phi_dot, psi_dot``.
    rows : iterable of sequences, or iterable of str
        Data rows (values), or ready-made lines (used by the link model to
        write corrupt lines).
    """
    lines = format_header(metadata, columns)
    for r in rows:
        lines.append(r if isinstance(r, str) else format_row(r, digits=digits))
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
