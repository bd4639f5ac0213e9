"""Writing result files: JSON, all or nothing."""

from __future__ import annotations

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
    files : dict of str -> dict or str
        File name -> JSON-able object (written as JSON) or text.

    Returns
    -------
    list of Path
        The written files.
    """
    out_dir = Path(out_dir)
    payload = {}
    for name, content in files.items():
        if isinstance(content, str):
            payload[name] = content
        else:
            payload[name] = json.dumps(to_jsonable(content), indent=2, allow_nan=False) + "\n"
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in payload.items():
        target = out_dir / name
        fd, tmp = tempfile.mkstemp(dir=out_dir, prefix=f".{name}.", suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
        written.append(target)
    return written
