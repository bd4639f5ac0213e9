"""Frequency responses of discrete SISO state spaces on the unit circle (used by the design checks)."""

from __future__ import annotations

import numpy as np

__all__ = ["ss_freqresp", "peak_gain", "bandwidth", "loop_grid", "error_band_grid"]


def loop_grid(Ts, n=4000, lowest=1e-3):
    """The grid of a designed loop's peak gain and bandwidth: ``n`` log-spaced frequencies (rad/s)
    from ``lowest`` to the Nyquist frequency ``pi / Ts``."""
    return np.geomspace(lowest, np.pi / Ts, n)


def error_band_grid(band, n=200, lowest=1e-3):
    """The grid of a reduced model's error: ``n`` log-spaced frequencies (rad/s) from ``lowest`` to
    ``band``."""
    return np.geomspace(lowest, band, n)


def ss_freqresp(A, B, C, D, omega, Ts):
    """``C (zI - A)^-1 B + D`` at ``z = exp(j omega Ts)`` for a SISO discrete system; ``omega`` in rad/s."""
    A, B, C = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C))
    d = float(np.asarray(D, float).ravel()[0])
    z = np.exp(1j * np.atleast_1d(np.asarray(omega, float)) * Ts)
    eye = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zz * eye - A, B))[0, 0] + d for zz in z])


def peak_gain(A, B, C, Ts):
    """Largest ``|G(e^{j w Ts})|`` on :func:`loop_grid` (the H-infinity norm of a stable system)."""
    return float(np.abs(ss_freqresp(A, B, C, 0.0, loop_grid(Ts), Ts)).max())


def bandwidth(A, B, C, Ts):
    """-3 dB bandwidth (rad/s): the first frequency of :func:`loop_grid` where ``|G|`` falls below
    ``1 / sqrt(2)`` of its value at the grid's lowest frequency (the DC gain, for these loops).

    The Nyquist frequency if it never does.
    """
    w = loop_grid(Ts)
    mag = np.abs(ss_freqresp(A, B, C, 0.0, w, Ts))
    below = np.nonzero(mag < mag[0] / np.sqrt(2))[0]
    return float(w[below[0]]) if below.size else float(np.pi / Ts)
