"""Datasets: named signals of one or several experiments, in the spirit of ``iddata``.

Array layout (the one rule, used by every function of sysid)
-------------------------------------------------------------
Time runs down the rows: a signal matrix has shape ``(N, n)`` with ``N``
samples and one column per signal.  A 1-D array of length ``N`` is one
signal.  sysid never transposes to "fix" an orientation and never cuts a
longer signal to the length of a shorter one: mismatches are errors.

Two classes:

- :class:`IOData` is what estimators take: outputs ``y`` and inputs ``u`` of
  one or several experiments (segments), a common ``Ts``, names and units.
  Build it from arrays, ``IOData(y=..., u=..., Ts=...)``, or select it from a
  :class:`Dataset`.
- :class:`Dataset` is what :func:`sysid.read_logs` returns: every file's
  gap-free segments with all their signals, the metadata and the ingest
  report.  ``dataset.select(inputs="u", outputs="phi_dot", experiment="balance")``
  gives an :class:`IOData` with one experiment per used segment.
"""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field, replace
from types import MappingProxyType

import numpy as np

from .errors import DataError, check_choice
from .signals import DEFAULT_UNITS, EXPERIMENTS

__all__ = ["IOData", "Segment", "LogData", "Dataset"]


def _readonly(a):
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


def _as_matrix(arr, what, index):
    a = np.asarray(arr, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    elif a.ndim != 2:
        raise DataError(f"{what} of experiment {index} must be 1-D (N,) or 2-D (N, n); got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = int(np.argwhere(~np.isfinite(a))[0, 0])
        raise DataError(f"{what} of experiment {index} has a NaN or Inf value at sample {bad}")
    return _readonly(a)


def _as_list(x):
    if isinstance(x, (list, tuple)):
        return list(x)
    return [x]


def _names(names, n, default, what):
    if names is None:
        return tuple(default if n == 1 else f"{default}{i + 1}" for i in range(n))
    names = (names,) if isinstance(names, str) else tuple(names)
    if len(names) != n:
        raise DataError(f"{what} has {len(names)} name(s) {names} but the data have {n} column(s)")
    return names


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class IOData:
    """Input-output data of one or several experiments with a common sampling time.

    Parameters
    ----------
    y : array_like or list of array_like
        Outputs: shape ``(N,)`` or ``(N, ny)``; a list gives one entry per
        experiment (segment), each with its own ``N``.
    u : array_like or list of array_like
        Inputs: shape ``(N,)`` or ``(N, nu)``, same structure as ``y``.
    Ts : float
        Sampling interval, seconds.
    output_names, input_names : str or sequence of str, optional
    output_units, input_units : str or sequence of str, optional
    experiment_names : sequence of str, optional

    Attributes
    ----------
    outputs, inputs : tuple of ndarray
        The output matrices ``(N_i, ny)`` and input matrices ``(N_i, nu)``, one per experiment
        (read-only copies).
    Ts : float
    output_names, input_names, output_units, input_units, experiment_names : tuple of str

    Raises
    ------
    DataError
        Different numbers of experiments, of samples within an experiment,
        or of columns across experiments; NaN/Inf; Ts not positive.
    """

    y: InitVar[object]
    u: InitVar[object]
    Ts: float
    output_names: tuple = None
    input_names: tuple = None
    output_units: tuple = None
    input_units: tuple = None
    experiment_names: tuple = None
    outputs: tuple = field(init=False)
    inputs: tuple = field(init=False)

    def __post_init__(self, y, u):
        ys, us = _as_list(y), _as_list(u)
        if len(ys) != len(us):
            raise DataError(f"y has {len(ys)} experiment(s) but u has {len(us)}")
        if not ys:
            raise DataError("no experiments given (empty list)")
        try:
            Ts = float(self.Ts)
        except (TypeError, ValueError):
            raise DataError(f"Ts must be a number of seconds, got {self.Ts!r}") from None
        if not Ts > 0 or not np.isfinite(Ts):
            raise DataError(f"Ts must be positive seconds, got {Ts}")
        Y = [_as_matrix(a, "y", i) for i, a in enumerate(ys)]
        U = [_as_matrix(a, "u", i) for i, a in enumerate(us)]
        for i, (a, b) in enumerate(zip(Y, U)):
            if a.shape[0] != b.shape[0]:
                raise DataError(
                    f"experiment {i}: y has {a.shape[0]} samples but u has {b.shape[0]} "
                    "(rows are samples; signals are never truncated to fit)"
                )
            if a.shape[1] != Y[0].shape[1] or b.shape[1] != U[0].shape[1]:
                raise DataError(
                    f"experiment {i} has {a.shape[1]} output and {b.shape[1]} input column(s); "
                    f"experiment 0 has {Y[0].shape[1]} and {U[0].shape[1]}"
                )
        ny, nu = Y[0].shape[1], U[0].shape[1]
        experiment_names = self.experiment_names
        if experiment_names is None:
            experiment_names = tuple(f"exp{i + 1}" for i in range(len(Y)))
        experiment_names = tuple(experiment_names)
        if len(experiment_names) != len(Y):
            raise DataError(f"{len(experiment_names)} experiment names for {len(Y)} experiments")
        for name, value in (
            ("outputs", tuple(Y)),
            ("inputs", tuple(U)),
            ("Ts", Ts),
            ("output_names", _names(self.output_names, ny, "y", "output_names")),
            ("input_names", _names(self.input_names, nu, "u", "input_names")),
            ("output_units", _names(self.output_units, ny, "", "output_units") if self.output_units else ("",) * ny),
            ("input_units", _names(self.input_units, nu, "", "input_units") if self.input_units else ("",) * nu),
            ("experiment_names", experiment_names),
        ):
            object.__setattr__(self, name, value)

    # --- derived views ------------------------------------------------------
    ny = property(lambda self: self.outputs[0].shape[1])
    nu = property(lambda self: self.inputs[0].shape[1])
    n_experiments = property(lambda self: len(self.outputs))
    n_samples = property(lambda self: tuple(a.shape[0] for a in self.outputs), doc="Samples per experiment.")
    N = property(lambda self: sum(self.n_samples), doc="Total number of samples.")

    def _single(self, arrays, what):
        if len(arrays) != 1:
            raise DataError(
                f"{what} is ambiguous: the data hold {len(arrays)} experiments; use .outputs/.inputs "
                "or .experiment(i)"
            )
        return arrays[0]

    def experiment(self, index):
        """Return experiment ``index`` as a single-experiment IOData."""
        return self._subset([index])

    def _subset(self, indices):
        return replace(self, y=[self.outputs[i] for i in indices], u=[self.inputs[i] for i in indices],
                       experiment_names=[self.experiment_names[i] for i in indices])

    def detrend(self, type="constant"):  # noqa: A002 - the name scipy.signal.detrend uses
        """Remove each experiment's mean (``"constant"``) or straight line (``"linear"``) from every signal.

        Like MATLAB's ``detrend(data, 0)`` / ``detrend(data, 1)``; uses ``scipy.signal.detrend``.
        """
        from scipy.signal import detrend as _detrend  # here, not at the top: scipy.signal costs ~0.5 s

        check_choice("type", type, ("constant", "linear"))
        return replace(self, y=[_detrend(a, axis=0, type=type) for a in self.outputs],
                       u=[_detrend(a, axis=0, type=type) for a in self.inputs])

    def __iter__(self):
        """Iterate over experiments as (y, u) matrix pairs."""
        return iter(zip(self.outputs, self.inputs))

    def merge(self, *others):
        """Return a dataset with the experiments of ``self`` and ``others`` (as MATLAB's ``merge``)."""
        allsets = (self, *others)
        for o in others:
            if not isinstance(o, IOData):
                raise DataError(f"merge takes IOData objects, got {type(o).__name__}")
            if o.Ts != self.Ts:
                raise DataError(f"cannot merge data with Ts={o.Ts} into data with Ts={self.Ts}")
            if o.output_names != self.output_names or o.input_names != self.input_names:
                raise DataError(
                    f"cannot merge {o.input_names}->{o.output_names} into {self.input_names}->{self.output_names}"
                )
        return replace(self, y=[a for d in allsets for a in d.outputs], u=[a for d in allsets for a in d.inputs],
                       experiment_names=[n for d in allsets for n in d.experiment_names])

    def __repr__(self):
        return (
            f"IOData({', '.join(self.input_names)} -> {', '.join(self.output_names)}, "
            f"Ts={self.Ts:g} s, {self.n_experiments} experiment(s), N={self.N})"
        )


# ``y`` and ``u`` are the constructor's arguments (InitVar) and, once built, the matrices of a
# single-experiment dataset: set after the class is made, so that dataclass does not take these
# properties for the arguments' defaults.
IOData.y = property(lambda self: self._single(self.outputs, "y"),
                    doc="Output matrix of a single-experiment dataset (N, ny).")
IOData.u = property(lambda self: self._single(self.inputs, "u"),
                    doc="Input matrix of a single-experiment dataset (N, nu).")


@dataclass(frozen=True)
class Segment:
    """A gap-free run of samples of one log at the target sampling time.

    Attributes
    ----------
    source : str
        The file.
    index : int
        Position of the segment in the file (0-based, over all segments).
    t_start : float
        Time of the first sample, seconds from the file's first sample.
    Ts : float
    signals : mapping of str -> ndarray
        Canonical, derived and extra signals (read-only arrays).
    used : bool
        False for segments shorter than the reader's minimum.
    """

    source: str
    index: int
    t_start: float
    Ts: float
    signals: MappingProxyType
    used: bool = True

    def __len__(self):
        return len(next(iter(self.signals.values())))


@dataclass(frozen=True)
class LogData:
    """One log file after ingest."""

    path: str
    experiment: str
    Ts: float
    metadata: dict
    units: dict
    segments: tuple
    report: object

    @property
    def signal_names(self):
        return tuple(self.segments[0].signals) if self.segments else ()


@dataclass(frozen=True)
class Dataset:
    """All logs of an identification run.

    Attributes
    ----------
    logs : tuple of LogData
    Ts : float
        Common sampling interval of every segment, seconds.
    """

    logs: tuple
    Ts: float
    report: object = field(default=None)

    def experiments(self):
        """Experiment kinds present (with at least one used segment)."""
        return tuple(
            k for k in EXPERIMENTS if any(s.used for lg in self.logs if lg.experiment == k for s in lg.segments)
        )

    def segments(self, experiment=None, source=None):
        """Used segments, optionally only of one experiment kind and/or one file."""
        if experiment is not None:
            check_choice("experiment", experiment, EXPERIMENTS)
        return tuple(
            s
            for lg in self.logs
            if (experiment is None or lg.experiment == experiment) and (source is None or lg.path == str(source))
            for s in lg.segments
            if s.used
        )

    def units(self, name):
        for lg in self.logs:
            if name in lg.units:
                return lg.units[name]
        return DEFAULT_UNITS.get(name, "")

    def select(self, *, inputs, outputs, experiment=None, source=None):
        """Input-output data for an estimator.

        Parameters
        ----------
        inputs, outputs : str or sequence of str
            Signal names (canonical, derived ``u``, ``theta_dot``, ``theta`` or extra columns).
        experiment : {"balance", "yaw"}, optional
            Use only logs of this kind.
        source : str, optional
            Use only this file.

        Returns
        -------
        IOData
            One experiment per used segment, named ``file#segment``.
        """
        ins = (inputs,) if isinstance(inputs, str) else tuple(inputs)
        outs = (outputs,) if isinstance(outputs, str) else tuple(outputs)
        segs = self.segments(experiment, source)
        if not segs:
            kind = f"{experiment!r} " if experiment else ""
            raise DataError(f"no used {kind}segments in the dataset")
        for name in ins + outs:
            for s in segs:
                if name not in s.signals:
                    raise DataError(
                        f"signal {name!r} is not in {s.source}; available: {', '.join(s.signals)}"
                    )
        return IOData(
            y=[np.column_stack([s.signals[n] for n in outs]) for s in segs],
            u=[np.column_stack([s.signals[n] for n in ins]) for s in segs],
            Ts=self.Ts,
            output_names=outs,
            input_names=ins,
            output_units=[self.units(n) for n in outs],
            input_units=[self.units(n) for n in ins],
            experiment_names=[f"{s.source}#{s.index}" for s in segs],
        )
