"""Discrete LQR (eqs. (7)-(8)) and the steady-state Kalman filter (eqs. (10)-(12)) of the paper.

The one home of both Riccati designs in the package: the cascade's loops
(:mod:`sysid.design.servo`), the simulator's own stabiliser (:mod:`sysid.sim.controller`) and the
controllers of the exact-structure data generators (:mod:`sysid.sim.generators`) all use
:func:`dlqr` and :func:`kalman_current` (``scipy.linalg.solve_discrete_are``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from ..errors import InputError

__all__ = ["LQRGain", "dlqr", "KalmanFilter", "kalman_current"]


@dataclass(frozen=True)
class LQRGain:
    """``u = -K x`` minimising ``sum x'Qx + u'Ru``; ``P`` solves the discrete Riccati equation (8)."""

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray

    def riccati_residual(self, A, B, Q, R):
        """Left-hand side of (8): ``A'PA - P - A'PB (R + B'PB)^-1 B'PA + Q`` (zero at the solution)."""
        P = self.P
        return A.T @ P @ A - P - A.T @ P @ B @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) + Q


def dlqr(A, B, Q, R):
    """Discrete LQR gain ``K = (R + B'PB)^-1 B'PA`` (eq. (7), with the inverse the text omits).

    Raises
    ------
    InputError
        When the Riccati equation has no stabilising solution (e.g. an unstable mode that ``B``
        cannot reach, or one that ``Q`` does not see on the unit circle).
    """
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    Q, R = np.atleast_2d(Q), np.atleast_2d(R)
    try:
        P = linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"the LQR Riccati equation has no stabilising solution ({exc})") from None
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return LQRGain(K, P, np.linalg.eigvals(A - B @ K))


@dataclass(frozen=True)
class KalmanFilter:
    """Steady-state current-estimate Kalman filter of form (10).

    ``x_hat(k+1) = A x_hat(k) + B u(k) + L (y(k+1) - C B u(k) - C A x_hat(k))``

    Attributes
    ----------
    L : ndarray (n, p)
        The gain ``K_KF = D C' (C D C' + Rv)^-1`` of (11).
    D : ndarray
        A-priori error covariance (11).
    De : ndarray
        A-posteriori error covariance (12): ``De = D - D C'(C D C' + Rv)^-1 C D``.
    """

    L: np.ndarray
    D: np.ndarray
    De: np.ndarray

    def predictor_gain(self, A):
        """Gain ``A L`` of the same filter in one-step predictor form.

        ``x_bar(k+1) = A x_bar(k) + B u(k) + A L (y(k) - C x_bar(k))`` propagates the prediction
        ``x_bar = A x_hat + B u`` of form (10) directly.
        """
        return np.atleast_2d(A) @ self.L

    def residuals(self, A, C, Qw, Rv):
        """Residuals of (11) and (12) (zero at the steady state)."""
        D, De = self.D, self.De
        r11 = A @ De @ A.T + Qw - D
        r12 = D - D @ C.T @ np.linalg.solve(C @ D @ C.T + Rv, C @ D) - De
        return r11, r12


def kalman_current(A, C, Qw, Rv):
    """Steady-state Kalman filter in current-estimate form for process noise ``Qw = J Dv J'``.

    Parameters
    ----------
    A : ndarray (n, n)
    C : ndarray (p, n)
    Qw : ndarray (n, n)
    Rv : float or ndarray (p, p)
        Measurement-noise covariance (the paper: 1e-5 for the tilt rate).
    """
    A, C, Qw = np.atleast_2d(A), np.atleast_2d(C), np.atleast_2d(Qw)
    Rv = np.atleast_2d(Rv)
    try:
        D = linalg.solve_discrete_are(A.T, C.T, Qw, Rv)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise InputError(f"the Kalman filter Riccati equation has no stabilising solution ({exc})") from None
    S = C @ D @ C.T + Rv
    L = D @ C.T @ np.linalg.inv(S)
    De = D - L @ C @ D
    return KalmanFilter(L, D, De)
