r"""KF_psi, eqs. (22)-(26): the yaw-gyro bias filter of the cascade's yaw channel.

The yaw rate is modelled from the wheel rates by the identified first-order models
``psi_dot = W_psi_theta1 theta1_dot + W_psi_theta2 theta2_dot + b``: state ``[b, m1, m2]`` with
``m_i`` the output of ``W_psi_theta_i`` and the gyro bias ``b`` a random walk
``b+ = b + b_const T0 v`` (23); output ``psi_dot = b + m1 + m2``.  The filter is in
current-estimate form (:func:`~sysid.design.riccati.kalman_current`); the controller uses
``psi_dot_hat = psi_dot - b_hat`` (26).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .options import CascadeOptions
from .riccati import kalman_current

__all__ = ["YawFilter", "design_yaw_filter"]


@dataclass(frozen=True)
class YawFilter:
    """KF_psi: ``x+ = A x + B [theta1_dot, theta2_dot]``, ``psi_dot = C x``, gain ``L``.

    ``state_names`` name the entries of ``x``: the gyro bias first, then the yaw rate each wheel
    rate's model contributes.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    state_names: tuple[str, ...]

    BIAS = 0  # index of the gyro bias in the state

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def poles(self) -> np.ndarray:
        """Poles of the estimation error ``(I - L C) A`` (current-estimate form)."""
        return np.linalg.eigvals((np.eye(self.order) - self.L @ self.C) @ self.A)


def design_yaw_filter(psi_model, T0: float, opts: CascadeOptions) -> YawFilter:
    """KF_psi of (22)-(25) from the yaw-rate model ``[theta1_dot, theta2_dot] -> psi_dot``."""
    if any(d != 0 for d in psi_model.delay):
        raise InputError("KF_psi supports yaw models without input delay (fit them with --yaw-delay 0)")
    nu = psi_model.nu
    A = np.eye(1 + nu)
    B = np.zeros((1 + nu, nu))
    for i in range(nu):
        Bi, Fi = psi_model.discrete(i)
        A[1 + i, 1 + i] = -Fi[1]
        B[1 + i, i] = Bi[1]
    C = np.ones((1, 1 + nu))
    Qw = np.diag([(opts.bias_b * T0) ** 2] + [B[1 + i, i] ** 2 * opts.D_theta for i in range(nu)])
    kf = kalman_current(A, C, Qw, opts.kf_psi_rv)
    names = ("psi_dot_bias",) + tuple(f"psi_dot_from_{name}" for name in psi_model.input_names)
    return YawFilter(A, B, C, kf.L, names)
