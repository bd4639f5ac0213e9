r"""Uncertainty weights from the identified models (in the spirit of MATLAB's ``rsample`` + ``ucover``).

For a nominal model ``G0`` the plant set is

.. math::  G = G_0 (1 + W \Delta) \quad\text{(multiplicative)}, \qquad G = G_0 + W \Delta \quad\text{(additive)},
           \qquad |\Delta(j\omega)| \le 1 .

1. Model spread (the *variance* part): ``n_samples`` parameter vectors drawn from the asymptotic
   Gaussian of the PEM estimate (its covariance), and, when given, models fitted on separate logs
   or segments.  Relative errors ``|G_i - G0| / |G0|`` (additive: ``|G_i - G0|``) on a log-spaced
   grid of frequencies up to Nyquist, evaluated on the unit circle ``z = e^{j w Ts}``; per
   frequency the ``confidence`` quantile over the sampled models and the maximum over the
   separately fitted ones (these are few: each counts).
2. Model error (the *structural* part, when the estimation data are given): the parameter spread
   only says how well the chosen structure is pinned down, not whether it is right.  A model
   error model (Ljung) is fitted from the input(s) to the residuals of ``G0``, and its
   frequency response with its confidence region bounds the structural error
   ``|G_true - G0|`` (see :func:`model_error_model`).
3. Envelope: variance part + structural part (the plant error is a structural bias plus the
   estimate's own spread; the triangle inequality adds the two bounds).  Both parts are kept
   (``variance_envelope``, ``structure_envelope``) and reported.
4. Weight: a stable, minimum-phase ``W`` of order 1-3 that covers the envelope at every grid
   point, fitted by a short sequence of small linear programs in the coefficients of ``|W|^2``
   (see :func:`fit_weight`; tens of milliseconds, where the former finite-difference
   least-squares fit of the corner frequencies took up to seconds).
   ``domain="discrete"`` gives ``W(z)`` by the bilinear transform of a weight fitted on the
   prewarped frequencies, so the cover holds on the unit circle exactly as in continuous time.
   The report says how tight the cover is (median and max of ``|W| / envelope``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy import linalg, optimize, signal, stats

from .errors import DataError, InputError, check_choice
from .estimate.filters import lfilter
from .estimate.threads import single_blas_thread
from .models.frequency import poly_response, poly_values, tf_response, unit_delay
from .models.polynomial import PolynomialModel
from .models.process import first_order_zoh

__all__ = ["UncertaintyWeight", "EnvelopeParts", "ModelErrorModel", "weight_grid", "sampled_responses", "envelope",
           "model_error_model", "structural_envelope", "fit_weight", "uncertainty"]

KINDS = ("multiplicative", "additive")
DOMAINS = ("continuous", "discrete")
CRITERIA = ("bic", "aic")


def weight_grid(Ts, *, n=200, w_min=None):
    """The grid of the uncertainty weights: ``n`` log-spaced frequencies (rad/s) from ``w_min``
    (default 1e-4 Nyquist) up to 0.999 Nyquist, on which the envelope is computed and covered."""
    nyq = np.pi / Ts
    return np.geomspace(w_min or nyq * 1e-4, 0.999 * nyq, n)


def _poly_response(spec, theta, omega, Ts):
    """``B / (A F)`` on the unit circle of the polynomial model with parameters ``theta``."""
    A, B, _, _, F = spec.unpack(theta)
    return PolynomialModel(A=A, B=B, F=F, Ts=Ts).freqresp(omega).response


def _process_response(K, T, delay, Ts, omega):
    """The ZOH model of ``K e^{-delay p} / (T p + 1)`` on the unit circle."""
    return poly_response(*first_order_zoh(K, T, delay, Ts), omega, Ts)


def nominal_response(result, omega, *, input=0):
    """``G0(e^{j w Ts})`` of a PEMResult or ProcessResult (input ``input`` of a process model)."""
    m = result.model
    if isinstance(result.model, PolynomialModel):
        return m.freqresp(omega).response
    return m.freqresp(omega, input=input, domain="discrete").response


def _gaussian_draws(rng, mean, cov, n):
    """``n`` draws of N(mean, cov) through the symmetric eigendecomposition of ``cov``.

    A covariance that rounding has left slightly indefinite (a direction with no information,
    a parameter at a bound) has its negative eigenvalues taken as zero, silently and exactly as
    ``method="svd"`` would sample it, but without numpy's warning.
    """
    cov = 0.5 * (np.asarray(cov, float) + np.asarray(cov, float).T)
    w, V = np.linalg.eigh(cov)
    return mean + (rng.standard_normal((n, len(w))) * np.sqrt(np.clip(w, 0.0, None))) @ V.T


def sampled_responses(result, omega, *, n_samples=200, seed=0, input=0):
    """Frequency responses of models drawn from the estimate's asymptotic Gaussian.

    Parameters
    ----------
    result : PEMResult or ProcessResult
    omega : ndarray
        Frequencies, rad/s.
    n_samples : int
    seed : int
    input : int
        Input of a multi-input process model.

    Returns
    -------
    ndarray, shape (n_samples, len(omega)), complex
    """
    m = result.model
    if m.cov is None:
        raise InputError("sampling needs the parameter covariance; the model has none")
    rng = np.random.default_rng(seed)
    if isinstance(result.model, PolynomialModel):
        theta = m.parameters
        draws = _gaussian_draws(rng, theta, m.cov, n_samples)
        return np.array([_poly_response(result.spec, th, omega, m.Ts) for th in draws])
    mean = np.array([m.K[input], m.T[input]])
    cov = m.cov[2 * input : 2 * input + 2, 2 * input : 2 * input + 2]
    out = []
    while len(out) < n_samples:
        K, T = _gaussian_draws(rng, mean, cov, 1)[0]
        if T > 0:  # a time constant is positive: draws beyond are rejected
            out.append(_process_response(K, T, m.delay[input], m.Ts, omega))
    return np.array(out)


def envelope(G0, sampled, refits=(), *, confidence=0.95, kind="multiplicative"):
    """Per-frequency bound on the model error.

    Returns
    -------
    env : ndarray
        ``max(quantile_confidence(|G_i - G0| / |G0|), max_refits(...))`` (additive: without ``/|G0|``).
    errors : ndarray (n_models, n_freq)
        The individual errors, sampled first, then refits.
    """
    check_choice("kind", kind, KINDS)
    if not 0 < confidence < 1:
        raise InputError(f"confidence must be in (0, 1), got {confidence}")
    den = np.abs(G0) if kind == "multiplicative" else 1.0
    errs = np.abs(np.asarray(sampled) - G0) / den
    env = np.quantile(errs, confidence, axis=0)
    if len(refits):
        rerr = np.abs(np.asarray(refits) - G0) / den
        env = np.maximum(env, rerr.max(axis=0))
        errs = np.vstack((errs, rerr))
    return env, errs


# --------------------------------------------------------------------------------------------
# model error model
# --------------------------------------------------------------------------------------------

_NA_GRID = (0, 1, 2, 4, 8, 16, 32, 64)
_FIR_GRID = (1, 2, 4, 8, 16, 32, 64)
_REP_GRID = (1, 2, 3)


def _basis_poles(result, input, clip):
    """Poles of the model error model's basis for input ``input``, one per conjugate pair.

    The error ``G_eps = H0^-1 (G - G0)`` has the poles of ``G`` (near those of ``G0``) and the
    zeros of ``H0`` (the roots of ``C``): a PolynomialModel gives the roots of ``A F`` and ``C``,
    a ProcessModel ``exp(-Ts/T_i)``.  Unstable roots are reflected into the unit circle, moduli
    are clipped to ``clip``, roots near 0 are dropped (the FIR lags hold them).
    """
    m = result.model
    if isinstance(result.model, PolynomialModel):
        polys = [np.convolve(m.A, m.F), np.asarray(m.C)]
        roots = np.concatenate([np.roots(p) for p in polys if len(np.trim_zeros(p, "b")) > 1] or [np.zeros(0)])
    else:
        roots = np.array([np.exp(-m.Ts / m.T[input])])
    roots = np.asarray(roots, complex)
    out = roots[np.abs(roots) > 1]
    roots[np.abs(roots) > 1] = 1.0 / np.conj(out)
    r = np.abs(roots)
    roots = np.where(r > clip, roots / np.maximum(r, 1e-300) * clip, roots)
    roots = roots[np.abs(roots) > 1e-3]
    roots = roots[roots.imag >= -1e-9 * np.maximum(np.abs(roots), 1.0)]  # one of each pair
    return tuple(complex(p.real, 0.0) if abs(p.imag) < 1e-9 else complex(p) for p in roots)


def _n_functions(poles):
    return sum(1 if p.imag == 0 else 2 for p in poles)


def _tm_signals(u, poles, n_rep):
    """Takenaka-Malmquist regressors of one input: ``n_rep`` passes of the chain over ``poles``
    (real pole ``xi``: ``sqrt(1-xi^2) q^-1/(1-xi q^-1)``; conjugate pair: ``q^-1/D``, ``q^-2/D``;
    each section followed by its all-pass)."""
    cols = []
    x = u
    for _ in range(n_rep):
        for p in poles:
            if p.imag == 0:
                a = p.real
                cols.append(np.sqrt(1 - a * a) * lfilter([0.0, 1.0], [1.0, -a], x))
                x = lfilter([-a, 1.0], [1.0, -a], x)
            else:
                den = np.real(np.poly([p, np.conj(p)]))
                cols.append(lfilter([0.0, 1.0], den, x))
                cols.append(lfilter([0.0, 0.0, 1.0], den, x))
                x = lfilter(den[::-1], den, x)
    return cols


def _tm_response(z1, poles, n_rep):
    """Frequency responses (n_freq, n_functions) of :func:`_tm_signals`' filters, ``z1 = e^{-jwTs}``."""
    out = []
    x = np.ones_like(z1)
    for _ in range(n_rep):
        for p in poles:
            if p.imag == 0:
                a = p.real
                out.append(np.sqrt(1 - a * a) * z1 / (1 - a * z1) * x)
                x = x * (z1 - a) / (1 - a * z1)
            else:
                d = np.real(np.poly([p, np.conj(p)]))
                D = d[0] + d[1] * z1 + d[2] * z1**2
                out.append(z1 / D * x)
                out.append(z1**2 / D * x)
                x = x * (d[2] + d[1] * z1 + d[0] * z1**2) / D
    return np.column_stack(out) if out else np.zeros((len(z1), 0), complex)


def _residual_segments(result, data):
    """One-step prediction errors of the nominal model on every experiment, with the inputs."""
    m = result.model
    poly = isinstance(result.model, PolynomialModel)
    if data.ny != 1:
        raise DataError(f"a model error model needs one output; the data have {data.ny}")
    nu = 1 if poly else m.nu
    if data.nu != nu:
        raise DataError(f"the model has {nu} input(s) but the data have {data.nu}")
    if poly:
        for name, p in (("C", m.C), ("F", m.F)):
            if len(p) > 1 and np.any(np.abs(np.roots(p)) >= 1):
                raise InputError(f"the predictor is unstable ({name} has roots on or outside the unit circle): "
                                 "its residuals cannot be modelled")
    segs = []
    for y, U in zip(data.outputs, data.inputs):
        e = m.prediction_error(y[:, 0], U[:, 0]) if poly else m.prediction_error(y[:, 0], U)
        if not np.all(np.isfinite(e)):
            raise InputError("the residuals of the nominal model are not finite")
        segs.append((e, U))
    return segs


@dataclass(frozen=True, eq=False)
class ModelErrorModel:
    r"""A model of the nominal model's structural error, fitted to its residuals.

    .. math::  \hat A(q)\,\varepsilon(t) = \sum_i \sum_k c_{ik} L_{ik}(q)\, \hat A(q) u_i(t) + v(t),
               \qquad G_\varepsilon = \sum_k c_{ik} L_{ik}, \qquad G - G_0 \approx H_0 G_\varepsilon

    (``eps = H0^-1 (y - G0 u)`` are the one-step prediction errors, ``H0 = C/(A D)`` the nominal
    noise model, 1 for a process model; ``1/A_hat`` the residuals' noise model; ``u`` filtered
    by ``input_factor`` when the nominal fit held a factor of ``B`` fixed).

    Attributes
    ----------
    Ts : float
        Sampling interval, seconds.
    na : int
        Order of the residuals' noise model ``A_hat`` (AR lags).
    ar : tuple of float
        ``a_1 .. a_na`` of ``A_hat = 1 + a_1 q^-1 + ..``.
    n_fir, n_rep : int
        FIR lags of each input and passes over the basis poles of ``G_eps``.
    poles : tuple of tuple of complex
        Basis poles per input (one per conjugate pair).
    theta, cov : ndarray
        Coefficients ``c`` and their covariance: the basis functions of input 1, of input 2, ..,
        then the FIR lags (lag 1 of every input, lag 2, ..).
    cov_factor : ndarray or None
        ``S`` with ``cov = S S'`` (from the triangular factor), used for the response's covariance.
    noise_variance : float
        Variance of the equation error ``v``.
    n_samples : int
        Rows of the regression (after each experiment's transient is dropped).
    criterion : {"bic", "aic"}
    criterion_value : float
    n_candidates : int
        Order combinations compared (both stages).
    H0 : (tuple, tuple)
        Nominal noise model ``(numerator, denominator)`` in powers of ``q^-1``.
    input_factor : tuple
        A factor of ``B`` the nominal fit held fixed (powers of ``q^-1``; ``(1.0,)``: none): the
        basis acts on the input filtered by it, so ``G_err`` keeps the known zeros.
    """

    Ts: float
    na: int
    ar: tuple
    n_fir: int
    n_rep: int
    poles: tuple
    theta: np.ndarray
    cov: np.ndarray
    noise_variance: float
    n_samples: int
    criterion: str
    criterion_value: float
    n_candidates: int
    H0: tuple = ((1.0,), (1.0,))
    input_factor: tuple = (1.0,)
    cov_factor: np.ndarray | None = None

    @property
    def n_parameters(self):
        return len(self.theta)

    def response(self, omega, *, input=0):
        r"""``G_err = H0 G_eps`` on the unit circle, with the covariance of its real and imaginary parts.

        Parameters
        ----------
        omega : ndarray
            Frequencies, rad/s.
        input : int

        Returns
        -------
        G_err : ndarray, complex
        cov : ndarray (n_freq, 2, 2)
            Covariance of ``[Re G_err, Im G_err]`` (``G_eps`` is linear in ``c``; ``H0`` and
            ``A_hat`` are held fixed).
        """
        omega = np.atleast_1d(np.asarray(omega, float))
        z1 = unit_delay(omega, self.Ts)
        nu = len(self.poles)
        if not 0 <= input < nu:
            raise InputError(f"input must be in 0..{nu - 1}, got {input}")
        Phi = np.zeros((len(z1), self.n_parameters), complex)
        off = 0
        for i, poles in enumerate(self.poles):
            n_i = self.n_rep * _n_functions(poles)
            if i == input:
                Phi[:, off : off + n_i] = _tm_response(z1, poles, self.n_rep)
            off += n_i
        Phi[:, off + input + nu * np.arange(self.n_fir)] = z1[:, None] ** np.arange(1, self.n_fir + 1)
        num, den = (np.asarray(p, float) for p in self.H0)
        fac = np.asarray(self.input_factor, float)
        Phi *= (poly_values(num, omega, self.Ts) * poly_values(fac, omega, self.Ts)
                / poly_values(den, omega, self.Ts))[:, None]
        Gr = np.stack((Phi.real, Phi.imag), axis=1)
        if self.cov_factor is not None:  # cov = S S': sums of squares, no cancellation when ill-conditioned
            GS = Gr @ self.cov_factor
            cov = GS @ np.swapaxes(GS, 1, 2)
        else:
            cov = np.einsum("fip,pq,fjq->fij", Gr, self.cov, Gr)
        return Phi @ self.theta, cov

    def bound(self, omega, *, confidence=0.95, input=0):
        r"""``|G_err| + sqrt(chi2_2(confidence) * lambda_max)`` (absolute units of ``G``).

        The largest ``|G|`` over the ``confidence`` ellipse of ``[Re, Im]`` (``lambda_max`` its
        largest eigenvalue): the true error lies below it with probability >= ``confidence``
        per frequency (asymptotically).

        Returns
        -------
        bound, estimate : ndarray
            The bound and ``|G_err|``.
        """
        if not 0 < confidence < 1:
            raise InputError(f"confidence must be in (0, 1), got {confidence}")
        G, cov = self.response(omega, input=input)
        lam = np.maximum(np.linalg.eigvalsh(cov)[:, -1], 0.0)
        k = np.sqrt(stats.chi2.ppf(confidence, 2))
        return np.abs(G) + k * np.sqrt(lam), np.abs(G)

    def to_dict(self):
        return {"method": "model error model A(q) eps = sum_k c_k L_k(q) A(q) u + v (A, c jointly by "
                          "least squares; orders from an ARX fit A eps = B u + v)",
                "na": self.na, "n_fir": self.n_fir, "basis_passes": self.n_rep,
                "basis_poles": [len(p) for p in self.poles], "parameters": self.n_parameters,
                "samples": self.n_samples, "criterion": self.criterion,
                "criterion_value": self.criterion_value, "candidates": self.n_candidates,
                "noise_variance": self.noise_variance, "input_factor": list(self.input_factor)}


def model_error_model(result, data, *, criterion="bic", na=_NA_GRID, n_fir=_FIR_GRID, n_rep=_REP_GRID,
                      pole_clip=0.99, settle=1e-3):
    r"""Fit a model of the structural error to the nominal model's residuals (model error modelling).

    The residuals are the nominal model's one-step prediction errors
    ``eps = H0^-1 (y - G0 u)`` (``H0`` its noise model; for a process model ``eps = y - G0 u``).
    If the structure were right they would be (nearly) white and uncorrelated with past inputs;
    what of ``eps`` the inputs explain is the model error ``G_eps = H0^-1 (G - G0)``, and
    ``G_err = H0 G_eps`` estimates ``G - G0``.  ``G_eps`` is linear in its coefficients,

    .. math::  G_\varepsilon(q) = \sum_i \sum_k c_{ik} L_{ik}(q),

    on a basis of ``n_rep`` passes of Takenaka-Malmquist (orthonormal) functions over the
    *nominal* model's poles (and the roots of its ``C``) and ``n_fir`` FIR lags per input.  The
    structural error of a model that is roughly right has its slow dynamics near those poles,
    so a few basis functions capture it, also at low frequencies, where a plain FIR or ARX model
    of 30-60 lags misses the tail of a slow impulse response (in a test, a 60-lag ARX model put
    the static error of a first-order fit of a second-order plant 14 % low, three standard
    errors).  At least one pass over the nominal poles is always kept, so an error in the
    nominal modes themselves is never dropped by the order selection.  A factor of ``B`` that
    the nominal fit held fixed (``b_factor``, e.g. the tilt's zero at ``z = 1``) is kept: the
    basis acts on the input filtered by it, so the relative error stays finite at that zero.

    Closed-loop data: the input is correlated with the noise through the feedback, so a plain
    FIR (output-error) fit from ``u`` to ``eps`` is biased unless ``eps`` is white.  It is white
    only for a model whose noise model is right (then the criterion selects ``na = 0``); the
    residuals of a process model (output error) or of a misfit are coloured.  The remedy is the
    direct prediction-error method's: a noise model flexible enough to whiten what is left,
    here an AR model ``1/A_hat``, estimated jointly with ``G_eps``; then ``G_eps`` is consistent
    in closed loop as in open loop (Ljung, *System Identification*, 2nd ed., sect. 13.4; Ljung &
    Wahlberg 1992 for high-order ARX), and the covariance is the joint one (in closed loop the
    errors of the noise model and of ``G_eps`` are correlated, so holding ``A_hat`` fixed would
    understate it).  Three least-squares stages:

    1. ``A(q) eps = B(q) u + v`` (ARX form, ``B`` on the same basis) on the grid of
       ``(na, n_fir, n_rep)``: the orders by ``criterion`` and ``A_hat``;
    2. ``A_hat eps = G_eps (A_hat u) + v``: the orders of ``G_eps`` by ``criterion`` again (the
       prefilter keeps ``G_eps`` out of a ratio ``B/A``, whose linearised variance explodes where a
       drifting residual puts a root of ``A`` near ``z = 1``);
    3. alternating least squares for ``A_hat`` and ``c`` (the joint minimum of ``sum v^2``), and
       the covariance ``lambda (J'J)^-1`` of ``c`` from the joint Jacobian ``J``.

    The orders are chosen by BIC by default: it does not add parameters for noise, so a
    correctly structured model gets a small error model.  The grid shrinks until the largest
    candidate has at most a tenth as many parameters as samples; every experiment has its own
    constant (intercept).

    What it measures: the nominal estimate makes its residuals orthogonal to its own gradient
    directions, so the error model sees the *bias* ``G_true - G*`` (``G*`` the structure's best
    approximation), not the estimate's own spread ``G* - G0`` in those directions; the weight
    therefore adds this bound to the variance part instead of taking the larger of the two.

    Parameters
    ----------
    result : PEMResult or ProcessResult
        The nominal model.
    data : IOData
        The estimation data (detrended as for the fit), one output, the model's inputs.
    criterion : {"bic", "aic"}
    na, n_fir, n_rep : sequence of int
        Candidate orders (AR lags of the residual's noise model, FIR lags per input, passes
        over the basis poles).
    pole_clip : float
        Largest modulus of a basis pole (integrators and unstable roots are moved inside).
    settle : float
        Each experiment's first samples, until the slowest basis pole has decayed to ``settle``
        (at most a quarter of the experiment), only serve as past values.

    Returns
    -------
    ModelErrorModel

    Raises
    ------
    DataError
        The data do not match the model or are too short.
    InputError
        The nominal model's predictor is unstable (its residuals diverge).
    OptionError
        Unknown criterion.
    """
    check_choice("criterion", criterion, CRITERIA)
    na, n_fir, n_rep = (sorted({int(v) for v in g}) for g in (na, n_fir, n_rep))
    if min(na) < 0 or min(n_fir) < 0 or min(n_rep) < 0 or max(n_fir) + max(n_rep) == 0:
        raise InputError("model error model orders must be >= 0 with some input terms")
    segs = _residual_segments(result, data)
    factor = tuple(float(v) for v in getattr(result, "b_factor", (1.0,)))
    if len(factor) > 1:  # a factor of B held fixed (the tilt's zero at z = 1): the error keeps it too
        segs = [(e, signal.lfilter(factor, [1.0], U, axis=0)) for e, U in segs]
    nu = segs[0][1].shape[1]
    poles = tuple(_basis_poles(result, i, pole_clip) for i in range(nu))
    n_tm = [_n_functions(p) for p in poles]
    n_total = sum(len(e) for e, _ in segs)
    while max(na) + max(n_rep) * sum(n_tm) + nu * max(n_fir) > n_total / 10:  # what the data support
        if len(na) > 1 and max(na) >= max(n_fir):
            na = na[:-1]
        elif len(n_fir) > 1:
            n_fir = n_fir[:-1]
        elif len(n_rep) > 1:
            n_rep = n_rep[:-1]
        elif len(na) > 1:
            na = na[:-1]
        else:
            raise DataError(f"the data are too short for a model error model ({n_total} samples)")
    rho = max([abs(p) for ps in poles for p in ps] + [0.5])
    settle_n = int(np.ceil(np.log(settle) / np.log(rho)))
    start = max(max(na) + max(n_fir), 1)  # rows before: past values of every candidate and of the prefilter

    def skip(n_seg):
        return max(min(settle_n, n_seg // 4), start)

    with single_blas_thread(n_total):  # tall thin matrices: one BLAS thread is faster (see estimate.threads)
        return replace(_fit_model_error(result, segs, poles, n_tm, nu, na, n_fir, n_rep, skip, criterion),
                       input_factor=factor)


def _fit_model_error(result, segs, poles, n_tm, nu, na, n_fir, n_rep, skip, criterion, sweeps=3):
    """The least-squares stages of :func:`model_error_model`."""
    m = result.model
    # 1. orders and noise model: A(q) eps = B(q) u + v over the whole grid
    R, N, n_exp = _triangular_factor(segs, poles, max(na), max(n_rep), max(n_fir), skip)
    if N < 10 * (min(na) + min(n_rep) * sum(n_tm) + nu * min(n_fir)):
        raise DataError(f"the data are too short for a model error model ({N} usable samples)")
    best = _select(R, N, na, n_rep, n_fir, max(na), n_tm, nu, criterion)
    if best is None:
        raise DataError("no model error model could be fitted (regressors are collinear)")
    a = best["orders"][0]
    ar = best["theta"][:a]
    # 2. the error itself: A_hat eps = G_eps (A_hat u) + v, G_eps = sum c_k L_k linear in c (never
    # divided by a near-unit-root A, as B/A would be for a drifting residual); its orders by the
    # criterion again
    def prefiltered(ar):
        A = np.r_[1.0, ar]
        return [(lfilter(A, [1.0], e), signal.lfilter(A, [1.0], U, axis=0)) for e, U in segs]

    R, N, n_exp = _triangular_factor(prefiltered(ar), poles, 0, max(n_rep), max(n_fir), skip)
    fit = _select(R, N, (0,), n_rep, n_fir, 0, n_tm, nu, criterion)
    if fit is None:
        raise DataError("no model error model could be fitted (regressors are collinear)")
    _, f, r = fit["orders"]
    # 3. joint least squares of (A, c) by alternating the two linear problems, and the covariance
    # of c from the joint Jacobian (in closed loop the noise model's error and c's are correlated)
    # the experiments long enough to give a row (index, first row): the same ones, raw and prefiltered
    rows = [(i, skip(len(e))) for i, (e, _) in enumerate(segs) if len(e) - skip(len(e)) >= 1]
    raw = [_design(*segs[i], poles, 0, r, f, st) for i, st in rows]
    raw = [X - X.mean(axis=0) for X in raw]
    p = raw[0].shape[1] - 1
    for sweep in range(sweeps if a else 1):
        pre = prefiltered(ar)
        Xf = [_design(*pre[i], poles, 0, r, f, st) for i, st in rows]
        Rf, N, n_exp = _qr_rows(Xf, p + 1)
        c = linalg.solve_triangular(Rf[:p, :p], Rf[:p, p])
        rss = float(Rf[p, p] ** 2)
        if not a or sweep == sweeps - 1:
            break
        res = [X[:, -1] - X[:, :-1] @ c for X in raw]  # eps - G_eps u
        Ra, _, _ = _qr_rows([np.column_stack([-x[a - k : len(x) - k] for k in range(1, a + 1)] + [x[a:]])
                             for x in res if len(x) > a], a + 1)
        ar = linalg.solve_triangular(Ra[:a, :a], Ra[:a, a])
    lam = rss / max(N - p - a - n_exp, 1)
    if a:
        res = [X[:, -1] - X[:, :-1] @ c for X in raw]
        J = [np.column_stack([x[a - k : len(x) - k] for k in range(1, a + 1)] + [Xi[a:, :-1]])
             for x, Xi in zip(res, Xf) if len(x) > a]
        Rj, _, _ = _qr_rows(J, a + p)
        R22 = Rj[a:, a:]  # (J'J)^-1's block of c is (R22' R22)^-1
    else:
        R22 = Rf[:p, :p]
    Rinv = linalg.solve_triangular(R22, np.eye(p))
    if isinstance(result.model, PolynomialModel):
        H0 = (tuple(np.asarray(m.C, float)), tuple(np.convolve(m.A, m.D)))
    else:
        H0 = ((1.0,), (1.0,))
    S = np.sqrt(lam) * Rinv
    return ModelErrorModel(Ts=m.Ts, na=a, ar=tuple(float(v) for v in ar), n_fir=f, n_rep=r,
                           poles=poles, theta=c, cov=S @ S.T, cov_factor=S, noise_variance=float(lam),
                           n_samples=N, criterion=criterion, criterion_value=float(fit["criterion"]),
                           n_candidates=best["candidates"] + fit["candidates"], H0=H0)


def _design(e, U, poles, na_max, rep_max, fir_max, st):
    """Rows ``st ..`` of ``[X | eps]`` of one experiment.

    Columns of ``X``: ``-eps(t-1) .. -eps(t-na_max)`` | Takenaka-Malmquist functions of input 0
    (``rep_max`` passes), of input 1, .. | FIR lags ``1 .. fir_max``, lag by lag over the inputs.
    """
    nu = U.shape[1]
    n_seg = len(e)
    n_tm = sum(_n_functions(p) for p in poles)
    fir_off = na_max + rep_max * n_tm
    X = np.empty((n_seg - st, fir_off + nu * fir_max + 1))
    for k in range(1, na_max + 1):
        X[:, k - 1] = -e[st - k : n_seg - k]
    j = na_max
    for i in range(nu):
        for col in _tm_signals(U[:, i], poles[i], rep_max):
            X[:, j] = col[st:]
            j += 1
    for k in range(1, fir_max + 1):
        X[:, fir_off + (k - 1) * nu : fir_off + k * nu] = U[st - k : n_seg - k]
    X[:, -1] = e[st:]
    return X


def _qr_rows(blocks, n_cols):
    """``R`` (``n_cols`` square) of the stacked blocks, each with its column means removed (an
    intercept per experiment, by Frisch-Waugh-Lovell); Householder QR over 8192 rows at a time,
    so ``R'R`` is the Gram matrix without squaring the condition number."""
    R, N, n_exp = np.zeros((0, n_cols)), 0, 0
    for X in blocks:
        X = X - X.mean(axis=0)
        for lo in range(0, len(X), 8192):
            R = np.linalg.qr(np.vstack((R, X[lo : lo + 8192])), mode="r")[:n_cols]
        N += len(X)
        n_exp += 1
    return np.vstack((R, np.zeros((n_cols - len(R), n_cols)))), N, n_exp


def _triangular_factor(segs, poles, na_max, rep_max, fir_max, skip):
    """``R`` of ``[X | eps]`` (see :func:`_design`) over the experiments, each from ``skip(n)`` on."""
    nu = segs[0][1].shape[1]
    n_cols = na_max + rep_max * sum(_n_functions(p) for p in poles) + nu * fir_max + 1
    blocks = (_design(e, U, poles, na_max, rep_max, fir_max, skip(len(e))) for e, U in segs
              if len(e) - skip(len(e)) >= 1)
    return _qr_rows(blocks, n_cols)


def _select(R, N, na, n_rep, n_fir, na_max, n_tm, nu, criterion):
    """The candidate ``(na, n_fir, n_rep)`` of the smallest criterion, by one small QR per
    ``(na, n_rep)`` (the FIR lags come last, so every ``n_fir`` is a leading block).

    Returns a dict with ``orders``, ``theta`` (unscaled), ``unit_cov`` (``(X'X)^-1``), ``rss``,
    ``criterion``, ``candidates``; None if no candidate could be fitted.
    """
    rep_max, fir_max = max(n_rep), max(n_fir)
    R = R.copy()
    scale = np.linalg.norm(R[:, :-1], axis=0) / np.sqrt(max(N, 1))  # RMS of every regressor
    scale[scale == 0] = 1.0
    R[:, :-1] /= scale
    r_y = R[:, -1]
    yy = float(r_y @ r_y)
    tm_off = np.cumsum([na_max] + [rep_max * k for k in n_tm])
    fir_off = na_max + rep_max * sum(n_tm)
    penalty = np.log(N) if criterion == "bic" else 2.0
    floor = 1e-14 * yy if yy > 0 else np.finfo(float).tiny  # zero residuals: the smallest model wins
    best, n_cand = None, 0
    for a in na:
        for r in n_rep:
            ix = np.r_[np.arange(a), *[tm_off[i] + np.arange(r * n_tm[i]) for i in range(nu)],
                       fir_off + np.arange(nu * fir_max)].astype(int)
            Q, Rs = linalg.qr(R[:, ix], mode="full", check_finite=False)
            w = Q.T @ r_y
            rss = np.cumsum((w**2)[::-1])[::-1]  # rss[k]: residual of the first k columns (a tail sum)
            sine = np.abs(np.diag(Rs)) / np.sqrt(N)  # of each column's angle to the ones before it
            bad = np.flatnonzero(sine < 1e-7)  # numerically collinear (a fast pole inside the FIR span)
            good = int(bad[0]) if len(bad) else len(ix)
            for f in n_fir:
                p = len(ix) - nu * (fir_max - f)
                if p == 0 or p > good or p > N / 10:
                    continue
                c = N * np.log(max(rss[p], floor) / N) + p * penalty
                n_cand += 1
                if best is None or c < best[0]:
                    best = (c, (a, f, r), ix[:p], Rs[:p, :p], w[:p], rss[p])
    if best is None:
        return None
    c, orders, ix, Rs, w, rss = best
    Rinv = linalg.solve_triangular(Rs, np.eye(len(ix)))
    return {"orders": orders, "theta": (Rinv @ w) / scale[ix],
            "unit_cov": (Rinv @ Rinv.T) / np.outer(scale[ix], scale[ix]), "rss": float(rss),
            "criterion": float(c), "candidates": n_cand}


def structural_envelope(result, mem, omega, *, confidence=0.95, kind="multiplicative", input=0):
    """The structural part of the envelope: the model error model's bound relative to ``|G0|``.

    Parameters
    ----------
    result : PEMResult or ProcessResult
    mem : ModelErrorModel
    omega : ndarray
        Frequencies, rad/s.
    confidence : float
    kind : {"multiplicative", "additive"}
    input : int

    Returns
    -------
    bound, estimate : ndarray
        ``(|G_err| + k sigma) / |G0|`` and ``|G_err| / |G0|`` (additive: without ``/|G0|``).
    """
    check_choice("kind", kind, KINDS)
    bound, est = mem.bound(omega, confidence=confidence, input=input)
    if kind == "multiplicative":
        G0 = np.abs(nominal_response(result, omega, input=input))
        bound, est = bound / G0, est / G0
    return bound, est


# --------------------------------------------------------------------------------------------
# weights
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EnvelopeParts:
    """How the envelope splits into the parameter spread (variance) and the structural part.

    Attributes
    ----------
    variance_median, structure_median : float
        Medians over the grid of the two parts.
    structure_share_median : float
        Median of ``structure / (variance + structure)``.
    structure_dominates : float
        Fraction of the grid where the structural part is the larger.
    """

    variance_median: float
    structure_median: float
    structure_share_median: float
    structure_dominates: float

    def to_dict(self):
        """The ``parts`` entry of uncertainty.json."""
        return asdict(self)


@dataclass(frozen=True)
class UncertaintyWeight:
    """A stable, minimum-phase weight covering a model's error envelope.

    Attributes
    ----------
    kind : {"multiplicative", "additive"}
    domain : {"continuous", "discrete"}
    order : int
    numerator, denominator : ndarray
        Coefficients in descending powers of s (continuous) or z (discrete).
    Ts : float
        Sampling interval, seconds (the discrete weight's dt).
    frequencies : ndarray
        Grid, rad/s.
    envelope : ndarray
        The covered bound on the grid (variance part + structural part).
    confidence : float
    tightness_median, tightness_max : float
        Median and maximum of ``|W| / envelope`` on the grid (>= 1 everywhere).
    n_sampled, n_refits : int
        Models behind the variance part.
    variance_envelope : ndarray or None
        The variance part: quantile of the sampled errors, maximum of the refits.
    structure_envelope : ndarray or None
        The structural part: the model error model's bound (None: not computed).
    model_error : ndarray or None
        The model error model's estimate ``|G_err| / |G0|`` (additive: ``|G_err|``).
    structure : dict or None
        The model error model (orders, samples, criterion; see :meth:`ModelErrorModel.to_dict`),
        or ``{"skipped": reason}``; None when no estimation data were given.
    errors : ndarray (n_models, n_freq) or None
        From :func:`uncertainty`: the individual relative (or additive) errors of the sampled
        models, then of the refits, behind the variance part (for plots; not in ``to_dict``).
    """

    kind: str
    domain: str
    order: int
    numerator: np.ndarray
    denominator: np.ndarray
    Ts: float
    frequencies: np.ndarray
    envelope: np.ndarray
    confidence: float
    tightness_median: float
    tightness_max: float
    n_sampled: int
    n_refits: int
    variance_envelope: np.ndarray | None = None
    structure_envelope: np.ndarray | None = None
    model_error: np.ndarray | None = None
    structure: dict | None = field(default=None)
    errors: np.ndarray | None = None

    def magnitude(self, omega):
        """|W| at ``omega`` (rad/s)."""
        return np.abs(tf_response(self.numerator, self.denominator, omega,
                                  self.Ts if self.domain == "discrete" else None))

    def to_control(self):
        """The weight as ``control.TransferFunction`` (dt = Ts when discrete)."""
        import control  # here, not at the top: python-control adds ~0.5 s to importing sysid.uncertainty

        if self.domain == "continuous":
            return control.tf(self.numerator, self.denominator)
        return control.tf(self.numerator, self.denominator, self.Ts)

    def poles(self):
        return np.roots(self.denominator)

    def zeros(self):
        return np.roots(self.numerator)

    def parts(self):
        """Which part of the envelope comes from the parameter spread and which from the structure.

        Returns
        -------
        EnvelopeParts or None
            None without a structural part.
        """
        if self.structure_envelope is None or self.variance_envelope is None:
            return None
        v, s = self.variance_envelope, self.structure_envelope
        tot = np.where(v + s > 0, v + s, 1.0)
        return EnvelopeParts(variance_median=float(np.median(v)), structure_median=float(np.median(s)),
                             structure_share_median=float(np.median(s / tot)),
                             structure_dominates=float(np.mean(s > v)))

    def summary(self):
        """One line for a reader: order, ``|W|`` at the grid's ends, tightness, and the envelope's parts."""
        var = "s" if self.domain == "continuous" else "z"
        k = self.magnitude(np.array([self.frequencies[0], self.frequencies[-1]]))
        text = (f"{self.kind} W({var}) order {self.order}: |W| {k[0]:.3g} at {self.frequencies[0]:.3g} rad/s, "
                f"{k[1]:.3g} at {self.frequencies[-1]:.3g} rad/s; cover tightness median {self.tightness_median:.2f}, "
                f"max {self.tightness_max:.2f} ({self.n_sampled} sampled + {self.n_refits} refitted models, "
                f"confidence {self.confidence:g})")
        p = self.parts()
        if p is not None:
            s = self.structure
            text += (f"; envelope = variance (median {p.variance_median:.3g}) + structure (median "
                     f"{p.structure_median:.3g}, larger at {100 * p.structure_dominates:.0f} % of the grid; "
                     f"model error model na={s['na']}, fir={s['n_fir']}, passes={s['basis_passes']}, "
                     f"{s['parameters']} parameters, N={s['samples']})")
        elif self.structure is not None and "skipped" in self.structure:
            text += f"; variance only (structure not assessed: {self.structure['skipped']})"
        else:
            text += "; variance only"
        return text

    def to_dict(self):
        def lst(a):
            return None if a is None else np.asarray(a, float).tolist()

        parts = self.parts()
        return {
            "kind": self.kind, "domain": self.domain, "order": self.order,
            "numerator": self.numerator.tolist(), "denominator": self.denominator.tolist(),
            "Ts": self.Ts if self.domain == "discrete" else None,
            "frequencies": self.frequencies.tolist(), "envelope": self.envelope.tolist(),
            "confidence": self.confidence,
            "tightness": {"median": self.tightness_median, "max": self.tightness_max},
            "models": {"sampled": self.n_sampled, "refits": self.n_refits},
            "envelope_variance": lst(self.variance_envelope),
            "envelope_structure": lst(self.structure_envelope),
            "model_error": lst(self.model_error),
            "structure": self.structure,
            "parts": None if parts is None else parts.to_dict(),
        }


_ETA = 1e-4  # corner bounds: |W|'s polynomials keep this share of their value at the grid's ends


def _lp(c, A_ub, A_eq, M, bounds):
    """``min c'v, A_ub v <= 0, A_eq v = M`` by HiGHS with unit-scaled columns; None if it fails."""
    cs = np.abs(np.vstack((A_ub, A_eq))).max(axis=0)
    cs[cs == 0] = 1.0
    A_ub = A_ub / cs
    rs = np.abs(A_ub).max(axis=1)  # the right-hand sides are 0: rows scale freely
    A_ub = A_ub / np.where(rs > 0, rs, 1.0)[:, None]
    lp = optimize.linprog(c / cs, A_ub=A_ub, b_ub=np.zeros(len(A_ub)), A_eq=A_eq / cs, b_eq=[M],
                          bounds=bounds, method="highs")
    return None if lp.status != 0 else lp.x / cs


def _fit_magnitude_squared(nu, env, order, *, max_iter=30, tol_minimax=0.2, tol=2e-3, fw_iter=6):
    r"""Nonnegative polynomials ``N, D`` of degree ``order`` in ``x = (nu/nu_s)^2`` with
    ``N(x_i) >= env_i^2 D(x_i)``: the minimax cover, then a smaller mean log-ratio.

    1. ``min_v max_i r_i``, ``r_i = N_i / (env_i^2 D_i)`` (a generalized fractional program,
       quasi-convex: solved globally by the Crouzeix-Ferland-Schaible iteration, one LP per
       step: ``min max_i (r_i / lambda_k - 1) D_i / D_k(x_i)`` at ``lambda_k = max r(v_k)``;
       stopped when a step gains less than ``tol_minimax``).
    2. From there, Frank-Wolfe on ``mean(log r)`` (one LP of the linearisation and a line search per
       step; the segment between two covering points covers, so every iterate covers).
    ``sum_i D_i / D_k(x_i) = M`` fixes the common scale of ``N`` and ``D``.
    """
    n = order
    e2 = env**2
    nu_s = np.sqrt(nu.min() * nu.max())
    x = (nu / nu_s) ** 2
    P = x[:, None] ** np.arange(n + 1)
    M = len(x)
    zero = np.zeros(n + 1)
    Pe = P / e2[:, None]
    cover = np.hstack((-Pe, P))  # rows <= 0  <=>  N_i >= e_i^2 D_i

    def ratios(v):
        return (P @ v[: n + 1]) / (e2 * (P @ v[n + 1 :]))

    def mean_log(v):
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.log(ratios(v))
        return float(np.mean(r)) if np.all(np.isfinite(r)) else np.inf

    lo, hi = P[np.argmin(x)], P[np.argmax(x)]

    def normalised(v):
        # positive constant and leading terms (no pole or zero at 0 or infinity, N and D > 0
        # everywhere), then the common scale with mean(log D) = 0
        v = np.maximum(v, 0.0)
        for p in (v[: n + 1], v[n + 1 :]):
            p[0] = max(p[0], _ETA * (lo @ p))
            p[n] = max(p[n], _ETA * (hi @ p) / hi[n])
        return v / np.exp(np.mean(np.log(P @ v[n + 1 :])))

    # start: the constant weight at the envelope's peak (feasible), written as N = c D with D's
    # roots spread over the grid, so that the first LP weighs every grid point alike
    d = np.real(np.poly(-np.geomspace(x.min(), x.max(), n + 2)[1:-1]))[::-1]
    v = normalised(np.r_[e2.max() * d, d])
    lam = float(ratios(v).max())
    for _ in range(max_iter):  # 1. minimax
        D = P @ v[n + 1 :]
        # (r_i / lambda - 1) D_i / D_k(x_i) <= tau
        A_ub = np.vstack((np.hstack((np.hstack((Pe / lam, -P)) / D[:, None], -np.ones((M, 1)))),
                          np.hstack((cover / D[:, None], np.zeros((M, 1))))))
        A_eq = np.r_[zero, (P / D[:, None]).sum(axis=0), 0.0][None, :]
        c = np.r_[zero, zero, 1.0]
        sol = _lp(c, A_ub, A_eq, M, [(0, None)] * (2 * n + 2) + [(None, None)])
        if sol is None:
            break
        w = normalised(sol[:-1])
        lam_w = float(ratios(w).max())
        if not lam_w < lam:
            break
        done = sol[-1] > -tol_minimax
        v, lam = w, lam_w
        if done:
            break
    F = mean_log(v)
    for _ in range(fw_iter):  # 2. Frank-Wolfe on the mean log-ratio
        N, D = P @ v[: n + 1], P @ v[n + 1 :]
        c = np.r_[(P / N[:, None]).sum(axis=0), zero]
        A_eq = np.r_[zero, (P / D[:, None]).sum(axis=0)][None, :]
        s = _lp(c, cover / D[:, None], A_eq, M, (0, None))
        if s is None or (M - c @ s) / M < tol:  # the linearised objective cannot drop further
            break
        step = normalised(s) - v
        t = optimize.minimize_scalar(lambda t: mean_log(v + t * step), bounds=(0.0, 1.0), method="bounded",
                                     options={"xatol": 1e-4}).x
        Ft = mean_log(v + t * step)
        if not Ft < F - 1e-6:
            break
        v, F = normalised(v + t * step), Ft
    return v[: n + 1].copy(), v[n + 1 :].copy(), nu_s


def _spectral_factor(coef, nu_s):
    """Monic polynomial in s whose roots are the left-half-plane roots of ``sum_k coef_k (-s^2/nu_s^2)^k``."""
    xr = np.roots(coef[::-1])
    s = np.sqrt(-xr.astype(complex))
    s = np.where(s.real > 0, -s, s)  # of each pair +-s the left-half-plane one
    return np.real(np.poly(s * nu_s))


def fit_weight(omega, env, *, order=2, domain="continuous", Ts=None, confidence=0.95, n_sampled=0, n_refits=0,
               kind="multiplicative"):
    r"""Fit a stable minimum-phase weight of ``order`` to ``env`` that covers every grid point.

    ``|W(j nu)|^2 = N(nu^2) / D(nu^2)`` with ``N``, ``D`` polynomials of degree ``order`` with
    nonnegative coefficients (so both are positive for every frequency).  The covering
    condition ``N(nu_i^2) >= env_i^2 D(nu_i^2)`` is linear in the coefficients.  Among the
    covering weights the fit first approaches the one of the smallest largest ratio
    ``|W| / env`` (a quasi-convex problem, solved from any start by a few linear programs of
    the Crouzeix-Ferland-Schaible iteration), then lowers the mean log-ratio
    ``mean(log(|W| / env))`` (a cover that is tight on a logarithmic scale) by Frank-Wolfe steps
    (one linear program and a line search each; every iterate covers).  The linear programs have
    ``2 order + 3`` unknowns (HiGHS, about a millisecond each).  ``W(s)`` is the spectral factor
    with the left-half-plane roots of ``N(-s^2)`` and ``D(-s^2)``: stable and minimum phase by
    construction.  Nonnegative coefficients hold every weight with real corners (the class the
    previous fit searched) and complex pairs with damping >= 1/sqrt(2), not resonant peaks (the
    middle coefficient of a lightly damped pair is negative).  The constant and leading coefficients keep at
    least 1e-4 of the polynomials' value at the grid's ends (corners within about 1/100 of the
    lowest and 100 times the highest frequency).  The weight is then scaled by the largest
    remaining ratio ``env / |W|`` (a rounding-level correction).  ``domain="discrete"`` fits on
    the prewarped frequencies ``(2/Ts) tan(w Ts/2)`` and maps by the bilinear transform, which
    keeps stability and minimum phase and makes ``|W(e^{jwTs})|`` the fitted magnitude exactly.

    Parameters
    ----------
    omega, env : ndarray
        Frequencies (rad/s, > 0) and the bound to cover (> 0; other points are ignored).
    order : {1, 2, 3}
    domain : {"continuous", "discrete"}
    Ts : float
        Sampling interval, seconds; needed for ``domain="discrete"``.
    confidence : float
        Recorded in the result.
    n_sampled, n_refits : int
        Recorded in the result.
    kind : {"multiplicative", "additive"}

    Returns
    -------
    UncertaintyWeight

    Raises
    ------
    InputError
        Bad order, too few usable points.
    OptionError
        Unknown domain.
    """
    check_choice("domain", domain, DOMAINS)
    check_choice("kind", kind, KINDS)
    if order not in (1, 2, 3):
        raise InputError(f"order must be 1, 2 or 3, got {order!r}")
    if domain == "discrete" and not Ts:
        raise InputError("a discrete weight needs Ts")
    omega, env = np.asarray(omega, float), np.asarray(env, float)
    if omega.shape != env.shape or omega.ndim != 1:
        raise InputError(f"omega and env must be 1-D of the same length, got {omega.shape} and {env.shape}")
    ok = np.isfinite(env) & (env > 0) & np.isfinite(omega) & (omega > 0)
    fit = ok & (omega < np.pi / Ts * (1 - 1e-9)) if domain == "discrete" else ok
    if fit.sum() < 2 * order + 2:
        raise InputError("the envelope has too few positive finite points to fit a weight")
    nu = 2.0 / Ts * np.tan(omega[fit] * Ts / 2) if domain == "discrete" else omega[fit]
    a, b, nu_s = _fit_magnitude_squared(nu, env[fit], order)
    num = np.sqrt(a[order] / b[order]) * _spectral_factor(a, nu_s)
    den = _spectral_factor(b, nu_s)
    if domain == "discrete":
        num, den = signal.bilinear(num, den, fs=1.0 / Ts)
        num, den = np.atleast_1d(num) / den[0], np.atleast_1d(den) / den[0]
    mag = np.abs(tf_response(num, den, omega, Ts if domain == "discrete" else None))
    scale = float(np.max(env[ok] / mag[ok])) * (1 + 1e-9)
    num = num * scale
    ratio = mag[ok] * scale / env[ok]
    return UncertaintyWeight(kind=kind, domain=domain, order=order, numerator=num, denominator=den,
                             Ts=float(Ts) if Ts else 0.0, frequencies=omega, envelope=env, confidence=confidence,
                             tightness_median=float(np.median(ratio)), tightness_max=float(np.max(ratio)),
                             n_sampled=n_sampled, n_refits=n_refits)


def uncertainty(result, *, refits=(), data=None, model_error=None, order=2, domain="continuous",
                kind="multiplicative", confidence=0.95, n_samples=200, seed=0, input=0, omega=None):
    """The uncertainty weight of an identified model.

    Parameters
    ----------
    result : PEMResult or ProcessResult
        The nominal model with its covariance.
    refits : sequence of PEMResult / ProcessResult
        Models of the same structure fitted on separate logs or segments.
    data : IOData, optional
        The estimation data: adds the structural part (a :func:`model_error_model` fitted to
        the residuals).  Without it (and without ``model_error``) the envelope is the variance
        part alone, as before.
    model_error : ModelErrorModel, optional
        A model error model already fitted (e.g. shared by the inputs of a two-input model).
    order : {1, 2, 3}
    domain : {"continuous", "discrete"}
    kind : {"multiplicative", "additive"}
    confidence : float
        Quantile of the sampled errors that the variance part keeps, and the confidence of the
        model error model's bound.
    n_samples : int
    seed : int
    input : int
        Input of a multi-input process model.
    omega : ndarray, optional
        Frequency grid (rad/s); default :func:`weight_grid`.

    Returns
    -------
    UncertaintyWeight
        With ``errors``, the individual relative (or additive) errors of the sampled and refitted
        models (for plots).
    """
    check_choice("kind", kind, KINDS)
    Ts = result.model.Ts
    omega = weight_grid(Ts) if omega is None else np.asarray(omega, float)
    G0 = nominal_response(result, omega, input=input)
    S = sampled_responses(result, omega, n_samples=n_samples, seed=seed, input=input)
    R = [nominal_response(r, omega, input=input) for r in refits]
    env_var, errs = envelope(G0, S, R, confidence=confidence, kind=kind)
    if model_error is None and data is not None:
        model_error = model_error_model(result, data)
    if model_error is None:
        w = fit_weight(omega, env_var, order=order, domain=domain, Ts=Ts, confidence=confidence,
                       n_sampled=n_samples, n_refits=len(R), kind=kind)
        return replace(w, variance_envelope=env_var, errors=errs)
    env_struct, est = structural_envelope(result, model_error, omega, confidence=confidence, kind=kind, input=input)
    env = env_var + env_struct
    w = fit_weight(omega, env, order=order, domain=domain, Ts=Ts, confidence=confidence, n_sampled=n_samples,
                   n_refits=len(R), kind=kind)
    return replace(w, variance_envelope=env_var, structure_envelope=env_struct, model_error=est,
                   structure=model_error.to_dict(), errors=errs)
