r"""The inner loop of the cascade: LQR_phidot and KF_phidot (eqs. (3)-(14)).

Designed from the tilt model's realisation (1) ``x+ = A x + B u + J v``, ``phi_dot = C x + H v``,
in one of the two forms of :mod:`sysid.design.servo` (``CascadeOptions.phidot_integral``):

- with the paper's integral state (5) ``x_i+ = x_i + T0 (r_phidot - phi_dot)``:
  ``Abar = [[1, -T0 C], [0, A]]``, ``Bbar = [0; B]`` (``G = [T0; 0]``, see ERRATA); LQR (6)-(8)
  with ``Q = diag(q_integral, q_output C'C)``, ``R = r``, ``Kbar = [-K_i, K]``; control law (9)
  ``u = K_i x_i - K x_hat``, ``x_i+ = x_i + T0 (r_phidot - C x_hat)``.  Its DC gain from
  ``r_phidot`` to ``phi_dot`` is 1.
- without it (the ``derived`` preset; a balancing robot's ``u -> phi_dot`` has a zero at
  ``z = 1``, which makes the integral state uncontrollable): the LQ tracker
  ``u = K_r r_phidot - K x_hat`` with ``Q = q_output C'C``.

KF_phidot (10)-(12) is in current-estimate form, process noise ``J Dv J'`` and measurement-noise
variance ``kf_rv``.

Closed loop (13), derived from (1), (9) and (10) without noise: the filter's innovation is
``phi_dot(k+1) - C B u - C A x_hat = C A (x - x_hat)``, so with the state ``[x_i, x, x_hat]``

.. math::
   \tilde A = \begin{bmatrix} 1 & 0 & -T_0 C \\ B K_i & A & -B K \\ B K_i & L C A & A - B K - L C A \end{bmatrix},
   \quad \tilde G = \begin{bmatrix} T_0 \\ 0 \\ 0 \end{bmatrix}, \quad \tilde C = [0\ \ C\ \ 0]

(``[x, x_hat]`` without the integral state).  The printed (13) differs in its last block row;
the form above follows from the paper's own (9) and (10) and is checked against a step-by-step
simulation of them in the tests.  (14) is its reduction to ``reduced_order`` states (the paper:
two) by discrete balanced truncation with matched DC gain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..lti.minimal import MinimalPart, minimal_part
from .frequency import error_band_grid, ss_freqresp
from .options import PAPER, CascadeOptions
from .realize import realize
from ..lti.reduce import ReducedModel, balanced_reduction
from .servo import Servo, lqg_servo

__all__ = ["TiltLoop", "design_tilt_loop"]


@dataclass(frozen=True)
class TiltLoop:
    """The designed inner loop.

    Attributes
    ----------
    A, B, C, J : ndarray
        Realisation (1) of the tilt model (the one designed on, after ``tilt_order``).
    servo : Servo
        LQR_phidot + KF_phidot and their closed loop (:mod:`sysid.design.servo`).
    reduced : ReducedModel
        (14): ``reduced_order`` states, matched DC.
    reduction_error : float
        Largest relative error of (14) against (13) below ``error_band`` rad/s.
    error_band : float
    T0 : float
    realization_record : MinimalPart or None
        The minimal realisation designed on and what was removed to get it
        (:func:`sysid.lti.minimal_part`).

    The gains and the closed loop (13) are those of ``servo``: ``K``, ``K_i`` (``u = K_i x_i - K
    x_hat``, or ``u = K_r r_phidot - K x_hat`` without integral action), ``K_r``, ``L``
    (``K_KF_phidot``), ``A_cl``, ``G_cl``, ``C_cl`` (``r_phidot -> phi_dot``; states ``[x, x_hat]``
    without integral action).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    J: np.ndarray
    servo: Servo
    reduced: ReducedModel
    reduction_error: float
    error_band: float
    T0: float
    realization_record: MinimalPart | None = None

    K = property(lambda self: self.servo.K)
    K_i = property(lambda self: self.servo.K_i)
    K_r = property(lambda self: self.servo.K_r)
    L = property(lambda self: self.servo.L)
    integral = property(lambda self: self.servo.integral)
    A_cl = property(lambda self: self.servo.A_cl)
    G_cl = property(lambda self: self.servo.G_cl)
    C_cl = property(lambda self: self.servo.C_y)

    def closed_loop_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A_cl)

    def closed_loop_response(self, omega) -> np.ndarray:
        """Frequency response of (13) at ``omega`` (rad/s)."""
        return ss_freqresp(self.A_cl, self.G_cl, self.C_cl, 0.0, omega, self.T0)


def design_tilt_loop(tilt_model, options: CascadeOptions = PAPER, *, error_band: float | None = None) -> TiltLoop:
    """Design LQR_phidot + KF_phidot on an identified tilt model and reduce the loop to (14).

    Parameters
    ----------
    tilt_model : PolynomialModel
        ``u -> phi_dot`` (ARMAX in the paper).
    options : CascadeOptions
        Its LQR_phidot and KF_phidot fields: ``phidot_integral`` (the paper's integral state on
        ``phi_dot``, or the LQ tracker without it), ``q_phidot_integral``, ``q_phidot_output``,
        ``r_phidot``, ``kf_phidot_rv``, ``integrate``, ``reduced_order`` (states of (14)) and
        ``tilt_order`` (reduce the realisation (1), input and noise input together, unstable
        modes kept, to this many states before the design; None designs on the full order).
        Default: the paper's.
    error_band : float, optional
        Band (rad/s) over which the reduction error is reported; default a tenth of Nyquist.

    Returns
    -------
    TiltLoop
    """
    o = options
    if o.phidot_integral and abs(np.sum(tilt_model.B)) <= 1e-9 * np.sum(np.abs(tilt_model.B)):
        raise InputError("the tilt model has a zero at z = 1 (B(1) = 0, as identify holds it by default), so the "
                         "paper's integral state on phi_dot is the tilt angle again and cannot be controlled "
                         "(README, 'Controller design'); design without it (the derived preset) or fit the tilt "
                         "model freely (identify --no-tilt-zero)")
    rz = realize(tilt_model)
    A, B, C, J = rz.A, rz.B, rz.C, rz.J * np.sqrt(rz.Dv)
    T0 = tilt_model.Ts
    if o.tilt_order is not None and o.tilt_order < A.shape[0]:
        red = balanced_reduction(A, np.hstack((B, J)), C, np.zeros((1, 2)), o.tilt_order, Ts=T0, method="truncate")
        A, B, C, J = red.A, red.B[:, :1], red.C, red.B[:, 1:]
    mp = minimal_part(A, np.hstack((B, J)), C, Ts=T0, controls=1, what="the tilt model (u -> phi_dot)")
    A, B, C, J = mp.A, mp.B[:, :1], mp.C, mp.B[:, 1:]
    sv = lqg_servo(A, B, C, J, T0, integral=o.phidot_integral, q_integral=o.q_phidot_integral,
                   q_output=o.q_phidot_output, r=o.r_phidot, kf_rv=o.kf_phidot_rv, Dv=1.0, integrate=o.integrate,
                   names=("LQR_phidot on the tilt model (u -> phi_dot)", "KF_phidot on the tilt model (u -> phi_dot)"))
    if not sv.stable:
        raise InputError("LQR_phidot + KF_phidot do not stabilise the tilt model: check the model and weights")
    red = balanced_reduction(sv.A_cl, sv.G_cl, sv.C_y, np.zeros((1, 1)), o.reduced_order, Ts=T0, method="matchdc")
    band = error_band or 0.1 * np.pi / T0
    err = reduction_error(sv.A_cl, sv.G_cl, sv.C_y, red, T0, band)
    return TiltLoop(A, B, C, J, sv, red, err, float(band), T0, mp)


def reduction_error(A, B, C, red: ReducedModel, T0: float, band: float) -> float:
    """Largest relative error of a reduced model against the full one on :func:`error_band_grid`."""
    w = error_band_grid(band)
    full = ss_freqresp(A, B, C, 0.0, w, T0)
    approx = ss_freqresp(red.A, red.B, red.C, red.D, w, T0)
    return float(np.max(np.abs(approx - full) / np.maximum(np.abs(full), 1e-12)))
