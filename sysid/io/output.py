"""Writing result files: JSON, all or nothing."""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_results", "to_jsonable", "to_matlab"]


def to_jsonable(obj):
    """Convert numpy scalars/arrays (also nested in dicts and lists) to JSON types."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def to_matlab(obj):
    """Convert a JSON-able document to what ``scipy.io.savemat`` writes as MATLAB types.

    Dicts become structs, numeric (nested) lists numeric arrays, lists of strings or of mixed
    items cell arrays, ``None`` an empty array ``[]``, booleans logicals.
    """
    obj = to_jsonable(obj)
    if isinstance(obj, dict):
        return {_field(k): to_matlab(v) for k, v in obj.items()}
    if obj is None:
        return np.zeros((0, 0))
    if isinstance(obj, list):
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in _flat(obj)):
            try:
                return np.array(obj, dtype=float)
            except ValueError:
                pass  # ragged nested lists: a cell array
        cell = np.empty((len(obj),), dtype=object)
        for i, v in enumerate(obj):
            cell[i] = to_matlab(v)
        return cell
    return obj


def _flat(items):
    for v in items:
        if isinstance(v, list):
            yield from _flat(v)
        else:
            yield v


def _field(name):
    """A valid MATLAB struct field name (letters, digits, underscores; starting with a letter)."""
    out = "".join(c if c.isalnum() or c == "_" else "_" for c in str(name))
    return out if out[:1].isalpha() else f"x{out}"


def write_results(out_dir, files):
    """Write every file of ``files`` into ``out_dir``, or none of them.

    Parameters
    ----------
    out_dir : str or Path
        Created if needed (only once everything is serialised).
    files : dict of str -> dict, str or matplotlib Figure
        File name (may contain a sub-folder) -> JSON-able object (written as JSON, or as a
        MATLAB file when the name ends in ``.mat``, see :func:`to_matlab`), text, or a figure
        (written as PNG).

    Returns
    -------
    list of Path
        The written files.
    """
    out_dir = Path(out_dir)
    payload = {}
    for name, content in files.items():
        if isinstance(content, str):
            payload[name] = content.encode("utf-8")
        elif name.endswith(".mat"):
            from scipy.io import savemat

            buf = io.BytesIO()
            savemat(buf, to_matlab(content), long_field_names=True, do_compression=True, oned_as="column")
            payload[name] = buf.getvalue()
        elif hasattr(content, "savefig"):
            buf = io.BytesIO()
            content.savefig(buf, format="png", dpi=110)
            _close(content)
            payload[name] = buf.getvalue()
        else:
            payload[name] = (json.dumps(to_jsonable(content), indent=2, allow_nan=False) + "\n").encode("utf-8")
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, data in payload.items():
        target = out_dir / name
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
        written.append(target)
    return written


def _close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)
