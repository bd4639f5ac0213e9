"""``analysis.json``: the analysis stage's results as one document.

The robust-stability numbers sit at the top (``mu_peak``, ``mu_peak_frequency`` in rad/s,
``mu_lower_peak``, ``mu_band`` as ``[[w_lo, w_hi], ...]`` in rad/s, ``robust_margin``), beside
``stability_margins`` and ``singular_values`` of the frequency analysis, ``time_responses`` (the
metrics), ``family`` (robustness on perturbed copies of a twin robot; ``null`` until computed) and
the full ``frequency`` and ``robust`` documents.
"""

from __future__ import annotations

__all__ = ["analysis_document", "ROBUST_KEYS"]

ROBUST_KEYS = ("mu_peak", "mu_peak_frequency", "mu_lower_peak", "mu_band", "robust_margin")


def analysis_document(frequency, robust=None, time=None, *, family=None, anti_windup=None):
    """The JSON-able ``analysis.json`` of a :class:`~sysid.analysis.frequency.FrequencyAnalysis`,
    an optional :class:`~sysid.analysis.robust.RobustStability` (None without uncertainty weights)
    and an optional :class:`~sysid.analysis.time.TimeAnalysis`; ``family`` and ``anti_windup``
    (a synthesised controller's :func:`~sysid.synthesis.windup_demonstration`) are their
    documents, included only when given."""
    fa = frequency.to_dict()
    rs = robust.to_dict() if robust is not None else None
    doc = {key: (rs[key] if rs is not None else None) for key in ROBUST_KEYS}
    doc.update(stability_margins=fa["stability_margins"], singular_values=fa["singular_values"],
               time_responses=time.to_dict() if time is not None else None, family=family,
               frequency={k: v for k, v in fa.items() if k not in ("stability_margins", "singular_values")},
               robust=rs)
    if anti_windup is not None:
        doc["anti_windup"] = anti_windup
    return doc
