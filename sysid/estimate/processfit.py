r"""Prediction-error estimation of first-order process models ``K e^{-delay p}/(T p + 1)``.

The model is output error with white noise, so the prediction error is
``eps = y - sum_i K_i xt_i`` with ``xt_i = (Bt_i/F_i) u_i`` the unit-gain ZOH
response (:func:`~sysid.models.process.first_order_zoh`).  The search runs
on ``theta = [K_1, log T_1, K_2, log T_2, ...]`` (``T > 0`` by construction)
with the analytic Jacobian

.. math::
   \frac{\partial\varepsilon}{\partial K_i} = -xt_i, \qquad
   \frac{\partial\varepsilon}{\partial \log T_i} = -K_i \frac{\partial xt_i}{\partial a_i} a_i \frac{T_s}{T_i},
   \qquad \frac{\partial xt}{\partial a} = \frac{\partial Bt/\partial a}{F} u + q^{-1} \frac{Bt}{F^2} u

(``a = exp(-Ts/T)``).  With ``initial="estimate"``, each segment's first
``d + 2`` samples (``d`` the whole-sample delay) are only used as past
inputs, and the unknown pre-sample state of each input's filter adds a term
``c_i a_i^t``: the ``c_i`` are solved by least squares in every evaluation
and their ``a``-derivative enters the Jacobian (exact variable projection).
The delay is fixed, or chosen on a grid of whole samples by the smallest loss.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..errors import DataError, InputError
from ..models.process import ProcessModel, first_order_zoh_derivative
from .engine import Evaluation, covariance, levenberg_marquardt
from ..validate import fit_percent
from .polyfit import check_data
from .spec import PEMOptions
from .threads import single_blas_thread

__all__ = ["ProcessResult", "process_model"]


def _evaluate(theta, segments, Ts, delays, initial, jacobian=True):
    nu = len(delays)
    K = theta[0::2]
    T = np.exp(theta[1::2])
    parts = [first_order_zoh_derivative(T[i], delays[i], Ts) for i in range(nu)]
    eps_list, J_list = [], []
    n_ic = 0
    for y, U in segments:
        start = max(int(np.floor(d / Ts + 1e-9)) + 2 for d in delays) if initial == "estimate" else 0
        n = len(y) - start
        if n <= 0:
            continue
        eps = y[start:].copy()
        J = np.zeros((n, 2 * nu)) if jacobian else None
        basis, dbasis = [], []
        tt = np.arange(n)
        for i, (Bt, dB, a) in enumerate(parts):
            F = np.array([1.0, -a])
            xt = signal.lfilter(Bt, F, U[:, i])[start:]
            eps -= K[i] * xt
            da_ds = a * Ts / T[i]
            if jacobian:
                dx = signal.lfilter(dB, F, U[:, i]) + np.r_[0.0, signal.lfilter(Bt, np.convolve(F, F), U[:, i])[:-1]]
                J[:, 2 * i] = -xt
                J[:, 2 * i + 1] = -K[i] * dx[start:] * da_ds
            if initial == "estimate":
                basis.append(a**tt)
                dbasis.append(tt * a ** np.maximum(tt - 1, 0) * da_ds)
        if basis:
            M = np.column_stack(basis)
            c = np.linalg.lstsq(M, eps, rcond=1e-10)[0]
            eps = eps - M @ c
            if jacobian:
                for i in range(nu):  # the c_i a_i^t term moves with log T_i
                    J[:, 2 * i + 1] -= c[i] * dbasis[i]
                Q, _ = np.linalg.qr(M)
                J -= Q @ (Q.T @ J)
            n_ic += int(np.linalg.matrix_rank(M))
        eps_list.append(eps)
        if jacobian:
            J_list.append(J)
    return Evaluation(np.concatenate(eps_list), np.vstack(J_list) if jacobian else None, n_ic)


def _initial(segments, Ts, delays):
    """Starting values: a common time constant from a log-spaced grid, the gains by least squares.

    For a fixed ``T`` the model is linear in the gains, so every grid point is
    a least-squares problem; the best one starts the search (which then frees
    every ``T_i``).  This does not depend on an ARX structure that a nearly
    static channel (the yaw rate from the wheel rates) does not have.
    """
    nu = len(delays)
    y = np.concatenate([y for y, _ in segments])
    best = None
    for T in np.geomspace(Ts / 5, 400 * Ts, 30):
        X = np.zeros((len(y), nu))
        for i in range(nu):
            Bt, _, a = first_order_zoh_derivative(T, delays[i], Ts)
            X[:, i] = np.concatenate([signal.lfilter(Bt, [1.0, -a], U[:, i]) for _, U in segments])
        K, *_ = np.linalg.lstsq(X, y, rcond=None)
        V = float(np.sum((y - X @ K) ** 2))
        if best is None or V < best[0]:
            best = (V, K, T)
    _, K, T = best
    theta = np.empty(2 * nu)
    theta[0::2] = K
    theta[1::2] = np.log(T)
    return theta


@dataclass(frozen=True)
class ProcessResult:
    """Result of a first-order process-model fit (immutable)."""

    model: ProcessModel
    loss: float
    n_samples: int
    fit_percent: float
    iterations: int
    termination: str
    delay_grid: tuple
    options: PEMOptions

    K = property(lambda self: self.model.K)
    T = property(lambda self: self.model.T)
    delay = property(lambda self: self.model.delay)
    cov = property(lambda self: self.model.cov)
    K_std = property(lambda self: self.model.K_std)
    T_std = property(lambda self: self.model.T_std)

    def summary(self):
        m = self.model
        lines = [f"first-order process model {', '.join(m.input_names)} -> {m.output_name}, Ts = {m.Ts:g} s, "
                 f"N = {self.n_samples}"]
        for i, name in enumerate(m.input_names):
            lines.append(f"  {name}: K = {m.K[i]:.6g} +- {m.K_std[i]:.3g}, T = {m.T[i]:.6g} +- {m.T_std[i]:.3g} s, "
                         f"delay = {m.delay[i]:g} s")
        lines.append(f"noise variance {m.noise_variance:.6g}, fit {self.fit_percent:.2f} %")
        lines.append(f"search: {self.iterations} iterations, {self.termination}")
        return "\n".join(lines)


def _fit_fixed(segments, Ts, delays, options):
    theta0 = _initial(segments, Ts, delays)

    def fun(theta, jacobian=True):
        return _evaluate(theta, segments, Ts, delays, options.initial, jacobian)

    lo, hi = np.log(Ts / 50), np.log(1e4 * Ts)

    def project(theta):  # keep T within [Ts/50, 1e4 Ts]: the ZOH model is meaningless outside
        theta = theta.copy()
        theta[1::2] = np.clip(theta[1::2], lo, hi)
        return theta

    return levenberg_marquardt(fun, theta0, max_iter=options.max_iter, tol=options.tol, display=options.display,
                               project=project)


def process_model(data, *, delay=0.0, max_delay=0.05, options=None):
    """Fit ``y = sum_i K_i e^{-delay_i p}/(T_i p + 1) u_i + e`` by prediction-error minimisation.

    Parameters
    ----------
    data : IOData
        One output, one or several inputs.
    delay : float, sequence of float, or "estimate"
        Input delays in seconds (fixed), or ``"estimate"``: a grid search over
        whole samples ``0 .. max_delay`` (the same delay for every input).
    max_delay : float
        Largest delay tried by ``delay="estimate"``, seconds.
    options : PEMOptions, optional
        ``max_iter``, ``tol``, ``initial``, ``display`` are used.

    Returns
    -------
    ProcessResult
    """
    options = options or PEMOptions()
    if data.ny != 1:
        raise DataError(f"a process model has one output; got {data.ny}")
    nu = data.nu
    if isinstance(delay, str):
        if delay != "estimate":
            raise InputError(f"delay must be seconds or 'estimate', got {delay!r}")
        grid = [k * data.Ts for k in range(int(np.floor(max_delay / data.Ts + 1e-9)) + 1)]
        candidates = [(g,) * nu for g in grid]
    else:
        d = tuple(float(x) for x in np.atleast_1d(delay))
        d = d * nu if len(d) == 1 else d
        if len(d) != nu or any(x < 0 for x in d):
            raise InputError(f"delay needs {nu} non-negative value(s) in seconds, got {delay!r}")
        candidates = [d]
    max_lag = max(int(np.floor(max(c) / data.Ts + 1e-9)) + 2 for c in candidates)
    usable = check_data(data, 2 * nu, max_lag, pe_order=2, what="process-model fit")
    segments = [(data.outputs[i][:, 0], data.inputs[i]) for i in usable]
    best = None
    with single_blas_thread(sum(len(y) for y, _ in segments)):
        for c in candidates:
            search = _fit_fixed(segments, data.Ts, c, options)
            if best is None or search.evaluation.V < best[1].evaluation.V:
                best = (c, search)
        delays, search = best
        ev = _evaluate(search.theta, segments, data.Ts, delays, options.initial)
    N = len(ev.eps)
    lam = ev.V / max(N - 2 * nu - ev.n_ic, 1)
    cov_log, _, _ = covariance(ev.J, lam)
    theta = search.theta
    K, T = theta[0::2], np.exp(theta[1::2])
    # delta method from [K, log T] to [K, T]
    Jt = np.diag(np.ravel(np.column_stack((np.ones(nu), T))))
    cov = Jt @ cov_log @ Jt.T
    model = ProcessModel(K=tuple(K), T=tuple(T), delay=delays, Ts=data.Ts, noise_variance=lam, cov=cov,
                         input_names=data.input_names, output_name=data.output_names[0])
    y_all = np.concatenate([y for y, _ in segments])
    ysim = np.concatenate([model.simulate(U) for _, U in segments])
    return ProcessResult(model=model, loss=ev.V / N, n_samples=N, fit_percent=fit_percent(y_all, ysim),
                         iterations=search.iterations, termination=search.termination,
                         delay_grid=tuple(c[0] for c in candidates), options=options)
