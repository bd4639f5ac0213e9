"""Starting values that converge from data alone.

- ARX: linear least squares (also the exact ARX estimate).
- ARMAX: Hannan-Rissanen: a long ARX model gives innovation estimates, then
  a least-squares regression on lagged outputs, inputs and innovations.
  Consistent in closed loop, and it never filters through ``1/A`` (A may be
  unstable).
- OE and BJ, ``B/F``: the long ARX model's plant ``Bh/Ah`` on the unit circle
  is fitted by Sanathanan-Koerner iterations (weighted linear least squares
  in the frequency domain, weights from the input spectrum), which works even
  when ``Ah`` is unstable; ``F`` is reflected to stability.
- BJ noise ``C/D``: Hannan-Rissanen ARMA on ``v = y - (B/F) u``.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..models.frequency import poly_response, poly_values, unit_delay
from .engine import reflect, scaled_r_factor

__all__ = ["arx_ls", "long_arx_order", "hannan_rissanen", "sk_fit", "arma_hr", "initial_theta"]


INIT_SAMPLES = 100_000  # starting values use at most this many samples (whole segments first)


def _subset(segments, limit=INIT_SAMPLES):
    """Leading segments (the last one cut) holding at most ``limit`` samples."""
    out, total = [], 0
    for y, u in segments:
        if total >= limit:
            break
        take = min(len(y), limit - total)
        out.append((y[:take], u[:take]))
        total += take
    return out


def _regression(segments, na, nb, nk, extra=None, nextra=0):
    """Stacked ARX(-like) regression  y(t) = -a y(t-i) + b u(t-nk-j+1) + c x(t-i), preallocated."""
    start = max(na, nb + nk - 1, nextra, 1)
    used = [i for i, (y, _) in enumerate(segments) if len(y) > start]
    rows = sum(len(segments[i][0]) - start for i in used)
    Phi = np.empty((rows, na + nb + nextra), order="F")
    Y = np.empty(rows)
    r = 0
    for i in used:
        y, u = segments[i]
        n = len(y)
        m = n - start
        for j in range(na):
            Phi[r : r + m, j] = -y[start - 1 - j : n - 1 - j]
        for j in range(nb):
            lag = nk + j
            Phi[r : r + m, na + j] = u[start - lag : n - lag]
        for j in range(nextra):
            Phi[r : r + m, na + nb + j] = extra[i][start - 1 - j : n - 1 - j]
        Y[r : r + m] = y[start:]
        r += m
    return Phi, Y, start


def _lstsq_scaled(Phi, Y):
    """Least squares through the R factor of the column-scaled [Phi, Y]."""
    scale = np.sqrt(np.sum(Phi**2, axis=0))
    scale[scale == 0] = 1.0
    R = scaled_r_factor(Phi, Y, scale)
    p = Phi.shape[1]
    return np.linalg.lstsq(R[:p, :p], R[:p, p], rcond=None)[0] / scale


def arx_ls(segments, na, nb, nk):
    """Least-squares ARX estimate; returns ``(A, B)`` in idpoly form."""
    Phi, Y, _ = _regression(segments, na, nb, nk)
    th = _lstsq_scaled(Phi, Y)
    return np.r_[1.0, th[:na]], np.r_[np.zeros(nk), th[na:]]


def long_arx_order(n_total, *orders):
    """Order of the long ARX model: 3x the largest order, at least 20, at most N/20."""
    return int(max(min(max(20, 3 * max(orders)), n_total // 20), max(orders) + 1))


def _arx_residuals(segments, A, B):
    return [signal.lfilter(A, [1.0], y) - signal.lfilter(B, [1.0], u) for y, u in segments]


def hannan_rissanen(segments, na, nb, nc, nk):
    """ARMAX starting values ``(A, B, C)`` by Hannan-Rissanen."""
    n_total = sum(len(y) for y, _ in segments)
    nh = long_arx_order(n_total, na, nb + nk, nc)
    Ah, Bh = arx_ls(segments, nh, nh, nk)
    ehat = _arx_residuals(segments, Ah, Bh)
    Phi, Y, _ = _regression(segments, na, nb, nk, extra=ehat, nextra=nc)
    th = _lstsq_scaled(Phi, Y)
    A = np.r_[1.0, th[:na]]
    B = np.r_[np.zeros(nk), th[na : na + nb]]
    C = reflect(np.r_[1.0, th[na + nb :]], margin=0.02)
    return A, B, C


def _input_weights(segments, omega, Ts):
    u = np.concatenate([u for _, u in segments])
    f, P = signal.welch(u - u.mean(), fs=2 * np.pi / Ts, nperseg=min(len(u), 1024))
    return np.interp(omega, f, P) + 1e-12 * P.max()


def sk_fit(num, den, nb, nf, nk, Ts, weights_omega, weights, iterations=10):
    """Fit ``B/F`` (orders nb, nf, delay nk) to the response of ``num/den`` on a frequency grid.

    Sanathanan-Koerner: minimise ``sum w |F G - B|^2 / |F_prev|^2`` repeatedly.
    """
    omega = weights_omega
    z1 = unit_delay(omega, Ts)
    G = poly_response(num, den, omega, Ts)
    F = np.r_[1.0, np.zeros(nf)]
    for _ in range(iterations):
        Fw = poly_values(F, omega, Ts)
        wt = np.sqrt(weights) / np.abs(Fw)
        # F G - B = G + sum f_i z^-i G - sum b_j z^-(nk+j-1)  -> linear in (f, b)
        cols = [G * z1**i for i in range(1, nf + 1)] + [-(z1 ** (nk + j)) for j in range(nb)]
        M = np.column_stack(cols) * wt[:, None]
        rhs = -G * wt
        Mr = np.vstack((M.real, M.imag))
        rr = np.concatenate((rhs.real, rhs.imag))
        th = _lstsq_scaled(Mr, rr)
        F = reflect(np.r_[1.0, th[:nf]], margin=0.01)
    B = np.r_[np.zeros(nk), th[nf:]]
    return B, F


def arma_hr(series, nc, nd):
    """ARMA ``D v = C e`` starting values by Hannan-Rissanen on a list of series."""
    n_total = sum(len(v) for v in series)
    nh = long_arx_order(n_total, nc, nd)
    dummy = [(v, np.zeros_like(v)) for v in series]
    Ah, _ = arx_ls(dummy, nh, 0, 1) if nh else (np.r_[1.0], None)
    ehat = [signal.lfilter(Ah, [1.0], v) for v in series]
    Phi, Y, _ = _regression(dummy, nd, 0, 1, extra=ehat, nextra=nc)
    th = _lstsq_scaled(Phi, Y)
    D = reflect(np.r_[1.0, th[:nd]], margin=0.02)
    C = reflect(np.r_[1.0, th[nd:]], margin=0.02)
    return C, D


def initial_theta(spec, segments, Ts):
    """Starting parameter vector for ``spec`` from the data (at most INIT_SAMPLES of them)."""
    segments = _subset(segments)
    if spec.structure == "arx":
        A, B = arx_ls(segments, spec.na, spec.nb, spec.nk)
        return spec.pack(A, B, [1.0], [1.0], [1.0])
    if spec.structure == "armax":
        A, B, C = hannan_rissanen(segments, spec.na, spec.nb, spec.nc, spec.nk)
        return spec.pack(A, B, C, [1.0], [1.0])
    # OE / BJ: plant from a long ARX model, fitted on the unit circle
    n_total = sum(len(y) for y, _ in segments)
    nh = long_arx_order(n_total, spec.nb + spec.nk, spec.nf, spec.nc, spec.nd)
    Ah, Bh = arx_ls(segments, nh, nh, spec.nk)
    omega = np.linspace(np.pi / Ts / 400, np.pi / Ts * 0.995, 400)
    B, F = sk_fit(Bh, Ah, spec.nb, spec.nf, spec.nk, Ts, omega, _input_weights(segments, omega, Ts))
    C = D = np.r_[1.0]
    if spec.structure == "bj" and (spec.nc or spec.nd):
        v = [y - signal.lfilter(B, F, u) for y, u in segments]
        C, D = arma_hr(v, spec.nc, spec.nd)
    return spec.pack([1.0], B, C, D, F)
