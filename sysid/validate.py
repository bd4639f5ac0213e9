"""Validation: fit to data (``compare``), residual analysis (``resid``), order selection.

``compare(model, data, horizon=1)`` is the one-step-ahead fit, ``horizon=np.inf`` the simulation
fit, any positive integer a k-step fit (as MATLAB's ``compare``).  Fit % is the normalised root
mean square error measure ``100 (1 - |y - y_hat| / |y - mean(y)|)`` per experiment.

``resid`` computes the residual autocorrelation and the cross-correlation with each input at
lags ``-max_lag .. max_lag``, the 99 % bounds ``2.576 / sqrt(N)``, and the Ljung-Box test of
``statsmodels``.  On closed-loop data residuals are correlated with *future* inputs through the
feedback (negative lags), so the verdict only looks at lags ``k >= 1`` (input leading residual).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats
from statsmodels.stats.diagnostic import acorr_ljungbox

from .data import IOData
from .errors import DataError, InputError, check_choice

__all__ = ["compare", "CompareResult", "resid", "ResidResult", "select_order", "fit_percent"]


def fit_percent(y, yhat):
    """NRMSE fit in percent: ``100 (1 - |y - yhat| / |y - mean(y)|)``."""
    y, yhat = np.ravel(y), np.ravel(yhat)
    den = np.linalg.norm(y - y.mean())
    return float(100.0 * (1.0 - np.linalg.norm(y - yhat) / den)) if den > 0 else float("nan")


def _check(model, data):
    if not isinstance(data, IOData):
        raise DataError(f"data must be IOData, got {type(data).__name__}")
    nu = getattr(model, "nu", 1)
    if data.nu != nu or data.ny != 1:
        raise DataError(f"the model takes {nu} input(s) and 1 output; the data have {data.nu} and {data.ny}")


@dataclass(frozen=True)
class CompareResult:
    """Fit per experiment of a model on data."""

    horizon: float
    fits: tuple
    experiment_names: tuple
    predictions: tuple

    @property
    def fit(self):
        """Fit over all experiments together, %."""
        return float(np.mean(self.fits)) if self.fits else float("nan")


def compare(model, data, *, horizon):
    """Fit % of ``model`` on ``data`` per experiment.

    Parameters
    ----------
    model : PolynomialModel or ProcessModel
    data : IOData
    horizon : int or numpy.inf
        1 for one-step prediction, k for k-step, ``numpy.inf`` for simulation (explicit: no default).

    Returns
    -------
    CompareResult
    """
    _check(model, data)
    fits, preds = [], []
    for y, u in data:
        yhat = model.predict(y[:, 0], u, horizon=horizon)
        preds.append(yhat)
        fits.append(fit_percent(y[:, 0], yhat))
    return CompareResult(float(horizon), tuple(fits), data.experiment_names, tuple(preds))


@dataclass(frozen=True)
class ResidResult:
    """Residual analysis of a model on data.

    Attributes
    ----------
    lags : ndarray
        ``0 .. max_lag`` for the autocorrelation.
    autocorrelation : ndarray
        Normalised, lag 0 = 1.
    cross_lags : ndarray
        ``-max_lag .. max_lag``; positive lag k: input at t - k vs residual at t.
    cross_correlation : ndarray (n_inputs, 2 max_lag + 1)
    bound : float
        99 % confidence bound of a white sequence, ``2.576 / sqrt(N)``.
    ljung_box_p : float
        p-value of the Ljung-Box statistic at ``max_lag``.
    white : bool
    independent : bool
        No significant correlation with past inputs (lags 1 .. max_lag).
    verdict : str
    """

    lags: np.ndarray
    autocorrelation: np.ndarray
    cross_lags: np.ndarray
    cross_correlation: np.ndarray
    bound: float
    ljung_box_p: float
    white: bool
    independent: bool
    verdict: str
    n_samples: int


def _xcorr(a, b, max_lag):
    """Normalised correlation of a(t) with b(t - k), k = -max_lag..max_lag, over concatenated segments."""
    out = np.zeros(2 * max_lag + 1)
    for k in range(-max_lag, max_lag + 1):
        num = 0.0
        for x, w in zip(a, b):
            if k >= 0:
                num += x[k:] @ w[: len(w) - k] if k < len(x) else 0.0
            else:
                num += x[: len(x) + k] @ w[-k:] if -k < len(x) else 0.0
        out[k + max_lag] = num
    norm = np.sqrt(sum(x @ x for x in a) * sum(w @ w for w in b))
    return out / norm if norm > 0 else out


def resid(model, data, *, max_lag=25, alpha=0.01):
    """Residual tests of ``model`` on ``data`` (prediction errors per experiment, each from rest).

    Parameters
    ----------
    model : PolynomialModel or ProcessModel
    data : IOData
    max_lag : int
        Largest lag of the correlation functions and of the Ljung-Box test.
    alpha : float
        Significance level (0.01: 99 % bounds).

    Returns
    -------
    ResidResult
    """
    _check(model, data)
    if not (isinstance(max_lag, int) and max_lag >= 1):
        raise InputError(f"max_lag must be a positive integer, got {max_lag!r}")
    skip = max_lag  # the first samples carry the initial-condition transient
    eps, us = [], []
    for y, u in data:
        if len(y) <= 2 * skip:
            continue
        e = model.prediction_error(y[:, 0], u)[skip:]
        eps.append(e - e.mean())
        us.append(u[skip:] - u[skip:].mean(axis=0))
    if not eps:
        raise DataError(f"every experiment is shorter than {2 * skip + 1} samples: no residual analysis")
    N = sum(len(e) for e in eps)
    ac = _xcorr(eps, eps, max_lag)[max_lag:]
    xc = np.array([_xcorr(eps, [u[:, j] for u in us], max_lag) for j in range(data.nu)])
    z = stats.norm.ppf(1 - alpha / 2)
    bound = z / np.sqrt(N)
    lb = acorr_ljungbox(np.concatenate(eps), lags=[max_lag], return_df=True)
    p = float(lb["lb_pvalue"].iloc[0])
    outside_ac = int(np.sum(np.abs(ac[1:]) > bound))
    white = p >= alpha
    past = xc[:, max_lag + 1 :]
    outside_xc = int(np.sum(np.abs(past) > bound))
    independent = outside_xc <= max(1, int(0.02 * past.size))
    parts = []
    parts.append("white" if white else f"not white (Ljung-Box p={p:.1g}, {outside_ac}/{max_lag} lags out)")
    parts.append("independent of past input" if independent
                 else f"correlated with past input ({outside_xc}/{past.size} lags out)")
    verdict = ("pass: " if white and independent else "fail: ") + ", ".join(parts)
    return ResidResult(np.arange(max_lag + 1), ac, np.arange(-max_lag, max_lag + 1), xc, float(bound), p,
                       bool(white), bool(independent), verdict, N)


def select_order(data, *, structure, grid, criterion="aic", nk=1, options=None):
    """Order selection by an information criterion (like MATLAB's ``arxstruc``/``selstruc``).

    Parameters
    ----------
    data : IOData
    structure : {"arx", "armax"}
    grid : iterable of tuples
        ``(na, nb)`` for ARX, ``(na, nb, nc)`` for ARMAX.
    criterion : {"aic", "bic", "fpe"}
    nk : int
    options : PEMOptions, optional

    Returns
    -------
    best : tuple
        The orders with the smallest criterion.
    table : list of (orders, value)
        Every order tried with its criterion value, sorted best first.
    """
    from .estimate import PolySpec, pem

    check_choice("structure", structure, ("arx", "armax"))
    check_choice("criterion", criterion, ("aic", "bic", "fpe"))
    rows = []
    for orders in grid:
        orders = tuple(orders)
        if structure == "arx":
            na, nb = orders
            spec = PolySpec("arx", na=na, nb=nb, nk=nk)
        else:
            na, nb, nc = orders
            spec = PolySpec("armax", na=na, nb=nb, nc=nc, nk=nk)
        r = pem(data, spec, options=options)
        rows.append((orders, float(getattr(r, criterion))))
    if not rows:
        raise InputError("grid is empty")
    rows.sort(key=lambda t: t[1])
    return rows[0][0], rows
