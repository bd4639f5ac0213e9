"""State-space realisations of identified polynomial models in the paper's forms (1) and (2).

``x(k+1) = A x(k) + B u(k) + J v(k)``, ``y(k) = C x(k) + H v(k)``, ``v`` white with variance
``Dv`` (the paper: ``Dv = 1``, ``H = 1`` after scaling).  The realisation is the observer
canonical innovations form of :meth:`sysid.models.PolynomialModel.innovations_form`, of order
``max(deg A F D, deg B D, deg C F)``: 9 for the paper's ARMAX(7,7,7,3), 10 for its
BJ(3,3,3,7,1) (the paper's 6 wheel states come from a reduction, see
:func:`sysid.design.balanced_reduction`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Realization", "realize", "realize_process"]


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
        import control

        return control.ss(self.A, np.hstack((self.B, self.J)), self.C, np.array([[0.0, self.H]]), self.Ts)


def _well_conditioned(A, B, C, J):
    """An equivalent realisation with better numerical conditioning.

    The observer canonical form's entries are the polynomial coefficients, which at 200 Hz are
    binomial-like and make Riccati solvers fail ("too far from generalized Schur form").  An
    orthogonal Schur transformation followed by diagonal balancing (``scipy.linalg.matrix_balance``)
    keeps the transfer functions and the order.
    """
    from scipy import linalg

    _, Z = linalg.schur(A, output="real")
    A1, B1, C1, J1 = Z.T @ A @ Z, Z.T @ B, C @ Z, Z.T @ J
    _, (scale, _) = linalg.matrix_balance(A1, permute=False, separate=True)
    A2 = (A1 * scale) / scale[:, None]
    return A2, B1 / scale[:, None], C1 * scale, J1 / scale[:, None]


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
