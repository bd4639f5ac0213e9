r"""Random plants of the physical classes a balancing robot's models come from.

Test truths that are easy to fit hide failures.  These generators draw truths
from the classes that the identified models must handle on real robots, so that
the estimators can be checked by Monte Carlo (``bench/pem_robustness.py``, the
seeded tests):

* :func:`random_tilt_plant` -- ``u -> phi_dot`` of a balancing robot, an
  ARMAX(7, 7, 7, 3) truth: a continuous-time plant with an unstable pendulum
  pole and a stable one (a few rad/s), motor and gyro lags (tens of rad/s), a
  lightly damped structural mode (30-90 rad/s, damping 0.05-0.3), a fast pole
  (100-200 rad/s) and a zero at s = 0 (the tilt *rate*), sampled with a
  zero-order hold at 200 Hz with two samples of transport delay; a noise
  polynomial ``C`` of degree 7 with roots up to 0.95 (one complex pair).
* :func:`random_wheel_plant` -- the Box-Jenkins analogue ``phi_dot ->
  theta_dot``, BJ(nb=3, nc=3, nd=3, nf=7, nk=1): slow ``F`` poles near 0.96,
  ``D`` roots up to 0.985.

Each returns a :class:`PlantDraw` with the polynomials, a stabilising LQG
controller for the closed loop (:func:`~sysid.sim.generators.lqg_controller`)
and :meth:`PlantDraw.simulate`, which writes closed-loop data in segments as a
faulty link leaves them (every log cut at random gaps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..data import IOData
from ..errors import InputError
from ..estimate import PolySpec, engine
from ..estimate.polyfit import offset_flags
from .excitation import prbs
from .generators import Truth, characteristic_polynomial, closed_loop_poly, lqg_controller

__all__ = ["PlantDraw", "random_tilt_plant", "random_wheel_plant", "zoh_polynomials"]


def zoh_polynomials(num, den, Ts, *, delay=0):
    """ZOH discretisation of a continuous ``num(s)/den(s)``, as ``(B, A)`` in powers of q^-1.

    ``delay`` whole samples of transport delay are added as leading zeros of ``B``.
    """
    numd, dend, _ = signal.cont2discrete((np.atleast_1d(num), np.atleast_1d(den)), Ts, method="zoh")
    numd = np.atleast_1d(np.squeeze(numd))
    n = len(dend) - 1
    numd = np.pad(numd, (n + 1 - len(numd), 0))  # powers of z -> q^-1: same coefficients, B[0] = 0
    B = np.r_[np.zeros(delay), numd]
    return B, np.asarray(dend, float) / dend[0]


@dataclass(frozen=True)
class PlantDraw:
    """One random plant of a class, with the controller that closes its loop.

    Attributes
    ----------
    truth : Truth
        The true polynomials (q^-1) and innovation variance.
    structure : str
        "armax" or "bj".
    orders : dict
        The orders that hold the truth exactly (``na, nb, nc, nd, nf, nk``).
    controller : (Kn, Kd)
        Feedback ``u = r - Kn/Kd y``.
    r_amplitude : float
        PRBS amplitude at the plant input.
    r_band : (float, float)
        PRBS band (fractions of Nyquist).
    seed : int
        Seed of the draw (the data seed is derived from it).
    description : dict
        The continuous-time quantities drawn (rad/s), for reports.
    """

    truth: Truth
    structure: str
    orders: dict
    controller: tuple
    r_amplitude: float
    r_band: tuple
    seed: int
    description: dict

    def simulate(self, *, seconds=60.0, n_logs=2, gaps_per_log=(0, 4), seed=None, noise_scale=1.0):
        """Closed-loop data: ``n_logs`` logs of ``seconds`` each, cut at random link gaps.

        Parameters
        ----------
        seconds : float
            Length of every log, s.
        n_logs : int
        gaps_per_log : (int, int)
            Inclusive range of the number of gaps per log (each drops 1-40 samples and starts a
            new segment, as the reader does after lost packets).
        seed : int, optional
            Data seed (default derived from the draw's seed).
        noise_scale : float
            Multiplies the innovation standard deviation.

        Returns
        -------
        data : IOData
            One experiment per segment.
        truth : Truth
        """
        Ts = self.truth.Ts
        n = int(round(seconds / Ts))
        if n < 200:
            raise InputError(f"seconds = {seconds} gives {n} samples per log; at least 200 are needed")
        ss = np.random.SeedSequence([self.seed, 7] if seed is None else [self.seed, 8, int(seed)])
        rng = np.random.default_rng(ss)
        t = self.truth
        data, truth = closed_loop_poly(A=t.A, B=t.B, C=t.C, D=t.D, F=t.F, controller=self.controller, Ts=Ts,
                                       noise_std=np.sqrt(t.noise_variance) * noise_scale, N=n,
                                       n_experiments=n_logs, r_amplitude=self.r_amplitude, r_band=self.r_band,
                                       burn_in=2000, seed=int(rng.integers(2**31)))
        ys, us = [], []
        for y, u in zip(data.outputs, data.inputs):
            k = int(rng.integers(gaps_per_log[0], gaps_per_log[1] + 1))
            cuts = np.sort(rng.choice(np.arange(400, n - 400), size=k, replace=False)) if k else []
            start = 0
            for c in cuts:
                if c - start >= 300:
                    ys.append(y[start:c, 0])
                    us.append(u[start:c, 0])
                    start = c + int(rng.integers(1, 41))
            ys.append(y[start:, 0])
            us.append(u[start:, 0])
        return IOData(y=ys, u=us, Ts=Ts), truth


    def true_loss(self, result, data):
        """The loss at the true parameters on the data ``result`` was fitted on, and its excess.

        Parameters
        ----------
        result : PEMResult
            A fit of this draw's structure on ``data`` (with its options: initial states,
            offsets, a held factor of B).
        data : IOData

        Returns
        -------
        V_true : float
            Sum of squared prediction errors at the true parameters.
        excess : float
            ``N (V_hat - V_true) / V_true``: at or below 0 when the fit reached the global
            minimum (which lies about ``-p`` below the truth for a correct structure).
        """
        t = self.truth
        segs = [(y[:, 0], u[:, 0]) for y, u in zip(data.outputs, data.inputs)]
        spec = result.spec
        theta = spec.pack(t.A, t.B, t.C, t.D, t.F)
        factor = np.asarray(result.b_factor, float)
        m = len(factor) - 1
        if m:  # B' on the input filtered by the held factor, as the fit saw it
            segs = [(y[m:], signal.lfilter(factor, [1.0], u)[m:]) for y, u in segs]
            quotient, rest = np.polydiv(np.trim_zeros(t.B, "f")[::-1], factor[::-1])
            if np.abs(rest).max() > 1e-9 * np.abs(t.B).max():
                raise InputError(f"the true B has no factor {tuple(factor)}")
            spec = PolySpec(spec.structure, na=spec.na, nb=spec.nb - m, nc=spec.nc, nd=spec.nd, nf=spec.nf,
                            nk=spec.nk)
            theta = spec.pack(t.A, np.r_[np.zeros(spec.nk), quotient[::-1]], t.C, t.D, t.F)
        V = engine.evaluate(spec, theta, segs, jacobian=False, initial=result.options.initial,
                            offsets=offset_flags(result.options, result.spec)).V
        N = result.n_samples
        return V, float(N * (result.loss * N - V) / V)


def _uniform(rng, lo, hi):
    return float(rng.uniform(lo, hi))


def _noise_roots(rng, n, *, r_max, n_complex_pairs=1):
    """``n`` stable roots: the slowest real one near ``r_max``, ``n_complex_pairs`` complex pairs."""
    roots = [_uniform(rng, r_max - 0.05, r_max)]
    for _ in range(n_complex_pairs):
        r, ang = _uniform(rng, 0.5, 0.9), _uniform(rng, 0.3, 1.5)
        roots += [r * np.exp(1j * ang), r * np.exp(-1j * ang)]
    while len(roots) < n:
        roots.append(_uniform(rng, -0.6, 0.8))
    return np.real(np.poly(roots[:n]))


def _stabilising_lqg(A, B, F, *, rho, margin=0.9995):
    """An LQG controller whose closed loop, as polynomials, has every root inside ``margin``.

    An output-weighted LQR on a plant with a zero at z = 1 puts a closed-loop pole next to that
    zero.  A small state weight ``q_state`` (which moves that pole off the zero) and the Kalman
    filter's process noise are tried in a fixed order until the loop is stable with margin
    (deterministic for a given draw).
    """
    for qs in (1e-3, 1e-2, 1e-1, 1.0):
        for q in (10.0, 1.0, 100.0):
            try:
                K = lqg_controller(A, B, F, rho=rho, q_input=q, q_state=qs)
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):  # no checked Riccati solution (NumericalError)
                continue
            if np.abs(np.roots(characteristic_polynomial(A, B, F, *K))).max() < margin:
                return K
    raise InputError("no stabilising LQG controller found for this draw")  # pragma: no cover


def _noise_for_snr(A, B, C, D, F, controller, r_amplitude, r_band, snr, seed):
    """Innovation standard deviation for which the closed-loop output's excitation-driven part has
    ``snr`` times the standard deviation of its noise-driven part (measured on 20,000 samples)."""
    Kn, Kd = controller
    P = characteristic_polynomial(A, B, F, Kn, Kd)
    n = 20_000
    r = prbs(n, amplitude=r_amplitude, band=r_band, seed=seed)
    e = np.random.default_rng(seed).standard_normal(n)
    y_r = signal.lfilter(np.convolve(B, Kd), P, r)[n // 4:]
    y_e = signal.lfilter(np.convolve(np.convolve(C, F), Kd), np.convolve(D, P), e)[n // 4:]
    return float(np.std(y_r) / (snr * np.std(y_e)))


def _experiment(rng, A, B, C, D, F, rho_range, noise_std):
    """The random closed-loop experiment of a draw: LQG controller, PRBS amplitude and band, noise level."""
    controller = _stabilising_lqg(A, B, F, rho=_uniform(rng, *rho_range))
    amp, band, snr = _uniform(rng, 0.5, 2.0), (0.0, _uniform(rng, 0.2, 1.0)), _uniform(rng, 2.0, 10.0)
    lam = (_noise_for_snr(A, B, C, D, F, controller, amp, band, snr, int(rng.integers(2**31)))
           if noise_std is None else float(noise_std))
    return controller, amp, band, lam


def random_tilt_plant(seed, *, Ts=0.005, noise_std=None):
    """A random ``u -> phi_dot`` plant of a balancing robot (ARMAX(7, 7, 7, 3) truth).

    Continuous time (rad/s): unstable pole ``+p_u``, ``p_u`` in [2, 6]; stable pole in
    [-8, -2]; motor lag in [-60, -20]; gyro lag in [-80, -20]; a structural mode at 30-90 rad/s
    with damping 0.05-0.3; a fast pole in [-200, -100]; a zero at s = 0.  ZOH at ``Ts`` with two
    samples of transport delay (nk = 3).  The noise polynomial ``C`` has a real root in
    [0.90, 0.95], one complex pair of modulus 0.5-0.9 and four other real roots.  The gain is
    chosen so that the plant's peak gain is 1; the innovation variance is chosen so that, in
    the closed loop, the excitation-driven part of ``phi_dot`` has 2-10 times the standard
    deviation of its noise-driven part (``noise_std`` overrides it).

    Returns
    -------
    PlantDraw
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 1]))
    pu, ps = _uniform(rng, 2, 6), _uniform(rng, 2, 8)
    motor, gyro = _uniform(rng, 20, 60), _uniform(rng, 20, 80)
    wn, zeta = _uniform(rng, 30, 90), _uniform(rng, 0.05, 0.3)
    fast = _uniform(rng, 100, 200)
    den = np.real(np.poly([pu, -ps, -motor, -gyro, -fast,
                           wn * (-zeta + 1j * np.sqrt(1 - zeta**2)), wn * (-zeta - 1j * np.sqrt(1 - zeta**2))]))
    num = np.array([1.0, 0.0])  # s: the tilt rate
    w = np.geomspace(0.5, 0.8 * np.pi / Ts, 200)
    peak = np.max(np.abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w)))
    num = num / peak
    B, A = zoh_polynomials(num, den, Ts, delay=2)
    # the zero at s = 0 maps to an exact zero at z = 1: make it exact in floating point too
    quotient = np.polydiv(np.trim_zeros(B, "f")[::-1], np.array([-1.0, 1.0]))[0][::-1]
    B = np.r_[np.zeros(3), np.convolve(quotient, [1.0, -1.0])]
    C = _noise_roots(rng, 7, r_max=0.95)
    one = np.array([1.0])
    controller, amp, band, lam = _experiment(rng, A, B, C, one, one, (0.3, 3.0), noise_std)
    truth = Truth(A, B, C, one, one, lam**2, Ts)
    return PlantDraw(truth=truth, structure="armax", orders=dict(na=7, nb=len(B) - 3, nc=7, nd=0, nf=0, nk=3),
                     controller=controller, r_amplitude=amp, r_band=band, seed=int(seed),
                     description=dict(unstable_pole=pu, stable_pole=-ps, motor=-motor, gyro=-gyro,
                                      mode_frequency=wn, mode_damping=zeta, fast_pole=-fast,
                                      C_roots=np.roots(C).tolist()))


def random_wheel_plant(seed, *, Ts=0.005, noise_std=None):
    """A random ``phi_dot -> theta_dot`` plant (BJ(nb=3, nc=3, nd=3, nf=7, nk=1) truth).

    ``F`` has two slow real poles of 0.94-0.975 (continuous 5-12 rad/s), one complex pair of
    modulus 0.6-0.9 and three other real poles in [0.1, 0.85]; ``B`` has three coefficients
    whose zeros lie in [-0.9, 0.9]; ``C`` roots: one in [0.4, 0.8] and a complex pair; ``D``: a
    root in [0.965, 0.985] and two in [0.3, 0.9].  The loop is closed by an LQG controller on
    the plant ``B/F``; the noise level gives a closed-loop signal-to-noise ratio (standard
    deviations of ``theta_dot``) of 2-10, as for the tilt plant.

    Returns
    -------
    PlantDraw
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 2]))
    slow = [np.exp(-_uniform(rng, 5, 12) * Ts) for _ in range(2)]
    r, ang = _uniform(rng, 0.6, 0.9), _uniform(rng, 0.2, 1.2)
    F = np.real(np.poly(slow + [r * np.exp(1j * ang), r * np.exp(-1j * ang)]
                        + [_uniform(rng, 0.1, 0.85) for _ in range(3)]))
    zb = [_uniform(rng, -0.9, 0.9) for _ in range(2)]
    B = np.r_[0.0, np.real(np.poly(zb))]
    B = B * np.sum(F) / np.sum(B) * _uniform(rng, 0.5, 2.0)  # DC gain 0.5-2
    rc, angc = _uniform(rng, 0.3, 0.8), _uniform(rng, 0.3, 2.0)
    C = np.real(np.poly([_uniform(rng, 0.4, 0.8), rc * np.exp(1j * angc), rc * np.exp(-1j * angc)]))
    D = np.real(np.poly([_uniform(rng, 0.965, 0.985), _uniform(rng, 0.3, 0.9), _uniform(rng, 0.3, 0.9)]))
    one = np.array([1.0])
    controller, amp, band, lam = _experiment(rng, one, B, C, D, F, (1.0, 20.0), noise_std)
    truth = Truth(one, B, C, D, F, lam**2, Ts)
    return PlantDraw(truth=truth, structure="bj", orders=dict(na=0, nb=3, nc=3, nd=3, nf=7, nk=1),
                     controller=controller, r_amplitude=amp, r_band=band, seed=int(seed),
                     description=dict(F_roots=np.roots(F).tolist(), D_roots=np.roots(D).tolist()))
