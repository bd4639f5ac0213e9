"""``scipy.signal.lfilter`` for the prediction-error search's hot loop: 1-D float signals, without
the per-call dispatch.

One evaluation of the prediction errors and their Jacobian filters every segment of every log
a dozen times (about 300 calls per evaluation on the sample logs, 35,000 in a Box-Jenkins
search).  Most signals are a few hundred samples long, and ``scipy.signal.lfilter`` then spends
three quarters of its time outside its C core (the array-API dispatch, argument checks, and for
an FIR filter ``numpy.apply_along_axis``).  :func:`lfilter` does what ``lfilter`` does for 1-D
float64 arrays along the last axis: the IIR case calls the same C routine that ``lfilter``
calls, the FIR case the same ``numpy.convolve``, so the results are bitwise the same
(``tests/test_estimate_filters.py``).  Where that C routine is not found (a future SciPy), it
is ``scipy.signal.lfilter`` itself.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

try:  # the C core of scipy.signal.lfilter (private: checked at import, with the public function as fallback)
    from scipy.signal._sigtools import _linear_filter
except ImportError:  # pragma: no cover - depends on the SciPy release
    _linear_filter = None

__all__ = ["lfilter"]


def lfilter(b, a, x, zi=None):
    """``scipy.signal.lfilter(b, a, x, zi=zi)`` for a 1-D float64 signal ``x``.

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator coefficients (1-D, ``a[0] != 0``).
    x : ndarray
        1-D float64 signal.
    zi : array_like, optional
        Initial state, ``max(len(a), len(b)) - 1`` values.

    Returns
    -------
    ndarray, or (ndarray, ndarray) with ``zi``
        As ``scipy.signal.lfilter``: the filtered signal, and the final state when ``zi`` is given.
    """
    b = np.asarray(b, dtype=float)
    a = np.asarray(a, dtype=float)
    if _linear_filter is None or x.ndim != 1 or x.dtype != np.float64 or b.ndim != 1 or a.ndim != 1:
        return signal.lfilter(b, a, x) if zi is None else signal.lfilter(b, a, x, zi=zi)
    if len(a) > 1:
        return _linear_filter(b, a, x, -1) if zi is None else _linear_filter(b, a, x, -1, np.asarray(zi, float))
    full = np.convolve(b / a[0], x)
    n = len(x)
    if zi is None:
        return full[:n]
    zi = np.asarray(zi, float)
    full[: len(zi)] += zi
    return full[:n], full[n:]
