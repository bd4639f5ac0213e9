"""The uncertainty stage of the workbench: the weight of every identified model (uncertainty.json).

After :func:`sysid.identify.identify`: each model's weight (:func:`sysid.uncertainty.uncertainty`)
covers the spread of its parameters, of its refits on single logs (or segments), and with
``UncertaintyOptions.structure`` the structural error that a model error model finds in its
residuals on the estimation data.  Keyed like models.json (one weight per input of a joint fit,
see :data:`sysid.model_table.MODEL_TABLE`).
"""

from __future__ import annotations

import builtins
from collections.abc import Mapping
from dataclasses import asdict, dataclass, replace

from .errors import InputError, check_choice
from .identify import _warm_refit
from .model_table import ENTRY_ROWS, MODEL_TABLE
from .progress import Stage
from .uncertainty import CRITERIA, model_error_model, uncertainty

__all__ = ["UncertaintyOptions", "ModelWeights", "model_weights"]


@dataclass(frozen=True)
class UncertaintyOptions:
    """Options of the uncertainty stage (see :mod:`sysid.uncertainty`).

    Attributes
    ----------
    order : {1, 2, 3}
    domain : {"continuous", "discrete"}
    kind : {"multiplicative", "additive"}
    confidence : float
    n_samples : int
    seed : int
    refits : bool
        Also fit every model on each log separately when there are several logs of its kind,
        or on each segment of a single log; only data sets with at least ``min_refit_samples``
        used samples are refitted.
    min_refit_samples : int
    structure : bool
        Add the structural part: a model error model fitted to each model's residuals on its
        estimation data (:func:`sysid.uncertainty.model_error_model`).  False: the parameter
        spread alone, as before.
    error_criterion : {"bic", "aic"}
        Order selection of the model error model.
    """

    order: int = 2
    domain: str = "continuous"
    kind: str = "multiplicative"
    confidence: float = 0.95
    n_samples: int = 200
    seed: int = 0
    refits: bool = True
    min_refit_samples: int = 2000
    structure: bool = True
    error_criterion: str = "bic"

    def __post_init__(self):
        check_choice("error_criterion", self.error_criterion, CRITERIA)

    def to_dict(self):
        return asdict(self)


@dataclass(frozen=True)
class ModelWeights(Mapping):
    """The uncertainty weights of the identified models: entry name (``tilt``, ..., ``psi_theta1``,
    ``psi_theta2``) -> :class:`~sysid.uncertainty.UncertaintyWeight` (which holds the individual
    errors of its sampled and refitted models, and their number)."""

    weights: dict
    options: UncertaintyOptions

    def __getitem__(self, key):
        return self.weights[key]

    def __iter__(self):
        return iter(self.weights)

    def __len__(self):
        return len(self.weights)

    def summary(self):
        return "\n".join(["uncertainty weights:", *(f"  {key}: {w.summary()}" for key, w in self.items())])

    def to_dict(self):
        """The uncertainty.json document, keyed like models.json."""
        models = {}
        for key, w in self.items():
            ENTRY_ROWS[key].section(models, create=True)[key] = w.to_dict()
        return {"models": models, "options": self.options.to_dict()}


def _refit_units(fitted, dataset, min_samples):
    """The separate data sets for refits: each log when there are several, else each long segment."""
    row = fitted.row
    if len(fitted.files) > 1:
        units = [row.select(dataset, source=path) for path in fitted.files]
    else:
        whole = row.select(dataset)
        units = [whole.experiment(i) for i in range(whole.n_experiments)] if whole.n_experiments > 1 else []
    return [u for u in units if u.N >= min_samples]


def _refit_unit(task):
    """One refit on a single log: ``(model key, IdentifyOptions, result, data)`` -> the model
    fitted on ``data`` as :attr:`~sysid.identify.FittedModel.refit` fits it (from ``result``), or
    None when the data are too poor to fit alone."""
    key, options, result, data = task
    row = MODEL_TABLE[key]
    try:
        return _warm_refit(row, row.fitter(options), result, options.pem)(data)
    except InputError:
        return None


def _error_model_unit(task):
    """A model's model error model on its estimation data: ``(result, data, criterion)`` -> the
    :class:`~sysid.uncertainty.ModelErrorModel`, or the reason (a str) why none can be fitted."""
    result, data, criterion = task
    try:
        return model_error_model(result, data, criterion=criterion)
    except InputError as exc:  # the variance part stands alone; the reason is reported
        return str(exc)


def _weight_unit(task):
    """The work unit of :func:`model_weights`'s ``map``: ``("refit", ...)`` (:func:`_refit_unit`)
    or ``("error model", ...)`` (:func:`_error_model_unit`)."""
    kind, args = task
    return _refit_unit(args) if kind == "refit" else _error_model_unit(args)


def model_weights(ident, dataset, *, options=None, map=None, progress=None):  # noqa: A002 - map: see sysid.parallel
    """Uncertainty weights of every identified model.

    Each weight covers the parameter spread (sampled parameters, refits) plus, with
    ``options.structure``, the structural error that a model error model finds in the model's
    residuals on its estimation data (the same logs, signals and detrending as the fit).  A model
    whose residuals cannot be modelled (an unstable predictor, too few samples) keeps the
    variance part and says why in ``weight.structure["skipped"]``.

    Parameters
    ----------
    ident : Identification
    dataset : Dataset
        The logs ``ident`` was identified from.
    options : UncertaintyOptions, optional
    map : callable, optional
        Where the refits on single logs and the model error models run: ``map(fn, items)`` ->
        results in order (see :mod:`sysid.parallel`); default: one after the other in this
        process.  The weights are the same whatever the map.
    progress : callable, optional
        Called with a :class:`~sysid.progress.ProgressEvent` of the stage ``"uncertainty"`` when
        it begins and after each model (:mod:`sysid.progress`).

    Returns
    -------
    ModelWeights
        With keys ``tilt``, ``wheel``, ``motor``, ``theta1_u1``, ``theta2_u2``, ``psi_theta1``,
        ``psi_theta2`` (those identified).
    """
    o = options or UncertaintyOptions()
    detrend = ident.options.detrend

    def prepared(data):
        return data if detrend == "none" else data.detrend(detrend)

    if map is None:
        map, fit_options = builtins.map, ident.options
    else:  # the search display prints in this process only
        fit_options = replace(ident.options, pem=replace(ident.options.pem, display=None))
    # every model's refits and model error model at once (the map may run them side by side),
    # taken model by model; the largest units (the error models) first
    refit_units = [(f, prepared(data)) for f in ident.fitted if o.refits
                   for data in _refit_units(f, dataset, o.min_refit_samples)]
    tasks = [("error model", (f.result, prepared(f.row.select(dataset)), o.error_criterion))
             for f in ident.fitted] if o.structure else []
    tasks += [("refit", (f.key, fit_options, f.result, data)) for f, data in refit_units]
    step = Stage(progress, "uncertainty", len(ident.fitted))
    done = iter(map(_weight_unit, tasks))
    error_models = {f.key: next(done) for f in ident.fitted} if o.structure else {}
    out = {}
    for f in ident.fitted:
        # a log too poor to fit alone (None) does not enter the spread
        refits = [r for r in (next(done) for g, _ in refit_units if g is f) if r is not None]
        mem = error_models.get(f.key)
        skipped = mem if isinstance(mem, str) else None
        mem = None if skipped is not None else mem
        for i, key in enumerate(f.row.entries):
            w = uncertainty(f.result, refits=refits, model_error=mem, order=o.order, domain=o.domain, kind=o.kind,
                            confidence=o.confidence, n_samples=o.n_samples, seed=o.seed, input=i)
            out[key] = w if skipped is None else replace(w, structure={"skipped": skipped})
        step(f.label)
    return ModelWeights(out, o)
