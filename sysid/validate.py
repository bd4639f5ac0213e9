"""Validation: fit to data (``compare``), residual analysis (``resid``), order selection.

``compare(model, data, horizon=1)`` is the one-step-ahead fit, ``horizon=np.inf`` the simulation
fit, any positive integer a k-step fit (as MATLAB's ``compare``).  Fit % is the normalised root
mean square error measure ``100 (1 - |y - y_hat| / |y - mean(y)|)`` per experiment.

``resid`` computes the residual autocorrelation and the cross-correlation with each input at
lags ``-max_lag .. max_lag``, the ``1 - alpha`` bounds ``z / sqrt(N_eff)``, and the Ljung-Box
test.  On closed-loop data residuals are correlated with *future* inputs through the feedback
(negative lags), so the verdict only looks at lags ``k >= 1`` (input leading residual).

Initial conditions
------------------
Every experiment (segment) starts from an unknown state.  By default (``initial="estimate"``,
as MATLAB's ``resid`` and ``compare`` and as the estimators here) both functions estimate the
initial states per experiment by least squares on the free responses, with the machinery the
estimator uses (:func:`sysid.estimate.engine.evaluate`; for a process model one state per
input, ``c_i a_i^t``): the prediction errors are then the part of the zero-state errors that no
initial state explains.  No sample is discarded, however slow the predictor's poles (a noise
root at 0.95 needs hundreds of samples to forget a wrong state; a fixed skip of ``max_lag``
samples leaves that transient in the residuals and the true model fails the whiteness test).
``initial="zero"`` takes zero initial states and discards, per experiment, a transient of
``skip`` samples (default: until the slowest predictor pole has decayed to 1e-4).

Degrees of freedom
------------------
The estimated states remove ``n_ic`` directions per experiment from the residuals, and the
mean removal one more.  Those directions are smooth free responses, so besides taking
``n_ic + 1`` samples' worth of degrees of freedom they bias the autocorrelation of white
residuals by about ``-n_ic / N`` at small lags, which over tens of experiments (a log cut by
link gaps) would inflate the Ljung-Box statistic.  ``resid`` computes both effects exactly from
the projections (the statistic uses the autocorrelation minus its mean under whiteness and
``N_eff``, about ``N - sum(n_ic + 1)``), so the true model is rejected at the rate ``alpha``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal, stats

from .data import IOData
from .errors import DataError, InputError, check_choice
from .estimate import PolySpec, engine, pem
from .estimate.threads import single_blas_thread
from .metrics import fit_percent
from .models.process import ProcessModel

__all__ = ["compare", "CompareResult", "resid", "ResidResult", "select_order", "OrderSelection", "INITIAL"]

INITIAL = ("estimate", "zero")
"""Valid ``initial`` options of :func:`compare` and :func:`resid`."""


def _check(model, data):
    if not isinstance(data, IOData):
        raise DataError(f"data must be IOData, got {type(data).__name__}")
    nu = getattr(model, "nu", 1)
    if data.nu != nu or data.ny != 1:
        raise DataError(f"the model takes {nu} input(s) and 1 output; the data have {data.nu} and {data.ny}")
    Ts = getattr(model, "Ts", None)
    if Ts is not None and abs(Ts - data.Ts) > 1e-9 * max(Ts, data.Ts):
        raise DataError(f"the model's sampling interval Ts = {Ts:g} s is not the data's ({data.Ts:g} s): a model is "
                        "compared only with data sampled as it was identified")


def _is_process(model):
    return isinstance(model, ProcessModel)


def _check_horizon(horizon):
    ok = horizon == np.inf
    if not ok:
        try:
            ok = float(horizon).is_integer() and horizon >= 1
        except (TypeError, ValueError):
            ok = False
    if not ok:
        raise InputError(f"horizon must be a positive integer or numpy.inf, got {horizon!r}")


# --- initial states -------------------------------------------------------------------------

def _delay_and_b(B):
    """``(nk, nb)`` of a numerator in powers of q^-1 (an all-zero B keeps one zero coefficient)."""
    nz = np.flatnonzero(B)
    nk = int(nz[0]) if len(nz) else len(B) - 1
    return nk, len(B) - nk


def _predictor_spec(model):
    """An engine structure and parameter vector whose one-step predictor is the model's.

    ARX/ARMAX (``D = F = 1``) and OE/BJ (``A = 1``) map onto themselves.  A general model
    ``A y = B/F u + C/D e`` has the predictor ``eps = (A D F y - D B u) / (C F)``: an ARMAX
    predictor (its initial states span those of the original filters).
    """
    A, B, C, D, F = model.A, model.B, model.C, model.D, model.F
    if len(D) == 1 and len(F) == 1:
        structure = "armax"
    elif len(A) == 1:
        structure = "bj"
    else:
        A, B, C = np.convolve(np.convolve(A, D), F), np.convolve(D, B), np.convolve(C, F)
        D = F = np.ones(1)
        structure = "armax"
    nk, nb = _delay_and_b(B)
    spec = PolySpec(structure, na=len(A) - 1 if structure == "armax" else 0, nb=nb, nc=len(C) - 1,
                    nd=len(D) - 1 if structure == "bj" else 0, nf=len(F) - 1 if structure == "bj" else 0, nk=nk)
    return spec, spec.pack(A, B, C, D, F)


def _simulation_spec(model):
    """The output-error structure ``y = B/(A F) u + e`` of the model's simulation."""
    AF = np.convolve(model.A, model.F)
    nk, nb = _delay_and_b(model.B)
    spec = PolySpec("oe", nb=nb, nf=len(AF) - 1, nk=nk)
    return spec, spec.pack([1.0], model.B, [1.0], [1.0], AF)


def _engine_errors(spec, theta, y, u):
    """Prediction errors of one experiment with least-squares initial states, and their number."""
    ev = engine.evaluate(spec, theta, [(y, u)], jacobian=False, initial="estimate")
    return ev.eps, int(ev.n_ic)


def _orthonormal(M, rtol=1e-10):
    """Orthonormal basis of the column space of ``M`` (singular values below ``rtol`` times the largest dropped)."""
    if M.shape[1] == 0:
        return M
    U, sv, _ = np.linalg.svd(M, full_matrices=False)
    keep = sv > sv[0] * rtol if sv[0] > 0 else np.zeros(len(sv), bool)
    return U[:, keep]


def _free_response_basis(spec, theta, n):
    """Orthonormal basis ``(n, r)`` of the predictor's free responses over ``n`` samples: the
    directions the estimated initial states remove from the residuals (the engine's own)."""
    return _orthonormal(engine.free_responses(spec, theta, n))


def _process_fit(model, y, U):
    """Output of a process model with its initial states estimated on one experiment.

    Each input's filter ``K (1 - a) q^-d-1 / (1 - a q^-1)`` (``a = exp(-Ts / T)``) adds the free
    response ``c_i a_i^(t - start)`` once every delay line holds in-experiment inputs, i.e. from
    sample ``start = max(d_i) + 2`` on (as in :func:`sysid.estimate.process_model`).  The
    ``c_i`` are fitted by least squares on those samples.  The first ``start`` samples depend on
    inputs before the experiment; they keep the zero-state output ``G u`` (a free response
    extrapolated backwards would grow as ``a^-t``).

    Returns
    -------
    yhat : ndarray (N,)
        ``G u``, plus ``sum_i c_i a_i^(t - start)`` from sample ``start`` on; output unit.
    start : int
        First sample the fit used.
    basis : ndarray (N, n_ic)
        Orthonormal basis of the free responses (zero before ``start``); ``n_ic`` is its rank,
        the degrees of freedom the states take.
    """
    yhat = model.simulate(U)
    n = len(y)
    start = min(max(int(np.floor(d / model.Ts + 1e-9)) + 2 for d in model.delay), n)
    basis = np.zeros((n, 0))
    if n - start == 0:
        return yhat, start, basis
    t = np.arange(n - start, dtype=float)
    Q = _orthonormal(np.column_stack([np.exp(-model.Ts / T) ** t for T in model.T]))
    yhat[start:] += Q @ (Q.T @ (y[start:] - yhat[start:]))
    basis = np.zeros((n, Q.shape[1]))
    basis[start:] = Q
    return yhat, start, basis


def _one_step_errors(model, y, U, initial):
    """One-step prediction errors of one experiment: ``(eps, lead, n_ic, basis)``.

    ``lead`` samples at the start carry no usable residual (process models' delay lines);
    ``basis`` (N, r) is an orthonormal basis of the directions the estimated initial states
    removed from ``eps`` (``r`` columns; none with ``initial="zero"``), ``n_ic`` their number.
    """
    n = len(y)
    if _is_process(model):
        if initial == "zero":
            return model.prediction_error(y, U), 0, 0, np.zeros((n, 0))
        yhat, start, basis = _process_fit(model, y, U)
        return y - yhat, start, basis.shape[1], basis
    if initial == "zero":
        return model.prediction_error(y, U[:, 0]), 0, 0, np.zeros((n, 0))
    spec, theta = _predictor_spec(model)
    eps, n_ic = _engine_errors(spec, theta, y, U[:, 0])
    return eps, 0, n_ic, _free_response_basis(spec, theta, n)


_TRANSIENT_DECAY = 1e-4  # initial='zero' skips until the slowest predictor root has decayed to this share


def _zero_state_transient(model):
    """Samples until the zero-initial-state transient of the one-step predictor has decayed.

    The transient decays with the predictor's slowest pole (roots of ``C`` and ``F`` of a
    polynomial model, ``a_i = exp(-Ts / T_i)`` of a process model); the skip is the regressor
    length plus the samples it takes that pole to fall to 1e-4.

    Raises
    ------
    DataError
        A pole on the unit circle (an integrator in ``F``): the transient never decays.
    """
    if _is_process(model):
        order = max(int(np.floor(d / model.Ts + 1e-9)) + 2 for d in model.delay)
        rho = max(np.exp(-model.Ts / T) for T in model.T)
    else:
        order = max(len(p) for p in (model.A, model.B, model.C, model.D, model.F)) - 1
        rho = engine.slowest_root(model.C, model.F)
    if rho < 1e-3:
        return int(order)
    if rho >= 1.0 - 1e-9:
        raise DataError(f"the predictor has a pole of modulus {rho:.6f}: with initial='zero' its transient never "
                        "decays; use initial='estimate' or give skip")
    return int(order + np.ceil(np.log(_TRANSIENT_DECAY) / np.log(rho)))


# --- compare --------------------------------------------------------------------------------

@dataclass(frozen=True)
class CompareResult:
    """Fit per experiment of a model on data.

    Attributes
    ----------
    horizon : float
        Prediction horizon in samples (``inf``: simulation).
    fits : tuple of float
        Fit % per experiment.
    experiment_names : tuple of str
    predictions : tuple of ndarray
        Predicted (or simulated) output per experiment, output unit.
    initial : str
        How the initial states were handled (``"estimate"`` or ``"zero"``).
    """

    horizon: float
    fits: tuple
    experiment_names: tuple
    predictions: tuple
    initial: str = "estimate"

    @property
    def fit(self):
        """Mean of the experiments' fit %, each experiment counting once (not the fit of all pooled)."""
        return float(np.mean(self.fits)) if self.fits else float("nan")


def _predict(model, y, U, horizon, initial):
    if initial == "zero":
        return model.predict(y, U if _is_process(model) else U[:, 0], horizon=horizon)
    if _is_process(model):
        return _process_fit(model, y, U)[0]
    u = U[:, 0]
    if horizon == np.inf:
        if not model.is_stable():
            raise InputError("the model is unstable (A F has roots outside the unit circle): "
                             "simulation diverges; use horizon=k with a finite k")
        eps, _ = _engine_errors(*_simulation_spec(model), y, u)
        return y - eps
    eps, _ = _engine_errors(*_predictor_spec(model), y, u)
    k = int(horizon)
    if k == 1:
        return y - eps
    imp = np.zeros(k)
    imp[0] = 1.0
    hbar = signal.lfilter(model.C, np.convolve(model.A, model.D), imp)  # first k terms of H = C/(A D)
    return y - signal.lfilter(hbar, [1.0], eps)


def compare(model, data, *, horizon, initial="estimate"):
    """Fit % of ``model`` on ``data`` per experiment (as MATLAB's ``compare``).

    Parameters
    ----------
    model : PolynomialModel or ProcessModel
    data : IOData
        One output; as many inputs as the model.
    horizon : int or numpy.inf
        Prediction horizon in samples: 1 for one-step prediction, k for k-step, ``numpy.inf``
        for simulation (explicit: no default).
    initial : {"estimate", "zero"}
        ``"estimate"`` (default, as MATLAB's ``compare``): each experiment's initial states are
        estimated by least squares, so no sample is discarded and none carries a transient.
        For a finite horizon they are the one-step predictor's states (fitted to the one-step
        errors), and the k-step prediction is ``y - Hbar_k eps`` with those errors ``eps``
        (``Hbar_k`` the first k impulse-response terms of ``H = C/(A D)``); for simulation the
        states of ``B/(A F)`` are fitted to the simulation error ``y - G u``.  A process model
        (output error: every horizon is a simulation) gets one state per input, ``c_i a_i^t``.
        ``"zero"``: zero initial states and pre-sample signals (the fit then includes the
        transient).

    Returns
    -------
    CompareResult

    Raises
    ------
    InputError
        Bad horizon or ``initial``, or ``horizon=inf`` for an unstable model.
    DataError
        The data do not fit the model's inputs and outputs.
    """
    _check(model, data)
    check_choice("initial", initial, INITIAL)
    _check_horizon(horizon)
    fits, preds = [], []
    with single_blas_thread(data.N):  # thin least-squares problems: one BLAS thread is faster
        for y, U in data:
            yhat = _predict(model, y[:, 0], U, horizon, initial)
            preds.append(yhat)
            fits.append(fit_percent(y[:, 0], yhat))
    return CompareResult(float(horizon), tuple(fits), data.experiment_names, tuple(preds), initial)


# --- resid ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ResidResult:
    """Residual analysis of a model on data.

    Attributes
    ----------
    lags : ndarray
        ``0 .. max_lag`` for the autocorrelation, samples.
    autocorrelation : ndarray
        Normalised, lag 0 = 1.
    cross_lags : ndarray
        ``-max_lag .. max_lag``, samples; positive lag k: input at t - k vs residual at t.
    cross_correlation : ndarray (n_inputs, 2 max_lag + 1)
    bound : float
        ``1 - alpha`` confidence bound of a white sequence's correlations, ``z / sqrt(N_eff)`` with
        ``z`` the normal ``1 - alpha/2`` quantile (``alpha = 0.01``: ``2.576 / sqrt(N_eff)``).
    ljung_box_p : float
        p-value of the Ljung-Box statistic at ``max_lag`` (chi-square with ``max_lag`` degrees
        of freedom).
    white : bool
        ``ljung_box_p >= alpha``.
    independent : bool
        No significant correlation with past inputs (lags 1 .. max_lag).
    verdict : str
    n_samples : int
        Residuals used (all experiments, after the skipped samples).
    initial : str
        ``"estimate"`` or ``"zero"``.
    skip : int
        Samples discarded at the start of every experiment.
    n_initial_states : int
        Initial states estimated, summed over the experiments used.
    n_effective : float
        ``N_eff``, about ``n_samples - n_initial_states - n_experiments`` (one mean per
        experiment): the degrees of freedom of the residuals, used by the test and the bounds.
    ljung_box_statistic : float
    n_experiments : int
        Experiments used (those with more than ``max_lag`` effective samples).
    null_autocorrelation : ndarray or None
        Mean of ``autocorrelation`` for white noise after the projections (about
        ``-n_ic / N`` at small lags); the test and the lags-out count use the difference.
    alpha : float
        Significance level of the test and the bounds.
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
    initial: str = "estimate"
    skip: int = 0
    n_initial_states: int = 0
    n_effective: float = 0.0
    ljung_box_statistic: float = float("nan")
    n_experiments: int = 0
    null_autocorrelation: np.ndarray | None = None
    alpha: float = 0.01


_CHANCE_OUTSIDE = 0.02  # share of lags (and at least one) allowed outside: white residuals put ~alpha out by chance


def _independent(past, bound):
    """The independence verdict on the cross-correlations with past inputs, and how many lie out.

    Even for residuals independent of the input about a share ``alpha`` (1 % by default) of the
    lags falls outside the ``1 - alpha`` bound by chance; up to ``_CHANCE_OUTSIDE`` of them (at least
    one) is taken as chance.
    """
    outside = int(np.sum(np.abs(past) > bound))
    return outside <= max(1, int(_CHANCE_OUTSIDE * past.size)), outside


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


def _null_moments(bases, max_lag):
    """Mean of the autocorrelation of white noise after the residual projections, and N_eff.

    An experiment's residuals are ``(I - J) P e`` with ``P`` the projection that removes the
    free-response directions ``Q`` (estimated initial states), ``J`` the mean removal and ``e``
    white.  Then ``E[sum_t eps(t) eps(t-k)] = sigma^2 tr(S_k (I - J - Qt Qt'))`` with ``S_k`` the
    lag-k shift and ``Qt = (I - J) Q``: ``-sigma^2 ((n - k)/n + sum_j Qt_j' S_k Qt_j)``, and
    ``E[sum_t eps(t)^2] = sigma^2 (n - 1 - |Qt|^2)``.  The slowly decaying free responses
    correlate with themselves at small lags, so each experiment biases the autocorrelation by
    about ``-n_ic / N``: with tens of experiments (a log cut by link gaps) the bias alone would
    inflate the Ljung-Box statistic.

    Parameters
    ----------
    bases : list of ndarray (n_i, r_i)
        Per experiment, the (orthonormal) removed directions restricted to the samples used.
    max_lag : int

    Returns
    -------
    mean : ndarray (max_lag + 1,)
        Expected normalised autocorrelation at lags ``0 .. max_lag`` (``mean[0] = 1``).
    n_effective : float
        ``sum_i (n_i - 1 - |Qt_i|^2)``: the residuals' degrees of freedom.
    """
    num = np.zeros(max_lag + 1)
    den = 0.0
    for Q in bases:
        n = len(Q)
        k = np.arange(max_lag + 1)
        num -= np.clip(n - k, 0, None) / n
        den += n - 1.0
        if Q.shape[1]:
            Qt = Q - Q.mean(axis=0)
            den -= float(np.sum(Qt * Qt))
            for lag in range(1, min(max_lag, n - 1) + 1):
                num[lag] -= float(np.sum(Qt[lag:] * Qt[:-lag]))
    mean = num / den
    mean[0] = 1.0
    return mean, den


def _ljung_box(r, mean, n_effective, n_experiments):
    """Ljung-Box statistic of residual autocorrelations pooled over experiments.

    ``Q = N (N + 2) sum_k (r_k - m_k)^2 / (N - M k)``, ``k = 1 .. K``, with ``N`` the effective
    number of residuals, ``M`` the number of experiments (a lag-k product exists ``N - M k``
    times) and ``m_k`` the autocorrelation's mean under whiteness (:func:`_null_moments`); for
    one experiment without estimated states this is the usual statistic.  Under whiteness
    ``Q ~ chi2(K)``.

    Returns
    -------
    statistic : float
    p_value : float
    """
    d = (np.asarray(r, float) - mean)[1:]
    K = len(d)
    k = np.arange(1, K + 1)
    N = float(n_effective)
    Q = float(N * (N + 2.0) * np.sum(d**2 / (N - n_experiments * k)))
    return Q, float(stats.chi2.sf(Q, K))


def resid(model, data, *, max_lag=25, alpha=0.01, initial="estimate", skip=None):
    """Residual tests of ``model`` on ``data``: whiteness and independence of past inputs.

    Parameters
    ----------
    model : PolynomialModel or ProcessModel
    data : IOData
        One output; as many inputs as the model.
    max_lag : int
        Largest lag of the correlation functions and of the Ljung-Box test, samples.
    alpha : float
        Significance level in (0, 1) of the test and of the bounds (0.01: 99 % bounds).
    initial : {"estimate", "zero"}
        ``"estimate"`` (default): least-squares initial states per experiment (see the module
        docstring), the residuals are the one-step errors no initial state explains.
        ``"zero"``: zero initial states.
    skip : int, optional
        Samples discarded at the start of every experiment, after the initial states are
        handled.  Default: 0 with ``"estimate"``; with ``"zero"`` the samples the predictor's
        slowest pole needs to decay to 1e-4 (plus its regressor length).  A process model with
        ``"estimate"`` always drops its first ``d + 2`` samples (``d`` the delay in samples),
        which only serve as past inputs.

    Returns
    -------
    ResidResult

    Notes
    -----
    The Ljung-Box statistic is computed from the autocorrelation minus its mean under whiteness
    and with the effective number of residuals ``N_eff`` (both from the projections that the
    estimated states and the mean removal apply, see :func:`_null_moments`), so that
    ``Q ~ chi2(max_lag)`` for the true model however many experiments there are.  Experiments
    with at most ``max_lag`` effective samples are left out.

    Raises
    ------
    InputError
        Bad ``max_lag``, ``alpha``, ``initial`` or ``skip``.
    DataError
        The data do not fit the model, no experiment has more than ``max_lag`` samples left
        after the skipped samples and the estimated states, or (``initial="zero"`` without
        ``skip``) the predictor has a pole on the unit circle.
    """
    _check(model, data)
    if isinstance(max_lag, bool) or not (isinstance(max_lag, (int, np.integer)) and max_lag >= 1):
        raise InputError(f"max_lag must be a positive integer, got {max_lag!r}")
    max_lag = int(max_lag)
    if isinstance(alpha, bool) or not (isinstance(alpha, (int, float, np.floating)) and 0.0 < alpha < 1.0):
        raise InputError(f"alpha must be a number in (0, 1), got {alpha!r}")
    check_choice("initial", initial, INITIAL)
    if skip is None:
        skip = 0 if initial == "estimate" else _zero_state_transient(model)
    elif isinstance(skip, bool) or not (isinstance(skip, (int, np.integer)) and skip >= 0):
        raise InputError(f"skip must be a non-negative integer (samples) or None, got {skip!r}")
    skip = int(skip)
    eps, us, bases = [], [], []
    n_ic_total = 0
    with single_blas_thread(data.N):  # thin least-squares problems: one BLAS thread is faster
        for y, U in data:
            e, lead, n_ic, basis = _one_step_errors(model, y[:, 0], U, initial)
            k = max(skip, lead)
            if len(e) - k - n_ic - 1 <= max_lag:
                continue
            e = e[k:]
            eps.append(e - e.mean())
            us.append(U[k:] - U[k:].mean(axis=0))
            bases.append(basis[k:])
            n_ic_total += n_ic
    if not eps:
        raise DataError(f"no experiment is long enough for the residual analysis: each needs more than "
                        f"{max_lag} samples after the {skip} skipped ones and its estimated initial states")
    N = sum(len(e) for e in eps)
    m = len(eps)
    null_mean, n_eff = _null_moments(bases, max_lag)
    ac = _xcorr(eps, eps, max_lag)[max_lag:]
    xc = np.array([_xcorr(eps, [u[:, j] for u in us], max_lag) for j in range(data.nu)])
    z = stats.norm.ppf(1 - alpha / 2)
    bound = z / np.sqrt(n_eff)
    Q, p = _ljung_box(ac, null_mean, n_eff, m)
    outside_ac = int(np.sum(np.abs(ac[1:] - null_mean[1:]) > bound))
    white = p >= alpha
    past = xc[:, max_lag + 1 :]
    independent, outside_xc = _independent(past, bound)
    parts = []
    parts.append("white" if white else f"not white (Ljung-Box p={p:.1g}, {outside_ac}/{max_lag} lags out)")
    parts.append("independent of past input" if independent
                 else f"correlated with past input ({outside_xc}/{past.size} lags out)")
    verdict = ("pass: " if white and independent else "fail: ") + ", ".join(parts)
    return ResidResult(np.arange(max_lag + 1), ac, np.arange(-max_lag, max_lag + 1), xc, float(bound), p,
                       bool(white), bool(independent), verdict, N, initial, skip, n_ic_total, float(n_eff), Q, m,
                       null_mean, float(alpha))


@dataclass(frozen=True)
class OrderSelection:
    """Result of :func:`select_order`.

    Attributes
    ----------
    best : tuple
        The orders with the smallest criterion.
    table : tuple of (tuple, float)
        Every order tried with its criterion value, best first.
    structure : str
    criterion : str
    """

    best: tuple
    table: tuple
    structure: str
    criterion: str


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
    OrderSelection
        ``best`` (the orders with the smallest criterion) and ``table`` (every order tried with
        its criterion value, best first).
    """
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
    return OrderSelection(best=rows[0][0], table=tuple(rows), structure=structure, criterion=criterion)
