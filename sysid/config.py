"""TOML configuration files: the options of a command, checked as the command line checks them.

A configuration file (``identify --config sysid.toml``; every sub-command takes one) is a TOML
table of the command's options, so that a lab can keep its settings next to its logs::

    logs = ["logs/*.csv"]       # globs, relative to this file's folder
    schema = "schemas/minisegway_drive.toml"
    out = "results"             # paths are relative to this file's folder too
    armax = [7, 7, 7, 3]        # an option of several values: an array
    u-limit = 12                # min_segment = 2.0 is the same key as min-segment = 2.0
    no-uncertainty = true       # a flag: true or false
    weight-domain = "discrete"

The valid keys are the command's long options without their dashes (``_`` may stand for ``-``),
taken from the command's argument parser, and the positional ``logs`` of the commands that read
logs; ``config`` itself, ``help`` and ``version`` are not keys.  Every value goes through the
option's own type and choices, the functions the command line uses, so a file and a command line
can never disagree on what is valid.  Options given on the command line override the file's
(``logs`` on the command line replace the file's).  An unknown key, a wrong type or a bad value is
an :class:`~sysid.errors.InputError` naming the file and the key, with the closest valid key or
the list of them, or what was expected.

The functions take the parser; nothing here knows the commands.  :mod:`sysid.fleet` validates its
manifest's tables with them too.
"""

from __future__ import annotations

import argparse
import difflib
import glob
import os
import tomllib
from pathlib import Path

from .errors import InputError
from .io.jsondoc import read_text

__all__ = ["path", "read_toml", "config_keys", "table_values", "config_values"]

_NOT_KEYS = ("config", "help", "version")
_MAGIC = set("*?[")


def path(text):
    """argparse type of a path: the text as it is.  In a configuration file a value of an option
    of this type is relative to the file's folder, and a list of them (``logs``) holds globs."""
    return text


def read_toml(file, *, what="configuration file"):
    """The table of a TOML file.

    Raises
    ------
    InputError
        The file is missing, a folder, unreadable, not UTF-8 or not TOML (with the line and
        column); the message names the file.
    """
    p = Path(file)
    # utf-8-sig: a byte-order mark (Windows editors write one) is not TOML
    text = read_text(p, expected=f"a TOML {what}", encoding="utf-8-sig")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: not valid TOML: {exc}") from None


def _key(action):
    """The configuration key of an argparse action: its first long option without the dashes, or a
    positional's name."""
    longs = [s for s in action.option_strings if s.startswith("--")]
    return longs[0][2:] if longs else action.dest


def config_keys(parser):
    """The valid keys of ``parser``'s configuration files -> argparse action: its options with a
    value or a flag, and the positionals the command line may leave out (``logs``)."""
    keys = {}
    for action in parser._actions:  # noqa: SLF001 - argparse has no public list of a parser's actions
        if action.default == argparse.SUPPRESS or action.dest == argparse.SUPPRESS:
            continue  # --help, --version, sub-commands
        if not action.option_strings and action.nargs != "*":
            continue  # a required positional names what the command works on: command line only
        if _key(action) in _NOT_KEYS:
            continue
        keys[_key(action)] = action
    return keys


def _shown(value):
    """A TOML value as the file writes it (for messages)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, dict):
        return "a table"
    return str(value)


def _expected(action):
    """What one value of ``action`` is, in words, when its type does not say it."""
    if action.choices is not None:
        return f"one of {', '.join(_shown(c) for c in action.choices)}"
    known = {int: "an integer", float: "a number", None: "a string", path: "a path (a string)"}
    if action.type in known:
        return known[action.type]
    longs = [s for s in action.option_strings if s.startswith("--")]
    return f"one value (as {longs[0]} {action.metavar or action.dest.upper()})" if longs else "one value"


def _scalar(action, value, where):
    """One value through the option's type and choices, as argparse does with a command-line word."""
    if isinstance(value, (list, dict)) or not isinstance(value, (str, int, float)):
        got = "an array" if isinstance(value, list) else "a table" if isinstance(value, dict) else \
            f"a {type(value).__name__}"
        raise InputError(f"{where}: expected {_expected(action)}, got {got}")
    if action.type is path and not isinstance(value, str):
        raise InputError(f"{where}: expected a path (a string), got {_shown(value)}")
    text = _shown(value) if isinstance(value, bool) else value if isinstance(value, str) else repr(value)
    convert = action.type or (lambda s: s)
    try:
        out = convert(text)
    except argparse.ArgumentTypeError as exc:
        raise InputError(f"{where}: {exc}") from None
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected {_expected(action)}, got {_shown(value)}") from None
    if action.choices is not None and out not in action.choices:
        raise InputError(f"{where}: expected {_expected(action)}, got {_shown(value)}")
    return out


def _paths(value, base, where):
    """A path (or a list of globs) of a configuration file, relative to its folder ``base``."""
    def under(p):
        p = os.path.expanduser(p)
        return p if os.path.isabs(p) or str(base) in ("", ".") else os.path.join(base, p)

    if not isinstance(value, list):
        return under(value)
    found = []
    for pattern in value:
        full = under(pattern)
        if not _MAGIC & set(pattern) or os.path.lexists(full):
            # a plain name (the reader says if it is missing), or a name that exists as it is: taken as it
            # is, though it holds glob characters ('run[1].csv' is that file, not 'run1.csv')
            found.append(full)
            continue
        # the pattern alone is globbed: the folder of the file is a name, whatever characters it holds
        expanded = os.path.expanduser(pattern)
        root = None if os.path.isabs(expanded) or str(base) in ("", ".") else str(base)
        matches = sorted(glob.glob(expanded, root_dir=root, recursive=True))
        if not matches:
            raise InputError(f"{where}: {pattern!r} matches no file (looked in {base or '.'}; a name with glob "
                             "characters is a pattern unless a file has that very name)")
        found += [m if root is None else os.path.join(root, m) for m in matches]
    return found


def _value(action, value, base, where):
    if action.nargs == 0:  # a flag: store_true / store_false
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected true or false, got {_shown(value)}")
        return action.const if value else action.default
    if action.nargs in (None, "?"):
        out = _scalar(action, value, where)
    else:
        count = action.nargs if isinstance(action.nargs, int) else None
        if action.nargs == "*" and isinstance(value, str):
            value = [value]
        names = f" ({' '.join(action.metavar)})" if isinstance(action.metavar, tuple) else ""
        if not isinstance(value, list) or (count is not None and len(value) != count) or \
                (action.nargs == "+" and not value):
            size = f"{count} values{names}" if count is not None else "values"
            got = f"{len(value)}" if isinstance(value, list) else _shown(value)
            raise InputError(f"{where}: expected an array of {size}, got {got}")
        out = [_scalar(action, v, f"{where} (item {i + 1})") for i, v in enumerate(value)]
    return _paths(out, base, where) if action.type is path else out


def table_values(parser, table, *, source, base=None, context="", exclude=()):
    """Check a configuration table against ``parser``'s options and convert its values.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The command's parser (its actions are the valid keys, see :func:`config_keys`).
    table : dict
        The TOML table (key -> value).
    source : str or Path
        The file, for the messages.
    base : str or Path, optional
        The folder relative paths are taken from (default: the file's folder).
    context : str
        Where in the file the table is, for the messages (``"robot 'r1'"``); empty: the top level.
    exclude : iterable of str
        Keys of the parser that this table may not hold (they are reported as not allowed here).

    Returns
    -------
    dict
        argparse destination -> value, as the command line would give it.

    Raises
    ------
    InputError
        An unknown or excluded key (with the closest valid key, or the list of them), or a value
        that the option does not take (with what it expects).
    """
    keys = {k: a for k, a in config_keys(parser).items() if k not in set(exclude)}
    base = Path(source).parent if base is None else base
    at = f"{source}: {context + ': ' if context else ''}"
    out = {}
    seen = {}
    for raw, value in table.items():
        key = raw if raw in keys else raw.replace("_", "-")
        if key not in keys:
            raise InputError(at + _unknown(raw, keys, excluded=key in set(exclude)))
        if key in seen:
            raise InputError(f"{at}keys {seen[key]!r} and {raw!r} are the same option; give it once")
        seen[key] = raw
        action = keys[key]
        out[action.dest] = _value(action, value, base, f"{at}key {raw!r}")
    return out


def _unknown(key, keys, *, excluded=False):
    if excluded:
        return f"key {key!r} is not allowed here"
    if key in _NOT_KEYS:
        return f"key {key!r} is not an option a file can set (it is the command line's alone)"
    lower = {k.lower(): k for k in keys}
    close = difflib.get_close_matches(key.replace("_", "-").lower(), list(lower), n=1, cutoff=0.75)
    if close:
        return f"unknown key {key!r} (did you mean {lower[close[0]]!r}?)"
    return f"unknown key {key!r}; valid keys: {', '.join(sorted(keys, key=str.lower))}"


def config_values(parser, file):
    """The options of a configuration file for ``parser``'s command (see :func:`table_values`)."""
    return table_values(parser, read_toml(file), source=file)
