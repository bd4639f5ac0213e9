"""models.json: the document the identification stage writes, and reading it back.

The document (:func:`models_document`)::

    {"Ts": 0.005,
     "models": {"tilt": {...}, "wheel": {...}, "motor": {...},
                "yaw": {"theta1_u1": {...}, "theta2_u2": {...}, "psi_theta1": {...}, "psi_theta2": {...}}},
     "skipped": [{"model": "yaw", "reason": "no yaw logs"}, ...],
     "signal_levels": {"u": ..., "phi_dot": ..., "theta_dot": ...},
     "options": {...}}

Where each model stands and what it is come from :data:`sysid.model_table.MODEL_TABLE`: a
polynomial model is its :meth:`~sysid.models.PolynomialModel.to_dict`, a process model one
:meth:`~sysid.models.ProcessModel.entry` per input (a joint fit of several inputs adds its joint
covariance to each), both with their validation on the estimation data.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model_table import MODEL_TABLE
from ..models import PolynomialModel, ProcessModel

__all__ = ["models_document", "load_models", "load_models_from_identification", "load_signal_levels"]

_COUNT = {2: "two", 3: "three"}


def _entries(fitted):
    """The models.json entries of one :class:`~sysid.identify.FittedModel`: entry name -> dict."""
    row, r = fitted.row, fitted.result
    validation = {"residuals": fitted.verdict, "files": list(fitted.files)}
    if row.polynomial:
        d = r.to_dict()
        d.update(fit_percent=fitted.fit_1step, fit_simulation_percent=fitted.fit_sim, **validation)
        return {row.entries[0]: d}
    out = {}
    for i, name in enumerate(row.entries):
        e = r.model.entry(i, fit_percent=fitted.fit_1step)
        e.update(**validation, iterations=r.iterations)
        if len(row.entries) > 1:
            e["joint_fit"] = f"{row.signals} (one {_COUNT.get(len(row.entries), len(row.entries))}-input fit)"
            e["covariance_joint"] = r.model.cov.tolist() if r.model.cov is not None else None
        out[name] = e
    return out


def models_document(ident):
    """The models.json document of an :class:`~sysid.identify.Identification`."""
    models = {}
    for f in ident.fitted:
        f.row.section(models, create=True).update(_entries(f))
    return {"Ts": ident.Ts, "models": models, "skipped": [s.to_dict() for s in ident.skipped],
            "signal_levels": ident.levels, "options": ident.options.to_dict()}


def _model(row, section):
    """The model of ``row`` from its entries in ``section`` (None when one is missing)."""
    if not all(name in section for name in row.entries):
        return None
    entries = [section[name] for name in row.entries]
    if row.polynomial:
        return PolynomialModel.from_dict(entries[0])
    if len(entries) == 1:
        return ProcessModel.from_dict(entries[0])
    first = entries[0]
    cov = first.get("covariance_joint")
    return ProcessModel(K=tuple(e["K"] for e in entries), T=tuple(e["T"] for e in entries),
                        delay=tuple(e["delay"] for e in entries), Ts=first["Ts"],
                        noise_variance=first.get("noise_variance", 0.0), cov=None if cov is None else np.asarray(cov),
                        input_names=tuple(e["input"] for e in entries), output_name=first["output"])


def _read(path):
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(doc, dict) or "models" not in doc:
        raise InputError(f"{path}: expected a models.json with a 'models' key")
    return doc


def load_models(path):
    """Read a models.json: ``{"tilt": PolynomialModel, "wheel": ..., "theta1_u1": ProcessModel, ...,
    "psi": ProcessModel (two inputs)}``, keyed as :data:`~sysid.model_table.MODEL_TABLE`."""
    models = _read(path)["models"]
    out = {}
    for key, row in MODEL_TABLE.items():
        model = _model(row, row.section(models))
        if model is not None:
            out[key] = model
    return out


def load_models_from_identification(ident):
    """The model objects of an :class:`~sysid.identify.Identification`, keyed as :func:`load_models` keys them."""
    return {f.key: f.result.model for f in ident.fitted}


def load_signal_levels(path):
    """The ``signal_levels`` of a models.json (None when it has none, e.g. no balance logs)."""
    return _read(path).get("signal_levels")
