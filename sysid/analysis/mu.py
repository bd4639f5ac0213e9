r"""The structured singular value mu for block-diagonal complex uncertainty.

For a square complex matrix ``M`` (``n x n``) and the set of block-diagonal perturbations

.. math::  \boldsymbol\Delta = \{\operatorname{diag}(\Delta_1, \dots, \Delta_m):
           \Delta_i \in \mathbb{C}^{k_i \times k_i}\}, \qquad \sum_i k_i = n,

.. math::  \mu(M) = \Big(\min\{\bar\sigma(\Delta) : \Delta \in \boldsymbol\Delta,\;
           \det(I - M\Delta) = 0\}\Big)^{-1}

(0 if no perturbation of the structure makes ``I - M Delta`` singular).  ``M`` is the
interconnection seen by the perturbation: the transfer from the perturbation's outputs to its
inputs.  The structure is ``blocks``, the block sizes ``(k_1, ..., k_m)``: a 1 is one complex
scalar (one uncertain model whose weighted error is a complex number of modulus at most 1), a
``k > 1`` a full complex ``k x k`` block; ``None`` is ``n`` complex scalar blocks.  Other block
kinds (repeated scalars ``delta I_k``, real parameters) are not supported; a tagged entry of
``blocks`` would carry them.

- :func:`mu_upper`: ``min_D sigma_max(D M D^-1)`` over positive block-scalar ``D`` (Doyle 1982),
  the exact mu for at most three blocks (complex scalars or full blocks).
- :func:`mu_lower`: the power iteration of Packard & Doyle for ``max_Q rho(Q M)`` over the
  structure's unitary matrices, which is mu; returns a verified destabilising perturbation.
- :func:`mu_frequency`: both bounds over frequency with the peak refined, as a :class:`MuResult`.

Both bounds are rigorous whatever the iterations do: the upper bound is ``sigma_max(D M D^-1)``
evaluated at the returned ``D``, the lower bound is ``1/||Delta||`` of a returned ``Delta`` for
which ``I - M Delta`` was checked to be singular.  ``mu_upper`` and ``mu_lower`` take one matrix
``(n, n)`` or a stack ``(k, n, n)`` (one per frequency) and work on the whole stack at once.

References
----------
J. C. Doyle, "Analysis of feedback systems with structured uncertainties", IEE Proc. D 129(6),
1982.  A. Packard and J. C. Doyle, "A power method for the structured singular value", Proc.
27th IEEE CDC, 1988; "The complex structured singular value", Automatica 29(1), 1993.  S.
Skogestad and I. Postlethwaite, "Multivariable Feedback Control", 2nd ed., Wiley 2005, ch. 8.
A. Sezginer and M. Overton, "The largest singular value of e^X A e^-X is convex on convex sets
of commuting matrices", IEEE TAC 35(2), 1990.  M. L. Overton, "On minimizing the maximum
eigenvalue of a symmetric matrix", SIAM J. Matrix Anal. Appl. 9(2), 1988.  E. E. Osborne, "On
pre-conditioning of matrices", J. ACM 7(4), 1960.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..errors import InputError, OptionError

__all__ = ["mu_upper", "mu_lower", "mu_frequency", "UpperBound", "LowerBound", "MuResult"]

# Upper bound: the search over log d is confined to |log d| <= _LOG_D_MAX (d = 1 on the first
# block); where the infimum is not attained (a reducible M, e.g. triangular, whose mu is 0 or
# that of its diagonal blocks) the bound is the value at the cap, still valid.
_LOG_D_MAX = 30.0
# Newton stops when its predicted decrease is below this share of the bound (round-off level).
_NEWTON_TOL = 1e-14
# Newton steps longer than this (in log d) are shortened: the scaling changes by e^2 at most.
_MAX_STEP = 2.0
# Lower bound: power iterations between two evaluations of rho(Q M) (eigenvalues, costlier).
_CHECK_EVERY = 8
# A perturbation is accepted when sigma_min(I - M Delta) <= _VERIFY_TOL (1 + ||M|| ||Delta||).
_VERIFY_TOL = 1e-9
# A lower bound within this share of the upper bound is taken as converged (bounds met).
_MET = 1e-12


class UpperBound(NamedTuple):
    """Upper bound on mu and the scaling that proves it (unpacks as ``mu, D = mu_upper(M)``).

    Attributes
    ----------
    mu : float or ndarray
        ``sigma_max(D M D^-1)``; an array ``(k,)`` for a stack of matrices.
    D : ndarray
        The positive diagonal scaling, ``(n, n)`` (``(k, n, n)`` for a stack), one value per block
        repeated over the block's rows, normalised to 1 on the first block.
    """

    mu: float | np.ndarray
    D: np.ndarray


class LowerBound(NamedTuple):
    """Lower bound on mu and a perturbation that attains it (``mu, Delta = mu_lower(M)``).

    Attributes
    ----------
    mu : float or ndarray
        ``1 / ||Delta||``; an array ``(k,)`` for a stack of matrices.
    Delta : ndarray
        ``(n, n)`` (``(k, n, n)``) complex, block diagonal in the structure, with
        ``det(I - M Delta) = 0`` (checked) and ``||Delta|| = 1 / mu``; all NaN where ``mu`` is 0
        (no perturbation of the structure makes ``I - M Delta`` singular).
    """

    mu: float | np.ndarray
    Delta: np.ndarray


# --------------------------------------------------------------------------- structure, input


@dataclass(frozen=True, eq=False)
class _Structure:
    """The block structure, with the index arrays the algorithms use."""

    sizes: tuple
    idx: np.ndarray     # (n,) block of every row
    P: np.ndarray       # (m, n) 0/1 block membership
    mask: np.ndarray    # (n, n) True inside the diagonal blocks

    @property
    def n(self):
        return self.idx.size

    @property
    def m(self):
        return len(self.sizes)

    @property
    def scalar(self):
        return all(k == 1 for k in self.sizes)

    def block_norm2(self, a):
        """Squared norms of ``a`` (``(..., n)``) per block -> ``(..., m)``."""
        return (a.real ** 2 + a.imag ** 2) @ self.P.T


def _structure(blocks, n):
    if blocks is None:
        sizes = (1,) * n
    else:
        try:
            raw = list(blocks) if not isinstance(blocks, (str, bytes)) else None
        except TypeError:
            raw = None
        ok = (raw is not None and len(raw) > 0
              and all(isinstance(k, numbers.Integral) and not isinstance(k, bool) and k > 0 for k in raw))
        sizes = tuple(int(k) for k in raw) if ok else None
        if sizes is None or sum(sizes) != n:
            raise InputError(f"blocks must be positive block sizes summing to M's size {n} (1: a complex "
                             f"scalar, k: a full complex k x k block), e.g. {(1,) * n}; got {blocks!r}")
    idx = np.repeat(np.arange(len(sizes)), sizes)
    P = (idx[None, :] == np.arange(len(sizes))[:, None]).astype(float)
    return _Structure(sizes, idx, P, idx[:, None] == idx[None, :])


def _stack(M, name="M"):
    """``M`` as a complex stack ``(k, n, n)`` and whether it was one matrix."""
    try:
        A = np.asarray(M)
    except Exception as exc:  # ragged nested lists and the like
        raise InputError(f"{name} must be a square matrix of shape (n, n) or a stack of shape (k, n, n); "
                         f"got {type(M).__name__} ({exc})") from None
    if A.ndim not in (2, 3) or A.shape[-1] != A.shape[-2] or A.shape[-1] == 0:
        raise InputError(f"{name} must be a square matrix of shape (n, n) or a stack of shape (k, n, n); "
                         f"got shape {A.shape}")
    if not (np.issubdtype(A.dtype, np.number) or A.dtype == bool):
        raise InputError(f"{name} must be numeric; got dtype {A.dtype}")
    A = A.astype(complex)
    if not np.all(np.isfinite(A)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(A))[0])
        raise InputError(f"{name} must be finite; got {A[bad]} at index {bad}")
    return (A[None] if A.ndim == 2 else A), A.ndim == 2


def _check_int(name, value, low):
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < low:
        raise OptionError(f"{name} must be an integer >= {low}; got {value!r}")
    return int(value)


def _seed_sequence(seed):
    """A fresh ``SeedSequence`` of ``seed`` (an int >= 0 or a ``SeedSequence``, copied so that
    spawning from it leaves the caller's untouched and a second call gives the same streams)."""
    if isinstance(seed, np.random.SeedSequence):
        return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key, pool_size=seed.pool_size)
    return np.random.SeedSequence(_check_int("seed", seed, 0))


def _normalised(M):
    """``M / c`` with ``c`` its largest entry modulus (1 for a zero matrix), and ``c``: mu is
    homogeneous, and the iterations' tolerances and the squares they form stay in range."""
    c = np.abs(M).max(axis=(1, 2), initial=0.0)
    c = np.where(c > 0, c, 1.0)[:, None, None]
    return M.real / c + 1j * (M.imag / c), c[:, 0, 0]     # real divisions: no overflow near 0


# --------------------------------------------------------------------------- upper bound


def _scaled(M, x, st):
    """``D M D^-1`` with ``D = diag(exp(x))`` per block; ``x`` is ``(k, m)``."""
    e = np.exp(x[:, st.idx])
    return M * (e[:, :, None] / e[:, None, :])


def _osborne(M, st, sweeps=4):
    """Block Osborne balancing: the ``D`` minimising ``||D M D^-1||_F`` (cyclic coordinate descent
    on ``sum |M_ij|^2 d_i^2 / d_j^2``), the upper bound's start."""
    N2 = st.P @ (M.real ** 2 + M.imag ** 2) @ st.P.T      # squared block norms (k, m, m)
    m = st.m
    N2[:, np.arange(m), np.arange(m)] = 0.0
    x = np.zeros((M.shape[0], m))
    for _ in range(sweeps):
        for j in range(m):
            r = np.einsum("kj,kj->k", N2[:, j, :], np.exp(2 * (x[:, [j]] - x)))   # row j, scaled
            c = np.einsum("kj,kj->k", N2[:, :, j], np.exp(2 * (x - x[:, [j]])))   # column j
            ok = (r > 0) & (c > 0)
            x[ok, j] += 0.25 * np.log(c[ok] / r[ok])
        x = np.clip(x - x[:, :1], -_LOG_D_MAX, _LOG_D_MAX)
    return x


def _sheet_hessian(X, U, s, Vh, A, st, j):
    r"""Second-order part of ``sigma_j(D M D^-1)`` (``j`` = 0 or 1) in the free ``log d``, without
    the coupling between ``sigma_1`` and ``sigma_2`` (the cluster model holds that exactly).

    ``X_k = P_k X - X P_k`` is the derivative of ``X`` along block ``k``, ``A_k = U^H X_k V``; the
    Hessian of an isolated ``sigma_j`` is that of the eigenvalue ``sigma_j`` of ``[[0, X], [X^H,
    0]]`` (eigenpairs ``+-sigma_m``, ``[u_m; +-v_m] / sqrt 2``):
    ``Re u_j^H X_kl v_j + 2 Re sum_m c_km conj(c_lm) / (sigma_j - lambda_m)``,
    ``c_km = (+-A_k[j, m] + conj(A_k[m, j])) / 2``; the ``+`` terms of the pair ``m`` = 1, 2 are
    left out.
    """
    Pf = st.P[1:]
    p = Pf.shape[0]
    u, v = U[:, :, j], Vh[:, j, :].conj()
    W = u.conj()[:, :, None] * X * v[:, None, :]
    B = (Pf @ W @ Pf.T).real
    hess = -(B + np.swapaxes(B, 1, 2))
    hess[:, np.arange(p), np.arange(p)] += s[:, [j]] * (st.block_norm2(u) + st.block_norm2(v))[:, 1:]
    ajm, amj = A[:, :, j, :], A[:, :, :, j].conj()         # (k, p, n)
    c_plus = 0.5 * (ajm + amj)[:, :, 2:]
    c_minus = 0.5 * (amj - ajm)
    d_plus = np.maximum(s[:, [j]] - s[:, 2:], 1e-13 * s[:, :1])
    d_minus = np.maximum(s[:, [j]] + s, 1e-300)
    hess += 2 * np.einsum("kpm,kqm->kpq", c_plus / d_plus[:, None, :], c_plus.conj()).real
    hess += 2 * np.einsum("kpm,kqm->kpq", c_minus / d_minus[:, None, :], c_minus.conj()).real
    return hess


def _local_model(X, U, s, Vh, st):
    r"""The local model of ``sigma_1(D M D^-1)`` at a point: its top two singular values as a 2 x 2
    Hermitian matrix, exact to first order, plus a quadratic for the rest.

    .. math::  f(x + \delta) \approx \lambda_{max}\Big(\mathrm{diag}(\sigma_1, \sigma_2)
               + \sum_k \delta_k R_k\Big) + \tfrac12 \delta^T H_c \delta,
               \qquad R_k = \mathrm{herm}\big((U^H X_k V)_{1:2, 1:2}\big)

    With ``Z = (I + a . sigma) / 2`` (``||a|| <= 1``, Pauli matrices) over the 2 x 2 density
    matrices, ``lambda_max(.) = max_a tr(Z .)`` and ``tr(Z sum delta_k R_k) = (c + J a) . delta``.
    Returns ``c (k, p)``, ``J (k, p, 3)`` and the two sheets' ``H_c`` ``(k, p, p)``; ``c + J e_z``
    is the gradient of ``sigma_1`` (``sigma (||u_k||^2 - ||v_k||^2)`` per block).
    """
    Pf = st.P[1:]
    G = np.einsum("kim,pi,kil->kpml", U.conj(), Pf, U)    # U^H P_p U
    H = np.einsum("kmi,pi,kli->kpml", Vh, Pf, Vh.conj())  # V^H P_p V
    A = G * s[:, None, None, :] - s[:, None, :, None] * H  # U^H X_p V
    g0, g1 = A[:, :, 0, 0].real, A[:, :, 1, 1].real
    r12 = 0.5 * (A[:, :, 0, 1] + A[:, :, 1, 0].conj())
    J = np.stack([r12.real, -r12.imag, 0.5 * (g0 - g1)], axis=-1)
    return 0.5 * (g0 + g1), J, _sheet_hessian(X, U, s, Vh, A, st, 0), _sheet_hessian(X, U, s, Vh, A, st, 1)


def _ball_max(Q, q):
    """``argmax -a^T Q a / 2 + q^T a`` over ``||a|| <= 1`` (``Q`` PSD, batched ``(k, 3, 3)``): the
    trust-region subproblem, ``a = (Q + lam I)^-1 q`` with the least ``lam >= 0`` in the ball."""
    lam_Q, V = np.linalg.eigh(Q)
    lam_Q = np.maximum(lam_Q, 0.0)
    qt = np.einsum("kji,kj->ki", V, q)

    def norm(lam):
        den = lam_Q + lam[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(qt == 0, 0.0, qt / den)     # a null direction of Q with q along it: inf
        return np.sqrt(np.sum(r ** 2, axis=1))

    lo = np.zeros(q.shape[0])
    hi = np.linalg.norm(q, axis=1) + 1e-300
    inside = norm(lo) <= 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        big = norm(mid) > 1.0
        lo, hi = np.where(big, mid, lo), np.where(big, hi, mid)
    lam = np.where(inside, 0.0, hi)
    den = lam_Q + lam[:, None]
    at = np.where(den > 0, qt / np.where(den > 0, den, 1.0), 0.0)
    return np.einsum("kij,kj->ki", V, at)


def _model_step(s, c, J, Hc0, Hc1):
    """Minimiser ``delta`` of the local model and its predicted decrease (min-max duality:
    ``delta(a) = -W (c + J a)``, ``W = H_c^-1``, then the concave maximisation over the ball; the
    sheets' ``H_c`` are weighted by the diagonal of ``Z`` found with the top sheet's)."""
    K, p = c.shape
    half, mean = 0.5 * (s[:, 0] - s[:, 1]), 0.5 * (s[:, 0] + s[:, 1])
    ez = np.zeros((K, 3))
    ez[:, 2] = half
    floor = 1e-9 * s[:, 0] + 1e-300
    a = np.zeros((K, 3))
    a[:, 2] = 1.0
    for _ in range(2):
        w0 = 0.5 * (1.0 + a[:, 2])
        Hc = w0[:, None, None] * Hc0 + (1.0 - w0)[:, None, None] * Hc1
        lam, V = np.linalg.eigh(0.5 * (Hc + np.swapaxes(Hc, 1, 2)))
        lam = np.maximum(lam, floor[:, None])
        W = (V / lam[:, None, :]) @ np.swapaxes(V, 1, 2)
        WJ = W @ J
        Q = np.swapaxes(J, 1, 2) @ WJ
        q = ez - np.einsum("kpi,kp->ki", WJ, c)
        a = _ball_max(Q, q)
    grad = c + np.einsum("kpi,ki->kp", J, a)
    delta = -np.einsum("kpq,kq->kp", W, grad)
    phi = mean + half * a[:, 2] - 0.5 * np.einsum("kp,kp->k", grad, -delta)
    return delta, s[:, 0] - phi


def _upper(M, st, max_iter=60):
    """Upper bound of a normalised stack: Newton steps of the two-sheet local model on ``log d``
    from Osborne's scaling, an Armijo line search on ``sigma_1`` itself.

    Returns ``(mu (k,), x (k, m), u (k, n), v (k, n))`` with ``x`` the log scaling and ``u, v``
    the top singular vectors of ``D M D^-1`` at the returned ``x``.
    """
    K = M.shape[0]
    if st.m == 1 or K == 0:
        x = np.zeros((K, st.m))
    else:
        x = _osborne(M, st)
        active = np.arange(K)
        for _ in range(max_iter):
            if active.size == 0:
                break
            Ma, xa = M[active], x[active]
            X = _scaled(Ma, xa, st)
            U, s, Vh = np.linalg.svd(X)
            f = s[:, 0]
            step, dec = _model_step(s, *_local_model(X, U, s, Vh, st))
            bad = ~np.all(np.isfinite(step), axis=1) | ~np.isfinite(dec)
            step[bad], dec[bad] = 0.0, 0.0
            longest = np.abs(step).max(axis=1)
            shrink = np.minimum(1.0, _MAX_STEP / np.maximum(longest, 1e-300))
            step *= shrink[:, None]
            dec *= shrink
            done = dec <= _NEWTON_TOL * f
            # backtracking (Armijo) line search on the points still moving
            t = np.ones(active.size)
            pending = ~done
            for _ in range(40):
                if not pending.any():
                    break
                k = np.nonzero(pending)[0]
                trial = xa[k].copy()
                trial[:, 1:] = np.clip(trial[:, 1:] + t[k, None] * step[k], -_LOG_D_MAX, _LOG_D_MAX)
                ft = np.linalg.svd(_scaled(Ma[k], trial, st), compute_uv=False)[:, 0]
                ok = ft <= f[k] - 1e-4 * t[k] * dec[k]
                x[active[k[ok]]] = trial[ok]
                pending[k[ok]] = False
                t[k[~ok]] *= 0.5
            done |= pending          # no acceptable step: at the minimum to round-off
            active = active[~done]
    X = _scaled(M, x, st)
    U, s, Vh = np.linalg.svd(X)
    return s[:, 0], x, U[:, :, 0], Vh[:, 0, :].conj()


def mu_upper(M, blocks=None, *, max_iter=60):
    r"""Upper bound on mu by optimal D-scaling: ``min_D sigma_max(D M D^-1)``.

    ``D = diag(d_1 I_{k_1}, ..., d_m I_{k_m})``, ``d_i > 0``, commutes with every perturbation of
    the structure, so ``mu(M) = mu(D M D^-1) <= sigma_max(D M D^-1)`` for every such ``D``; the
    bound is convex in ``log d`` (Sezginer & Overton 1990) and equals mu for at most three blocks
    (Doyle 1982).  The search starts from the block Osborne balancing (the ``D`` minimising
    ``||D M D^-1||_F``) and runs a damped Newton method on ``log d``.  Its local model keeps the
    top two singular values as a 2 x 2 Hermitian matrix, exact to first order (the gradient of
    ``sigma_1`` is ``sigma_1 (||u_i||^2 - ||v_i||^2)``, ``u, v`` its singular vectors), plus the
    analytic second-order terms of the others, and is minimised exactly (a trust-region
    subproblem over the 2 x 2 density matrices), as in Overton's methods for the largest
    eigenvalue: the plain Newton step where ``sigma_1`` is isolated, and still quadratic where
    ``sigma_1 = sigma_2`` at the minimum -- a kink that is generic from four blocks on and stalls
    a smooth method.  An Armijo line search on ``sigma_1`` itself accepts the steps.

    Parameters
    ----------
    M : array_like, shape (n, n) or (k, n, n)
        The matrix seen by the perturbation, or a stack of them (one per frequency).
    blocks : sequence of int, optional
        Block sizes summing to ``n``: 1 a complex scalar, ``k`` a full complex ``k x k`` block.
        Default: ``n`` complex scalars.
    max_iter : int, optional
        Newton iterations at most (default 60; the bound is valid whatever the number).

    Returns
    -------
    UpperBound
        ``(mu, D)``: ``mu = sigma_max(D M D^-1)`` (float, or ``(k,)``) and ``D`` ``(n, n)``
        (``(k, n, n)``) diagonal positive, 1 on the first block.

    Raises
    ------
    InputError
        ``M`` not square ``(n, n)`` / ``(k, n, n)``, not finite, or ``blocks`` not fitting ``n``.
    OptionError
        ``max_iter`` not an integer >= 0.

    Examples
    --------
    >>> import numpy as np
    >>> mu, D = mu_upper(np.array([[1.0, 4.0], [1.0, 1.0]]))
    >>> round(float(mu), 12), np.round(np.diag(D), 6).tolist()
    (3.0, [1.0, 2.0])
    """
    st_M, one = _stack(M)
    st = _structure(blocks, st_M.shape[-1])
    max_iter = _check_int("max_iter", max_iter, 0)
    Mn, c = _normalised(st_M)
    mu, x, _, _ = _upper(Mn, st, max_iter)
    d = np.exp(x[:, st.idx])
    D = d[:, :, None] * np.eye(st.n)
    mu = mu * c
    return UpperBound(float(mu[0]), D[0]) if one else UpperBound(mu, D)


# --------------------------------------------------------------------------- lower bound


def _q_matrix(a, b, st):
    """The structure's unitary-block ``Q`` with ``Q a = b`` blockwise (``||a_i|| = ||b_i||``):
    ``Q_i = b_i a_i^H / (||a_i|| ||b_i||)`` (for scalars the phase of ``b_i / a_i``); 0 on a
    block where ``a_i`` or ``b_i`` vanishes."""
    if st.scalar:
        r = b * a.conj()
        mag = np.abs(r)
        q = np.where(mag > 1e-300, r / np.where(mag > 1e-300, mag, 1.0), 0.0)
        return q[..., :, None] * np.eye(st.n)
    na, nb = np.sqrt(st.block_norm2(a)), np.sqrt(st.block_norm2(b))
    den = (na * nb)[..., st.idx]
    scale = np.where(den > 1e-300, 1.0 / np.where(den > 1e-300, den, 1.0), 0.0)
    return (b * scale)[..., :, None] * a.conj()[..., None, :] * st.mask


def _delta_norm(Delta, st):
    """``sigma_max`` of a block-diagonal ``Delta`` (``(..., n, n)``): the largest block norm."""
    if st.scalar:
        return np.abs(np.diagonal(Delta, axis1=-2, axis2=-1)).max(axis=-1)
    out = np.zeros(Delta.shape[:-2])
    start = 0
    for k in st.sizes:
        blk = Delta[..., start:start + k, start:start + k]
        out = np.maximum(out, np.linalg.norm(blk, 2, axis=(-2, -1)) if k > 1 else np.abs(blk[..., 0, 0]))
        start += k
    return out


def _diagonal_candidate(M, st):
    """The safe lower bound ``max_i sigma_max(M_ii)`` with its rank-one destabilising ``Delta``
    (``Delta_i = v u^H / sigma`` on the block ``i`` alone: ``det(I - M_ii Delta_i) = 0``)."""
    K, n = M.shape[:2]
    best = np.zeros(K)
    Delta = np.zeros((K, n, n), complex)
    start = 0
    for k in st.sizes:
        sl = slice(start, start + k)
        U, s, Vh = np.linalg.svd(M[:, sl, sl])
        better = s[:, 0] > best
        if better.any():
            inv = 1.0 / s[better, 0]
            blk = Vh[better, 0, :].conj()[:, :, None] * U[better, :, 0].conj()[:, None, :] * inv[:, None, None]
            Delta[better] = 0.0
            Delta[np.ix_(np.nonzero(better)[0], np.arange(start, start + k), np.arange(start, start + k))] = blk
            best[better] = s[better, 0]
        start += k
    return best, Delta


def _verified(M, Delta, st):
    """Which perturbations make ``I - M Delta`` singular to round-off."""
    n = M.shape[-1]
    sv = np.linalg.svd(np.eye(n) - M @ Delta, compute_uv=False)
    scale = 1.0 + np.linalg.norm(M, 2, axis=(-2, -1)) * _delta_norm(Delta, st)
    return np.isfinite(sv[:, -1]) & (sv[:, -1] <= _VERIFY_TOL * scale)


def _lower(M, st, rng, *, starts=4, max_iter=200, warm=None, target=None):
    """Lower bound of a normalised stack ``M`` (``(k, n, n)``) by the Packard-Doyle power iteration.

    ``warm``: optional start vectors ``(b, w)`` (``(k, n)`` each), e.g. from the upper bound's
    singular vectors; ``target``: the upper bounds, to stop a point once the bounds meet.
    Returns ``(mu (k,), Delta (k, n, n))``, every ``Delta`` verified (NaN where ``mu`` is 0).
    """
    K, n = M.shape[:2]
    best, Delta = _diagonal_candidate(M, st)
    S = starts + (warm is not None)
    if K and S and max_iter:
        z = rng.standard_normal((K, starts, 2, n)) + 1j * rng.standard_normal((K, starts, 2, n))
        b, w = z[:, :, 0], z[:, :, 1]
        if warm is not None:
            b = np.concatenate([warm[0][:, None, :], b], axis=1)
            w = np.concatenate([warm[1][:, None, :], w], axis=1)
        b = b / np.linalg.norm(b, axis=-1, keepdims=True)
        w = w / np.linalg.norm(w, axis=-1, keepdims=True)
        active = np.arange(K)
        if target is not None:
            active = active[best < target * (1 - _MET)]
        prev = np.full((K, S), np.inf)
        for it in range(1, max_iter + 1):
            if active.size == 0:
                break
            Ma = M[active][:, None]                                   # (k, 1, n, n)
            ba, wa = b[active], w[active]
            a = (Ma @ ba[..., None])[..., 0]
            beta = np.linalg.norm(a, axis=-1)
            a = a / np.where(beta > 0, beta, 1.0)[..., None]
            na = np.sqrt(st.block_norm2(a))
            nw = np.sqrt(st.block_norm2(wa))
            zz = a * (nw / np.where(na > 0, na, 1.0))[..., st.idx]
            wa = (np.swapaxes(Ma, -1, -2).conj() @ zz[..., None])[..., 0]
            alpha = np.linalg.norm(wa, axis=-1)
            wa = wa / np.where(alpha > 0, alpha, 1.0)[..., None]
            nw = np.sqrt(st.block_norm2(wa))
            ba = wa * (na / np.where(nw > 0, nw, 1.0))[..., st.idx]
            b[active], w[active] = ba, wa
            if it % _CHECK_EVERY and it != max_iter:
                continue
            # candidates: rho(Q M) of every start, Delta = Q / lambda
            Q = _q_matrix(a, ba, st)
            lam = np.linalg.eigvals(Q @ Ma)
            j = np.abs(lam).argmax(axis=-1)
            lam = np.take_along_axis(lam, j[..., None], -1)[..., 0]   # (k, S)
            s_best = np.abs(lam).argmax(axis=-1)
            r = np.arange(active.size)
            val, lam1 = np.abs(lam[r, s_best]), lam[r, s_best]
            better = val > best[active] * (1 + 1e-15)
            if better.any():
                cand = Q[r[better], s_best[better]] / lam1[better, None, None]
                ok = _verified(M[active[better]], cand, st)
                idx = active[better][ok]
                Delta[idx] = cand[ok]
                best[idx] = 1.0 / _delta_norm(cand[ok], st)
            converged = np.all(np.abs(beta - prev[active]) <= 1e-13 * beta, axis=-1) \
                & np.all(np.abs(alpha - beta) <= 1e-10 * np.maximum(beta, 1e-300), axis=-1)
            prev[active] = beta
            if target is not None:
                converged |= best[active] >= target[active] * (1 - _MET)
            active = active[~converged]
    ok = (best > 0) & _verified(M, Delta, st)
    Delta[~ok] = np.nan
    best[~ok] = 0.0
    return best, Delta


def _warm_start(x, u, v, st):
    """Power-iteration start from the upper bound's optimum: ``b = D^-1 v``, ``w = D v``."""
    d = np.exp(x[:, st.idx])
    return v / d, v * d


def mu_lower(M, blocks=None, *, seed=0, starts=4, max_iter=200, scaled_start=True):
    r"""Lower bound on mu by the power iteration of Packard & Doyle, with the destabilising ``Delta``.

    ``mu(M) = max rho(Q M)`` over the structure's unitary ``Q`` (Doyle 1982).  The power
    iteration (Packard & Doyle 1988; Skogestad & Postlethwaite ch. 8) seeks a fixed point of

    .. math::  \beta a = M b,\quad z_i = \frac{\|w_i\|}{\|a_i\|} a_i,\quad
               \alpha w = M^H z,\quad b_i = \frac{\|a_i\|}{\|w_i\|} w_i

    (``||a|| = ||w|| = 1``, blocks ``i`` of the structure), where ``M Q a = beta a`` with
    ``Q_i = b_i a_i^H / (||a_i|| ||b_i||)``.  Every few iterations each start's current ``Q``
    gives a candidate: ``lambda`` the eigenvalue of ``Q M`` of largest modulus, ``Delta = Q /
    lambda``, so ``det(I - M Delta) = 0`` with ``||Delta|| = 1/|lambda|`` whether or not the
    iteration has converged.  The best candidate over the starts is kept; ``max_i
    sigma_max(M_ii)`` (``Delta`` on one block) is the fallback.  The returned ``Delta`` is
    verified (``sigma_min(I - M Delta) <= 1e-9 (1 + ||M|| ||Delta||)``), otherwise a smaller
    verified one is returned.

    Parameters
    ----------
    M : array_like, shape (n, n) or (k, n, n)
        The matrix seen by the perturbation, or a stack of them.
    blocks : sequence of int, optional
        Block sizes (as :func:`mu_upper`); default ``n`` complex scalars.
    seed : int or numpy.random.SeedSequence, optional
        Seed of the random starts (default 0): the result is deterministic for a given seed.
    starts : int, optional
        Random starts (default 4), besides the scaled start.
    max_iter : int, optional
        Power iterations at most per start (default 200).
    scaled_start : bool, optional
        Also start from the singular vectors of the optimally scaled ``D M D^-1`` (default True;
        where the upper bound is tight this start is at the answer).

    Returns
    -------
    LowerBound
        ``(mu, Delta)``; ``mu`` a float (``(k,)`` for a stack), ``Delta`` ``(n, n)``
        (``(k, n, n)``) block diagonal with ``det(I - M Delta) = 0`` and ``||Delta|| = 1/mu``.

    Raises
    ------
    InputError
        ``M`` not square ``(n, n)`` / ``(k, n, n)``, not finite, or ``blocks`` not fitting ``n``.
    OptionError
        ``seed``, ``starts``, ``max_iter`` not integers >= 0, ``scaled_start`` not a bool.

    Examples
    --------
    >>> import numpy as np
    >>> M = np.array([[1.0, 4.0], [1.0, 1.0]])
    >>> mu, Delta = mu_lower(M)
    >>> round(float(mu), 12), round(float(abs(np.linalg.det(np.eye(2) - M @ Delta))), 12)
    (3.0, 0.0)
    """
    st_M, one = _stack(M)
    st = _structure(blocks, st_M.shape[-1])
    rng = np.random.default_rng(_seed_sequence(seed))
    starts = _check_int("starts", starts, 0)
    max_iter = _check_int("max_iter", max_iter, 0)
    if not isinstance(scaled_start, (bool, np.bool_)):
        raise OptionError(f"scaled_start must be True or False; got {scaled_start!r}")
    Mn, c = _normalised(st_M)
    warm = target = None
    if scaled_start:
        target, x, u, v = _upper(Mn, st)
        warm = _warm_start(x, u, v, st)
    mu, Delta = _lower(Mn, st, rng, starts=starts, max_iter=max_iter, warm=warm, target=target)
    mu, Delta = mu * c, Delta / c[:, None, None]
    return LowerBound(float(mu[0]), Delta[0]) if one else LowerBound(mu, Delta)


# --------------------------------------------------------------------------- over frequency

# Refinement: rounds of a denser local grid around the highest local maxima of the upper bound
# (each round puts _ZOOM_POINTS into the bracket of two neighbours: the bracket shrinks to 2/9),
# then around every crossing of 1 (band edges, _EDGE_POINTS a round).
_PEAKS = 3
_ZOOM_POINTS = 8
_PEAK_ROUNDS = 8
_EDGE_POINTS = 6
_EDGE_ROUNDS = 4
_BRACKET_TOL = 1e-9     # relative width below which a bracket is not refined further


@dataclass(frozen=True, eq=False)
class MuResult:
    """Bounds on mu over frequency and what they say about robust stability.

    Attributes
    ----------
    omega : ndarray
        Every frequency evaluated (rad/s), increasing: the grid, with ``refine`` also the
        frequencies of the system's poles inside it and the refinement points.
    upper, lower : ndarray
        The upper and lower bound of mu at each frequency.
    peak_upper, peak_frequency : float
        Largest upper bound and its frequency.
    peak_lower : float
        Largest lower bound (at ``delta_frequency``).
    delta : ndarray or None
        ``(n, n)`` complex block-diagonal perturbation with ``||delta|| = 1 / peak_lower`` and
        ``det(I - M(j w) delta) = 0`` at ``w = delta_frequency`` (for a discrete-time system at
        ``z = e^{j w Ts}``): the loop closed with it has a pole on the stability boundary there.
        None where ``peak_lower`` is 0.
    delta_frequency : float or None
        The frequency of ``delta``.
    bands : tuple of (float, float)
        Frequency intervals where the upper bound is >= 1 (edges interpolated between refined
        points).
    robust_margin : float
        ``1 / peak_upper``: stable for every perturbation of the structure with
        ``||Delta_i|| < robust_margin`` (in units of the weights), if ``M`` is stable; inf where
        the upper bound is 0.
    blocks : tuple of int
        The structure.
    nominal_stable : bool or None
        Whether the system ``M`` is stable (the mu test presumes it); None when ``M`` was given
        as a callable or as samples.
    refined : bool
        Whether the peak and the band edges were refined.
    """

    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    peak_upper: float
    peak_frequency: float
    peak_lower: float
    delta: np.ndarray | None
    delta_frequency: float | None
    bands: tuple
    robust_margin: float
    blocks: tuple
    nominal_stable: bool | None
    refined: bool

    @property
    def robustly_stable(self):
        """True if proven (``peak_upper < 1`` and ``M`` not known unstable), False if disproven
        (``peak_lower >= 1`` or ``M`` unstable), None if the bounds straddle 1."""
        if self.nominal_stable is False or self.peak_lower >= 1:
            return False
        return True if self.peak_upper < 1 else None

    def summary(self):
        """The verdict in plain language, with the peak and the bands."""
        bands = ", ".join(f"{lo:.4g} and {hi:.4g}" for lo, hi in self.bands)
        peak = (f"peak mu between {self.peak_lower:.4g} and {self.peak_upper:.4g} "
                f"(upper bound at {self.peak_frequency:.4g} rad/s)")
        if self.nominal_stable is False:
            return (f"not robustly stable: the nominal interconnection M is unstable, so mu ({peak}) "
                    f"says nothing about robust stability")
        if self.peak_upper < 1:
            return (f"robustly stable for every perturbation up to {self.robust_margin:.4g} times the "
                    f"weights ({peak})")
        if self.peak_lower >= 1:
            return (f"not robustly stable: mu >= 1 between {bands} rad/s; a perturbation of "
                    f"{1 / self.peak_lower:.4g} times the weights destabilises the loop at "
                    f"{self.delta_frequency:.4g} rad/s ({peak})")
        text = f"robust stability not proven: the upper bound of mu is >= 1 between {bands} rad/s"
        if self.peak_lower > 0:
            text += (f" but the lower bound stays below 1: stable for perturbations up to "
                     f"{self.robust_margin:.4g} times the weights, unstable for one of "
                     f"{1 / self.peak_lower:.4g} times them")
        return f"{text} ({peak})"

    def to_dict(self):
        """JSON-able dict (``delta`` as real and imaginary parts; an infinite margin as None)."""
        delta = None if self.delta is None else {
            "frequency": self.delta_frequency, "real": self.delta.real.tolist(),
            "imag": self.delta.imag.tolist()}
        margin = self.robust_margin if np.isfinite(self.robust_margin) else None
        return {"blocks": list(self.blocks), "omega": self.omega.tolist(), "upper": self.upper.tolist(),
                "lower": self.lower.tolist(), "peak_upper": self.peak_upper,
                "peak_frequency": self.peak_frequency, "peak_lower": self.peak_lower, "delta": delta,
                "bands": [[lo, hi] for lo, hi in self.bands], "robust_margin": margin,
                "robustly_stable": self.robustly_stable, "nominal_stable": self.nominal_stable,
                "refined": self.refined, "summary": self.summary()}


def _omega(omega):
    try:
        w = np.asarray(omega, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"omega must be a 1-D array of frequencies (rad/s); got {type(omega).__name__}") from None
    if w.ndim != 1 or w.size == 0:
        raise InputError(f"omega must be a 1-D array of frequencies (rad/s) of shape (k,), k >= 1; "
                         f"got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0) or np.any(np.diff(w) <= 0):
        raise InputError("omega must be finite, non-negative and strictly increasing (rad/s); "
                         f"got {w[:6].tolist()}{' ...' if w.size > 6 else ''}")
    return w


def _lti_evaluator(sys, w):
    """``(evaluate, pole frequencies, nominal stability, n)`` of a python-control system."""
    import control

    if isinstance(sys, control.FrequencyResponseData):
        raise InputError("M is a FrequencyResponseData (samples only): pass its response as an array "
                         "of shape (k, n, n) with its omega and refine=False")
    if sys.noutputs != sys.ninputs:
        raise InputError(f"M must be square (as many perturbation inputs as outputs); got a system with "
                         f"{sys.noutputs} outputs and {sys.ninputs} inputs")
    discrete = sys.isdtime()
    Ts = (1.0 if sys.dt is True else float(sys.dt)) if discrete else None
    if discrete and w[-1] > np.pi / Ts * (1 + 1e-12):
        raise InputError(f"omega must not exceed the Nyquist frequency pi/Ts = {np.pi / Ts:.6g} rad/s of "
                         f"the discrete-time M; got {w[-1]:.6g}")
    poles = np.asarray(sys.poles(), complex)
    if discrete:
        stable = bool(np.all(np.abs(poles) < 1))
        freqs = np.abs(np.angle(poles)) / Ts
    else:
        stable = bool(np.all(poles.real < 0))
        freqs = np.abs(poles.imag)
    freqs = freqs[(freqs > w[0]) & (freqs < w[-1])]

    def point(ws):
        return np.exp(1j * ws * Ts) if discrete else 1j * ws

    if isinstance(sys, control.StateSpace):
        A, B, C, D = (np.asarray(x, complex) for x in (sys.A, sys.B, sys.C, sys.D))
        eye = np.eye(A.shape[0])

        def evaluate(ws):
            z = point(ws)
            if A.shape[0] == 0:
                return np.broadcast_to(D, (ws.size,) + D.shape).copy()
            pencil = z[:, None, None] * eye - A
            try:
                X = np.linalg.solve(pencil, np.broadcast_to(B, (ws.size,) + B.shape))
            except np.linalg.LinAlgError:
                k = next(k for k in range(ws.size) if np.linalg.matrix_rank(pencil[k]) < A.shape[0])
                raise InputError(f"M(omega) must be finite; M has a pole at omega = {ws[k]:g} rad/s") from None
            return C @ X + D
    else:
        def evaluate(ws):
            return np.moveaxis(np.asarray(sys(point(ws), squeeze=False, warn_infinite=False), complex), -1, 0)
    return evaluate, np.unique(freqs), stable, sys.ninputs


def _callable_evaluator(fun, w):
    first = np.asarray(fun(float(w[0])))
    if first.ndim != 2 or first.shape[0] != first.shape[1] or first.shape[0] == 0:
        raise InputError(f"M(omega) must return a square matrix of shape (n, n); got shape {first.shape} "
                         f"at omega = {w[0]:g}")
    n = first.shape[0]

    def evaluate(ws):
        out = np.empty((ws.size, n, n), complex)
        for i, wi in enumerate(ws):
            Mi = np.asarray(fun(float(wi)))
            if Mi.shape != (n, n):
                raise InputError(f"M(omega) must return a square matrix of shape ({n}, {n}) at every "
                                 f"frequency; got shape {Mi.shape} at omega = {wi:g}")
            out[i] = Mi
        return out
    return evaluate, np.zeros(0), None, n


def _merge(w, up, lo, De, w_new, r):
    up_new, lo_new, De_new = r
    w = np.concatenate([w, w_new])
    order = np.argsort(w, kind="stable")
    w, up, lo, De = w[order], np.concatenate([up, up_new])[order], np.concatenate([lo, lo_new])[order], \
        np.concatenate([De, De_new])[order]
    keep = np.r_[True, np.diff(w) > 0]
    return w[keep], up[keep], lo[keep], De[keep]


def _peak_points(w, up):
    """Refinement points inside the brackets of the highest local maxima of the upper bound."""
    K = w.size
    if K < 2:
        return np.zeros(0)
    left = np.r_[True, up[1:] >= up[:-1]]
    right = np.r_[up[:-1] >= up[1:], True]
    peaks = np.nonzero(left & right)[0]
    peaks = peaks[np.argsort(-up[peaks], kind="stable")][:_PEAKS]
    pts = []
    for i in peaks:
        a, b = w[max(i - 1, 0)], w[min(i + 1, K - 1)]
        if b - a > _BRACKET_TOL * max(w[i], 1e-300):
            pts.append(np.linspace(a, b, _ZOOM_POINTS + 2)[1:-1])
    return np.unique(np.concatenate(pts)) if pts else np.zeros(0)


def _edge_points(w, up):
    """Refinement points inside every bracket where the upper bound crosses 1."""
    above = up >= 1
    i = np.nonzero(above[1:] != above[:-1])[0]
    pts = [np.linspace(w[k], w[k + 1], _EDGE_POINTS + 2)[1:-1] for k in i
           if w[k + 1] - w[k] > _BRACKET_TOL * w[k + 1]]
    return np.unique(np.concatenate(pts)) if pts else np.zeros(0)


def _bands(w, up):
    """Intervals where ``up >= 1``; edges by linear interpolation between the bracketing points."""
    above = up >= 1
    bands = []
    k, K = 0, w.size
    while k < K:
        if not above[k]:
            k += 1
            continue
        j = k
        while j + 1 < K and above[j + 1]:
            j += 1
        lo = w[k] if k == 0 else w[k - 1] + (1 - up[k - 1]) / (up[k] - up[k - 1]) * (w[k] - w[k - 1])
        hi = w[j] if j == K - 1 else w[j] + (up[j] - 1) / (up[j] - up[j + 1]) * (w[j + 1] - w[j])
        bands.append((float(lo), float(hi)))
        k = j + 1
    return tuple(bands)


def mu_frequency(M, omega, blocks=None, *, refine=True, seed=0, starts=2):
    r"""Upper and lower bounds on mu over frequency, the peak refined, as a :class:`MuResult`.

    At every frequency: :func:`mu_upper` (D-scaling), then :func:`mu_lower` started from the
    scaled singular vectors (where the bounds meet, at once) and from ``starts`` random vectors;
    all frequencies of a pass are computed together.  With ``refine`` the grid is first
    completed with the frequencies of the system's poles inside it (a narrow resonance between
    grid points is not missed), then the three highest local maxima of the upper bound are
    zoomed into (rounds of 8 points between the neighbours of the maximum: the bracket shrinks
    to 2/9 a round, 8 rounds), then every crossing of 1 (4 rounds of 6 points).  The peak found
    is the largest value evaluated: a grid method cannot prove that no narrower peak lies
    between its points.

    Parameters
    ----------
    M : python-control LTI system, callable or array_like
        The interconnection seen by the perturbation (its outputs to the perturbation's inputs,
        as many inputs as outputs): a ``StateSpace`` / ``TransferFunction`` (continuous: at
        ``s = j w``; discrete: at ``z = e^{j w Ts}``), a callable ``M(w) -> (n, n)`` array, or
        the samples ``(k, n, n)`` at ``omega`` (then ``refine=False``).
    omega : array_like, shape (k,)
        Frequencies (rad/s), non-negative, strictly increasing; at most the Nyquist frequency
        for a discrete-time system.
    blocks : sequence of int, optional
        Block sizes (as :func:`mu_upper`); default one complex scalar per input.
    refine : bool, optional
        Refine the peak and the band edges (default True; needs ``M`` evaluable anywhere).
    seed : int or numpy.random.SeedSequence, optional
        Seed of the lower bound's random starts (default 0): results are deterministic.
    starts : int, optional
        Random starts of the lower bound per frequency (default 2).

    Returns
    -------
    MuResult

    Raises
    ------
    InputError
        ``omega`` not a strictly increasing non-negative 1-D array (or beyond Nyquist), ``M`` not
        square, not finite at a frequency, of the wrong shape, or ``blocks`` not fitting.
    OptionError
        ``refine=True`` with sampled ``M``; ``refine`` not a bool; ``seed``, ``starts`` invalid.

    Examples
    --------
    >>> import control
    >>> P = control.ss([[0.5, 0.1], [0.0, 0.3]], [[1.0, 0.0], [0.0, 1.0]],
    ...                [[0.4, 0.2], [0.1, 0.3]], 0, dt=0.01)
    >>> res = mu_frequency(P, np.geomspace(0.1, 314, 50))
    >>> res.robustly_stable, round(res.robust_margin, 4)
    (True, 1.0424)
    """
    w = _omega(omega)
    if not isinstance(refine, (bool, np.bool_)):
        raise OptionError(f"refine must be True or False; got {refine!r}")
    starts = _check_int("starts", starts, 0)
    seeds = _seed_sequence(seed)
    samples = None
    if _is_lti(M):
        evaluate, extra, nominal, n = _lti_evaluator(M, w)
    elif callable(M):
        evaluate, extra, nominal, n = _callable_evaluator(M, w)
    else:
        samples, _ = _stack(M)
        if samples.shape[0] != w.size:
            raise InputError(f"M sampled at omega must have shape ({w.size}, n, n); got shape {np.shape(M)}")
        if refine:
            raise OptionError("refine=True needs M evaluable at any frequency (a python-control system or a "
                              "callable); pass refine=False with samples")
        extra, nominal, n = np.zeros(0), None, samples.shape[-1]
    st = _structure(blocks, n)

    def bounds(ws, Ms=None):
        if Ms is None:
            Ms, _ = _stack(evaluate(ws), "M(omega)") if ws.size else (np.zeros((0, n, n), complex), None)
        bad = ~np.all(np.isfinite(Ms), axis=(1, 2))
        if bad.any():
            raise InputError(f"M(omega) must be finite; got a non-finite entry at omega = {ws[bad][0]:g}")
        Mn, c = _normalised(Ms)
        up, x, u, v = _upper(Mn, st)
        lo, De = _lower(Mn, st, np.random.default_rng(seeds.spawn(1)[0]), starts=starts,
                        warm=_warm_start(x, u, v, st), target=up)
        return up * c, lo * c, De / c[:, None, None]

    if samples is not None:
        up, lo, De = bounds(w, samples)
    else:
        if refine and extra.size:
            w = np.unique(np.concatenate([w, extra]))
        up, lo, De = bounds(w)
        if refine:
            for _ in range(_PEAK_ROUNDS):
                new = np.setdiff1d(_peak_points(w, up), w)
                if new.size == 0:
                    break
                w, up, lo, De = _merge(w, up, lo, De, new, bounds(new))
            for _ in range(_EDGE_ROUNDS):
                new = np.setdiff1d(_edge_points(w, up), w)
                if new.size == 0:
                    break
                w, up, lo, De = _merge(w, up, lo, De, new, bounds(new))
    i, j = int(np.argmax(up)), int(np.argmax(lo))
    peak_upper, peak_lower = float(up[i]), float(lo[j])
    delta = De[j].copy() if peak_lower > 0 else None
    for a in (w, up, lo) + (() if delta is None else (delta,)):
        a.setflags(write=False)
    return MuResult(omega=w, upper=up, lower=lo, peak_upper=peak_upper, peak_frequency=float(w[i]),
                    peak_lower=peak_lower, delta=delta,
                    delta_frequency=float(w[j]) if peak_lower > 0 else None, bands=_bands(w, up),
                    robust_margin=1.0 / peak_upper if peak_upper > 0 else np.inf, blocks=st.sizes,
                    nominal_stable=nominal, refined=bool(refine and samples is None))


def _is_lti(obj):
    try:
        import control
    except ImportError:  # pragma: no cover - control is a dependency
        return False
    return isinstance(obj, control.LTI)
