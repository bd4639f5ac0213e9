"""Writing logs in the canonical format."""

from __future__ import annotations


import numpy as np

__all__ = ["format_header", "format_row"]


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
