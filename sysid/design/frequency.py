"""Frequency responses of discrete SISO state spaces on the unit circle (used by the design checks)."""

from __future__ import annotations

import numpy as np

__all__ = ["ss_freqresp", "peak_gain", "bandwidth", "frequency_grid"]


def frequency_grid(Ts, n=4000, lowest=1e-3):
    """``n`` log-spaced frequencies (rad/s) from ``lowest`` to the Nyquist frequency ``pi / Ts``."""
    return np.geomspace(lowest, np.pi / Ts, n)


def ss_freqresp(A, B, C, D, omega, Ts):
    """``C (zI - A)^-1 B + D`` at ``z = exp(j omega Ts)`` for a SISO discrete system; ``omega`` in rad/s."""
    A, B, C = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C))
    d = float(np.asarray(D, float).ravel()[0])
    z = np.exp(1j * np.atleast_1d(np.asarray(omega, float)) * Ts)
    eye = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zz * eye - A, B))[0, 0] + d for zz in z])


def peak_gain(A, B, C, Ts):
    """Largest ``|G(e^{j w Ts})|`` on :func:`frequency_grid` (the H-infinity norm of a stable system)."""
    return float(np.abs(ss_freqresp(A, B, C, 0.0, frequency_grid(Ts), Ts)).max())


def bandwidth(A, B, C, Ts):
    """-3 dB bandwidth (rad/s): the first grid frequency where ``|G|`` falls below ``|G(1)| / sqrt(2)``.

    The Nyquist frequency if it never does.
    """
    w = frequency_grid(Ts)
    mag = np.abs(ss_freqresp(A, B, C, 0.0, w, Ts))
    below = np.nonzero(mag < mag[0] / np.sqrt(2))[0]
    return float(w[below[0]]) if below.size else float(np.pi / Ts)
