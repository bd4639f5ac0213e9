"""State-space realisations of identified polynomial models in the paper's forms (1) and (2).

``x(k+1) = A x(k) + B u(k) + J v(k)``, ``y(k) = C x(k) + H v(k)``, ``v`` white with variance
``Dv`` (the paper: ``Dv = 1``, ``H = 1`` after scaling).  The realisation is the observer
canonical innovations form of :meth:`sysid.models.PolynomialModel.innovations_form`, of order
``max(deg A F D, deg B D, deg C F)``: 9 for the paper's ARMAX(7,7,7,3), 10 for its
BJ(3,3,3,7,1) (the paper's 6 wheel states come from a reduction, see
:func:`sysid.design.balanced_reduction`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import linalg

__all__ = ["Realization", "realize", "realize_process", "cancel_common_factors"]


@dataclass(frozen=True)
class Realization:
    """``(A, B, C, J, H)`` of form (1)/(2) with the innovation variance ``Dv``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    J: np.ndarray
    H: float
    Dv: float
    Ts: float

    @property
    def order(self):
        return self.A.shape[0]

    def to_control(self):
        """``control.StateSpace`` from ``[u, v]`` to ``y``."""
        import control  # 0.3-0.5 s to import: see sysid.design.loops.thetadot_plant

        return control.ss(self.A, np.hstack((self.B, self.J)), self.C, np.array([[0.0, self.H]]), self.Ts)


def _well_conditioned(A, B, C, J):
    """An equivalent realisation with better numerical conditioning.

    The observer canonical form's entries are the polynomial coefficients, which at 200 Hz are
    binomial-like and make Riccati solvers fail ("too far from generalized Schur form").  An
    orthogonal Schur transformation followed by diagonal balancing (``scipy.linalg.matrix_balance``)
    keeps the transfer functions and the order.
    """
    _, Z = linalg.schur(A, output="real")
    A1, B1, C1, J1 = Z.T @ A @ Z, Z.T @ B, C @ Z, Z.T @ J
    _, (scale, _) = linalg.matrix_balance(A1, permute=False, separate=True)
    A2 = (A1 * scale) / scale[:, None]
    return A2, B1 / scale[:, None], C1 * scale, J1 / scale[:, None]


def _deflate(p, root):
    """``p`` (powers of q^-1) divided by ``(1 - root q^-1)`` (with the conjugate factor for a complex root).

    The (small) remainder of the division is dropped: the root was only near one of ``p``.
    """
    f = np.array([1.0, -root.real]) if abs(root.imag) < 1e-12 else np.array([1.0, -2 * root.real, abs(root) ** 2])
    return np.polydiv(p, f)[0]


def _matching_root(p, pole, tol):
    """The root of ``p`` of the same kind (real, or complex in the same half plane) within ``tol`` of ``pole``."""
    if len(p) < 2:
        return None
    roots = np.roots(p)
    if abs(pole.imag) < 1e-12:
        roots = roots[np.abs(roots.imag) < 1e-12]
    else:
        roots = roots[np.sign(roots.imag) == np.sign(pole.imag)]
    if not len(roots):
        return None
    r = roots[np.argmin(np.abs(roots - pole))]
    return r if abs(r - pole) < tol else None


def cancel_common_factors(model, *, tol=5e-3):
    """The model without the stable factors that cancel from every transfer function it holds.

    A prediction-error fit on data from a plant of lower order than its structure may spend a
    degree of freedom on a factor common to ``A``, ``B`` and ``C`` (ARMAX), to ``B`` and ``F`` or
    to ``C`` and ``D`` (BJ): it cancels in ``G`` and ``H`` alike but leaves a nearly
    uncontrollable and unobservable mode that makes the design's Riccati equations ill posed
    (MATLAB users remove it with ``minreal``).  A root is common when a root of the same kind
    (real, or a complex pair) of every other polynomial lies within ``tol`` of it; unstable
    poles are never removed, and an exact factor ``(1 - q^-1)`` of ``B`` (the tilt model's held
    zero) is kept exactly.  The parameter covariance does not apply to the reduced polynomials
    and is dropped.

    Returns
    -------
    PolynomialModel
        ``model`` itself when nothing cancels.
    """
    A, B, C, D, F = (np.asarray(getattr(model, k), float) for k in "ABCDF")
    nk = int(np.argmax(np.abs(B) > 0)) if np.any(B) else 0
    Bp, held = B[nk:], 0
    while len(Bp) > 1 and abs(np.sum(Bp)) <= 1e-9 * np.sum(np.abs(Bp)):
        Bp, held = np.polydiv(Bp, [1.0, -1.0])[0], held + 1
    polys = {"A": A, "B": Bp, "C": C, "D": D, "F": F}
    groups = [("A", ("B", "C")), ("F", ("B",)), ("D", ("C",))]
    removed, changed = 0, True
    while changed:
        changed = False
        for den, nums in groups:
            if len(polys[den]) < 2:
                continue
            for pole in np.roots(polys[den]):
                if abs(pole) >= 1.0 or (pole.imag < -1e-12):  # a complex pair is handled at its upper root
                    continue
                matches = {n: _matching_root(polys[n], pole, tol) for n in nums}
                if any(r is None for r in matches.values()):
                    continue
                polys[den] = _deflate(polys[den], pole)
                for n, r in matches.items():
                    polys[n] = _deflate(polys[n], r)
                removed, changed = removed + 1, True
                break
            if changed:
                break
    if not removed:
        return model
    Bp = polys["B"]
    for _ in range(held):
        Bp = np.convolve(Bp, [1.0, -1.0])
    return replace(model, A=polys["A"], B=np.r_[np.zeros(nk), Bp], C=polys["C"], D=polys["D"], F=polys["F"],
                   cov=None, parameter_names=())


def realize(model, *, unit_noise=True, balanced=True):
    """Form (1)/(2) of a :class:`~sysid.models.PolynomialModel`.

    Parameters
    ----------
    model : PolynomialModel
    unit_noise : bool
        Scale ``v`` to unit variance (``Dv = 1``, ``J`` and ``H`` carry the noise level,
        ``H = sqrt(lambda)``) as the paper does; otherwise ``H = 1`` and ``Dv = lambda``.
    balanced : bool
        Return the numerically better conditioned equivalent of the observer form (same order
        and transfer functions; see :func:`_well_conditioned`); False gives the observer form.

    Returns
    -------
    Realization
    """
    A, B, C, K = model.innovations_form()
    if balanced:
        A, B, C, K = _well_conditioned(A, B, C, K)
    lam = float(model.noise_variance)
    if unit_noise:
        s = np.sqrt(lam)
        return Realization(A, B, C, K * s, s, 1.0, model.Ts)
    return Realization(A, B, C, K, 1.0, lam, model.Ts)


def realize_process(model, input=0):  # noqa: A002 - the name ProcessModel uses
    """State space ``(A, B, C)`` of input ``input`` of a first-order process model.

    The exact ZOH discretisation ``B(q^-1)/F(q^-1)`` of ``K e^{-delay p}/(Tp + 1)``
    (:meth:`sysid.models.ProcessModel.discrete`, fractional delays included) in controllable
    canonical form; the delay samples are states, so ``C B = 0`` when the delay is at least one
    sample and the realisation has no feedthrough unless the model has neither delay nor lag.

    Returns
    -------
    A, B, C, D : ndarray
    """
    b, f = model.discrete(input)
    n = max(len(b), len(f))
    b = np.concatenate((b, np.zeros(n - len(b)))) / f[0]
    f = np.concatenate((f, np.zeros(n - len(f)))) / f[0]
    m = n - 1
    A = np.zeros((m, m))
    A[0, :] = -f[1:]
    A[1:, :-1] = np.eye(m - 1)
    B = np.zeros((m, 1))
    B[0, 0] = 1.0
    C = (b[1:] - b[0] * f[1:])[None, :]
    D = np.array([[b[0]]])
    return A, B, C, D
