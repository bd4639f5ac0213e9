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
Per segment, the initial states of the predictor's filters and (optionally) constant
offsets are nuisance parameters, eliminated by variable projection with the exact
(Golub-Pereyra) Jacobian, see :func:`evaluate`.  The search is Levenberg-Marquardt as a
trust-region method on column-scaled Jacobians, solved through a QR factorisation of
``[J, eps]`` (never the normal equations) and the SVD of its small R factor, with the
roots of ``C``, ``D`` and ``F`` reflected into the unit disc after every step.  ``A`` is
left free: it may be unstable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg
from scipy.optimize import brentq

from .filters import lfilter

__all__ = ["Evaluation", "evaluate", "free_responses", "levenberg_marquardt", "poly_search", "covariance",
           "stabilize", "reflect", "scaled_r_factor", "slowest_root"]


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


def _state_counts(A, B, C, D, F):
    """Initial-state columns used per filter group (B/F, A, D/C), without duplicates.

    ``lfilter``'s initial state ``zi`` adds ``zi[t]`` to the recursion's equation at time ``t``
    (``F w = B u + zi``), so the free responses of the prediction error are
    ``-(D/CF) delta_j`` (``j`` below the B/F state size), ``(D/C) delta_j`` and
    ``(1/C) delta_j``.  Without D and F (ARX, ARMAX) the three groups are the same filter
    ``1/C`` up to sign, and only the largest group is kept.
    """
    sizes = _filter_states(A, B, C, D, F)
    if len(D) == 1 and len(F) == 1:
        keep = int(np.argmax(sizes))
        return tuple(m if i == keep else 0 for i, m in enumerate(sizes))
    return sizes


def free_responses(spec, theta, n):
    """Responses (``n`` samples) of the prediction error to unit initial states of its filters.

    Their span is what an estimated initial state removes from the residuals of a segment
    (used by :func:`sysid.validate.resid` to count and project the same directions).
    """
    A, B, C, D, F = spec.unpack(theta)
    return _free_responses(A, B, C, D, F, n, _state_counts(A, B, C, D, F))


def _free_responses(A, B, C, D, F, L, counts):
    """Responses (first L samples) of the prediction error to unit initial states (see _state_counts)."""
    imp = np.zeros(L)
    imp[0] = 1.0
    cols = []
    for num, den, m in zip((-D, D, [1.0]), (np.convolve(C, F), C, C), counts):
        if m:
            h = lfilter(num, den, imp)
            for j in range(min(m, L)):
                col = np.zeros(L)
                col[j:] = h[: L - j]
                cols.append(col)
    return np.column_stack(cols) if cols else np.zeros((L, 0))


def slowest_root(*polys):
    """Largest root modulus of polynomials in q^-1 (0 without roots): how slowly their filters forget."""
    roots = np.concatenate([np.roots(p) for p in polys if len(p) > 1] or [np.zeros(1)])
    return float(np.max(np.abs(roots))) if len(roots) else 0.0


_IC_DECAY = 1e-10  # a free response fallen to this share of its start is taken as gone
_IC_MARGIN = 64  # samples added to the decay time, and the least horizon: the free responses' finite parts
#                  (numerators, state shifts: the model orders) must have ended by then


def _ic_horizon(C, F, n):
    """Transient rows of a segment's nuisance matrix: after them every row is the tail row (see
    :func:`_head_basis`).  The free responses decay as the slowest root of C and F (the recursive
    part of the predictor's filters): ``log(_IC_DECAY) / log(rho)`` samples, plus ``_IC_MARGIN``;
    without roots (``rho < 1e-3``) only the margin, with a root on the unit circle all ``n`` rows."""
    rho = slowest_root(C, F)
    if rho < 1e-3:
        return _IC_MARGIN
    if rho >= 0.9999:
        return n
    return int(min(n, max(_IC_MARGIN, np.ceil(np.log(_IC_DECAY) / np.log(rho)) + _IC_MARGIN)))


def _backward(num, den, x, *, step=False):
    """``rho(s) = sum_t x(t) h(t - s)``: correlation of ``x`` with the impulse (or step) response of num/den."""
    if step:
        den = np.convolve(den, [1.0, -1.0])
    return lfilter(num, den, x[::-1])[::-1]


@dataclass
class Evaluation:
    """Stacked prediction errors (and Jacobian) over all segments.

    ``n_ic`` counts the nuisance parameters estimated per segment (initial states and
    offsets), i.e. the degrees of freedom they take.
    """

    eps: np.ndarray
    J: np.ndarray | None
    n_ic: int

    @property
    def V(self):
        return float(self.eps @ self.eps)


_NUISANCE_RTOL = 1e-10  # nuisance directions (unit-norm columns) weaker than this share of the strongest are
#                         not estimated: solving for them would amplify rounding errors by more than 1e10
_HEAD_RTOL = 1e-12  # the head's own SVD keeps a little more: the tail row may still lift a weak direction


def _head_columns(A, B, C, D, F, L, counts, off_y, off_u):
    """The first ``L`` rows of a segment's nuisance matrix ``M`` and the row ``t`` that every later
    row equals once the transients have decayed (see :func:`_head_basis`).  Every column is a
    causal filter's response, so the first ``L' < L`` rows of these are the columns for ``L'``."""
    head, tail = [], []
    n_state = sum(counts)
    if n_state:
        head.append(_free_responses(A, B, C, D, F, L, counts))
        tail.append(np.zeros(n_state))
    ones = np.ones(L)
    if off_y:  # d eps / d y0 = -(D/C) A 1
        head.append(-lfilter(D, C, lfilter(A, [1.0], ones))[:, None])
        tail.append([-D.sum() * A.sum() / C.sum()])
    if off_u:  # d eps / d u0 = (D/CF) B 1
        CF = np.convolve(C, F)
        head.append(lfilter(D, CF, lfilter(B, [1.0], ones))[:, None])
        tail.append([D.sum() * B.sum() / CF.sum()])
    return np.hstack(head), np.concatenate(tail)


def _head_basis(M, t):
    """The transient rows ``M`` of one segment's nuisance matrix (:func:`_head_columns`; shared by
    all segments with as many of them) as the SVD ``(U, s, V')`` of ``M`` with unit-norm columns,
    the column norms, and the tail row ``t`` in those units.

    ``M``'s columns are the free responses of the initial states (:func:`_free_responses`)
    and the responses to unit offsets of the output and the input.
    """
    colnorm = np.sqrt(np.sum(M**2, axis=0))
    colnorm[colnorm == 0] = 1.0
    U, sv, Vt = np.linalg.svd(M / colnorm, full_matrices=False)
    keep = sv > sv[0] * _HEAD_RTOL if sv[0] > 0 else np.zeros(len(sv), bool)
    return U[:, keep], sv[keep], Vt[keep], colnorm, t / colnorm


def _nuisance_basis(head, nt):
    """SVD ``(U, s, V' D^-1)`` of one segment's nuisance matrix ``M`` in compressed rows.

    The first rows are the transients (``head``, :func:`_head_basis`); when ``nt > 0`` one
    more row, scaled by ``sqrt(nt)``, stands for the ``nt`` identical rows after them.  From the
    head's SVD ``H = U_H S_H V_H'`` the compressed matrix is ``diag(U_H, 1) K`` with the small
    ``K = [S_H V_H'; sqrt(nt) t']``, so only ``K`` is decomposed per segment.  The rank is
    decided on unit-norm columns (singular values above ``_NUISANCE_RTOL`` of the largest).
    """
    U_H, s_H, Vt_H, colnorm, t = head
    if nt and np.any(t):
        K = np.vstack((s_H[:, None] * Vt_H, np.sqrt(nt) * t[None, :]))
        U_K, sv, Vt = np.linalg.svd(K, full_matrices=False)
        keep = sv > sv[0] * _NUISANCE_RTOL
        U_K, sv, Vt = U_K[:, keep], sv[keep], Vt[keep]
        U = np.vstack((U_H @ U_K[:-1], U_K[-1:]))
    else:
        keep = s_H > s_H[0] * _NUISANCE_RTOL
        U, sv, Vt = U_H[:, keep], s_H[keep], Vt_H[keep]
        if nt:
            U = np.vstack((U, np.zeros((1, U.shape[1]))))
    return U, sv, Vt / colnorm  # V' D^-1: back to M's columns


def evaluate(spec, theta, segments, *, jacobian=True, initial="zero", free=None, offsets=(False, False)):
    r"""Prediction errors, optionally the Jacobian, over all segments.

    Every segment has its own nuisance parameters ``x``: the predictor's initial states
    (``initial="estimate"``) and constant offsets of the output and the input
    (``offsets``), i.e. the model is ``A (y - y0) = B/F (u - u0) + C/D e``.  They enter the
    prediction errors linearly, ``eps = eps0(theta) + M(theta) x``, and are eliminated by
    variable projection: ``eps = P(theta) eps0`` with ``P`` the projection onto the
    orthogonal complement of the range of ``M``.  The Jacobian is the exact derivative of
    that projected residual (Golub and Pereyra):

    .. math:: J = P\,\partial_	heta arepsilon|_x - (M^+)^T (\partial_	heta M)^T arepsilon

    whose first term is the derivative at fixed ``x`` along the corrected trajectories and
    whose second term (dropped by Kaufman's approximation) involves only the filters that
    ``M`` depends on.  Without the second term the Gauss-Newton step is exact only in the
    gradient, and the search converges linearly on data with slow noise roots.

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
    offsets : (bool, bool)
        Estimate a constant offset of the output, of the input, per segment.

    Returns
    -------
    Evaluation
    """
    A, B, C, D, F = spec.unpack(theta)
    sl = spec.slices()
    p = spec.n_params
    free = np.ones(p, bool) if free is None else free
    off_y, off_u = bool(offsets[0]), bool(offsets[1])
    estimate_ic = initial == "estimate"
    nuisance = estimate_ic or off_y or off_u
    CF = np.convolve(C, F)
    total = sum(len(y) for y, _ in segments)
    eps_all = np.empty(total)
    J_all = np.empty((total, int(free.sum())), order="F") if jacobian else None
    col_of = np.cumsum(free) - 1
    n_ic = 0
    horizon = _ic_horizon(C, F, total) if nuisance else 0
    row = 0
    nbf, na_s, ndc = _filter_states(A, B, C, D, F)
    counts = _state_counts(A, B, C, D, F) if estimate_ic else (0, 0, 0)
    n_state = sum(counts)
    heads, cache = {}, {}
    if nuisance:  # the longest segment's transient rows; a shorter segment's are their first rows
        columns = _head_columns(A, B, C, D, F, max(min(len(y), horizon) for y, _ in segments), counts,
                                off_y, off_u)
    for y, u in segments:
        n = len(y)
        w = lfilter(B, F, u)
        v = lfilter(A, [1.0], y) - w
        eps = lfilter(D, C, v)
        basis = None
        if nuisance:
            L = min(n, horizon)
            nt = n - L
            if L not in heads:
                heads[L] = _head_basis(columns[0][:L], columns[1])
            key = (L, nt if (off_y or off_u) else min(nt, 1))  # M depends on the segment only through these
            if key not in cache:
                cache[key] = _nuisance_basis(heads[L], nt)
            U_, sv, Vt = cache[key]
            e_c = eps[:L] if not nt else np.r_[eps[:L], eps[L:].sum() / np.sqrt(nt)]
            x = -(Vt.T @ ((U_.T @ e_c) / sv))
            z = x[:n_state]
            y0 = x[n_state] if off_y else 0.0
            u0 = x[n_state + off_y] if off_u else 0.0
            m1, m2, _ = counts
            z1, z2, z3 = np.zeros(nbf), np.zeros(na_s), np.zeros(ndc)  # each group's states, the rest 0
            z1[:m1], z2[:m2], z3[: n_state - m1 - m2] = z[:m1], z[m1 : m1 + m2], z[m1 + m2 :]
            yc, uc = y - y0, u - u0
            w = lfilter(B, F, uc, zi=z1)[0] if len(z1) else lfilter(B, F, uc)
            Ay = lfilter(A, [1.0], yc, zi=z2)[0] if len(z2) else lfilter(A, [1.0], yc)
            v = Ay - w
            eps = lfilter(D, C, v, zi=z3)[0] if len(z3) else lfilter(D, C, v)
            n_ic += len(sv)
            basis = (U_, sv, Vt, L, nt)
            y, u = yc, uc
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
                put("a", lfilter(D, C, y), 1, 1.0)
            if free[sl["b"]].any():
                put("b", lfilter(D, CF, u), spec.nk, -1.0)
            if spec.nf and free[sl["f"]].any():
                put("f", lfilter(D, CF, w), 1, 1.0)
            if spec.nc and free[sl["c"]].any():
                put("c", lfilter([1.0], C, eps), 1, -1.0)
            if spec.nd and free[sl["d"]].any():
                put("d", lfilter([1.0], C, v), 1, 1.0)
            if basis is not None:
                G = _nuisance_derivative_products(spec, (A, B, C, D, F), eps, basis, free, col_of,
                                                  counts=counts, off_y=off_y, off_u=off_u)
                _project(Jseg, basis, G)
        eps_all[row : row + n] = eps
        row += n
    return Evaluation(eps_all, J_all, n_ic)


def _project(J, basis, G):
    """``J <- P J - (M^+)^T G`` in place, with ``M = U S V'`` given in compressed rows.

    The compressed basis has ``L`` head rows and, when ``nt > 0``, one more row standing for
    ``nt`` identical tail rows (scaled by ``sqrt(nt)``).
    """
    U_, sv, Vt, L, nt = basis
    Uh = U_[:L]
    QtJ = Uh.T @ J[:L]
    if nt:
        ut = U_[L] / np.sqrt(nt)
        QtJ += np.outer(ut, J[L:].sum(axis=0))
    coef = QtJ + (Vt @ G) / sv[:, None]
    J[:L] -= Uh @ coef
    if nt:
        J[L:] -= ut @ coef


def _nuisance_derivative_products(spec, polys, r, basis, free, col_of, *, counts, off_y, off_u):
    """``G = (d M / d theta)' r``: one column per free parameter, one row per column of ``M``.

    Every column of ``M`` is a filter (a ratio of C, D, F, A, B) applied to a unit impulse
    (initial states) or step (offsets); its derivative with respect to a coefficient is
    another filter applied to the shifted impulse or step, so every product with ``r`` is a
    value of one backward-filtered correlation sequence.
    """
    A, B, C, D, F = polys
    sl = spec.slices()
    L = basis[3]
    nbf, na_s, ndc = counts
    n_state = nbf + na_s + ndc
    m_cols = n_state + off_y + off_u
    G = np.zeros((m_cols, int(free.sum())))
    rh = r[:L]
    C2, CF = np.convolve(C, C), np.convolve(C, F)

    def add(row, letter, seq, base_lag):
        """G[row, theta_letter_i] += seq[base_lag + i]."""
        s = sl[letter]
        for i in range(s.stop - s.start):
            k = s.start + i
            if free[k]:
                j = base_lag + i
                if j < len(seq):
                    G[row, col_of[k]] += seq[j]

    # initial-state columns: group 1 -(D/CF) delta_j, group 2 (D/C) delta_j, group 3 (1/C) delta_j
    if n_state:
        cache = {}

        def corr(key, num, den):
            if key not in cache:
                cache[key] = _backward(num, den, rh)
            return cache[key]

        col = 0
        for j in range(nbf):
            if spec.nc:
                add(col, "c", corr("D/C2F", D, np.convolve(C2, F)), j + 1)
            if spec.nd:
                add(col, "d", -corr("1/CF", [1.0], CF), j + 1)
            if spec.nf:
                add(col, "f", corr("D/CF2", D, np.convolve(CF, F)), j + 1)
            col += 1
        for j in range(na_s):
            if spec.nc:
                add(col, "c", -corr("D/C2", D, C2), j + 1)
            if spec.nd:
                add(col, "d", corr("1/C", [1.0], C), j + 1)
            col += 1
        for j in range(ndc):
            if spec.nc:
                add(col, "c", -corr("1/C2", [1.0], C2), j + 1)
            col += 1
    row = n_state
    if off_y:  # -(D/C) A 1
        if spec.na:
            add(row, "a", -_backward(D, C, r, step=True), 1)
        if spec.nc:
            add(row, "c", _backward(np.convolve(D, A), C2, r, step=True), 1)
        if spec.nd:
            add(row, "d", -_backward(A, C, r, step=True), 1)
        row += 1
    if off_u:  # (D/CF) B 1
        add(row, "b", _backward(D, CF, r, step=True), spec.nk)
        if spec.nc:
            add(row, "c", -_backward(np.convolve(D, B), np.convolve(C2, F), r, step=True), 1)
        if spec.nd:
            add(row, "d", _backward(B, CF, r, step=True), 1)
        if spec.nf:
            add(row, "f", -_backward(np.convolve(D, B), np.convolve(CF, F), r, step=True), 1)
    return G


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
            Q1 = linalg.blas.dgemm(1.0, J, T[:p])  # Fortran order, as dger needs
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


def _damping_for_radius(sv, c, radius):
    """``lambda >= 0`` for which the damped step ``|d(lambda)| = radius`` (``d_i = s_i c_i / (s_i^2 + lambda)``)."""
    top = sv[0] ** 2

    def excess(t):
        return np.log(np.linalg.norm(sv * c / (sv**2 + np.exp(t))) + 1e-300) - np.log(radius)

    lo, hi = np.log(top * 1e-30), np.log(top * 1e12)
    if excess(lo) <= 0:
        return float(np.exp(lo))
    if excess(hi) >= 0:
        return float(np.exp(hi))
    return float(np.exp(brentq(excess, lo, hi, xtol=1e-3)))


_STEP_TRIALS = 60  # trial steps per iteration; each failed one shrinks the radius to a quarter (4^-60 ~ 1e-36)
_ACCEPT_RATIO = 1e-4  # a trial step is taken when it gains this share of the decrease its linear model predicts


def levenberg_marquardt(fun, theta0, *, max_iter, tol, free=None, display=None, project=None, on_boundary=None):
    """Minimise the sum of squared residuals ``fun(theta).eps`` over the free parameters.

    Levenberg-Marquardt as a trust-region method (Moré's, as in MINPACK) in the
    column-scaled coordinates of the Jacobian: the step is the Gauss-Newton step when it lies
    within the trust radius, otherwise the damped step whose length equals the radius (the
    damping found from the SVD of the small R factor).  The radius shrinks to a quarter of
    the step after a step whose actual decrease is below a quarter of the decrease the linear
    model predicted, and grows to three times the step after one above three quarters.
    Identified polynomial models are badly conditioned (scaled condition numbers of 1e8
    occur on closed-loop data); a damping parameter with a floor, or one that jumps by a
    fixed factor, shrinks the step in the weak directions by orders of magnitude and makes
    the search crawl, while a radius adapts to the step length itself.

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
    on_boundary : callable, optional
        ``on_boundary(theta) -> bool``: the point lies on the boundary of the feasible set.
        Three steps in a row there each gaining less than ten times the stopping limit, or
        changed by ``project`` and gaining less than the limit, end the search on the boundary.

    Returns
    -------
    SearchResult
    """
    project = project or (lambda th: th)
    free = np.ones(len(theta0), bool) if free is None else np.asarray(free, bool)
    theta = project(np.asarray(theta0, float).copy())
    ev = fun(theta, jacobian=True)
    history = [ev.V]
    termination = "maximum number of iterations reached"
    it = 0
    if not free.any() or max_iter == 0:
        return SearchResult(theta, ev, 0, "no free parameters" if not free.any() else "max_iter = 0", history)
    radius = None
    at_boundary = 0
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
        Us, sv, Vst = np.linalg.svd(Rj)
        c = Us.T @ qe
        keep = sv > 1e-15 * sv[0]
        sv, c, Vst = sv[keep], c[keep], Vst[keep]
        gn = c / sv
        gn_norm = float(np.linalg.norm(gn))
        radius = gn_norm if radius is None else radius
        improved = False
        for _ in range(_STEP_TRIALS):
            if gn_norm <= radius:
                coef = gn
            else:
                lam = _damping_for_radius(sv, c, radius)
                coef = sv * c / (sv**2 + lam)
            d = -(Vst.T @ coef)
            d_norm = float(np.linalg.norm(coef))
            model_drop = float(np.sum(c**2) - np.sum((c - sv * coef) ** 2))  # |qe|^2 - |Rj d + qe|^2
            cand = theta.copy()
            cand[free] += d / scale
            raw = cand.copy()
            cand = project(cand)
            projected = not np.allclose(cand, raw, rtol=0.0, atol=1e-12)
            try:
                with np.errstate(all="ignore"):
                    ev_new = fun(cand, jacobian=False)
                ok = bool(np.isfinite(ev_new.V) and ev_new.V < ev.V)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError):
                ok = False  # a wild trial step: treat as no decrease
            ratio = (ev.V - ev_new.V) / model_drop if ok and model_drop > 0 else 0.0
            if ok and ratio > _ACCEPT_RATIO:
                improved = True
                break
            radius = 0.25 * d_norm
        if not improved:
            termination = "no further decrease of the loss along the search direction"
            break
        rel = (ev.V - ev_new.V) / max(ev.V, 1e-300)
        theta = cand
        ev = fun(theta, jacobian=True)
        history.append(ev.V)
        # on the stability boundary the projection undoes the outward part of every step, and the
        # search would crawl: three steps in a row there that each gain less than ten times the
        # statistical limit (a step worth under 0.3 standard deviations) end it
        edge = on_boundary is not None and on_boundary(theta)
        at_boundary = at_boundary + 1 if (edge and rel < 10 * limit) or (projected and rel < limit) else 0
        if at_boundary >= 3:
            termination = (f"converged on the stability boundary: the last steps lowered the loss by "
                           f"{rel:.2g} (relative) each, too little to matter (limit {limit:.2g})")
            break
        if ratio < 0.25:
            radius = 0.25 * d_norm
        elif ratio > 0.75:
            radius = max(radius, 3.0 * d_norm)
        if display is not None:
            display(f"iteration {it}: loss {ev.V / len(ev.eps):.6g}, relative decrease {rel:.3g}, "
                    f"gain ratio {ratio:.2f}, step {d_norm:.3g} ({d_norm / gn_norm:.2g} of Gauss-Newton)")
        if tol is not None and rel < tol:
            termination = f"relative loss decrease {rel:.2g} below tolerance {tol:g}"
            break
    return SearchResult(theta, ev, it, termination, history)


RESTART_ITERATIONS = 20  # iteration budget of a search restarted without a cancellation


def _drop_roots(p, roots, idx, *, monic):
    """``p`` (powers of q^-1) with the roots ``roots[idx]`` (and their conjugates) moved to 0."""
    r = roots.copy()
    for i in idx:
        j = int(np.argmin(np.abs(r - np.conj(roots[i]))))  # the conjugate partner (itself if real)
        r[i] = 0.0
        r[j] = 0.0
    lead = 1.0 if monic else p[0]
    out = lead * np.real(np.poly(r))
    return np.pad(out, (0, len(p) - len(out)))


def cancellation_candidates(spec, theta, *, tol=0.03):
    """Parameter vectors with each near pole-zero cancellation of the model removed.

    A local minimum of the prediction-error loss often holds a pair of nearly equal roots in a
    numerator and a denominator (``B`` and ``F`` or ``A``, ``C`` and ``D`` or ``A``): a degree
    of freedom spent on nothing.  For each pair closer than ``tol`` the candidate has both
    roots (with their conjugates; in ARMAX also a root of the other polynomial sharing the
    pole) moved to 0, i.e. it is the lower-order model padded with free coefficients.  A
    search restarted from it may reach a lower minimum.  When both numerators of an ARMAX
    cancel the same pole, the two pairs give one candidate (listed once).

    Returns
    -------
    list of ndarray
    """
    A, B, C, D, F = spec.unpack(theta)
    nk = spec.nk
    Bp = B[nk:]
    polys = {"A": A, "B": Bp, "C": C, "D": D, "F": F}
    pairs = [("B", "F"), ("C", "D")] if spec.structure in ("oe", "bj") else [("B", "A"), ("C", "A")]
    out = []
    for num, den in pairs:
        if len(polys[num]) < 2 or len(polys[den]) < 2 or not np.any(polys[num][1:]):
            continue
        zn, zd = np.roots(polys[num]), np.roots(polys[den])
        if not len(zn) or not len(zd):
            continue
        dist = np.abs(zn[:, None] - zd[None, :])
        dist[:, np.abs(zd) >= 1.0] = np.inf  # an unstable pole of a stabilised loop is never an idle one
        i, j = np.unravel_index(np.argmin(dist), dist.shape)
        if dist[i, j] >= tol or abs(zd[j]) < 1e-6:
            continue
        new = dict(polys)
        new[num] = _drop_roots(polys[num], zn, [i], monic=num != "B")
        new[den] = _drop_roots(polys[den], zd, [j], monic=True)
        if den == "A":  # the other numerator sharing this pole of A cancels it too: drop it there as well
            other = "C" if num == "B" else "B"
            zo = np.roots(polys[other]) if len(polys[other]) > 1 and np.any(polys[other][1:]) else np.zeros(0)
            if len(zo) and np.min(np.abs(zo - zd[j])) < tol:
                new[other] = _drop_roots(polys[other], zo, [int(np.argmin(np.abs(zo - zd[j])))], monic=other != "B")
        cand = spec.pack(new["A"], np.r_[np.zeros(nk), new["B"]], new["C"], new["D"], new["F"])
        if not any(np.array_equal(cand, c) for c in out):  # B and C sharing the cancelled pole of A: one candidate
            out.append(cand)
    return out


def poly_search(spec, theta0, segments, *, max_iter, tol, initial, free=None, display=None,
                offsets=(False, False), max_restarts=2):
    """:func:`levenberg_marquardt` for a polynomial structure, with C, D, F kept stable.

    When the converged model holds a near pole-zero cancellation, the search is restarted
    from the model without it (:func:`cancellation_candidates`, at most ``max_restarts``
    times) and the lower minimum is kept; the iterations of every search are counted.
    """
    def fun(theta, jacobian=True):
        return evaluate(spec, theta, segments, jacobian=jacobian, initial=initial, free=free, offsets=offsets)

    def on_boundary(th):
        """A pole of the plant or the noise model (F, D) on the unit circle: an integrating
        plant or noise fitted by a structure that requires them stable.  (A root of C there is
        left to the ordinary rule: the tilt models of the simulated robots pass through it.)"""
        _, _, _, D, F = spec.unpack(th)
        return any(len(p) > 1 and np.abs(np.roots(p)).max() > 0.999 for p in (D, F))

    def search(th0, limit=max_iter):
        return levenberg_marquardt(fun, th0, max_iter=limit, tol=tol, free=free, display=display,
                                   project=lambda th: stabilize(spec, th), on_boundary=on_boundary)

    best = search(theta0)
    if free is not None and not np.all(free):
        return best
    iterations, history = best.iterations, list(best.history)
    tried = 0
    while tried < max_restarts:
        candidates = cancellation_candidates(spec, best.theta)
        if not candidates:
            break
        improved = False
        for th in candidates[: max_restarts - tried]:
            tried += 1
            r = search(th, min(max_iter, RESTART_ITERATIONS))  # a restart that does not converge soon is dropped
            iterations += r.iterations
            if r.evaluation.V < best.evaluation.V and r.termination.startswith("converged"):
                best, improved = r, True
                history += r.history
                break
        if not improved:
            break
    termination = best.termination
    if termination.startswith("no further"):
        _, _, C, D, F = spec.unpack(best.theta)
        edge = [(name, float(np.abs(np.roots(p)).max())) for name, p in (("C", C), ("D", D), ("F", F))
                if len(p) > 1 and np.abs(np.roots(p)).max() > 0.999]
        if edge:
            name, rho = max(edge, key=lambda e: e[1])
            termination = (f"converged on the stability boundary: {name} has a root at |z| = {rho:.4f}; the loss "
                           f"has no lower point among stable {name}")
    return SearchResult(best.theta, best.evaluation, iterations, termination, history)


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
