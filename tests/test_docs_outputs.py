"""docs/outputs.md documents every file and every key the result folder gets, and nothing that is not there.

One run (module fixture, in process): ``identify`` on one balance and the yaw log of ``data/`` with
``--robot nxtway_gs`` (every document: ingest, models, uncertainty, controller, analysis with the
twin's time responses and the physical family), the same with ``--synthesis hinf`` (the
synthesised controller's controller.json, analysis.json's ``anti_windup`` and
``figures/time_anti_windup.png``; about 20 s: the ``--synthesis mu`` rows are not run, a mu design
takes 30 s), ``sysid validate`` on its models and, when the CLI has the command, a one-robot
``sysid fleet`` (fleet.json; the robot's folder is checked as identify's).  To keep the
run short, the family is closed on 4 copies per spread instead of 100, the twin's runs are a few
seconds long and the figures are not rendered (each a 1 x 1 PNG): the files and keys do not depend
on any of that.

The convention (docs/outputs.md, "Conventions"): a documented key is the first cell of a row of a
``| key | type | unit | present | meaning |`` table, in backticks, its full path in the document of
the ``##`` section it stands in; ``.`` nests, ``[]`` is every item of a list of objects, ``*`` any one
key, ``{a,b}`` brace expansion; numeric arrays, lists of strings and empty lists are leaves.  The
checks:

- every key path of every JSON document the run writes matches a row of its section;
- a row whose ``present`` is ``always`` is in every object of the run that holds its siblings (in
  controller.json, ``always for the cascade`` and ``always for a synthesised controller``: in the
  documents of that kind, told by their ``preset``);
- every file of the result folders matches a row of the "Files" table.
"""

from __future__ import annotations

import contextlib
import fnmatch
import functools
import io
import json
import re
import struct
import zlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "outputs.md"
LOGS = [str(ROOT / "data" / "nxtway_gs_balance_seed1.csv"), str(ROOT / "data" / "nxtway_gs_yaw_seed3.csv")]
ITEM = "[]"
SCOPES = {"always for the cascade": "cascade", "always for a synthesised controller": "synthesis"}
"""The ``present`` cells that are ``always`` in one kind of controller.json only, and that kind."""
SYNTHESIS_PRESETS = ("hinf", "mu")
"""controller.json ``preset`` of a synthesised controller (``sysid.synthesis.METHODS``)."""


# --------------------------------------------------------------------------- the document


def _cells(line):
    """The cells of a Markdown table row (``\\|`` is a pipe inside a cell)."""
    body = line.strip()
    if body.startswith("|"):
        body = body[1:]
    if body.endswith("|") and not body.endswith("\\|"):
        body = body[:-1]
    return [c.strip() for c in re.split(r"(?<!\\)\|", body)]


def expand(text):
    """Shell brace expansion: ``a.{b,c.*}.d`` -> ``["a.b.d", "a.c.*.d"]``."""
    m = re.search(r"\{([^{}]*)\}", text)
    if m is None:
        return [text]
    return [out for alt in m.group(1).split(",") for out in expand(text[:m.start()] + alt + text[m.end():])]


def segments(pattern):
    """``files[].segments[].length`` -> ``("files", "[]", "segments", "[]", "length")``."""
    out = []
    for part in pattern.split("."):
        name = part
        n_items = 0
        while name.endswith(ITEM):
            name, n_items = name[: -len(ITEM)], n_items + 1
        if not name:
            raise ValueError(f"empty key in {pattern!r}")
        out.append(name)
        out.extend([ITEM] * n_items)
    return tuple(out)


def parse_doc(text):
    """``(keys, files)``: document name -> list of (row text, pattern segments, always); and the
    Files table's rows as (expanded file pattern, row text).  ``always`` is True, False (a
    condition) or the kind of document the row is always in (a value of ``SCOPES``)."""
    keys, files = {}, []
    section, table = None, None
    for line in text.splitlines():
        if line.startswith("## "):
            names = re.findall(r"`([^`]+)`", line)
            docs = [n for n in names if n.endswith(".json") or n == ".sysid-results"]
            section = docs[0] if docs else line[3:].strip()
            table = None
            continue
        if not line.lstrip().startswith("|"):
            table = None
            continue
        cells = _cells(line)
        if table is None:  # a table's header row
            low = [c.lower() for c in cells]
            if low[:1] == ["key"] and "present" in low:
                table = ("key", low.index("present"), len(cells))
            elif low[:1] == ["file"] and section == "Files":
                table = ("file", None, len(cells))
            else:
                table = ("other", None, len(cells))
            continue
        if set(cells[0]) <= {"-", ":", " "}:  # the separator row
            continue
        kind, present, width = table
        assert kind == "other" or len(cells) == width, (
            f"docs/outputs.md: {len(cells)} cells where the header has {width} (a '|' to escape as '\\|'?): {line!r}")
        token = re.fullmatch(r"`([^`]+)`", cells[0])
        if kind == "key":
            assert token, f"docs/outputs.md: a key row's first cell is one key path in backticks: {line!r}"
            cell = cells[present].strip().lower()
            assert not cell.startswith("always") or cell == "always" or cell in SCOPES, (
                f"docs/outputs.md: 'always' is alone or one of {sorted(SCOPES)}: {line!r}")
            always = True if cell == "always" else SCOPES.get(cell, False)
            for path in expand(token.group(1)):
                keys.setdefault(section, []).append((line, segments(path), always))
        elif kind == "file" and token:
            files += [(p, line) for p in expand(token.group(1))]
    return keys, files


# --------------------------------------------------------------------------- the generated documents


def _has_object(value):
    return isinstance(value, dict) or (isinstance(value, list) and any(_has_object(v) for v in value))


def walk(doc):
    """``(paths, objects)`` of a JSON document: every key path (a tuple; ``[]`` for the items of a
    list holding objects; numeric arrays, lists of strings and empty lists are leaves), and every
    object with its path (the root's is ``()``)."""
    paths, objects = set(), []

    def visit(value, path):
        if isinstance(value, dict):
            objects.append((path, value))
            for key, v in value.items():
                paths.add(path + (str(key),))
                visit(v, path + (str(key),))
        elif isinstance(value, list) and _has_object(value):
            for v in value:
                visit(v, path + (ITEM,))

    visit(doc, ())
    return paths, objects


def matches(pattern, path):
    return len(pattern) == len(path) and all(
        p == q or (p == "*" and q != ITEM) for p, q in zip(pattern, path))


def dotted(path):
    return ".".join(path).replace("." + ITEM, ITEM)


def undocumented(rows, paths):
    """The generated paths no row documents."""
    return sorted(dotted(p) for p in paths if not any(matches(pattern, p) for _, pattern, _ in rows))


def scope(name, doc):
    """The kind of document for the scoped ``always`` rows: a controller.json's ``"cascade"`` or
    ``"synthesis"``; None for the other documents."""
    if name != "controller.json":
        return None
    return "synthesis" if doc.get("preset") in SYNTHESIS_PRESETS else "cascade"


def missing_always(rows, objects, kind=None):
    """``always`` rows (and those always in documents of ``kind``) absent from an object that holds
    the row's siblings: (row path, object path)."""
    out = []
    for _, pattern, always in rows:
        if not (always is True or (kind is not None and always == kind)) or pattern[-1] in ("*", ITEM):
            continue
        parent, key = pattern[:-1], pattern[-1]
        for path, obj in objects:
            if matches(parent, path) and key not in obj:
                out.append(f"{dotted(pattern)} (missing in {dotted(path) or 'the document'})")
    return sorted(set(out))


# --------------------------------------------------------------------------- the run


def _png():
    """A valid 1 x 1 PNG (what the stubbed figures write)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00\x00")) + chunk(b"IEND", b""))


def _quick(monkeypatch):
    """Fewer family copies, short twin runs and figures not rendered (a 1 x 1 PNG each, no layout
    pass): the same files and keys, a fraction of the time (rendering the 15 figures took longer
    than everything else together)."""
    from matplotlib.figure import Figure

    from sysid.analysis import family, time

    def savefig(self, fname, *args, **kwargs):
        if hasattr(fname, "write"):
            fname.write(_png())
        else:
            Path(fname).write_bytes(_png())

    monkeypatch.setattr(Figure, "savefig", savefig)
    monkeypatch.setattr(Figure, "tight_layout", lambda self, *args, **kwargs: None)

    defaults = getattr(family.family_robustness, "__kwdefaults__", None) or {}
    if "copies" in defaults:
        monkeypatch.setitem(defaults, "copies", 4)
    options = getattr(time, "TimeOptions", None)
    if options is not None:
        monkeypatch.setattr(time, "TimeOptions", functools.partial(
            options, theta_profile=((0.0, 0.0), (0.5, 0.0), (0.5, 0.3), (1.5, 0.3), (2.5, 0.6), (3.0, 0.6),
                                    (3.0, 0.0), (3.5, 0.0)),
            yaw_seconds=2.0, disturbance_seconds=2.0, step_time=0.5))


def _has_command(name):
    import argparse

    from sysid.cli import build_parser

    return any(isinstance(a, argparse._SubParsersAction) and name in a.choices for a in build_parser()._actions)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The result folders of one identify, one identify --synthesis hinf, one validate and (when
    the CLI has it) a one-robot fleet: ``{"identify": folder, "hinf": folder, "validate": folder,
    "fleet": folder}``."""
    from sysid.cli import main

    base = tmp_path_factory.mktemp("docs_outputs")
    folders = {"identify": base / "result", "hinf": base / "hinf", "validate": base / "validation"}
    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stdout(io.StringIO()) as printed:
        _quick(mp)
        rc = main(["identify", *LOGS, "--robot", "nxtway_gs", "--out", str(folders["identify"])])
        assert rc == 0, printed.getvalue()[-2000:]
        # the synthesised controller (controller.json's synthesis, analysis.json's anti_windup): the
        # default allowance and tracking; mu is not run (30 s), its D-K rows are conditional
        rc = main(["identify", *LOGS, "--robot", "nxtway_gs", "--synthesis", "hinf", "--out", str(folders["hinf"])])
        assert rc == 0, printed.getvalue()[-2000:]
        rc = main(["validate", str(folders["identify"] / "models.json"), *LOGS, "--out", str(folders["validate"])])
        assert rc == 0, printed.getvalue()[-2000:]
        if _has_command("fleet"):  # sysid fleet (issue 14): a robot designed without uncertainty and analysis
            manifest = base / "fleet.toml"
            manifest.write_text(f'[[robot]]\nname = "r1"\nlogs = [{json.dumps(LOGS[0])}]\n'
                                "no-uncertainty = true\nno-analysis = true\n", encoding="utf-8")
            folders["fleet"] = base / "fleet"
            rc = main(["fleet", str(manifest), "--out", str(folders["fleet"])])
            assert rc == 0, printed.getvalue()[-2000:]
    return folders


@pytest.fixture(scope="module")
def documented():
    return parse_doc(DOC.read_text(encoding="utf-8"))


def _robot_folders(folder):
    """A fleet folder's robot folders (fleet.json's ``robots[].folder``); none elsewhere."""
    doc = folder / "fleet.json"
    if not doc.is_file():
        return set()
    return {r["folder"] for r in json.loads(doc.read_text(encoding="utf-8"))["robots"] if r.get("folder")}


def _written(run):
    """Every file of the result folders: (folder name, path as the Files table names it, file); a
    fleet robot's files without their ``<name>/``."""
    out = []
    for name, folder in run.items():
        robots = _robot_folders(folder)
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                rel = p.relative_to(folder).as_posix()
                head, _, rest = rel.partition("/")
                out.append((name, rest if head in robots and rest else rel, p))
    return out


def _json_documents(run):
    """The JSON documents written: file name -> every parsed copy, in the order of ``run``'s folders
    (the marker is JSON too)."""
    docs = {}
    for _, rel, path in _written(run):
        if rel.endswith(".json") or rel == ".sysid-results":
            docs.setdefault(rel, []).append(json.loads(path.read_text(encoding="utf-8")))
    return docs


# --------------------------------------------------------------------------- the checks


def test_the_run_writes_every_document(run):
    names = {rel for _, rel, _ in _written(run)}
    for doc in ("ingest.json", "models.json", "uncertainty.json", "controller.json", "analysis.json",
                "validation.json", ".sysid-results", *(("fleet.json",) if "fleet" in run else ())):
        assert doc in names, f"the fixture's run wrote no {doc}: the test no longer covers it"
    analysis = json.loads((run["identify"] / "analysis.json").read_text())
    assert analysis["family"] is not None and analysis["robust"] is not None
    controller = json.loads((run["hinf"] / "controller.json").read_text())
    assert controller["preset"] == "hinf" and scope("controller.json", controller) == "synthesis"
    assert controller["synthesis"]["yaw"] is not None and controller["synthesis"]["forward"]["dk"] is None
    assert scope("controller.json", json.loads((run["identify"] / "controller.json").read_text())) == "cascade"
    analysis = json.loads((run["hinf"] / "analysis.json").read_text())
    assert analysis["anti_windup"]["scenarios"] and "anti_windup" not in json.loads(
        (run["identify"] / "analysis.json").read_text())
    assert (run["hinf"] / "figures" / "time_anti_windup.png").is_file()


def test_every_written_key_is_documented(run, documented):
    keys, _ = documented
    problems = {}
    for name, copies in _json_documents(run).items():
        if name not in keys:
            problems[name] = ["(the document has no section in docs/outputs.md)"]
            continue
        paths = set().union(*(walk(doc)[0] for doc in copies))
        missing = undocumented(keys[name], paths)
        if missing:
            problems[name] = missing
    assert not problems, "keys written but not documented in docs/outputs.md:\n" + "\n".join(
        f"  {name}: {path}" for name, paths in problems.items() for path in paths)


def test_documented_always_keys_are_written(run, documented):
    keys, _ = documented
    problems = {}
    for name, copies in _json_documents(run).items():
        gone = sorted(set().union(*(missing_always(keys.get(name, []), walk(doc)[1], scope(name, doc))
                                    for doc in copies)))
        if gone:
            problems[name] = gone
    assert not problems, ("keys documented as 'always' in docs/outputs.md but not written (mark them "
                          "conditional or remove them):\n" + "\n".join(
                              f"  {name}: {row}" for name, rows in problems.items() for row in rows))


def test_every_written_file_is_documented(run, documented):
    _, files = documented
    patterns = [p for p, _ in files]
    loose = [f"{folder}: {rel}" for folder, rel, _ in _written(run)
             if not any(fnmatch.fnmatchcase(rel, p) for p in patterns)]
    assert not loose, "files written but not in the 'Files' table of docs/outputs.md:\n  " + "\n  ".join(loose)


def test_every_documented_json_has_a_files_row(documented):
    keys, files = documented
    patterns = [p for p, _ in files]
    assert set(keys) >= {"ingest.json", "models.json", "uncertainty.json", "controller.json", "analysis.json",
                         "validation.json", ".sysid-results", "fleet.json"}
    for name in keys:
        assert any(fnmatch.fnmatchcase(name, p) for p in patterns), f"{name} has a section but no 'Files' row"


def test_the_checks_see_a_missing_row(run, documented):
    """Not vacuous: a key whose row is removed is reported by its path, and so are a new key, a new
    list of objects and an 'always' key that is gone."""
    keys, _ = documented
    doc = json.loads((run["identify"] / "models.json").read_text())
    rows = keys["models.json"]
    paths, objects = walk(doc)
    before, gone_before = set(undocumented(rows, paths)), set(missing_always(rows, objects))
    without = [r for r in rows if dotted(r[1]) != "models.tilt.termination"]
    assert len(without) == len(rows) - 1
    assert set(undocumented(without, paths)) - before == {"models.tilt.termination"}
    doc["models"]["tilt"]["new_key"] = 1.0
    doc["files"] = [{"path": "x"}]
    del doc["models"]["wheel"]["bic"]
    paths, objects = walk(doc)
    assert set(undocumented(rows, paths)) - before == {"files", "files[].path", "models.tilt.new_key"}
    assert set(missing_always(rows, objects)) - gone_before == {"models.wheel.bic (missing in models.wheel)"}


def test_the_checks_see_a_missing_synthesis_row(run, documented):
    """The same for the synthesised controller: a removed row under ``synthesis`` is reported, and
    the scoped ``always`` rows are required in their kind of controller.json only."""
    keys, _ = documented
    rows = keys["controller.json"]
    hinf = json.loads((run["hinf"] / "controller.json").read_text())
    cascade = json.loads((run["identify"] / "controller.json").read_text())
    paths = walk(hinf)[0]
    assert not undocumented(rows, paths)
    without = [r for r in rows if "synthesis.{forward,yaw}.gamma_optimal" not in r[0]]
    assert len(without) == len(rows) - 2
    assert set(undocumented(without, paths)) == {"synthesis.forward.gamma_optimal", "synthesis.yaw.gamma_optimal"}
    assert not missing_always(rows, walk(hinf)[1], "synthesis")
    assert not missing_always(rows, walk(cascade)[1], "cascade")
    # the cascade's gains are not asked of the synthesised controller, nor its synthesis of the cascade
    assert "K_phidot (missing in the document)" in missing_always(rows, walk(hinf)[1], "cascade")
    assert "synthesis (missing in the document)" in missing_always(rows, walk(cascade)[1], "synthesis")
    del hinf["has_yaw"], hinf["synthesis"]["forward"]["reduction"]["rs_mu"]
    assert set(missing_always(rows, walk(hinf)[1], "synthesis")) == {
        "has_yaw (missing in the document)", "synthesis.forward.reduction.rs_mu (missing in synthesis.forward.reduction)"}


def test_parser_conventions():
    assert expand("models.{tilt,wheel,yaw.*}.A") == ["models.tilt.A", "models.wheel.A", "models.yaw.*.A"]
    assert segments("files[].segments[].length") == ("files", ITEM, "segments", ITEM, "length")
    assert _cells(r"| `a` | \|W\| | x |") == ["`a`", r"\|W\|", "x"]
    head = "## `controller.json`\n\n| key | type | unit | present | meaning |\n| --- | --- | --- | --- | --- |\n"
    keys, _ = parse_doc(head + "| `a` | x | - | always | |\n| `b` | x | - | always for the cascade | |\n"
                        "| `c` | x | - | always for a synthesised controller | |\n| `d` | x | - | with mu | |\n")
    assert [r[2] for r in keys["controller.json"]] == [True, "cascade", "synthesis", False]
    with pytest.raises(AssertionError):
        parse_doc(head + "| `a` | x | - | always with mu | |\n")
    from sysid.synthesis import METHODS

    assert tuple(METHODS) == SYNTHESIS_PRESETS
    paths, _ = walk({"a": [1, 2], "b": [{"c": [[1.0, 2.0]], "d": ["s"]}], "e": [], "f": {"g": None}})
    assert paths == {("a",), ("b",), ("b", ITEM, "c"), ("b", ITEM, "d"), ("e",), ("f",), ("f", "g")}
    assert matches(("m", "*", "K"), ("m", "yaw", "K")) and not matches(("m", "*"), ("m", ITEM))
