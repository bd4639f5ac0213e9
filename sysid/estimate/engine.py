r"""The prediction-error engine: residuals, analytic Jacobians, Levenberg-Marquardt, covariance.

One engine serves ARX, ARMAX, OE and BJ: they differ only in which
polynomials are free (:class:`~sysid.estimate.spec.PolySpec`).  For the
general model the one-step prediction error and its gradient are

.. math::
   w = \frac{B}{F} u, \quad v = A y - w, \quad \varepsilon = \frac{D}{C} v

   \frac{\partial\varepsilon}{\partial a_i} = \frac{D}{C} y(t-i), \quad
   \frac{\partial\varepsilon}{\partial b_i} = -\frac{D}{CF} u(t-n_k-i+1), \quad
   \frac{\partial\varepsilon}{\partial f_i} = \frac{D}{CF} w(t-i)

   \frac{\partial\varepsilon}{\partial c_i} = -\frac{1}{C}\varepsilon(t-i), \quad
   \frac{\partial\varepsilon}{\partial d_i} = \frac{1}{C} v(t-i)

each a single ``scipy.signal.lfilter`` pass plus shifts: no finite differences.
The search is Levenberg-Marquardt on column-scaled Jacobians, solved through
a QR factorisation of ``[J, eps]`` (never the normal equations), with the
roots of ``C``, ``D`` and ``F`` reflected into the unit disc after every
step.  ``A`` is left free: it may be unstable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg, signal

__all__ = ["Evaluation", "evaluate", "levenberg_marquardt", "poly_search", "covariance", "stabilize", "reflect",
           "scaled_r_factor"]


def reflect(p, *, margin=0.0):
    """Reflect the roots of a monic polynomial in q^-1 that lie outside the unit circle.

    A root ``z`` with ``|z| > 1 - margin`` becomes ``(1 - margin)^2 / conj(z)``.
    """
    p = np.asarray(p, float)
    if len(p) < 2:
        return p
    r = np.roots(p)
    lim = 1.0 - margin
    bad = np.abs(r) > lim
    if not bad.any():
        return p
    r[bad] = lim**2 / np.conj(r[bad])
    return np.real(np.poly(r))


def stabilize(spec, theta):
    """Project C, D and F onto stable polynomials (A is not touched)."""
    A, B, C, D, F = spec.unpack(theta)
    return spec.pack(A, B, reflect(C), reflect(D), reflect(F))


def _filter_states(A, B, C, D, F):
    """Dimensions of the predictor's filter states: B/F, the pre-sample part of A y, D/C."""
    return max(len(B), len(F)) - 1, len(A) - 1, max(len(D), len(C)) - 1


def _free_responses(A, B, C, D, F, L):
    """Responses (first L samples) of the prediction error to unit initial states of its filters."""
    zeros = np.zeros(L)
    nbf, na, ndc = _filter_states(A, B, C, D, F)
    cols = []
    for j in range(nbf):
        zi = np.zeros(nbf)
        zi[j] = 1.0
        cols.append(-signal.lfilter(D, C, signal.lfilter(B, F, zeros, zi=zi)[0]))
    for j in range(na):
        zi = np.zeros(na)
        zi[j] = 1.0
        cols.append(signal.lfilter(D, C, signal.lfilter(A, [1.0], zeros, zi=zi)[0]))
    for j in range(ndc):
        zi = np.zeros(ndc)
        zi[j] = 1.0
        cols.append(signal.lfilter(D, C, zeros, zi=zi)[0])
    return np.column_stack(cols) if cols else np.zeros((L, 0))


def _ic_horizon(C, F, n):
    roots = np.concatenate([np.roots(p) for p in (C, F) if len(p) > 1] or [np.zeros(1)])
    rho = float(np.max(np.abs(roots))) if len(roots) else 0.0
    if rho < 1e-3:
        return 64
    if rho >= 0.9999:
        return n
    return int(min(n, max(64, np.ceil(np.log(1e-10) / np.log(rho)) + 64)))


@dataclass
class Evaluation:
    """Stacked prediction errors (and Jacobian) over all segments."""

    eps: np.ndarray
    J: np.ndarray | None
    n_ic: int

    @property
    def V(self):
        return float(self.eps @ self.eps)


def evaluate(spec, theta, segments, *, jacobian=True, initial="zero", free=None):
    """Prediction errors, optionally the Jacobian, over all segments.

    Parameters
    ----------
    spec : PolySpec
    theta : ndarray
    segments : sequence of (y, u)
        1-D arrays per segment.
    jacobian : bool
    initial : {"zero", "estimate"}
    free : ndarray of bool, optional
        Columns of the Jacobian to compute (default all).

    Returns
    -------
    Evaluation
    """
    A, B, C, D, F = spec.unpack(theta)
    sl = spec.slices()
    p = spec.n_params
    free = np.ones(p, bool) if free is None else free
    CF = np.convolve(C, F)
    total = sum(len(y) for y, _ in segments)
    eps_all = np.empty(total)
    J_all = np.empty((total, int(free.sum())), order="F") if jacobian else None
    col_of = np.cumsum(free) - 1
    n_ic = 0
    horizon = _ic_horizon(C, F, total) if initial == "estimate" else 0
    row = 0
    nbf, na_s, ndc = _filter_states(A, B, C, D, F)
    for y, u in segments:
        n = len(y)
        w = signal.lfilter(B, F, u)
        v = signal.lfilter(A, [1.0], y) - w
        eps = signal.lfilter(D, C, v)
        Q = None
        if initial == "estimate":
            L = min(n, horizon)
            M = _free_responses(A, B, C, D, F, L)
            if M.shape[1]:
                # least-squares initial states, then every signal with those states, so that the
                # Jacobian below is taken along the actual (initial-state corrected) trajectories
                U_, sv, Vt = np.linalg.svd(M, full_matrices=False)
                keep = sv > sv[0] * 1e-10 if sv[0] > 0 else np.zeros(len(sv), bool)
                Q = U_[:, keep]
                z = -(Vt[keep].T @ ((Q.T @ eps[:L]) / sv[keep]))
                z1, z2, z3 = z[:nbf], z[nbf : nbf + na_s], z[nbf + na_s :]
                if nbf:
                    w = signal.lfilter(B, F, u, zi=z1)[0]
                Ay = signal.lfilter(A, [1.0], y, zi=z2)[0] if na_s else signal.lfilter(A, [1.0], y)
                v = Ay - w
                eps = signal.lfilter(D, C, v, zi=z3)[0] if ndc else signal.lfilter(D, C, v)
                n_ic += Q.shape[1]
        Jseg = None
        if jacobian:
            Jseg = J_all[row : row + n]

            def put(letter, base, lag0, sign):
                s = sl[letter]
                if sign < 0:
                    base = -base
                for i in range(s.stop - s.start):
                    k = s.start + i
                    if free[k]:
                        c, lag = col_of[k], min(lag0 + i, n)
                        Jseg[:lag, c] = 0.0
                        Jseg[lag:, c] = base[: n - lag]

            if spec.na and free[sl["a"]].any():
                put("a", signal.lfilter(D, C, y), 1, 1.0)
            if free[sl["b"]].any():
                put("b", signal.lfilter(D, CF, u), spec.nk, -1.0)
            if spec.nf and free[sl["f"]].any():
                put("f", signal.lfilter(D, CF, w), 1, 1.0)
            if spec.nc and free[sl["c"]].any():
                put("c", signal.lfilter([1.0], C, eps), 1, -1.0)
            if spec.nd and free[sl["d"]].any():
                put("d", signal.lfilter([1.0], C, v), 1, 1.0)
        if Q is not None and jacobian:
            Jseg[:L] -= Q @ (Q.T @ Jseg[:L])
        eps_all[row : row + n] = eps
        row += n
    return Evaluation(eps_all, J_all, n_ic)


def _gram(J, eps, scale):
    """Gram matrix of [J diag(1/scale), eps]."""
    p = J.shape[1]
    G = np.empty((p + 1, p + 1))
    G[:p, :p] = (J.T @ J) / np.outer(scale, scale)
    G[:p, p] = G[p, :p] = (J.T @ eps) / scale
    G[p, p] = eps @ eps
    return G


def scaled_r_factor(J, eps, scale):
    """R of a QR factorisation of ``[J diag(1/scale), eps]`` (Q is never formed).

    CholeskyQR2 (two Cholesky passes on Gram matrices: BLAS-3, no copy of J,
    about 10x faster than Householder for N >> p) when the first pass shows the
    matrix is well enough conditioned (``cond < 1e7``) for it to be as accurate
    as Householder; Householder QR of the scaled matrix otherwise.
    """
    p = J.shape[1]
    try:
        R1 = linalg.cholesky(_gram(J, eps, scale), lower=False, check_finite=False)
        d = np.abs(np.diag(R1))
        if d.min() > 1e-7 * d.max():
            T = linalg.solve_triangular(R1, np.eye(p + 1), lower=False, check_finite=False)
            T[:p] /= scale[:, None]
            Q1 = np.asfortranarray(J @ T[:p])
            Q1 = linalg.blas.dger(1.0, eps, T[p], a=Q1, overwrite_a=True)  # + eps T[p] in place
            R2 = linalg.cholesky(Q1.T @ Q1, lower=False, check_finite=False)
            return R2 @ R1
    except linalg.LinAlgError:
        pass
    M = np.column_stack((J / scale, eps))
    return linalg.qr(M, mode="r", check_finite=False)[0][: p + 1]


@dataclass
class SearchResult:
    theta: np.ndarray
    evaluation: Evaluation
    iterations: int
    termination: str
    history: list


def levenberg_marquardt(fun, theta0, *, max_iter, tol, free=None, display=None, project=None):
    """Minimise the sum of squared residuals ``fun(theta).eps`` over the free parameters.

    Parameters
    ----------
    fun : callable
        ``fun(theta, jacobian=bool) -> Evaluation`` with ``J`` the derivative
        of ``eps`` with respect to the free parameters.
    theta0 : ndarray
    max_iter : int
    tol : float or None
        The search ends when the Gauss-Newton step predicts a relative loss
        decrease below ``tol``.  None (default): ``0.01 / N``, i.e. the step
        still to go is below 0.1 standard deviations of the estimate (in the
        metric of the parameter covariance) -- a statistically meaningful stop.
    free : ndarray of bool, optional
        Parameters to adjust (default all).
    display : callable, optional
        Receives a progress line per iteration.
    project : callable, optional
        ``project(theta) -> theta`` applied after every step (stability).

    Returns
    -------
    SearchResult
    """
    project = project or (lambda th: th)
    free = np.ones(len(theta0), bool) if free is None else np.asarray(free, bool)
    theta = project(np.asarray(theta0, float).copy())
    ev = fun(theta, jacobian=True)
    history = [ev.V]
    mu = 1e-6
    termination = "maximum number of iterations reached"
    it = 0
    if not free.any() or max_iter == 0:
        return SearchResult(theta, ev, 0, "no free parameters" if not free.any() else "max_iter = 0", history)
    while it < max_iter:
        scale = np.sqrt(np.sum(ev.J**2, axis=0))
        scale[scale == 0] = 1.0
        R = scaled_r_factor(ev.J, ev.eps, scale)
        k = R.shape[1] - 1
        Rj, qe = R[:k, :k], R[:k, k]
        predicted = float(qe @ qe) / max(ev.V, 1e-300)  # relative decrease of a full Gauss-Newton step
        limit = 0.01 / len(ev.eps) if tol is None else tol
        if predicted < limit:
            termination = (f"converged: a Gauss-Newton step would lower the loss by {predicted:.2g} (relative), "
                           f"below {limit:.2g}")
            break
        it += 1
        improved = False
        while mu < 1e12:
            # min |Rj d + qe|^2 + mu |d|^2  (scaled coordinates): a small (2k x k) problem
            step = linalg.lstsq(np.vstack((Rj, np.sqrt(mu) * np.eye(k))), np.concatenate((-qe, np.zeros(k))),
                                check_finite=False, lapack_driver="gelsy")[0] / scale
            cand = theta.copy()
            cand[free] += step
            cand = project(cand)
            try:
                with np.errstate(all="ignore"):
                    ev_new = fun(cand, jacobian=False)
                ok = np.isfinite(ev_new.V) and ev_new.V < ev.V
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                ok = False  # a wild trial step: treat as no decrease
            if ok:
                improved = True
                break
            mu *= 10.0
        if not improved:
            termination = "no further decrease of the loss along the search direction"
            break
        rel = (ev.V - ev_new.V) / max(ev.V, 1e-300)
        theta = cand
        ev = fun(theta, jacobian=True)
        history.append(ev.V)
        mu = max(mu / 10.0, 1e-12)
        if display is not None:
            display(f"iteration {it}: loss {ev.V / len(ev.eps):.6g}, relative decrease {rel:.3g}, lambda {mu:.1e}")
        if tol is not None and rel < tol:
            termination = f"relative loss decrease {rel:.2g} below tolerance {tol:g}"
            break
    return SearchResult(theta, ev, it, termination, history)


def poly_search(spec, theta0, segments, *, max_iter, tol, initial, free=None, display=None):
    """:func:`levenberg_marquardt` for a polynomial structure, with C, D, F kept stable."""
    def fun(theta, jacobian=True):
        return evaluate(spec, theta, segments, jacobian=jacobian, initial=initial, free=free)

    return levenberg_marquardt(fun, theta0, max_iter=max_iter, tol=tol, free=free, display=display,
                               project=lambda th: stabilize(spec, th))


def covariance(J, noise_variance, *, rcond=1e-10):
    """Parameter covariance ``lambda (J'J)^-1`` from a column-scaled QR + SVD of the Jacobian.

    Returns
    -------
    cov : ndarray (p, p)
    singular_values : ndarray
        Of the column-scaled Jacobian.
    unidentifiable : list of ndarray
        Unit parameter directions (in scaled coordinates) whose singular value is
        below ``rcond`` times the largest; they are left out of the inverse.
    """
    scale = np.sqrt(np.sum(J**2, axis=0))
    scale[scale == 0] = 1.0
    R = linalg.qr(J / scale, mode="r", check_finite=False)[0][: J.shape[1]]
    _, s, Vt = np.linalg.svd(R)
    keep = s > rcond * s[0] if len(s) else np.zeros(0, bool)
    inv = (Vt[keep].T / s[keep] ** 2) @ Vt[keep]
    cov = noise_variance * inv / np.outer(scale, scale)
    return cov, s, [Vt[i] for i in np.flatnonzero(~keep)]
