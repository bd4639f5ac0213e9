"""BLAS threading for the estimators.

The PEM search multiplies tall, thin matrices (N x 20) many times.  On a
small machine OpenBLAS's thread start-up and contention cost more than the
second core gains for such shapes (measured on the 2-core CI machine:
ARMAX(7,7,7,3), N = 24,000: 0.22 s on one thread, 0.45-0.75 s on two), so
below ``threshold`` samples the fits run with one BLAS thread, through
``threadpoolctl`` (the same mechanism scikit-learn uses).
"""

from __future__ import annotations

import contextlib

from threadpoolctl import threadpool_limits

__all__ = ["single_blas_thread"]


@contextlib.contextmanager
def single_blas_thread(n_samples, threshold=200_000):
    """Limit BLAS to one thread while the block runs, if ``n_samples < threshold``."""
    if n_samples >= threshold:
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
