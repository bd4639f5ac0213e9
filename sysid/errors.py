"""Exception types of sysid.

Every error caused by the user's input (a log, a schema, an option, an
array) subclasses :class:`InputError`, itself a :class:`ValueError`, so a
caller can catch bad input apart from failures of the computation.  A numerical
problem that the models pose (a Riccati equation with no stabilising solution,
a realisation too ill-conditioned to solve on) is a :class:`NumericalError`, an
:class:`ArithmeticError`: not the user's input, but not a bug either; its
message names the model, the mode and what to try.  The CLI maps
:class:`InputError` to exit code 2 and anything else (NumericalError included)
to exit code 1.
"""

from __future__ import annotations

__all__ = ["InputError", "LogFormatError", "SchemaError", "DataError", "OptionError", "NumericalError"]


class InputError(ValueError):
    """Bad input: the message names what is wrong and where."""


class LogFormatError(InputError):
    """A log file cannot be read.

    Parameters
    ----------
    path : str
        The file.
    message : str
        What was expected and what came.
    line : int, optional
        1-based line number in the file.
    column : str, optional
        Column name.
    """

    def __init__(self, path, message, *, line=None, column=None):
        self.path = str(path)
        self.line = line
        self.column = column
        where = self.path
        if line is not None:
            where += f":{line}"
        if column is not None:
            where += f": column '{column}'"
        super().__init__(f"{where}: {message}")


class SchemaError(InputError):
    """A TOML schema for foreign logs is invalid."""

    def __init__(self, path, message):
        self.path = str(path)
        super().__init__(f"{self.path}: {message}")


class DataError(InputError):
    """Arrays or signal selections that do not fit together."""


class OptionError(InputError, TypeError):
    """An option has an invalid value (lists the valid choices)."""


class NumericalError(ArithmeticError):
    """A numerical problem posed by the models cannot be solved reliably.

    Parameters
    ----------
    message : str
        What failed, in terms of the models (which loop, which mode, what to try).
    problem : str, optional
        The problem that failed (e.g. ``"LQR_phidot"``).
    details : dict, optional
        Numbers behind the message (mode frequencies and moduli, residuals, solvers tried).
    """

    def __init__(self, message, *, problem=None, details=None):
        self.problem = problem
        self.details = dict(details or {})
        super().__init__(message)


def check_choice(name, value, choices):
    """Return ``value`` if it is one of ``choices``, else raise OptionError.

    Parameters
    ----------
    name : str
        Name of the option (for the message).
    value : object
        The given value.
    choices : iterable of str
        Valid values.
    """
    choices = tuple(choices)
    if value not in choices:
        listed = ", ".join(repr(c) for c in choices)
        raise OptionError(f"{name} must be one of {listed}; got {value!r}")
    return value
