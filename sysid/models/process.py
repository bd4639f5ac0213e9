"""First-order continuous process models K/(T p + 1), optionally with input delay."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

__all__ = ["first_order_zoh"]


def first_order_zoh(K, T, delay, Ts):
    """Exact zero-order-hold discretisation of ``K exp(-delay p) / (T p + 1)``.

    With ``delay = (d + eps) Ts``, ``d`` integer and ``0 <= eps < 1``, the
    sampled model is

    ``y(k) = a y(k-1) + K (1 - a^(1-eps)) u(k-d-1) + K (a^(1-eps) - a) u(k-d-2)``,

    ``a = exp(-Ts / T)``.

    Parameters
    ----------
    K : float
        Static gain (output unit per input unit).
    T : float
        Time constant, seconds (> 0).
    delay : float
        Input delay, seconds (>= 0).
    Ts : float
        Sampling interval, seconds.

    Returns
    -------
    B, F : ndarray
        Numerator and denominator in powers of ``q^-1`` (idpoly convention:
        ``B`` starts with ``d + 1`` zeros, ``F = [1, -a]``).
    """
    if not T > 0:
        raise InputError(f"time constant T must be positive seconds, got {T}")
    if not delay >= 0:
        raise InputError(f"delay must be >= 0 seconds, got {delay}")
    a = np.exp(-Ts / T)
    n_delay = delay / Ts
    d = int(np.floor(n_delay + 1e-9))
    eps = max(n_delay - d, 0.0)
    a_eps = a ** (1.0 - eps)
    B = np.zeros(d + 3)
    B[d + 1] = K * (1.0 - a_eps)
    B[d + 2] = K * (a_eps - a)
    if eps < 1e-9:
        B = B[: d + 2]
    return B, np.array([1.0, -a])
