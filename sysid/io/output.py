"""Writing result files (JSON, MATLAB .mat, PNG figures, text), all or nothing.

A result folder (``identify``, ``inspect``) is written as a whole: every file goes into a
temporary sibling folder, which is moved into place at the end; a folder that holds an earlier
run's results (it has the marker file ``.sysid-results``) is replaced as a whole, so no stale
file of that run survives, and a folder holding anything else is refused.  A failed or
interrupted run leaves the previous folder exactly as it was.  Commands that add files to a
folder (``design``, ``validate``, ``simulate``) stage every file first and then move each into
place atomically, leaving the folder's other files alone.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import InputError, check_choice

__all__ = ["write_results", "figure_png", "check_out_dir", "to_jsonable", "to_matlab", "MARKER", "MODES"]

MARKER = ".sysid-results"
MODES = ("replace", "update")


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


def check_out_dir(out_dir, *, mode="replace"):
    """Refuse an output folder that cannot take the results, before any work is done.

    Raises
    ------
    InputError
        ``out_dir`` is a file; or, with ``mode="replace"``, a non-empty folder that is not a
        sysid result folder (no ``.sysid-results`` marker); or its parent cannot be written.
    """
    out_dir = _target(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: is a file, expected a folder for the results")
    if mode == "replace" and out_dir.is_dir():
        if Path.cwd().resolve().is_relative_to(out_dir.resolve()):
            raise InputError(f"--out {out_dir}: is the current folder (or holds it) and cannot be replaced; "
                             "choose a sub-folder for the results")
        foreign = _not_results(out_dir)
        if foreign:
            shown = ", ".join(foreign[:3]) + (f" (+{len(foreign) - 3} more)" if len(foreign) > 3 else "")
            raise InputError(f"--out {out_dir}: the folder holds files that are not sysid results ({shown}); "
                             "choose a new or empty folder (a result folder of an earlier run is replaced as a "
                             "whole)")
    parent = out_dir.parent if not out_dir.exists() else out_dir
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    target = parent if mode == "update" or not out_dir.exists() else out_dir.parent
    # try it: os.access cannot see a read-only file system, and says yes to root everywhere
    try:
        os.rmdir(tempfile.mkdtemp(dir=target, prefix=f".{out_dir.name}.", suffix=".probe"))
    except OSError as exc:
        raise InputError(f"--out {out_dir}: cannot write in {target} ({exc.strerror})") from None


def _target(out_dir):
    """The folder ``--out`` names; a symbolic link to a folder stands for the folder itself (it is
    the folder that is replaced; the link stays)."""
    out_dir = Path(out_dir)
    return out_dir.resolve() if out_dir.is_symlink() else out_dir


def _marker_files(folder):
    """The files the marker of ``folder`` lists, or None when it has no (readable) marker."""
    try:
        return list(json.loads((Path(folder) / MARKER).read_text(encoding="utf-8"))["files"])
    except (ValueError, KeyError, TypeError, OSError):
        return None


def _not_results(folder):
    """Files in ``folder`` that an earlier run did not write (every file, if it has no marker)."""
    files = _marker_files(folder)
    listed = set() if files is None else set(files) | {MARKER}
    parents = {Path(f).parent.as_posix() for f in listed} | {"."}
    found = []
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        if p.is_symlink() or not p.is_dir():
            if rel not in listed or p.is_symlink():
                found.append(rel)
        elif not any(q == rel or q.startswith(rel + "/") for q in parents):
            found.append(rel + "/")  # a folder the earlier run did not make
    return found


@contextmanager
def _no_interrupt():
    """Defer SIGINT while the result folder is swapped (two renames and removing the old one).

    A Python-level handler records the signal and the interrupt is raised once the swap is done
    (masking the signal in the main thread is not enough: another thread, such as a BLAS worker,
    may take it).  Outside the main thread (where handlers cannot be set) nothing is deferred.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        if callable(previous):
            previous(signal.SIGINT, None)
        raise KeyboardInterrupt


_RENDERING = threading.Lock()  # figure_png's rc_context is matplotlib's global state


def figure_png(fig, *, dpi=110) -> bytes:
    """A matplotlib figure as PNG bytes (the figure is closed: pyplot forgets it).  A top-level
    function of the figure alone, so that a process map can render figures in workers.

    What ``fig.savefig(buf, format="png", dpi=dpi)`` draws, faster:

    - text without FreeType hinting (``text.hinting: no_hinting`` while it draws): the glyphs
      are as readable at this resolution, and hinting them was a fifth of the cost of a text;
    - PNG encoding at zlib level 3 (matplotlib's is 6: a quarter less time, ~3 % larger) of the
      RGB pixels when every one is opaque (the figures' backgrounds are): 7 % smaller than the
      RGBA matplotlib writes.
    """
    import matplotlib as mpl
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    fig.set_dpi(dpi)  # the figure is closed below: no need to restore it
    canvas = FigureCanvasAgg(fig)  # its own Agg canvas (a figure made without pyplot has none)
    with _RENDERING, mpl.rc_context({"text.hinting": "no_hinting"}):
        canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    image = Image.fromarray(rgba)
    if rgba[..., 3].min() == 255:
        image = image.convert("RGB")
    buf = io.BytesIO()
    image.save(buf, format="png", compress_level=3, dpi=(dpi, dpi))
    _close(fig)
    return buf.getvalue()


def _serialise(files):
    payload = {}
    for name, content in files.items():
        if isinstance(content, bytes):  # already serialised (a figure rendered in a worker process)
            payload[name] = content
        elif isinstance(content, str):
            payload[name] = content.encode("utf-8")
        elif name.endswith(".mat"):
            from scipy.io import savemat

            buf = io.BytesIO()
            savemat(buf, to_matlab(content), long_field_names=True, do_compression=True, oned_as="column")
            payload[name] = buf.getvalue()
        elif hasattr(content, "savefig"):
            payload[name] = figure_png(content)
        else:
            payload[name] = (json.dumps(to_jsonable(content), indent=2, allow_nan=False) + "\n").encode("utf-8")
    return payload


def _write_tree(root, payload):
    for name, data in payload.items():
        target = root / name
        if target.parent.exists() and not target.parent.is_dir():
            raise InputError(f"cannot write {name}: {target.parent.name} is both a file and a folder of the results")
        target.parent.mkdir(parents=True, exist_ok=True)
        with open(target, "wb") as fh:
            fh.write(data)
        os.chmod(target, 0o644)


def write_results(out_dir, files, *, mode="replace"):
    """Write every file of ``files`` into ``out_dir``, or none of them.

    Parameters
    ----------
    out_dir : str or Path
        The folder (created if needed, only once everything is serialised and written).
    files : dict of str -> dict, str, bytes or matplotlib Figure
        File name (may contain a sub-folder) -> JSON-able object (written as JSON, or as a
        MATLAB file when the name ends in ``.mat``, see :func:`to_matlab`), text, bytes (written
        as they are), or a figure (written as PNG).
    mode : {"replace", "update"}
        ``"replace"`` (a result folder): the folder ends up holding exactly these files (and the
        marker); an earlier result folder is replaced as a whole, another non-empty folder is
        refused (:func:`check_out_dir`).  ``"update"``: these files are added to (or replace
        their namesakes in) the folder; its other files stay, and a result folder's marker lists
        the added files too (another folder gets no marker).

    Returns
    -------
    list of Path
        The written files (their final paths).
    """
    check_choice("mode", mode, MODES)
    out_dir = _target(out_dir)
    check_out_dir(out_dir, mode=mode)
    payload = _serialise(files)
    parent = out_dir.absolute().parent
    parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out_dir.name}.", suffix=".tmp"))
    try:
        _write_tree(staging, payload)
        if mode == "replace":
            (staging / MARKER).write_text(json.dumps({"files": sorted(payload)}, indent=2) + "\n", encoding="utf-8")
            os.chmod(staging, 0o755)
            old = None
            with _no_interrupt():
                if out_dir.exists():
                    old = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out_dir.name}.", suffix=".old"))
                    os.rmdir(old)
                    os.rename(out_dir, old)
                os.rename(staging, out_dir)
                if old is not None:  # still deferred: an interrupt now must not leave the old folder
                    shutil.rmtree(old, ignore_errors=True)
        else:
            listed = _marker_files(out_dir)  # None: not a result folder
            out_dir.mkdir(parents=True, exist_ok=True)
            with _no_interrupt():
                for name in payload:
                    target = out_dir / name
                    target.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(staging / name, target)
                if listed is not None:
                    # files added to a result folder are its results: a later run may replace the folder.
                    # Another folder (the user's, or simulate's logs) never gets a marker.
                    (staging / MARKER).write_text(json.dumps({"files": sorted(set(listed or ()) | set(payload))},
                                                             indent=2) + "\n", encoding="utf-8")
                    os.replace(staging / MARKER, out_dir / MARKER)
    finally:
        if staging.exists():
            shutil.rmtree(staging, ignore_errors=True)
    return [out_dir / name for name in payload]


def _close(fig):
    import matplotlib.pyplot as plt

    plt.close(fig)
