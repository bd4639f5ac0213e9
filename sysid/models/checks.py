"""Whether identified models can carry a design: the models that are unconverged or unbounded.

:func:`design_blockers` is a pure function of the models (and, when known, how each search
ended); the design stage refuses to design from a model it names.  It does not judge how well a
model fits (the fit % and the residual tests do): it names a model whose numbers the logs did not
determine, so that a controller designed from it would be designed from noise.

* a value that is not finite (a coefficient, a gain, a time constant, a delay, the noise
  variance, a variance of the covariance);
* a process model's gain or time constant whose standard error exceeds the value itself
  (relative standard error above :data:`MAX_RELATIVE_SE`: e.g. ``T = 0.0001 +- 1.6e16 s``); the
  yaw-rate model's time constant far below one sample (:data:`LAG_BELOW_SAMPLE`) is not judged so:
  the yaw rate from the wheel rates is a kinematic static gain, the loss does not depend on its lag
  there and that lag's standard error is unbounded whatever the data;
* a polynomial model's coefficient whose standard error exceeds :data:`MAX_COEFFICIENT_SE`
  times ``max(1, |value|)`` (the coefficients of a well-determined model are of order one and
  known to a fraction of that);
* a search that ended otherwise than converged (``terminations``: ``"max_iter reached"`` ...);
* models of different sampling intervals (one design has one sampling period).
"""

from __future__ import annotations

import math

import numpy as np

from .polynomial import PolynomialModel
from .process import ProcessModel

__all__ = ["LAG_BELOW_SAMPLE", "MAX_COEFFICIENT_SE", "MAX_RELATIVE_SE", "design_blockers", "terminations_of"]

MAX_RELATIVE_SE = 1.0
"""Largest standard error of a process model's gain or time constant, relative to the value."""
KINEMATIC = ("psi",)
"""Models that may be a static gain (the yaw rate from the wheel rates, ``(r/b)(theta2_dot - theta1_dot)``)."""
LAG_BELOW_SAMPLE = 0.1
"""A process model's time constant below this many sampling periods is not judged by its standard error."""
MAX_COEFFICIENT_SE = 10.0
"""Largest standard error of a polynomial coefficient, relative to ``max(1, |value|)``."""


def _finite(values):
    return all(math.isfinite(float(v)) for v in np.ravel(values))


def _process_blockers(key, m):
    out = []
    for i, name in enumerate(m.input_names):
        label = key if m.nu == 1 else f"{key} ({name})"
        values = {"K": m.K[i], "T": m.T[i], "delay": m.delay[i]}
        bad = [k for k, v in values.items() if not math.isfinite(v)]
        if bad:
            out.append(f"{label}: {', '.join(f'{k} = {values[k]}' for k in bad)} is not finite")
            continue
        for what, v, se, unit in (("K", m.K[i], m.K_std[i], ""), ("T", m.T[i], m.T_std[i], " s")):
            if math.isnan(se):
                continue  # not estimated (no covariance): nothing to judge
            if what == "T" and key in KINEMATIC and abs(v) < LAG_BELOW_SAMPLE * float(m.Ts):
                # the yaw rate from the wheel rates is a kinematic relation, a static gain r/b: its lag far
                # below one sample (the discrete pole exp(-Ts/T) is 0 to the last digit) leaves the loss
                # flat in T, so T's linearised standard error is unbounded whatever the data say; the
                # gain K is judged above.  (A motor's lag below a sample is no motor: still judged.)
                continue
            if not math.isfinite(se) or se > MAX_RELATIVE_SE * abs(v):
                rel = se / abs(v) if v != 0 else math.inf
                out.append(f"{label}: {what} = {v:.4g} +- {se:.2g}{unit} (relative standard error {rel:.2g} > "
                           f"{MAX_RELATIVE_SE:g}): the logs do not determine it")
    if not math.isfinite(m.noise_variance):
        out.append(f"{key}: the noise variance {m.noise_variance} is not finite")
    if m.cov is not None and not _finite(m.cov):
        out.append(f"{key}: its covariance holds values that are not finite")
    return out


def _polynomial_blockers(key, m):
    for name in "ABCDF":
        if not _finite(getattr(m, name)):
            return [f"{key}: the polynomial {name} holds values that are not finite"]
    out = []
    if not math.isfinite(m.noise_variance):
        out.append(f"{key}: the noise variance {m.noise_variance} is not finite")
    if m.cov is not None:
        if not _finite(m.cov):
            return out + [f"{key}: its covariance holds values that are not finite"]
        values, std = m.parameters, m.std
        bound = MAX_COEFFICIENT_SE * np.maximum(1.0, np.abs(values))
        wild = np.flatnonzero(std > bound)
        if len(wild):
            j = int(wild[np.argmax(std[wild] / bound[wild])])
            out.append(f"{key}: {len(wild)} coefficient(s) unbounded, e.g. {m.parameter_names[j]} = {values[j]:.4g} "
                       f"+- {std[j]:.2g} (standard error above {MAX_COEFFICIENT_SE:g} x max(1, |value|)): the logs "
                       "do not determine them")
    return out


def design_blockers(models, *, terminations=None):
    """Why the ``models`` cannot carry a design: one line per model that is unconverged or unbounded
    (empty when every model can).

    Parameters
    ----------
    models : dict
        key -> :class:`~sysid.models.PolynomialModel` or :class:`~sysid.models.ProcessModel`
        (:func:`sysid.load_models`, :func:`sysid.load_models_from_identification`).
    terminations : dict, optional
        key -> how the model's search ended (``PEMResult.termination``; :func:`terminations_of`);
        a search that did not end ``"converged ..."`` blocks the design.  Keys missing: not judged.

    Returns
    -------
    list of str
        ``"motor: T = 0.0001 +- 1.6e+16 s (relative standard error 1.6e+20 > 1): the logs do not
        determine it"``, in the order of ``models``.
    """
    out = []
    terminations = terminations or {}
    rates = {key: float(m.Ts) for key, m in models.items() if hasattr(m, "Ts")}
    if len(rates) > 1 and max(rates.values()) - min(rates.values()) > 1e-9 * max(rates.values()):
        listed = ", ".join(f"{key} {ts:g} s" for key, ts in rates.items())
        out.append(f"the models' sampling intervals differ ({listed}): one design has one sampling period")
    for key, m in models.items():
        if isinstance(m, ProcessModel):
            out += _process_blockers(key, m)
        elif isinstance(m, PolynomialModel):
            out += _polynomial_blockers(key, m)
        ended = terminations.get(key)
        if ended is not None and not str(ended).startswith("converged"):
            out.append(f"{key}: the search did not converge ({ended})")
    return out


def terminations_of(ident):
    """key -> how each search of an :class:`~sysid.identify.Identification` ended (for
    :func:`design_blockers`)."""
    return {f.key: getattr(f.result, "termination", None) for f in ident.fitted}
