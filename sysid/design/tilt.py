r"""The inner loop of the cascade: LQR_phidot with integral action and KF_phidot (eqs. (3)-(14)).

Design, from the tilt model's realisation (1) ``x+ = A x + B u + J v``, ``phi_dot = C x + H v``:

- Augmented system (5) with the integral state ``x_i+ = x_i + T0 (r_phidot - phi_dot)``:
  ``Abar = [[1, -T0 C], [0, A]]``, ``Bbar = [0; B]`` (``G = [T0; 0]``, see ERRATA).
- LQR (6)-(8): ``Q = diag(q_integral, q_output C'C)``, ``R = r``; ``Kbar = [-K_i, K]``, so
  ``u = K_i x_i - K x``.
- KF_phidot (10)-(12), current-estimate form, process noise ``J Dv J'`` and measurement-noise
  variance ``kf_rv``.
- Control law (9): ``u = K_i x_i - K x_hat``, ``x_i+ = x_i + T0 (r_phidot - C x_hat)``.

Closed loop (13), derived here from (1), (9) and (10) without noise: the filter's innovation is
``phi_dot(k+1) - C B u - C A x_hat = C A (x - x_hat)``, so with the state ``[x_i, x, x_hat]``

.. math::
   \tilde A = \begin{bmatrix} 1 & 0 & -T_0 C \\ B K_i & A & -B K \\ B K_i & L C A & A - B K - L C A \end{bmatrix},
   \quad \tilde G = \begin{bmatrix} T_0 \\ 0 \\ 0 \end{bmatrix}, \quad \tilde C = [0\ \ C\ \ 0].

(The printed (13) differs in its last block row; the form above follows from the paper's own
(9) and (10) and is checked against a step-by-step simulation of them in the tests.)  Its DC
gain from ``r_phidot`` to ``phi_dot`` is 1 (integral action).  (14) is its reduction to two
states by discrete balanced truncation with matched DC gain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .realize import realize
from .reduce import balanced_reduction
from .riccati import dlqr, kalman_current

__all__ = ["TiltLoop", "design_tilt_loop"]


@dataclass(frozen=True)
class TiltLoop:
    """The designed inner loop.

    Attributes
    ----------
    A, B, C, J : ndarray
        Realisation (1) of the tilt model.
    K, K_i : ndarray, float
        LQR gains: ``u = K_i x_i - K x_hat``.
    L : ndarray
        KF_phidot gain ``K_KF_phidot``.
    A_cl, G_cl, C_cl : ndarray
        Closed loop (13), ``r_phidot -> phi_dot``.
    reduced : ReducedModel
        (14): two states, matched DC.
    reduction_error : float
        Largest relative error of (14) against (13) below ``error_band`` rad/s.
    error_band : float
    T0 : float
    weights : dict
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    J: np.ndarray
    K: np.ndarray
    K_i: float
    L: np.ndarray
    A_cl: np.ndarray
    G_cl: np.ndarray
    C_cl: np.ndarray
    reduced: object
    reduction_error: float
    error_band: float
    T0: float
    weights: dict

    def closed_loop_poles(self):
        return np.linalg.eigvals(self.A_cl)

    def closed_loop_response(self, omega):
        """Frequency response of (13) at ``omega`` (rad/s)."""
        return _freq(self.A_cl, self.G_cl, self.C_cl, 0.0, omega, self.T0)


def _freq(A, B, C, D, omega, Ts):
    z = np.exp(1j * np.asarray(omega, float) * Ts)
    n = A.shape[0]
    return np.array([(C @ np.linalg.solve(zz * np.eye(n) - A, B))[0, 0] + np.asarray(D).ravel()[0] for zz in z])


def integral_lqg(A, B, C, J, T0, *, q_integral, q_output, r, kf_rv, Dv=1.0):
    """LQR with integral action on the output plus a current-estimate Kalman filter, and the closed loop.

    Plant ``x+ = A x + B w + J v``, ``y = C x`` (no feedthrough); control ``w = K_i x_i - K x_hat``,
    ``x_i+ = x_i + T0 (r - C x_hat)``.  Used for both loops of the cascade (eqs. (3)-(13) and
    (15)-(18)).

    Returns
    -------
    K, K_i, L, A_cl, G_cl, C_cl
    """
    n = A.shape[0]
    Abar = np.block([[np.ones((1, 1)), -T0 * C], [np.zeros((n, 1)), A]])
    Bbar = np.vstack((np.zeros((1, 1)), B))
    Q = np.zeros((n + 1, n + 1))
    Q[0, 0] = q_integral
    Q[1:, 1:] = q_output * C.T @ C
    g = dlqr(Abar, Bbar, Q, np.array([[r]]))
    K_i, K = -g.K[0, 0], g.K[:, 1:]
    kf = kalman_current(A, C, J @ J.T * Dv, kf_rv)
    L = kf.L
    LCA = L @ C @ A
    A_cl = np.block([
        [np.ones((1, 1)), np.zeros((1, n)), -T0 * C],
        [B * K_i, A, -B @ K],
        [B * K_i, LCA, A - B @ K - LCA],
    ])
    G_cl = np.vstack(([[T0]], np.zeros((2 * n, 1))))
    C_cl = np.hstack((np.zeros((1, 1)), C, np.zeros((1, n))))
    return K, float(K_i), L, A_cl, G_cl, C_cl


def design_tilt_loop(tilt_model, *, q_integral=4000.0, q_output=2.0, r=3.0, kf_rv=1e-5, reduced_order=2,
                     error_band=None):
    """Design LQR_phidot + KF_phidot on an identified tilt model and reduce the loop to (14).

    Parameters
    ----------
    tilt_model : PolynomialModel
        ``u -> phi_dot`` (ARMAX in the paper).
    q_integral, q_output, r : float
        ``Q = diag(q_integral, q_output C'C)``, ``R = r`` (the paper: 4000, 2, 3).
    kf_rv : float
        Measurement-noise variance of KF_phidot (the paper: 1e-5).
    reduced_order : int
        States of (14) (the paper: 2).
    error_band : float, optional
        Band (rad/s) over which the reduction error is reported; default a tenth of Nyquist.

    Returns
    -------
    TiltLoop
    """
    rz = realize(tilt_model)
    A, B, C, J = rz.A, rz.B, rz.C, rz.J
    T0 = tilt_model.Ts
    K, K_i, L, A_cl, G_cl, C_cl = integral_lqg(A, B, C, J, T0, q_integral=q_integral, q_output=q_output, r=r,
                                               kf_rv=kf_rv, Dv=rz.Dv)
    if np.abs(np.linalg.eigvals(A_cl)).max() >= 1:
        raise InputError("LQR_phidot + KF_phidot do not stabilise the tilt model: check the model and weights")
    red = balanced_reduction(A_cl, G_cl, C_cl, np.zeros((1, 1)), reduced_order, Ts=T0, method="matchdc")
    band = error_band or 0.1 * np.pi / T0
    err = reduction_error(A_cl, G_cl, C_cl, red, T0, band)
    return TiltLoop(A, B, C, J, K, K_i, L, A_cl, G_cl, C_cl, red, err, float(band), T0,
                    {"q_integral": q_integral, "q_output": q_output, "r": r, "kf_rv": kf_rv})


def reduction_error(A, B, C, red, T0, band):
    """Largest relative error of a reduced model against the full one on 1e-3 .. ``band`` rad/s."""
    w = np.geomspace(1e-3, band, 200)
    full = _freq(A, B, C, 0.0, w, T0)
    approx = _freq(red.A, red.B, red.C, red.D, w, T0)
    return float(np.max(np.abs(approx - full) / np.maximum(np.abs(full), 1e-12)))
