"""Discrete LQR (eqs. (7)-(8)) and the steady-state Kalman filter (eqs. (10)-(12)) of the paper.

The one home of both Riccati designs in the package: the cascade's loops
(:mod:`sysid.design.servo`), the simulator's own stabiliser (:mod:`sysid.sim.controller`) and the
controllers of the exact-structure data generators (:mod:`sysid.sim.generators`) all use
:func:`dlqr` and :func:`kalman_current`, which solve with :func:`sysid.lti.solve_dare` (scaled,
a chain of solvers, Newton refinement, the residual and the closed loop checked; its record is
``solution``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..lti.riccati import DareSolution, riccati_residual, solve_dare

__all__ = ["LQRGain", "dlqr", "KalmanFilter", "kalman_current"]


@dataclass(frozen=True)
class LQRGain:
    """``u = -K x`` minimising ``sum x'Qx + u'Ru``; ``P`` solves the discrete Riccati equation (8)."""

    K: np.ndarray
    P: np.ndarray
    poles: np.ndarray
    solution: DareSolution | None = None  # which solver, the residual, the attempts

    def riccati_residual(self, A, B, Q, R):
        """Left-hand side of (8): ``A'PA - P - A'PB (R + B'PB)^-1 B'PA + Q`` (zero at the solution)."""
        return riccati_residual(*(np.atleast_2d(np.asarray(x, float)) for x in (A, B, Q, R)), self.P)


def _symmetric(M):
    M = np.atleast_2d(np.asarray(M, float))
    return 0.5 * (M + M.T)


def dlqr(A, B, Q, R, *, problem="the LQR", Ts=None):
    """Discrete LQR gain ``K = (R + B'PB)^-1 B'PA`` (eq. (7), with the inverse the text omits).

    ``Q`` and ``R`` are symmetrised (a product ``q C'C`` is symmetric only up to round-off).

    Parameters
    ----------
    problem : str
        What is designed, for a failure's message (e.g. ``"LQR_phidot on the tilt model"``).
    Ts : float, optional
        Sampling period, s (mode frequencies in that message).

    Raises
    ------
    NumericalError
        When no stabilising solution of the Riccati equation can be found and checked (e.g. an
        unstable mode that ``B`` nearly cannot reach, or one near the unit circle that ``Q``
        nearly does not see); the message names the modes.
    """
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    sol = solve_dare(A, B, _symmetric(Q), _symmetric(R), problem=problem, Ts=Ts)
    return LQRGain(sol.K, sol.P, sol.poles, sol)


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
    solution: DareSolution | None = None  # the dual Riccati equation's record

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


def kalman_current(A, C, Qw, Rv, *, problem="the Kalman filter", Ts=None):
    """Steady-state Kalman filter in current-estimate form for process noise ``Qw = J Dv J'``.

    Parameters
    ----------
    A : ndarray (n, n)
    C : ndarray (p, n)
    Qw : ndarray (n, n)
        Symmetrised (``J J'`` is symmetric only up to round-off).
    Rv : float or ndarray (p, p)
        Measurement-noise covariance (the paper: 1e-5 for the tilt rate).
    problem, Ts
        As for :func:`dlqr`.

    Raises
    ------
    NumericalError
        When the dual Riccati equation has no checked stabilising solution.
    """
    A, C = np.atleast_2d(A), np.atleast_2d(C)
    Qw, Rv = _symmetric(Qw), _symmetric(Rv)
    sol = solve_dare(A.T, C.T, Qw, Rv, problem=problem, Ts=Ts)
    D = sol.P
    S = C @ D @ C.T + Rv
    L = np.linalg.solve(S, C @ D).T  # D C' S^-1 (S and D symmetric)
    De = 0.5 * ((D - L @ C @ D) + (D - L @ C @ D).T)
    return KalmanFilter(L, D, De, sol)
