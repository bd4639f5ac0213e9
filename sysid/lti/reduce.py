r"""Discrete-time balanced model reduction with matched DC gain.

python-control 0.10.2's ``balred`` calls slycot with ``dico='C'`` whatever the system's time
base, so it reduces a discrete system as if it were continuous; this module does the
discrete square-root algorithm itself.

1. Unstable (and unit-circle) modes are split off by an ordered real Schur form and a Sylvester
   equation, and kept unchanged.
2. The stable part ``(A, B, C)`` gets its discrete Gramians
   ``Wc = A Wc A' + B B'`` and ``Wo = A' Wo A + C'C`` (``scipy.linalg.solve_discrete_lyapunov``);
   with square-root factors ``Wc = Lc Lc'``, ``Wo = Lo Lo'`` and the SVD
   ``Lo' Lc = U S V'`` the balancing transformation is ``T = Lc V S^-1/2``,
   ``T^-1 = S^-1/2 U' Lo'``; ``S`` holds the Hankel singular values.
3. The balanced realisation is partitioned after ``order`` states.  ``method="truncate"`` drops
   the rest; ``method="matchdc"`` (default) residualises it (discrete singular perturbation):
   ``Ar = A11 + A12 (I - A22)^-1 A21``, ``Br = B1 + A12 (I - A22)^-1 B2``,
   ``Cr = C1 + C2 (I - A22)^-1 A21``, ``Dr = D + C2 (I - A22)^-1 B2``, which keeps the DC gain
   exactly -- what a loop with a mode near ``z = 1`` (the tilt angle as the integral of the tilt
   rate) needs.

Both methods keep stability and satisfy ``||G - Gr||_inf <= 2 sum(discarded singular values)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from ..errors import InputError, check_choice

__all__ = ["ReducedModel", "balanced_reduction", "hankel_singular_values"]


def _sqrt_psd(W):
    """A factor L with W = L L' for a symmetric positive semi-definite W (eigen-decomposition)."""
    W = 0.5 * (W + W.T)
    w, V = np.linalg.eigh(W)
    return V * np.sqrt(np.clip(w, 0, None))


def _split_unstable(A, B, C, tol=1e-9):
    """Block-diagonal split: (As, Bs, Cs) with |eig| < 1 - tol, and (Au, Bu, Cu) with the rest."""
    T, Z, sdim = linalg.schur(A, output="real", sort=lambda re, im: np.hypot(re, im) < 1 - tol)
    n = A.shape[0]
    if sdim == n:
        return (A, B, C), (np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0)))
    T11, T12, T22 = T[:sdim, :sdim], T[:sdim, sdim:], T[sdim:, sdim:]
    # find X with T11 X - X T22 = -T12, then [[I, X], [0, I]] decouples the blocks
    X = linalg.solve_sylvester(T11, -T22, -T12)
    Tinv = np.block([[np.eye(sdim), -X], [np.zeros((n - sdim, sdim)), np.eye(n - sdim)]])
    Tm = np.block([[np.eye(sdim), X], [np.zeros((n - sdim, sdim)), np.eye(n - sdim)]])
    Bz, Cz = Z.T @ B, C @ Z
    Bd, Cd = Tinv @ Bz, Cz @ Tm
    return ((T11, Bd[:sdim], Cd[:, :sdim]), (T22, Bd[sdim:], Cd[:, sdim:]))


def hankel_singular_values(A, B, C):
    """Hankel singular values of a stable discrete system (descending)."""
    A, B, C = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C))
    if np.any(np.abs(np.linalg.eigvals(A)) >= 1):
        raise InputError("Hankel singular values need a stable system (all |eig(A)| < 1)")
    Wc = linalg.solve_discrete_lyapunov(A, B @ B.T)
    Wo = linalg.solve_discrete_lyapunov(A.T, C.T @ C)
    return np.linalg.svd(_sqrt_psd(Wo).T @ _sqrt_psd(Wc), compute_uv=False)


@dataclass(frozen=True)
class ReducedModel:
    """A reduced discrete state-space model.

    Attributes
    ----------
    A, B, C, D : ndarray
    Ts : float
    hsv : ndarray
        Hankel singular values of the stable part (descending).
    n_unstable : int
        Unstable modes kept as they are.
    error_bound : float
        ``2 * sum`` of the discarded Hankel singular values (bound on the H-infinity error).
    method : str
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Ts: float
    hsv: np.ndarray
    n_unstable: int
    error_bound: float
    method: str

    @property
    def order(self):
        return self.A.shape[0]

    def to_control(self):
        import control  # 0.3-0.5 s to import: see sysid.design.loops.thetadot_plant

        return control.ss(self.A, self.B, self.C, self.D, self.Ts)


def balanced_reduction(A, B, C, D, order, *, Ts, method="matchdc"):
    """Reduce a discrete system to ``order`` states by square-root balanced truncation.

    Parameters
    ----------
    A, B, C, D : array_like
    order : int
        States of the reduced model (including the unstable ones kept).
    Ts : float
        Sampling interval, s.
    method : {"matchdc", "truncate"}

    Returns
    -------
    ReducedModel
    """
    check_choice("method", method, ("matchdc", "truncate"))
    A, B, C = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C))
    D = np.atleast_2d(np.asarray(D, float))
    (As, Bs, Cs), (Au, Bu, Cu) = _split_unstable(A, B, C)
    nu = Au.shape[0]
    if not (isinstance(order, (int, np.integer)) and nu <= order <= A.shape[0]):
        raise InputError(f"order must be an integer from {nu} (the unstable modes) to {A.shape[0]}, got {order!r}")
    k = order - nu
    Wc = linalg.solve_discrete_lyapunov(As, Bs @ Bs.T)
    Wo = linalg.solve_discrete_lyapunov(As.T, Cs.T @ Cs)
    Lc, Lo = _sqrt_psd(Wc), _sqrt_psd(Wo)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    keep = s > s[0] * 1e-14 if len(s) else np.zeros(0, bool)
    r = int(keep.sum())  # minimal part of the stable subsystem
    if k > r:
        raise InputError(f"the stable part has only {r} controllable and observable states; order {order} too large")
    S_ = np.sqrt(s[:r])
    T = Lc @ Vt[:r].T / S_
    Ti = (U[:, :r] / S_).T @ Lo.T
    # each balanced state's sign is the SVD's choice, which differs between BLAS kernels: fix it so that
    # the input's largest entry on the state is positive (the same realisation, and controller.json,
    # on every machine; issue 22)
    flip = np.sign((Ti @ Bs)[np.arange(r), np.argmax(np.abs(Ti @ Bs), axis=1)]) if Bs.size else np.ones(r)
    flip[flip == 0] = 1.0
    T, Ti = T * flip, Ti * flip[:, None]
    Ab, Bb, Cb = Ti @ As @ T, Ti @ Bs, Cs @ T
    A11, A12, A21, A22 = Ab[:k, :k], Ab[:k, k:], Ab[k:, :k], Ab[k:, k:]
    B1, B2, C1, C2 = Bb[:k], Bb[k:], Cb[:, :k], Cb[:, k:]
    if method == "matchdc" and A22.size:
        M = np.linalg.inv(np.eye(A22.shape[0]) - A22)
        Ar = A11 + A12 @ M @ A21
        Br = B1 + A12 @ M @ B2
        Cr = C1 + C2 @ M @ A21
        Dr = D + C2 @ M @ B2
    else:
        Ar, Br, Cr, Dr = A11, B1, C1, D.copy()
    if nu:
        Ar = linalg.block_diag(Ar, Au)
        Br = np.vstack((Br, Bu))
        Cr = np.hstack((Cr, Cu))
    return ReducedModel(Ar, Br, Cr, Dr, float(Ts), s, nu, float(2 * np.sum(s[k:])), method)
