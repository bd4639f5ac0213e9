r"""Exact-structure data generators: closed-loop data from a known polynomial or first-order model.

The plant is in MATLAB's idpoly convention, polynomials in ``q^-1``:

.. math::  A(q) y = \frac{B(q)}{F(q)} u + \frac{C(q)}{D(q)} e, \qquad e \sim N(0, \lambda)

and the loop is closed by a given linear controller ``u = r - K(q) y`` with
``K = Kn / Kd`` (``r`` is the excitation added at the plant input).  With the
characteristic polynomial ``P = A F Kd + B Kn``:

.. math::
   y = \frac{B Kd}{P} r + \frac{C F Kd}{D P} e, \qquad
   u = \frac{A F Kd}{P} r - \frac{Kn C F}{D P} e

Both are computed with ``scipy.signal.lfilter``: exact, fast, and valid for
an unstable ``A`` as long as ``P`` is stable (checked).  A burn-in is
simulated and dropped so that every experiment starts in stationarity.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..data import IOData
from ..design.riccati import dlqr, kalman_current
from ..errors import InputError
from ..models.process import first_order_zoh
from .excitation import prbs

__all__ = ["Truth", "closed_loop_poly", "closed_loop_first_order", "characteristic_polynomial", "lqg_controller"]


@dataclass(frozen=True)
class Truth:
    """The true system behind generated data (polynomials in q^-1)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    F: np.ndarray
    noise_variance: float
    Ts: float


def _poly(p, name):
    p = np.atleast_1d(np.asarray(p, dtype=float))
    if p.ndim != 1 or len(p) == 0:
        raise InputError(f"{name} must be a 1-D coefficient array, got shape {p.shape}")
    return p


def _monic(p, name):
    p = _poly(p, name)
    if p[0] != 1.0:
        raise InputError(f"{name} must be monic (leading coefficient 1), got {p[0]}")
    return p


def _add(a, b):
    n = max(len(a), len(b))
    return np.pad(a, (0, n - len(a))) + np.pad(b, (0, n - len(b)))


def characteristic_polynomial(A, B, F, Kn, Kd):
    """``P = A F Kd + B Kn`` (powers of q^-1)."""
    return _add(np.convolve(np.convolve(A, F), Kd), np.convolve(B, Kn))


def _stable(p):
    r = np.roots(p) if len(p) > 1 else np.array([])
    return bool(np.all(np.abs(r) < 1.0))


# process-noise variance lqg_controller's filter adds on every state: it keeps the Riccati
# equation well posed for states the input channel does not reach (the delay of B)
STATE_NOISE_FLOOR = 1e-12


def lqg_controller(A, B, F=(1.0,), *, rho=1.0, q_input=1.0, r_meas=1.0, q_state=0.0):
    """A stabilising LQG output-feedback controller for the plant ``B / (A F)``.

    The plant is realised in state space (``scipy.signal.tf2ss``); the
    controller is the discrete LQR (state weight ``C'C + q_state I``, input weight
    ``rho``) with a one-step Kalman predictor (process noise ``q_input`` on
    the input channel, measurement noise ``r_meas``):
    ``x(k+1) = (A - B K - L C) x(k) + L y(k)``, ``u(k) = -K x(k)``.

    Returns
    -------
    Kn, Kd : ndarray
        ``u = -Kn/Kd y``, polynomials in q^-1 (``Kn[0] = 0``: strictly proper).
    """
    A, B, F = _poly(A, "A"), _poly(B, "B"), _poly(F, "F")
    den = np.convolve(A, F)
    n = max(len(den), len(B))
    num, den = np.pad(B, (0, n - len(B))), np.pad(den, (0, n - len(den)))
    with warnings.catch_warnings():  # leading zeros of B (the delay) are expected here
        warnings.simplefilter("ignore", signal.BadCoefficients)
        Ad, Bd, Cd, _ = signal.tf2ss(num, den)
    K = dlqr(Ad, Bd, Cd.T @ Cd + q_state * np.eye(len(Ad)), np.array([[rho]])).K
    kf = kalman_current(Ad, Cd, q_input * Bd @ Bd.T + STATE_NOISE_FLOOR * np.eye(len(Ad)), np.array([[r_meas]]))
    L = kf.predictor_gain(Ad)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        Kn, Kd = signal.ss2tf(Ad - Bd @ K - L @ Cd, L, K, np.zeros((1, 1)))
    return np.asarray(Kn[0], dtype=float), np.asarray(Kd, dtype=float)


def closed_loop_poly(*, A=(1.0,), B, C=(1.0,), D=(1.0,), F=(1.0,), controller=None, Ts=0.005,
                     noise_std=1.0, N=10_000, n_experiments=1, excitation=None, r_amplitude=1.0,
                     r_band=(0.0, 1.0), burn_in=1000, seed=0):
    """Closed-loop (or open-loop) data from a known polynomial model.

    Parameters
    ----------
    A, B, C, D, F : array_like
        Plant polynomials in ``q^-1``; ``A, C, D, F`` monic.  ``B`` carries
        its delay as leading zeros (``B = [0]*nk + [b1, ...]``).
    controller : (Kn, Kd) or None
        Feedback ``u = r - Kn/Kd y``; None for open loop (``u = r``).
    Ts : float
        Sampling interval, seconds.
    noise_std : float
        Standard deviation of the white innovation ``e``.
    N : int or sequence of int
        Samples per experiment.
    n_experiments : int
        Number of independent experiments (used when ``N`` is an int).
    excitation : ndarray or list of ndarray, optional
        The reference ``r`` per experiment; default a PRBS of ``r_amplitude``
        in ``r_band`` (fractions of Nyquist).
    burn_in : int
        Samples simulated and dropped before each experiment.
    seed : int

    Returns
    -------
    data : IOData
    truth : Truth

    Raises
    ------
    InputError
        If the closed loop ``A F Kd + B Kn`` is unstable, or ``C``, ``D``, ``F``
        are not monic and stable.
    """
    A, C, D, F = (_monic(p, n) for p, n in ((A, "A"), (C, "C"), (D, "D"), (F, "F")))
    B = _poly(B, "B")
    for p, n in ((C, "C"), (D, "D"), (F, "F")):
        if not _stable(p):
            raise InputError(f"{n} must have all roots inside the unit circle")
    if controller is None:
        Kn, Kd = np.array([0.0]), np.array([1.0])
    else:
        Kn, Kd = _poly(controller[0], "Kn"), _monic(controller[1], "Kd")
    P = characteristic_polynomial(A, B, F, Kn, Kd)
    if not _stable(P):
        raise InputError(
            "the closed loop is unstable: A F Kd + B Kn has roots of modulus "
            f"{np.abs(np.roots(P)).max():.4f} >= 1; give a stabilising controller"
        )
    sizes = [int(N)] * n_experiments if np.isscalar(N) else [int(n) for n in N]
    rng = np.random.default_rng(seed)
    ys, us = [], []
    DP = np.convolve(D, P)
    num_yr, num_ye = np.convolve(B, Kd), np.convolve(np.convolve(C, F), Kd)
    num_ur, num_ue = np.convolve(np.convolve(A, F), Kd), -np.convolve(np.convolve(Kn, C), F)
    for i, n in enumerate(sizes):
        total = n + burn_in
        if excitation is None:
            r = prbs(total, amplitude=r_amplitude, band=r_band, seed=int(rng.integers(2**31)))
        else:
            r_given = np.asarray(excitation[i] if isinstance(excitation, (list, tuple)) else excitation, float)
            if r_given.shape != (n,):
                raise InputError(f"excitation of experiment {i} must have shape ({n},), got {r_given.shape}")
            r = np.concatenate((np.zeros(burn_in), r_given))
        e = noise_std * rng.standard_normal(total)
        y = signal.lfilter(num_yr, P, r) + signal.lfilter(num_ye, DP, e)
        u = signal.lfilter(num_ur, P, r) + signal.lfilter(num_ue, DP, e)
        ys.append(y[burn_in:])
        us.append(u[burn_in:])
    data = IOData(y=ys, u=us, Ts=Ts)
    return data, Truth(A, B, C, D, F, noise_std**2, Ts)


def closed_loop_first_order(*, K, T, delay=0.0, Ts=0.005, controller=None, noise_std=0.01, N=10_000,
                            n_experiments=1, inputs=None, r_amplitude=1.0, r_band=(0.0, 1.0), burn_in=1000,
                            seed=0):
    """Data from first-order process models ``y = sum_i K_i exp(-delay_i p)/(T_i p + 1) u_i + e``.

    Parameters
    ----------
    K, T, delay : float or sequence of float
        Gains, time constants (s) and input delays (s), one per input.
    Ts : float
    controller : (Kn, Kd) or None
        Feedback ``u = r - Kn/Kd y`` (single input only); None: open loop.
    noise_std : float
        White output noise (the process-model noise assumption).
    N, n_experiments, burn_in, seed, r_amplitude, r_band
        As in :func:`closed_loop_poly`.
    inputs : ndarray (N, nu) or list of them, optional
        Open-loop input signals; default independent PRBS per input.

    Returns
    -------
    data : IOData
    truth : dict with ``K``, ``T``, ``delay`` tuples and ``noise_variance``
    """
    Ks, Tp, dl = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (K, T, delay))
    nu = len(Ks)
    if len(Tp) != nu or len(dl) not in (1, nu):
        raise InputError(f"K, T and delay need one value per input: got {len(Ks)}, {len(Tp)}, {len(dl)}")
    dl = np.broadcast_to(dl, (nu,))
    truth = {"K": tuple(Ks), "T": tuple(Tp), "delay": tuple(dl), "noise_variance": noise_std**2}
    polys = [first_order_zoh(k, t, d, Ts) for k, t, d in zip(Ks, Tp, dl)]
    if controller is not None:
        if nu != 1:
            raise InputError("a feedback controller needs a single-input model")
        data, _ = closed_loop_poly(B=polys[0][0], F=polys[0][1], controller=controller, Ts=Ts,
                                   noise_std=noise_std, N=N, n_experiments=n_experiments, burn_in=burn_in,
                                   r_amplitude=r_amplitude, r_band=r_band, seed=seed)
        return data, truth
    sizes = [int(N)] * n_experiments if np.isscalar(N) else [int(n) for n in N]
    rng = np.random.default_rng(seed)
    ys, us = [], []
    for i, n in enumerate(sizes):
        if inputs is None:
            U = np.column_stack([prbs(n + burn_in, amplitude=r_amplitude, band=r_band,
                                      seed=int(rng.integers(2**31))) for _ in range(nu)])
        else:
            U = np.asarray(inputs[i] if isinstance(inputs, (list, tuple)) else inputs, dtype=float)
            U = U.reshape(len(U), -1)
            if U.shape != (n, nu):
                raise InputError(f"inputs of experiment {i} must have shape ({n}, {nu}), got {U.shape}")
            U = np.vstack((np.zeros((burn_in, nu)), U))
        y = noise_std * rng.standard_normal(len(U))
        for j, (b, f) in enumerate(polys):
            y += signal.lfilter(b, f, U[:, j])
        ys.append(y[burn_in:])
        us.append(U[burn_in:])
    return IOData(y=ys, u=us, Ts=Ts), truth
