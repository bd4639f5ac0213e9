r"""One loop of the cascade: an LQR with a current-estimate Kalman filter, and its closed loop.

Plant ``x+ = A x + B w + J v``, ``y = C x`` (no feedthrough), reference ``r``.  Two forms:

- ``integral=True`` -- the paper's eqs. (3)-(13) and (15)-(18): the integral state
  ``x_i+ = x_i + T0 (r - C x_hat)`` joins the plant (5), ``Q = diag(q_integral, q_output C'C)``,
  and ``w = K_i x_i - K x_hat``.  It needs a plant whose DC gain is not zero: a zero of the
  plant at ``z = 1`` makes the integrator's mode uncontrollable.  With
  ``integrate="measurement"`` the integrator takes the measured output instead,
  ``x_i+ = x_i + T0 (r - y)`` (same gains): only then does it remove the static error of a
  constant disturbance the filter's model lacks -- integrating the estimate drives
  ``C x_hat``, not ``y``, to ``r``, and a biased filter leaves ``y`` off.
- ``integral=False`` -- LQR on the plant alone, ``Q = q_output C'C``, and the reference enters
  through a feedforward gain, ``w = K_r r - K x_hat``, that makes the closed loop's largest gain
  ``max_w |r -> y|`` one (its H-infinity norm, on :func:`~sysid.design.frequency.loop_grid`).
  This is the form for the tilt-rate loop of a balancing robot, whose ``u -> phi_dot`` has a zero at
  ``z = 1`` (a constant duty cannot hold a constant tilt rate): no gain gives unit DC gain, and a
  DC-based normalisation (the LQ tracker's ``K_r = (R + B'PB)^-1 B'(I - (A - BK)')^-1 C'Q``)
  scales with the model's near-zero DC gain, which identification determines worst.

The Kalman filter is in current-estimate form (10): with the prediction ``x_bar``,
``x_hat = x_bar + L (y - C x_bar)`` and ``x_bar+ = A x_hat + B w``, process noise
``J Dv J'`` and measurement-noise variance ``kf_rv``.

Closed loop, noise-free, state ``[x_i, x, x_hat]`` (``x_i`` only with ``integral``): the filter's
innovation is ``y(k+1) - C x_bar(k+1) = C A (x - x_hat)``, so

.. math::
   x^+ = A x + B w, \qquad \hat x^+ = A \hat x + B w + L C A (x - \hat x),

with ``w`` from the control law.  :class:`Servo` holds it with two outputs, ``y`` and ``w``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, check_choice
from ..lti.modes import eigenvector_condition
from .frequency import loop_grid, peak_gain, ss_freqresp
from .riccati import KalmanFilter, LQRGain, dlqr, kalman_current

__all__ = ["Servo", "lqg_servo", "INTEGRATE"]


@dataclass(frozen=True)
class Servo:
    """A designed loop: gains and its closed loop ``r -> (y, w)``.

    Attributes
    ----------
    K : ndarray (1, n)
        State-feedback gain on ``x_hat``.
    K_i : float
        Gain on the integral state (0 without integral action).
    K_r : float
        Reference feedforward gain (0 with integral action).
    L : ndarray (n, 1)
        Kalman gain.
    integral : bool
    integrate : {"estimate", "measurement"} or None
        What the integral state integrates.
    A_cl, G_cl : ndarray
        Closed-loop state matrix and reference input.
    C_y : ndarray (1, n_cl)
        Plant output ``y``.
    C_w, D_w : ndarray
        The loop's control signal ``w = C_w x_cl + D_w r``.
    """

    K: np.ndarray
    K_i: float
    K_r: float
    L: np.ndarray
    integral: bool
    A_cl: np.ndarray
    G_cl: np.ndarray
    C_y: np.ndarray
    C_w: np.ndarray
    D_w: np.ndarray
    integrate: str | None = None  # "estimate" or "measurement" (None without integral action)
    lqr: LQRGain | None = None  # P, and the Riccati residual check, of the (augmented) plant
    kf: KalmanFilter | None = None  # D, De, residual checks
    lqr_problem: tuple[np.ndarray, ...] = ()  # (A, B, Q, R) the LQR solved
    kf_problem: tuple[np.ndarray, ...] = ()  # (A, C, Qw, Rv) the filter solved

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A_cl)

    @property
    def stable(self) -> bool:
        return bool(np.abs(self.poles).max() < 1)

    def feedback_peak_gain(self, Ts) -> float:
        """Peak gain (on :func:`~sysid.design.frequency.loop_grid`) of the loop's observer-based
        feedback from the measured ``y`` to ``w`` (``w = -K x_hat``, integral state left out), in
        units of ``w`` per unit of ``y``: a gain that does not depend on the realisation's coordinates.

        With ``x_hat = x_bar + L (y - C x_bar)`` and ``x_bar+ = A x_hat + B w``:
        ``x_bar+ = (A - BK)(I - LC) x_bar + (A - BK) L y``, ``w = -K (I - LC) x_bar - K L y``.
        """
        A, C = self.kf_problem[0], self.kf_problem[1]
        n = A.shape[0]
        B = self.lqr_problem[1][-n:]
        ABK = A - B @ self.K
        ILC = np.eye(n) - self.L @ C
        w = loop_grid(Ts)
        return float(np.abs(ss_freqresp(ABK @ ILC, ABK @ self.L, -self.K @ ILC, -(self.K @ self.L)[0, 0], w,
                                        Ts)).max())

    def conditioning(self, Ts, *, realization=None, units=("y", "w")) -> dict:
        """How close to the edge the loop's design is (controller.json ``conditioning``): the
        Riccati solutions' records (solver, relative residual, attempts), the realisation's
        eigenvector condition number and what :func:`sysid.lti.minimal_part` removed, and the
        feedback's peak gain in physical units (:meth:`feedback_peak_gain`)."""
        A = self.kf_problem[0]
        out = {"realization": {**(realization.to_dict() if realization is not None else {"states": int(A.shape[0])}),
                               "eigenvector_condition": eigenvector_condition(A)},
               "lqr": self.lqr.solution.to_dict() if self.lqr is not None and self.lqr.solution else None,
               "kf": self.kf.solution.to_dict() if self.kf is not None and self.kf.solution else None,
               "state_feedback_norm": float(np.linalg.norm(self.K, 2)),
               "feedback_peak_gain": {"value": self.feedback_peak_gain(Ts), "unit": f"{units[1]} per {units[0]}"}}
        return out


INTEGRATE = ("estimate", "measurement")


def _gram(C):
    """``C'C``, symmetric by construction (a matrix product is symmetric only up to round-off)."""
    G = C.T @ C
    return 0.5 * (G + G.T)


def lqg_servo(A, B, C, J, T0, *, integral, q_output, r, kf_rv, q_integral=0.0, Dv=1.0, integrate="estimate",
              names=("LQR", "KF")):
    """Design one loop (see the module docstring for the two forms).

    Parameters
    ----------
    A, B, C, J : ndarray
        Plant ``(n, n)``, ``(n, 1)``, ``(1, n)``, ``(n, m)``.
    T0 : float
        Sampling period, s (the integrator's step).
    integral : bool
    q_output, r : float
        Output and control weights.
    kf_rv : float
        Measurement-noise variance of the filter (units of ``y`` squared).
    q_integral : float
        Weight on the integral state (``integral=True`` only).
    Dv : float
        Variance of ``v``.
    integrate : {"estimate", "measurement"}
        What the integral state integrates: ``r - C x_hat`` (the paper) or ``r - y``.
    names : (str, str)
        The LQR's and the filter's names in a failure's message (e.g. ``("LQR_phidot on the tilt
        model u -> phi_dot", "KF_phidot ...")``).

    Returns
    -------
    Servo

    Raises
    ------
    NumericalError
        When a Riccati equation has no checked stabilising solution (the message names the modes).
    """
    check_choice("integrate", integrate, INTEGRATE)
    A, B, C, J = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C, J))
    n = A.shape[0]
    R = np.array([[float(r)]])
    if integral:
        Abar = np.block([[np.ones((1, 1)), -T0 * C], [np.zeros((n, 1)), A]])
        Bbar = np.vstack((np.zeros((1, 1)), B))
        Q = np.zeros((n + 1, n + 1))
        Q[0, 0] = q_integral
        Q[1:, 1:] = q_output * _gram(C)
        g = dlqr(Abar, Bbar, Q, R, problem=names[0], Ts=T0)
        problem = (Abar, Bbar, Q, R)
        K_i, K, K_r = -g.K[0, 0], g.K[:, 1:], 0.0
    else:
        Q = q_output * _gram(C)
        g = dlqr(A, B, Q, R, problem=names[0], Ts=T0)
        problem = (A, B, Q, R)
        K, K_i = g.K, 0.0
        peak = peak_gain(A - B @ K, B, C, T0)  # state feedback and filter separate: r -> y is this
        if not peak > 0:
            raise InputError("the loop has no gain from the reference to the output (C (zI - A + BK)^-1 B = 0)")
        K_r = 1.0 / peak
    kf_problem = (A, C, Dv * _gram(J.T), np.atleast_2d(kf_rv))
    kf = kalman_current(*kf_problem, problem=names[1], Ts=T0)
    L = kf.L
    LCA = L @ C @ A
    core = np.block([[A, -B @ K], [LCA, A - B @ K - LCA]])
    if integral:
        on_x, on_xh = (-T0 * C, np.zeros((1, n))) if integrate == "measurement" else (np.zeros((1, n)), -T0 * C)
        A_cl = np.block([
            [np.ones((1, 1)), on_x, on_xh],
            [B * K_i, A, -B @ K],
            [B * K_i, LCA, A - B @ K - LCA],
        ])
        G_cl = np.vstack(([[T0]], np.zeros((2 * n, 1))))
        C_y = np.hstack((np.zeros((1, 1)), C, np.zeros((1, n))))
        C_w = np.hstack(([[K_i]], np.zeros((1, n)), -K))
        D_w = np.zeros((1, 1))
    else:
        A_cl = core
        G_cl = np.vstack((B * K_r, B * K_r))
        C_y = np.hstack((C, np.zeros((1, n))))
        C_w = np.hstack((np.zeros((1, n)), -K))
        D_w = np.array([[K_r]])
    return Servo(K, float(K_i), float(K_r), L, bool(integral), A_cl, G_cl, C_y, C_w, D_w,
                 integrate if integral else None, g, kf, problem, kf_problem)
