"""uncertainty.json read back and checked against its schema (:func:`load_weights`).

The document (:meth:`sysid.weights.ModelWeights.to_dict`) keys its weights as models.json keys
its models (``models.tilt``, ``models.yaw.psi_theta1``, ...); each weight is a transfer function
``numerator / denominator`` (descending powers of ``s``, or of ``z`` with its ``Ts``), its kind
and domain, and the envelope it covers.  What the analysis and the synthesis read of it is
checked where it is read: every entry a known model's, the kinds and domains known, the
coefficients finite numbers, the weight stable (denominator roots in the left half-plane, or
inside the unit circle), a discrete weight's Ts a positive number, the envelope finite and >= 0
on as many frequencies as it has.
"""

from __future__ import annotations

import numpy as np

from ..model_table import ENTRY_ROWS, MODEL_TABLE
from .jsondoc import DocumentError, integer, mapping, number, numbers, read_json, text

__all__ = ["check_weights_document", "load_weights"]

WHAT = "an uncertainty.json written by identify"
KINDS = ("multiplicative", "additive")
DOMAINS = ("continuous", "discrete")
MAX_ORDER = 10  # identify's --weight-order is 1 to 3


def _entry(path, where, w):
    mapping(w, where, path=path)
    for key in ("numerator", "denominator", "domain"):
        if key not in w:
            raise DocumentError(path, where, f"lacks the key {key!r} (a weight is numerator / denominator in its "
                                             "domain)")
    text(w.get("kind", "multiplicative"), f"{where}.kind", path=path, choices=KINDS)
    domain = text(w["domain"], f"{where}.domain", path=path, choices=DOMAINS)
    if "order" in w:
        integer(w["order"], f"{where}.order", path=path, low=0, high=MAX_ORDER)
    num = numbers(w["numerator"], f"{where}.numerator", path=path, max_len=MAX_ORDER + 1)
    den = numbers(w["denominator"], f"{where}.denominator", path=path, max_len=MAX_ORDER + 1)
    if den[0] == 0:
        raise DocumentError(path, f"{where}.denominator[0]", "must not be 0 (the leading coefficient)")
    if len(num) > len(den):
        raise DocumentError(path, f"{where}.numerator", f"has {len(num)} coefficients, more than the denominator's "
                                                      f"{len(den)} (an improper weight)")
    poles = np.roots(den) if len(den) > 1 else np.zeros(0)
    if domain == "discrete":
        if w.get("Ts") is None:
            raise DocumentError(path, f"{where}.Ts", "is missing: a discrete weight needs its sampling interval")
        number(w["Ts"], f"{where}.Ts", path=path, low=0.0, low_open=True, high=10.0)
        unstable = np.abs(poles) >= 1
    else:
        if w.get("Ts") is not None:
            raise DocumentError(path, f"{where}.Ts", f"must be null for a continuous weight, got {w['Ts']!r}")
        unstable = poles.real >= 0
    if unstable.any():
        raise DocumentError(path, f"{where}.denominator", f"has an unstable root ({complex(poles[unstable][0]):.4g}): "
                                                        "a weight must be stable")
    if "envelope" in w or "frequencies" in w:
        f = numbers(w.get("frequencies"), f"{where}.frequencies", path=path, low=0.0)
        e = numbers(w.get("envelope"), f"{where}.envelope", path=path, low=0.0)
        if len(f) != len(e):
            raise DocumentError(path, f"{where}.envelope", f"has {len(e)} values for {len(f)} frequencies")


def check_weights_document(doc, *, path=None):
    """Raise :class:`~sysid.io.jsondoc.DocumentError` unless ``doc`` is an uncertainty.json document
    (module docstring); ``path``: the file named in the messages."""
    mapping(doc, "", path=path)
    models = mapping(doc.get("models"), "models", path=path)
    groups = {row.group for row in MODEL_TABLE.values() if row.group}
    known = ", ".join(ENTRY_ROWS)
    for key, value in models.items():
        entries = mapping(value, f"models.{key}", path=path).items() if key in groups else [(None, value)]
        for sub, w in entries:
            name = key if sub is None else sub
            where = f"models.{key}" if sub is None else f"models.{key}.{sub}"
            row = ENTRY_ROWS.get(name)
            if row is None or (row.group or None) != (key if sub is not None else None):
                raise DocumentError(path, where, f"is not a model's weight (uncertainty.json holds {known})")
            _entry(path, where, w)


def load_weights(path):
    """The uncertainty.json at ``path`` read once and checked (:func:`check_weights_document`): the
    document, as :func:`sysid.analysis.robust_stability` and :func:`sysid.synthesis.synthesize` take
    it."""
    doc = read_json(path, what=WHAT)
    check_weights_document(doc, path=path)
    return doc
