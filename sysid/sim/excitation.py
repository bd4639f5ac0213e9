"""Identification excitation signals (in the spirit of MATLAB's ``idinput``).

``band`` is given as in ``idinput``: ``(low, high)`` as fractions of the
Nyquist frequency, ``0 <= low < high <= 1``.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..errors import OptionError, check_choice

__all__ = ["prbs", "multisine", "excitation", "KINDS"]

KINDS = ("prbs", "multisine", "none")


def _check_band(band):
    lo, hi = band
    if not (0 <= lo < hi <= 1):
        raise OptionError(f"band must be (low, high) fractions of Nyquist with 0 <= low < high <= 1; got {band}")
    return lo, hi


def prbs(n, *, amplitude=1.0, band=(0.0, 1.0), seed=None):
    """Pseudo-random binary sequence of ``n`` samples with values +-amplitude.

    A maximum-length sequence (``scipy.signal.max_len_seq``), each bit held
    for ``round(1/high)`` samples so that its power lies below ``high`` times
    Nyquist; ``low`` must be 0 (as for ``idinput``'s PRBS).  The register is
    started from a seeded random state so that different seeds give
    different (shifted) sequences.
    """
    lo, hi = _check_band(band)
    if lo != 0:
        raise OptionError("a PRBS is a low-pass signal: band must start at 0")
    hold = max(1, int(round(1 / hi)))
    n_bits = int(np.ceil(n / hold))
    nbits = int(min(max(np.ceil(np.log2(n_bits + 1)), 4), 16))
    rng = np.random.default_rng(seed)
    state = rng.integers(0, 2, nbits)
    state[rng.integers(nbits)] = 1  # never the all-zero state
    seq = signal.max_len_seq(nbits, state=state, length=n_bits)[0]
    return amplitude * np.repeat(2.0 * seq - 1.0, hold)[:n]


def multisine(n, *, amplitude=1.0, band=(0.0, 1.0), Ts=1.0, n_sines=30, seed=None):
    """Sum of sines at log-spaced frequencies within ``band``, random phases, peak ``amplitude``.

    Frequencies are rounded to the DFT grid of ``n`` samples so the signal is
    periodic over the record.
    """
    lo, hi = _check_band(band)
    rng = np.random.default_rng(seed)
    k_lo = max(1, int(np.ceil(lo * n / 2)))
    k_hi = max(k_lo + 1, int(np.floor(hi * n / 2)) - 1)
    ks = np.unique(np.round(np.geomspace(k_lo, k_hi, n_sines)).astype(int))
    t = np.arange(n)
    x = np.zeros(n)
    for k in ks:
        x += np.cos(2 * np.pi * k * t / n + rng.uniform(0, 2 * np.pi))
    return amplitude * x / np.max(np.abs(x))


def excitation(kind, n, *, amplitude, band, Ts, seed):
    """Dispatch to :func:`prbs`, :func:`multisine` or zeros (``kind="none"``)."""
    check_choice("excitation", kind, KINDS)
    if kind == "prbs":
        return prbs(n, amplitude=amplitude, band=band, seed=seed)
    if kind == "multisine":
        return multisine(n, amplitude=amplitude, band=band, Ts=Ts, seed=seed)
    return np.zeros(n)
