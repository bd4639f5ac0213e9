r"""H-infinity synthesis of a discrete generalised plant through the bilinear (w-plane) transform.

python-control's :func:`control.hinfsyn` (SLICOT's SB10AD through slycot) designs continuous-time
controllers only.  The discrete plant at ``T0`` is mapped exactly into the w-plane by the
bilinear transform ``z = (1 + s T0/2) / (1 - s T0/2)``:

.. math::  A_w = \alpha (A + I)^{-1}(A - I),\; B_w = \sqrt{2\alpha}(A + I)^{-1} B,\;
           C_w = \sqrt{2\alpha}\, C (A + I)^{-1},\; D_w = D - C (A + I)^{-1} B,\quad \alpha = 2/T_0,

which maps the unit circle onto the imaginary axis (``w -> (2/T0) tan(w T0 / 2)``), so every
H-infinity norm and every stability statement is the same on both sides; the w-plane controller
is mapped back by the inverse transform, so the discrete controller at ``T0`` achieves exactly
the gamma of the w-plane design (no approximation: only the frequency axis is warped).

Gamma: :func:`control.hinfsyn` calls SB10AD with gamma = 1e100 and its bisection and scan, 3-5 s
on the forward plant here, and returns the controller at the optimum, which is on the edge of
existence and numerically poor: its X Riccati solution is near-singular (reciprocal condition
8e-15), and on the forward plant of the NXTway's logs its closed loop came out unstable with
gamma reported 5.96.  So the optimum is found here by bisection on ``log gamma`` with the same
routine for a given gamma (SB10AD, ``job=4``, 15 ms a call): a gamma is achievable when SB10AD
returns a controller and the discrete loop it closes is stable; the bisection ends at a relative
width of ``gamma_tol`` (it agrees with ``hinfsyn``'s optimum to that, checked by the tests).  The
controller used is the sub-optimal one at ``gamma_factor`` times the optimum, well conditioned.
The achieved closed-loop H-infinity norm is checked on a frequency grid of the discrete loop
(:func:`hinf_norm`).

Where SB10AD finds no controller in the w-plane at a gamma, SLICOT's discrete routine SB10DD is
tried on the discrete plant itself (no transform), and its controller accepted only when the
discrete loop is stable and its norm on the grid is within gamma.  The forward plant with the
actuator channel (:mod:`sysid.synthesis.plant`) needs it: with the tilt model's output-form
channel and an input-form channel at the duty, SB10AD reported "not admissible" (INFO 6) at
every gamma from 1 to 1e4 and every constant scaling of the channels tried, while SB10DD returns
stabilising controllers (measured on the twin's logs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import linalg

from ..errors import InputError

# SB10AD's own closed-loop stability test (w-plane poles' real parts below actol) rejects loops whose
# weights' near-integrators (W_e's pole at eps w_b, ~1e-3 rad/s) come out a round-off above zero;
# the stability of every loop is decided here on the discrete loop instead (_attempt)
_ACTOL = 1e-6

__all__ = ["d2w", "w2d", "lft", "hinf_norm", "HinfResult", "hinf_controller", "hinf_controllers", "optimal_gamma", "norm_grid"]


def d2w(A, B, C, D, T0, *, balance=False):
    """The discrete system at ``T0`` in the w-plane (module docstring); needs no pole at z = -1.
    ``balance``: then an exact diagonal similarity (powers of two) that balances the w-plane ``A``."""
    A = np.atleast_2d(A)
    a, n = 2.0 / T0, A.shape[0]
    M = np.linalg.inv(A + np.eye(n))
    Aw, Bw, Cw, Dw = a * M @ (A - np.eye(n)), np.sqrt(2 * a) * M @ B, np.sqrt(2 * a) * C @ M, D - C @ M @ B
    if balance and n:
        Aw, (scale, _) = linalg.matrix_balance(Aw, permute=False, separate=True)
        Bw, Cw = Bw / scale[:, None], Cw * scale[None, :]
    return Aw, Bw, Cw, Dw


def w2d(A, B, C, D, T0):
    """The inverse of :func:`d2w`: a w-plane system as the discrete system at ``T0``."""
    A = np.atleast_2d(A)
    a, n = 2.0 / T0, A.shape[0]
    P = np.linalg.inv(a * np.eye(n) - A)
    return (a * np.eye(n) + A) @ P, np.sqrt(2 * a) * P @ B, np.sqrt(2 * a) * C @ P, D + C @ P @ B


def lft(P, K, *, ncon: int, nmeas: int):
    """Lower linear fractional transformation ``F_l(P, K)``, positive feedback ``u = K y``.

    Parameters
    ----------
    P : tuple (A, B, C, D)
        Inputs ``[w, u]`` (the last ``ncon``), outputs ``[z, y]`` (the last ``nmeas``); ``D22 = 0``.
    K : tuple (A, B, C, D)
        ``y -> u``.

    Returns
    -------
    tuple (A, B, C, D)
        ``w -> z``; the plant's states first.
    """
    A, B, C, D = (np.atleast_2d(np.asarray(x, float)) for x in P)
    Ak, Bk, Ck, Dk = (np.atleast_2d(np.asarray(x, float)) for x in K)
    nw, nz = B.shape[1] - ncon, C.shape[0] - nmeas
    B1, B2, C1, C2 = B[:, :nw], B[:, nw:], C[:nz], C[nz:]
    D11, D12, D21, D22 = D[:nz, :nw], D[:nz, nw:], D[nz:, :nw], D[nz:, nw:]
    if np.any(D22 != 0):
        raise InputError("lft: the plant must have no feedthrough from the control to the measurements")
    Acl = np.block([[A + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak]])
    Bcl = np.vstack((B1 + B2 @ Dk @ D21, Bk @ D21))
    Ccl = np.hstack((C1 + D12 @ Dk @ C2, D12 @ Ck))
    return Acl, Bcl, Ccl, D11 + D12 @ Dk @ D21


def norm_grid(T0, n=1500, w_min=1e-4):
    """Frequencies for the norm checks, rad/s: log-spaced from ``w_min`` to just below Nyquist."""
    return np.logspace(np.log10(w_min), np.log10(np.pi / T0) - 1e-9, n)


def hinf_norm(A, B, C, D, T0, omega=None):
    """Largest singular value of the discrete system on a frequency grid, and its frequency (rad/s)."""
    from ..analysis.loop import ss_response

    w = norm_grid(T0) if omega is None else np.asarray(omega, float)
    sv = np.linalg.svd(ss_response(A, B, C, D, w, T0), compute_uv=False)[:, 0]
    i = int(np.argmax(sv))
    return float(sv[i]), float(w[i])


@dataclass(frozen=True)
class HinfResult:
    """A discrete H-infinity controller of a generalised plant.

    Attributes
    ----------
    A, B, C, D : ndarray
        The controller ``y -> u`` at ``T0`` (positive feedback ``u = K y``).
    T0 : float
    gamma_optimal : float
        The optimal gamma (:func:`optimal_gamma`).
    gamma : float
        The gamma the controller was designed for (``gamma_factor`` x the optimum).
    achieved : float
        The closed loop's H-infinity norm on the check grid (<= ``gamma``, verified).
    achieved_frequency : float
        rad/s.
    spectral_radius : float
        The closed loop's largest pole modulus (< 1).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    T0: float
    gamma_optimal: float
    gamma: float
    achieved: float
    achieved_frequency: float
    spectral_radius: float

    @property
    def order(self) -> int:
        return self.A.shape[0]

    @property
    def system(self):
        return self.A, self.B, self.C, self.D


def _attempt(P, Pw, gamma, ncon, nmeas):
    """The discrete controller and closed loop at ``gamma``, or None when SB10AD finds none or the loop
    is unstable."""
    from slycot import sb10ad

    Aw, Bw, Cw, Dw = Pw
    try:
        out = sb10ad(Aw.shape[0], Bw.shape[1], Cw.shape[0], ncon, nmeas, gamma, Aw, Bw, Cw, Dw, job=4, actol=_ACTOL)
    except (ValueError, ArithmeticError):  # slycot's SlycotArithmeticError: no controller at this gamma
        out = None
    if out is not None:
        K = w2d(*out[1:5], float(P.dt))
        cl = lft((P.A, P.B, P.C, P.D), K, ncon=ncon, nmeas=nmeas)
        if np.all(np.isfinite(cl[0])) and np.abs(np.linalg.eigvals(cl[0])).max() < 1:
            return K, cl
    return _attempt_discrete(P, gamma, ncon, nmeas)


def _attempt_discrete(P, gamma, ncon, nmeas):
    """SB10DD on the discrete plant itself, when SB10AD found nothing in the w-plane: accepted only when
    the loop is stable and its norm on the check grid is within ``gamma`` (SB10DD's own tests pass
    controllers whose loops are not, on these ill-conditioned plants)."""
    from slycot import sb10dd

    try:
        out = sb10dd(P.nstates, P.ninputs, P.noutputs, ncon, nmeas, gamma, P.A, P.B, P.C, P.D)
    except (ValueError, ArithmeticError):
        return None
    K = tuple(np.atleast_2d(np.asarray(x, float)) for x in out[1:5])
    cl = lft((P.A, P.B, P.C, P.D), K, ncon=ncon, nmeas=nmeas)
    if not np.all(np.isfinite(cl[0])) or np.abs(np.linalg.eigvals(cl[0])).max() >= 1:
        return None
    if hinf_norm(*cl, float(P.dt))[0] > gamma * 1.001:
        return None
    return K, cl


def optimal_gamma(P, *, ncon: int, nmeas: int, gamma_tol: float = 1e-3, start: float = 1.0) -> float:
    """The smallest achievable gamma of the discrete plant ``P``, to a relative ``gamma_tol`` (module
    docstring).

    Scans upward by factors of two from ``start / 8`` to the first achievable gamma, then bisects on
    ``log gamma`` between it and the one before.  Scanning from below matters: on D-scaled plants
    SB10AD's existence test also fails far *above* the optimum (its closed-loop stability check
    meets the near-integrators of the weights), so the achievable set seen is an interval; a
    bracket found by growing a gamma from above the interval would not exist.
    """
    T0 = float(P.dt)
    Pw = d2w(P.A, P.B, P.C, P.D, T0)
    lo, hi = None, float(start) / 8.0
    for _ in range(80):
        if _attempt(P, Pw, hi, ncon, nmeas) is not None:
            break
        lo, hi = hi, hi * 2.0
    else:
        raise ArithmeticError(f"H-infinity synthesis: no stabilising controller up to gamma = {hi:.3g}")
    if lo is None:  # the first gamma tried is achievable: go down
        lo = hi
        for _ in range(60):
            lo /= 2.0
            if _attempt(P, Pw, lo, ncon, nmeas) is None:
                break
            hi = lo
    while hi / lo > 1 + gamma_tol:
        mid = np.sqrt(lo * hi)
        if _attempt(P, Pw, mid, ncon, nmeas) is None:
            lo = mid
        else:
            hi = mid
    return float(hi)


def _check_slycot():
    try:
        import slycot  # noqa: F401
    except ImportError as exc:  # pragma: no cover - the dependency is declared
        raise ImportError("the H-infinity synthesis needs slycot: pip install slycot (or sysid[synthesis])") from exc


def _controller_at(P, Pw, gamma, gamma_opt, ncon, nmeas, omega):
    """The HinfResult at ``gamma``, or None when none is found or its norm on the grid exceeds gamma."""
    found = _attempt(P, Pw, gamma, ncon, nmeas)
    if found is None:
        return None
    K, cl = found
    T0 = float(P.dt)
    rho = float(np.abs(np.linalg.eigvals(cl[0])).max())
    achieved, w_peak = hinf_norm(*cl, T0, omega)
    if achieved > gamma * 1.001:
        return None
    return HinfResult(*K, T0, float(gamma_opt), float(gamma), achieved, w_peak, rho)


def hinf_controllers(P, *, ncon: int, nmeas: int, factors, gamma_tol: float = 1e-3, start: float = 1.0,
                     omega=None) -> list:
    """The H-infinity controllers of ``P`` at each of ``factors`` times the optimal gamma where SB10AD (or
    SB10DD) finds a stabilising one whose achieved norm on the grid is within its gamma (module
    docstring); one optimal-gamma search for all.

    Returns
    -------
    list of HinfResult
        In the order of ``factors``; those where no controller was found are left out.
    """
    _check_slycot()
    gamma_opt = optimal_gamma(P, ncon=ncon, nmeas=nmeas, gamma_tol=gamma_tol, start=start)
    Pw = d2w(P.A, P.B, P.C, P.D, float(P.dt))
    found = (_controller_at(P, Pw, f * gamma_opt, gamma_opt, ncon, nmeas, omega) for f in factors)
    return [h for h in found if h is not None]


def hinf_controller(P, *, ncon: int, nmeas: int, gamma_factor: float = 1.1, gamma_tol: float = 1e-3,
                    start: float = 1.0, omega=None) -> HinfResult:
    """H-infinity controller of the discrete generalised plant ``P`` (module docstring).

    Parameters
    ----------
    P : control.StateSpace
        Discrete, inputs ``[w, u]``, outputs ``[z, y]``, no feedthrough ``u -> y``.
    ncon, nmeas : int
        Number of controls (the last inputs) and measurements (the last outputs).
    gamma_factor : float
        The controller is the sub-optimal one at this factor times the optimal gamma (> 1).  SB10AD's
        existence tests are conditioned badly near the optimum of scaled plants (a gamma the
        bisection accepted may be refused a little above it): when no controller is found there,
        0.97, 0.95, 1.2 and 1.5 times it are tried in turn.
    gamma_tol : float
        Relative accuracy of the optimal gamma (:func:`optimal_gamma`).
    start : float
        Where the search for the optimal gamma starts (an estimate of it).
    omega : array_like, optional
        Grid of the check (default :func:`norm_grid`).

    Returns
    -------
    HinfResult

    Raises
    ------
    ArithmeticError
        No stabilising controller found whose closed loop's norm on the grid is within its gamma.
    """
    _check_slycot()
    if not gamma_factor > 1:
        raise InputError(f"gamma_factor must be above 1, got {gamma_factor!r}")
    gamma_opt = optimal_gamma(P, ncon=ncon, nmeas=nmeas, gamma_tol=gamma_tol, start=start)
    Pw = d2w(P.A, P.B, P.C, P.D, float(P.dt))
    for factor in (1.0, 0.97, 0.95, 1.2, 1.5):
        h = _controller_at(P, Pw, gamma_factor * factor * gamma_opt, gamma_opt, ncon, nmeas, omega)
        if h is not None:
            return h
    raise ArithmeticError(f"H-infinity synthesis: no controller at gamma = {gamma_factor * gamma_opt:.6g} nor near "
                          f"it")
