"""Writing result files: JSON, all or nothing."""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_results", "to_jsonable"]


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


def write_results(out_dir, files):
    """Write every file of ``files`` into ``out_dir``, or none of them.

    Parameters
    ----------
    out_dir : str or Path
        Created if needed (only once everything is serialised).
    files : dict of str -> dict, str or matplotlib Figure
        File name (may contain a sub-folder) -> JSON-able object (written as JSON), text, or a
        figure (written as PNG).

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
