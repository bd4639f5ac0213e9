"""Bringing a log segment to the target sampling time.

Two steps, each only when needed:

1. Jittered (non-uniform) time stamps are linearly interpolated onto a
   uniform grid close to the native rate (``numpy.interp``).
2. The uniform signal is converted to the target rate by polyphase
   filtering, ``scipy.signal.resample_poly(x, up, down, padtype="line")``,
   whose Kaiser-window FIR filter is the anti-aliasing filter.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from scipy import signal

from ..errors import InputError

__all__ = ["RatePlan", "plan_rate", "to_target_rate"]


@dataclass(frozen=True)
class RatePlan:
    """How a segment sampled at ``Ts_in`` is brought to ``Ts_out``."""

    Ts_in: float
    Ts_out: float
    up: int
    down: int
    Ts_grid: float
    interpolate: bool
    jitter_std: float

    @property
    def identity(self):
        return self.up == self.down == 1 and not self.interpolate

    def describe(self):
        if self.identity:
            return None
        parts = []
        if self.interpolate:
            parts.append(
                f"linear interpolation of non-uniform time stamps (dt std {self.jitter_std * 1e6:.1f} us) "
                f"onto a uniform {1 / self.Ts_grid:g} Hz grid"
            )
        if (self.up, self.down) != (1, 1):
            parts.append(
                f"scipy.signal.resample_poly(up={self.up}, down={self.down}) with its Kaiser-window "
                f"anti-aliasing FIR, {1 / self.Ts_grid:g} Hz -> {1 / self.Ts_out:g} Hz"
            )
        return "resampled: " + "; then ".join(parts)


def plan_rate(Ts_in, Ts_out, *, jitter_std=0.0, jitter_tol=1e-3):
    """Choose the resampling steps from ``Ts_in`` to ``Ts_out``.

    Parameters
    ----------
    Ts_in : float
        Median sampling interval of the input, seconds.
    Ts_out : float
        Target sampling interval, seconds.
    jitter_std : float
        Standard deviation of the input sampling intervals, seconds.
    jitter_tol : float
        Relative jitter (std / Ts_in) below which the input counts as uniform.
    """
    if not (Ts_in > 0 and Ts_out > 0):
        raise InputError(f"sampling intervals must be positive; got Ts_in={Ts_in}, Ts_out={Ts_out}")
    ratio = Fraction(Ts_out / Ts_in).limit_denominator(64)
    if ratio == 0 or abs(float(ratio) - Ts_out / Ts_in) > 1e-3 * Ts_out / Ts_in:
        raise InputError(
            f"cannot resample from Ts={Ts_in:g} s to Ts={Ts_out:g} s: the rate ratio is not close to a "
            "ratio of small integers"
        )
    down, up = ratio.numerator, ratio.denominator  # Ts_out/Ts_in = down/up
    Ts_grid = Ts_out * up / down
    interpolate = jitter_std > jitter_tol * Ts_in or abs(Ts_grid - Ts_in) > 1e-9 * Ts_in
    return RatePlan(Ts_in, Ts_out, up, down, Ts_grid, interpolate, jitter_std)


def to_target_rate(t, X, plan):
    """Apply a :class:`RatePlan` to one gap-free segment.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time stamps of the samples, seconds (increasing).
    X : ndarray, shape (n, m)
        Signals, one column each.
    plan : RatePlan

    Returns
    -------
    ndarray, shape (n_out, m)
    """
    X = np.asarray(X, dtype=float)
    if plan.identity:
        return X
    if plan.interpolate:
        n_grid = int(np.floor((t[-1] - t[0]) / plan.Ts_grid + 1e-9)) + 1
        grid = t[0] + plan.Ts_grid * np.arange(n_grid)
        X = np.column_stack([np.interp(grid, t, X[:, j]) for j in range(X.shape[1])])
    if (plan.up, plan.down) == (1, 1):
        return X
    if X.shape[0] < 2:
        return X[:: plan.down]
    return signal.resample_poly(X, plan.up, plan.down, axis=0, padtype="line")
