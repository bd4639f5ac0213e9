r"""Frequency responses of polynomial transfer functions: the one place they are evaluated.

Two conventions occur in the package:

- idpoly polynomials in increasing powers of ``q^-1`` (``[1, a1, ..., a_n]``, the models and the
  estimators): on the unit circle ``q^-1 = e^{-j w Ts}`` (:func:`unit_delay`,
  :func:`poly_values`, :func:`poly_response`; the same as ``scipy.signal.freqz(num, den,
  worN=omega * Ts)``, without its overhead);
- transfer functions in descending powers of ``s`` or ``z`` (the uncertainty weights, python-control,
  SIPPY): :func:`tf_response` at ``s = j w`` or ``z = e^{j w Ts}``.

All evaluate by Horner's rule (``numpy.polyval``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["FrequencyResponse", "unit_delay", "poly_values", "poly_response", "tf_response"]


@dataclass(frozen=True, eq=False)
class FrequencyResponse:
    """A model's frequency response on a grid, optionally with confidence bounds (immutable).

    Attributes
    ----------
    omega : ndarray
        Frequencies, rad/s.
    response : ndarray, complex
        The response at ``omega``.
    magnitude, phase : ndarray
        ``|response|`` and its unwrapped phase (rad), computed when first asked for.
    confidence : float or None
        Level of the bounds, e.g. 0.99 (None: no bounds).
    magnitude_std, phase_std : ndarray or None
        Standard errors of magnitude and phase (rad) from the parameter covariance (delta method).
    magnitude_bounds, phase_bounds : ndarray (2, n) or None
        Lower and upper bounds at ``confidence``.
    """

    omega: np.ndarray
    response: np.ndarray
    confidence: float | None = None
    magnitude_std: np.ndarray | None = None
    phase_std: np.ndarray | None = None
    magnitude_bounds: np.ndarray | None = None
    phase_bounds: np.ndarray | None = None

    @cached_property
    def magnitude(self):
        return np.abs(self.response)

    @cached_property
    def phase(self):
        return np.unwrap(np.angle(self.response))


def unit_delay(omega, Ts):
    """``q^-1`` on the unit circle, ``e^{-j w Ts}``, at the frequencies ``omega`` (rad/s)."""
    return np.exp(-1j * np.asarray(omega, float) * Ts)


def poly_values(p, omega, Ts):
    """Values of ``p(q^-1) = p[0] + p[1] q^-1 + ...`` (idpoly coefficients) at ``q = e^{j w Ts}``.

    ``omega`` in rad/s, ``Ts`` in seconds, as for :func:`poly_response`; complex, shaped like ``omega``.
    """
    return np.polyval(np.asarray(p, float)[::-1], unit_delay(omega, Ts))


def poly_response(num, den, omega, Ts):
    """``num(q^-1) / den(q^-1)`` at ``q = e^{j w Ts}``: the frequency response of a discrete filter.

    Parameters
    ----------
    num, den : array_like
        Coefficients in increasing powers of ``q^-1`` (``scipy.signal.lfilter``'s ``b, a``).
    omega : array_like
        Frequencies, rad/s.
    Ts : float
        Sampling interval, seconds.

    Returns
    -------
    ndarray, complex, shaped like ``omega``

    Examples
    --------
    A first-order low-pass ``0.5 q^-1 / (1 - 0.5 q^-1)`` has unit gain at DC:

    >>> float(abs(poly_response([0.0, 0.5], [1.0, -0.5], [0.0], 0.01)[0]))
    1.0
    """
    return poly_values(num, omega, Ts) / poly_values(den, omega, Ts)


def tf_response(num, den, omega, Ts=None):
    """``num(x) / den(x)`` with coefficients in descending powers of ``x``.

    ``x = j w`` (``Ts=None``: a continuous transfer function in ``s``) or ``x = e^{j w Ts}`` (a
    discrete one in ``z``, as python-control and ``scipy.signal`` write them).

    Parameters
    ----------
    num, den : array_like
        Coefficients, highest power first.
    omega : array_like
        Frequencies, rad/s.
    Ts : float, optional
        Sampling interval, seconds, of a discrete transfer function.

    Returns
    -------
    ndarray, complex, shaped like ``omega``
    """
    omega = np.asarray(omega, float)
    x = 1j * omega if Ts is None else np.exp(1j * omega * Ts)
    return np.polyval(num, x) / np.polyval(den, x)
