"""Measures of how well a model fits data: fit % and the information criteria.

Pure functions of numbers and arrays (numpy only, nothing else of sysid), so that the estimators
(which report them for their own fits) and :mod:`sysid.validate` (which computes them on any data)
share one definition without depending on each other.
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_percent", "fpe", "aic", "bic"]

_LOG_2PI_PLUS_1 = np.log(2 * np.pi) + 1  # the Gaussian log-likelihood's constant per sample


def fit_percent(y, yhat):
    """NRMSE fit in percent: ``100 (1 - |y - yhat| / |y - mean(y)|)``.

    Parameters
    ----------
    y, yhat : array_like
        Measured and predicted (or simulated) output, any shape (flattened).

    Returns
    -------
    float
        100 for a perfect fit, 0 for the mean's, negative below that; NaN for a constant ``y``.

    Examples
    --------
    >>> fit_percent([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    100.0
    >>> fit_percent([1.0, 2.0, 3.0], [2.0, 2.0, 2.0])
    0.0
    """
    y, yhat = np.ravel(y), np.ravel(yhat)
    den = np.linalg.norm(y - y.mean())
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den)) if den > 0 else float("nan")


def fpe(loss, n_params, n_samples):
    """Akaike's final prediction error (MATLAB's definition): ``V (1 + p/N) / (1 - p/N)``.

    ``loss`` is ``V = (1/N) sum eps^2``, ``n_params`` ``p``, ``n_samples`` ``N``.
    """
    p, N = n_params, n_samples
    return loss * (1 + p / N) / (1 - p / N)


def aic(loss, n_params, n_samples):
    """Akaike's information criterion (MATLAB's definition): ``N log V + 2 p + N (log 2 pi + 1)``."""
    p, N = n_params, n_samples
    return N * np.log(loss) + 2 * p + N * _LOG_2PI_PLUS_1


def bic(loss, n_params, n_samples):
    """Bayesian information criterion (MATLAB's definition): ``N log V + p log N + N (log 2 pi + 1)``."""
    p, N = n_params, n_samples
    return N * np.log(loss) + p * np.log(N) + N * _LOG_2PI_PLUS_1
