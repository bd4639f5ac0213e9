r"""D-K iteration: mu synthesis on a generalised plant (:class:`~sysid.synthesis.plant.Problem`).

The structure is the analysis' for the channel (one complex scalar per uncertain model) plus one
full complex performance block ``w_perf -> z_perf`` (robust performance; the block is made square
by zero rows or columns, which leaves mu unchanged: the padded entries of a perturbation multiply
zeros).  The first step is the ``"hinf"`` design (``D = I``, :func:`~sysid.synthesis.hinf.hinf_controller`).
Then, from the current controller ``K`` with closed loop ``M = F_l(P, K)``:

1. mu of ``M`` on the frequency grid by :func:`sysid.analysis.mu.mu_upper`, whose optimal scalings
   ``d_k(w)`` (one positive number per channel, relative to the performance block) are the data.
2. D fits, tried in turn: (a) the *min-norm* fit (:func:`refine_dscales`): the stable
   minimum-phase ``d_k(s) = g prod_i (s + z_i)/(s + p_i)`` of order ``order`` (``z_i, p_i > 0``, so
   ``d`` and ``1/d`` are stable) minimising the peak over the grid of ``sigma_max(D M D^-1)`` --
   the current controller's scaled closed-loop norm, which bounds the next K step's optimal gamma --
   started from (b) the *log fit* (:func:`fit_dscale`: least squares on ``log |d|``, weighted by
   ``sqrt(mu / max mu)``).  Both on the bilinear transform's warped axis (:func:`warped`), so the
   discretised ``d`` takes the fitted values on the unit circle.
3. K step for a fit: the H-infinity controllers of the scaled plant ``diag(D, I) P diag(D^-1, I)``
   at each of :data:`K_STEP_FACTORS` times its optimal gamma
   (:func:`~sysid.synthesis.hinf.hinf_controllers`); the one with the lowest mu peak.
4. The D step is *accepted* only when that peak is below ``(1 - tol)`` times the current one;
   otherwise the next fit is tried, and when none is accepted the iteration stops with the current
   controller.

So the accepted iterations' peaks fall strictly: mu improves on hinf or the design is hinf's.  By
construction the min-norm fit's scaled peak of the current controller is at most the log fit's and
at least its mu, and a K step at the optimal gamma could only lower it; in practice SB10AD's
existence test on the scaled plants is unreliable near that bound (on the NXTway's logs the
current controller achieved 2.02 on a scaled plant for which the bisection found no controller
below 3.49), which is why several gamma factors and two fits are tried and the acceptance test
guards the descent.  Every attempt is reported (:attr:`DKResult.attempts`), with each accepted
iteration's peak (upper bound, robust performance) and its robust-stability part.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize

from ..errors import InputError
from .hinf import HinfResult, hinf_controller, hinf_controllers, lft

__all__ = ["DScale", "fit_dscale", "refine_dscales", "scaled_norm", "warped", "closed_loop_response", "DKIteration",
           "DKResult", "dk_iteration", "closed_loop_mu", "dk_grid", "K_STEP_FACTORS"]


K_STEP_FACTORS = (1.02, 1.1, 1.25, 1.5)
"""The sub-optimality factors of a D step's K step: the controller of the scaled plant at each of them
times its optimal gamma is made and the one with the lowest mu peak kept (SB10AD's controllers near
the optimum of a scaled plant are poorly conditioned and the bound ``mu <= gamma`` leaves room)."""


def dk_grid(T0, n=80):
    """The D-K grid, rad/s: ``n`` log-spaced points from 1e-3 rad/s to 0.98 x Nyquist."""
    return np.logspace(-3, np.log10(0.98 * np.pi / T0), n)


@dataclass(frozen=True)
class DScale:
    """A fitted scaling ``d(s) = gain prod (s + zeros_i) / (s + poles_i)`` (continuous, rad/s).

    Attributes
    ----------
    gain : float
    zeros, poles : ndarray
        Positive (minimum phase and stable).
    rms_log_error : float
        RMS of ``ln |d_fit| - ln d`` over the grid fitted.
    """

    gain: float
    zeros: np.ndarray
    poles: np.ndarray
    rms_log_error: float

    def __call__(self, omega):
        s = 1j * np.asarray(omega, float)
        out = np.full(s.shape, self.gain, complex)
        for z, p in zip(self.zeros, self.poles):
            out *= (s + z) / (s + p)
        return out

    def tf(self):
        """``(num, den)`` in descending powers of s."""
        num, den = np.array([self.gain]), np.array([1.0])
        for z, p in zip(self.zeros, self.poles):
            num, den = np.polymul(num, [1.0, z]), np.polymul(den, [1.0, p])
        return num, den

    def to_dict(self):
        return {"gain": self.gain, "zeros": self.zeros.tolist(), "poles": self.poles.tolist(),
                "rms_log_error": self.rms_log_error}


def fit_dscale(omega, d, *, order: int = 2, weight=None, lowest: float | None = None) -> DScale:
    """Fit a stable minimum-phase ``d(s)`` of ``order`` to the magnitudes ``d`` (> 0) at ``omega`` (rad/s).

    Least squares on ``ln |d_fit(j omega)| - ln d`` (times ``weight``) in the logarithms of the gain,
    zeros and poles, which keeps them positive; started from the constant ``exp(mean ln d)`` with the
    zeros and poles spread over the grid, and held between ten times the grid's lowest frequency and half its highest.
    ``order = 0`` is the constant.
    """
    omega, d = np.asarray(omega, float), np.asarray(d, float)
    lowest = 10 * omega[0] if lowest is None else float(lowest)
    if not (isinstance(order, (int, np.integer)) and 0 <= order <= 4):
        raise InputError(f"order of the D-scaling fit must be an integer 0-4, got {order!r}")
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        raise InputError("the D-scalings to fit must be positive and finite")
    target = np.log(d)
    wt = np.ones_like(d) if weight is None else np.asarray(weight, float)

    def model(x):
        g, z, p = x[0], np.exp(x[1:1 + order]), np.exp(x[1 + order:])
        val = np.full(omega.shape, g)
        for zi, pi in zip(z, p):
            val = val + 0.5 * np.log((omega**2 + zi**2) / (omega**2 + pi**2))
        return val

    # zeros and poles within the grid's span (below half its top: the bilinear transform puts a pole beyond
    # Nyquist near z = -1, where the w-plane transform of the scaled plant is ill-conditioned)
    lo_b, hi_b = np.log(lowest), np.log(omega[-1] / 2)
    lower = np.concatenate(([-np.inf], np.full(2 * order, lo_b)))
    upper = np.concatenate(([np.inf], np.full(2 * order, hi_b)))
    spread = np.exp(np.linspace(lo_b + 1, hi_b - 1, max(order, 1)))
    x0 = np.concatenate(([target.mean()], np.log(spread[:order]), np.log(spread[:order])))
    best = None
    for shift in (0.0, 1.0, -1.0):  # zeros above or below the poles at the start
        x = x0.copy()
        x[1:1 + order] = np.clip(x[1:1 + order] + shift, lo_b, hi_b)
        r = optimize.least_squares(lambda x: wt * (model(x) - target), x, bounds=(lower, upper), method="trf")
        if best is None or r.cost < best.cost:
            best = r
    x = best.x
    err = float(np.sqrt(np.mean((model(x) - target) ** 2)))
    return DScale(float(np.exp(x[0])), np.exp(x[1:1 + order]), np.exp(x[1 + order:]), err)


def _pad(Mw, nzp, nwp):
    """``M`` (k, nz, nw) with the performance block made square by zero rows or columns."""
    k = max(nzp, nwp)
    if nzp < k:
        Mw = np.concatenate((Mw, np.zeros((Mw.shape[0], k - nzp, Mw.shape[2]))), axis=1)
    if nwp < k:
        Mw = np.concatenate((Mw, np.zeros((Mw.shape[0], Mw.shape[1], k - nwp))), axis=2)
    return Mw


def closed_loop_response(problem, K, omega):
    """``M(e^{j w T0})`` of ``F_l(P, K)`` with the performance block padded square, ``(len(omega), n, n)``."""
    from ..analysis.loop import ss_response

    P = problem.P
    cl = lft((P.A, P.B, P.C, P.D), K, ncon=1, nmeas=problem.nmeas)
    return _pad(ss_response(*cl, omega, problem.T0), len(problem.performance_outputs),
                len(problem.performance_inputs))


def closed_loop_mu(problem, K, omega):
    """Robust-performance mu (upper bound), its scalings and the robust-stability mu of ``F_l(P, K)``.

    Returns
    -------
    mu_rp : ndarray (len(omega),)
    d : ndarray (len(omega), n_unc)
        The optimal scalings of the channels relative to the performance block.
    mu_rs : ndarray (len(omega),)
        mu of the uncertainty channels alone.
    """
    from ..analysis.loop import ss_response
    from ..analysis.mu import mu_upper

    P = problem.P
    cl = lft((P.A, P.B, P.C, P.D), K, ncon=1, nmeas=problem.nmeas)
    Mw = ss_response(*cl, omega, problem.T0)
    n = problem.n_unc
    M = _pad(Mw, len(problem.performance_outputs), len(problem.performance_inputs))
    rp = mu_upper(M, problem.blocks)
    Dg = np.diagonal(rp.D, axis1=1, axis2=2)
    d = Dg[:, :n] / Dg[:, n:n + 1]
    rs = mu_upper(Mw[:, :n, :n])
    return np.asarray(rp.mu), d, np.asarray(rs.mu)


def warped(omega, T0):
    """The bilinear transform's w-plane frequency of ``omega``: ``(2/T0) tan(omega T0 / 2)``, rad/s (a
    continuous ``d(s)`` discretised by the bilinear transform takes at ``e^{j omega T0}`` its value at
    ``j warped(omega)``)."""
    return (2.0 / T0) * np.tan(np.asarray(omega, float) * T0 / 2.0)


def _scale_magnitudes(fits, nu):
    return np.stack([np.abs(f(nu)) for f in fits], axis=1)


def scaled_norm(M, nu, fits, *, n_unc=None):
    """``sigma_max(D M D^-1)`` at each frequency, ``D = diag(|d_1|, ..., |d_n|, 1, ..., 1)`` from the fitted
    scalings evaluated at the warped frequencies ``nu`` (the phases of ``d_k`` do not change it: a
    diagonal unitary similarity)."""
    n = len(fits) if n_unc is None else n_unc
    d = np.ones((M.shape[0], M.shape[1]))
    d[:, :n] = _scale_magnitudes(fits, nu)
    S = M * d[:, :, None] / d[:, None, :]
    return np.linalg.svd(S, compute_uv=False)[:, 0]


def refine_dscales(M, nu, start, *, lowest, highest, sharpness: float = 200.0):
    """The D-scalings of the order of ``start`` that minimise the peak over frequency of
    :func:`scaled_norm` of the closed loop ``M`` (the scaled H-infinity norm the next K step meets),
    started from ``start`` (the log-magnitude fits of the pointwise scalings).

    The peak is smoothed as ``(1/b) ln sum exp(b ln sigma_max)`` (``b = sharpness``) and minimised by
    L-BFGS-B in the fits' parameters (log gain, log zeros and poles held in ``[lowest, highest]``);
    the result is kept only when its true peak on the grid is lower than the start's.

    Returns
    -------
    tuple of DScale
        One per channel; ``rms_log_error`` is the RMS of ``ln |d_fit| - ln |d_start|``.
    """
    order = len(start[0].zeros)
    n = len(start)
    x0 = np.concatenate([np.concatenate(([np.log(f.gain)], np.log(f.zeros), np.log(f.poles))) for f in start])
    lo_b, hi_b = np.log(lowest), np.log(highest)
    x0 = np.where(np.arange(x0.size) % (2 * order + 1) == 0, x0, np.clip(x0, lo_b, hi_b))
    bounds = [(None, None) if i % (2 * order + 1) == 0 else (lo_b, hi_b) for i in range(x0.size)]

    def unpack(x):
        k = 2 * order + 1
        return tuple(DScale(float(np.exp(x[j * k])), np.exp(x[j * k + 1:j * k + 1 + order]),
                            np.exp(x[j * k + 1 + order:(j + 1) * k]), 0.0) for j in range(n))

    def objective(x):
        ls = np.log(scaled_norm(M, nu, unpack(x), n_unc=n))
        top = ls.max()
        return top + np.log(np.sum(np.exp(sharpness * (ls - top)))) / sharpness

    r = optimize.minimize(objective, x0, method="L-BFGS-B", bounds=bounds, options={"maxiter": 300})
    fits = unpack(r.x)
    if scaled_norm(M, nu, fits, n_unc=n).max() >= scaled_norm(M, nu, start, n_unc=n).max():
        return tuple(start)
    ref = _scale_magnitudes(start, nu)
    new = _scale_magnitudes(fits, nu)
    return tuple(replace(f, rms_log_error=float(np.sqrt(np.mean(np.log(new[:, j] / ref[:, j]) ** 2))))
                 for j, f in enumerate(fits))


@dataclass(frozen=True)
class DKIteration:
    """One accepted D-K iteration: its controller and mu peaks.

    Attributes
    ----------
    index : int
        0 is the H-infinity design (D = I).
    hinf : HinfResult
        The K step's controller (on the scaled plant).
    mu_peak : float
        Peak over the grid of robust-performance mu (upper bound) with this controller.
    mu_peak_frequency : float
        rad/s.
    rs_mu_peak : float
        Peak of the robust-stability mu (uncertainty channels alone).
    scalings : tuple of DScale
        The D-scalings this iteration's K step used (empty for the first).
    fit : str
        Which D fit it was (``"none"`` for the first, else ``"min-norm order q"`` or ``"log-fit order q"``).
    scaled_peak : float or None
        The previous controller's closed-loop peak scaled by these D's (the bound the K step starts
        from: the new controller's gamma is at most ``gamma_factor`` times it).
    """

    index: int
    hinf: HinfResult
    mu_peak: float
    mu_peak_frequency: float
    rs_mu_peak: float
    scalings: tuple
    fit: str = "none"
    scaled_peak: float | None = None

    def to_dict(self):
        return {"iteration": self.index, "gamma": self.hinf.gamma, "gamma_optimal": self.hinf.gamma_optimal,
                "achieved_norm": self.hinf.achieved, "order": self.hinf.order, "mu_peak": self.mu_peak,
                "mu_peak_frequency": self.mu_peak_frequency, "rs_mu_peak": self.rs_mu_peak, "fit": self.fit,
                "scaled_peak": self.scaled_peak, "scalings": [s.to_dict() for s in self.scalings]}


@dataclass(frozen=True)
class DKResult:
    """:func:`dk_iteration`'s result: every accepted iteration, every D step tried, and the best.

    Attributes
    ----------
    iterations : tuple of DKIteration
        The accepted iterations (their mu peaks fall strictly, by more than ``tol`` each).
    best : int
        Index of the iteration with the lowest mu peak (the last accepted; its controller is the design).
    stop : str
        Why the iteration ended.
    order : int
        Order of the D-scaling fits.
    omega : ndarray
        The grid, rad/s.
    attempts : tuple of dict
        Every D step tried, in order: ``iteration`` (the one it would have been), ``fit``,
        ``scaled_peak``, ``mu_peak`` (None when the K step failed), ``accepted`` and ``error``.
    """

    iterations: tuple
    best: int
    stop: str
    order: int
    omega: np.ndarray
    attempts: tuple = ()

    @property
    def controller(self) -> HinfResult:
        return self.iterations[self.best].hinf

    @property
    def peaks(self) -> list:
        return [it.mu_peak for it in self.iterations]

    def to_dict(self):
        return {"iterations": [it.to_dict() for it in self.iterations], "best": self.best, "stop": self.stop,
                "dscale_order": self.order, "grid_rad_s": [float(self.omega[0]), float(self.omega[-1]),
                                                           int(self.omega.size)],
                "attempts": list(self.attempts),
                "rule": "a D step is accepted only when the new controller's mu peak is below (1 - tol) times "
                        "the current one; the D fits tried in turn: the one minimising the current "
                        "controller's scaled closed-loop peak, then the log-magnitude fit of the pointwise "
                        "scalings; the K step's gamma factor is the one of K_STEP_FACTORS with the lowest mu"}


def _scaled_plant(problem, scalings):
    """``diag(D, I) P diag(D^-1, I)`` with each channel's ``d_k`` discretised by the bilinear transform."""
    import control

    from .plant import _bilinear_tf

    P, T0, n = problem.P, problem.T0, problem.n_unc
    nw, nz = P.ninputs, P.noutputs
    outs, ins = [], []
    for s in scalings:
        num, den = _bilinear_tf(*s.tf(), T0)
        outs.append(control.ss(control.tf(num, den, T0)))
        ins.append(control.ss(control.tf(den, num, T0)))
    eye = lambda k: control.ss(np.zeros((0, 0)), np.zeros((0, k)), np.zeros((k, 0)), np.eye(k), T0)  # noqa: E731
    Dout = control.append(*outs, eye(nz - n))
    Din = control.append(*ins, eye(nw - n))
    return control.ss(Dout * P * Din)


def _candidates(M, nu, d, rp, order, lowest, highest):
    """The D fits to try from the current controller (module docstring), as ``(label, fits)``."""
    weight = np.sqrt(rp / rp.max())
    logfit = tuple(fit_dscale(nu, d[:, j], order=order, weight=weight, lowest=lowest) for j in range(d.shape[1]))
    return [(f"min-norm order {order}", refine_dscales(M, nu, logfit, lowest=lowest, highest=highest)),
            (f"log-fit order {order}", logfit)]


def dk_iteration(problem, *, max_iter: int = 6, order: int = 2, tol: float = 0.01, gamma_factor: float = 1.1,
                 omega=None) -> DKResult:
    """mu synthesis by D-K iteration (module docstring).

    Parameters
    ----------
    problem : Problem
    max_iter : int
        Most accepted K steps (the first is the H-infinity design).
    order : int
        Order of each channel's D-scaling fit (0-4).
    tol : float
        A D step is accepted when it lowers the mu peak by more than this fraction; the iteration
        stops when no D fit does.
    gamma_factor : float
        Sub-optimality of the first (hinf) K step (:func:`~sysid.synthesis.hinf.hinf_controller`); the
        D steps choose theirs among :data:`K_STEP_FACTORS`.
    omega : array_like, optional
        Grid of the mu evaluations and fits (default :func:`dk_grid`).

    Returns
    -------
    DKResult
    """
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise InputError(f"max_iter must be a positive integer, got {max_iter!r}")
    if not 0 <= tol < 1:
        raise InputError(f"tol must be in [0, 1), got {tol!r}")
    w = dk_grid(problem.T0) if omega is None else np.asarray(omega, float)
    nu = warped(w, problem.T0)
    lowest, highest = 10 * nu[0], nu[-1] / 2

    def evaluate(k, h, fits, label, scaled):
        # the scalings act on w_unc and z_unc only: K (y -> u) is the unscaled plant's controller too
        M = closed_loop_response(problem, h.system, w)
        rp, d, rs = closed_loop_mu(problem, h.system, w)
        i = int(np.argmax(rp))
        return DKIteration(k, h, float(rp[i]), float(w[i]), float(rs.max()), () if fits is None else fits, label,
                           scaled), (M, d, rp)

    h = hinf_controller(problem.P, ncon=1, nmeas=problem.nmeas, gamma_factor=gamma_factor)
    current, data = evaluate(0, h, None, "none", None)
    iterations, attempts, stop = [current], [], f"max_iter = {max_iter} reached"
    for k in range(1, max_iter):
        M, d, rp = data
        accepted = None
        for label, fits in _candidates(M, nu, d, rp, order, lowest, highest):
            scaled = float(scaled_norm(M, nu, fits).max())
            row = {"iteration": k, "fit": label, "scaled_peak": scaled, "mu_peak": None, "accepted": False,
                   "error": None}
            attempts.append(row)
            try:
                hs = hinf_controllers(_scaled_plant(problem, fits), ncon=1, nmeas=problem.nmeas,
                                      factors=K_STEP_FACTORS, start=scaled)
            except ArithmeticError as exc:
                hs, row["error"] = [], str(exc)
            if not hs:
                row["error"] = row["error"] or "no controller at any gamma factor tried"
                continue
            # the K step's gamma: the one of K_STEP_FACTORS whose controller has the lowest mu peak
            it, it_data = min((evaluate(k, h, fits, label, scaled) for h in hs), key=lambda e: e[0].mu_peak)
            row["mu_peak"], row["gamma_factor"] = it.mu_peak, it.hinf.gamma / it.hinf.gamma_optimal
            if it.mu_peak < (1 - tol) * current.mu_peak:
                row["accepted"] = True
                accepted = (it, it_data)
                break
        if accepted is None:
            stop = (f"iteration {k}: no D fit lowered the mu peak by more than {tol:g} (relative); the last "
                    f"accepted iteration is kept")
            break
        current, data = accepted
        iterations.append(current)
    return DKResult(tuple(iterations), len(iterations) - 1, stop, order, w, tuple(attempts))
