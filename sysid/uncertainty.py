r"""Uncertainty weights from the identified models (in the spirit of MATLAB's ``rsample`` + ``ucover``).

For a nominal model ``G0`` the plant set is

.. math::  G = G_0 (1 + W \Delta) \quad\text{(multiplicative)}, \qquad G = G_0 + W \Delta \quad\text{(additive)},
           \qquad |\Delta(j\omega)| \le 1 .

1. Model spread: ``n_samples`` parameter vectors drawn from the asymptotic Gaussian of the PEM
   estimate (its covariance), and, when given, models fitted on separate logs or segments.
2. Relative errors ``|G_i - G0| / |G0|`` (additive: ``|G_i - G0|``) on a log-spaced grid of
   frequencies up to Nyquist, evaluated on the unit circle ``z = e^{j w Ts}``.
3. Envelope: per frequency, the ``confidence`` quantile over the sampled models, and the maximum
   over the separately fitted models (these are few: each counts).
4. Weight: a stable, minimum-phase ``W(s) = k prod_i (s/z_i + 1)/(s/p_i + 1)`` of order 1-3
   with real positive ``z_i``, ``p_i`` (so stable and minimum phase by construction), fitted to the
   log-magnitude of the envelope by least squares with a one-sided penalty (a point below the
   envelope costs 30 times one above), then scaled up by the largest remaining ratio
   envelope/|W| so that it covers at every grid point.  ``domain="discrete"`` maps it by the
   bilinear transform (which keeps stability and minimum phase) and covers again on the unit
   circle.  The report says how tight the cover is (median and max of ``|W| / envelope``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from .errors import InputError, check_choice

__all__ = ["UncertaintyWeight", "frequency_grid", "sampled_responses", "envelope", "fit_weight", "uncertainty"]

KINDS = ("multiplicative", "additive")
DOMAINS = ("continuous", "discrete")


def frequency_grid(Ts, *, n=200, w_min=None):
    """Log-spaced frequencies (rad/s) from ``w_min`` (default 0.01 Nyquist / 100) up to 0.999 Nyquist."""
    nyq = np.pi / Ts
    return np.geomspace(w_min or nyq * 1e-4, 0.999 * nyq, n)


def _poly_response(spec, theta, z1):
    A, B, _, _, F = spec.unpack(theta)
    return np.polyval(B[::-1], z1) / (np.polyval(A[::-1], z1) * np.polyval(F[::-1], z1))


def _process_response(K, T, delay, Ts, z1):
    from .models.process import first_order_zoh

    B, F = first_order_zoh(K, T, delay, Ts)
    return np.polyval(B[::-1], z1) / np.polyval(F[::-1], z1)


def nominal_response(result, omega, *, input=0):
    """``G0(e^{j w Ts})`` of a PEMResult or ProcessResult (input ``input`` of a process model)."""
    z1 = np.exp(-1j * omega * result.model.Ts)
    if hasattr(result, "spec"):
        return _poly_response(result.spec, result.model.parameters, z1)
    m = result.model
    return _process_response(m.K[input], m.T[input], m.delay[input], m.Ts, z1)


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
    z1 = np.exp(-1j * omega * m.Ts)
    if hasattr(result, "spec"):
        theta = m.parameters
        draws = rng.multivariate_normal(theta, m.cov, size=n_samples, method="svd")
        return np.array([_poly_response(result.spec, th, z1) for th in draws])
    mean = np.array([m.K[input], m.T[input]])
    cov = m.cov[2 * input : 2 * input + 2, 2 * input : 2 * input + 2]
    out = []
    while len(out) < n_samples:
        K, T = rng.multivariate_normal(mean, cov, method="svd")
        if T > 0:  # a time constant is positive: draws beyond are rejected
            out.append(_process_response(K, T, m.delay[input], m.Ts, z1))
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
        Sampling interval (the discrete weight's dt).
    frequencies : ndarray
        Grid, rad/s.
    envelope : ndarray
        The covered bound on the grid.
    confidence : float
    tightness_median, tightness_max : float
        Median and maximum of ``|W| / envelope`` on the grid (>= 1 everywhere).
    n_sampled, n_refits : int
        Models behind the envelope.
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

    def magnitude(self, omega):
        """|W| at ``omega`` (rad/s)."""
        omega = np.asarray(omega, float)
        x = 1j * omega if self.domain == "continuous" else np.exp(1j * omega * self.Ts)
        return np.abs(np.polyval(self.numerator, x) / np.polyval(self.denominator, x))

    def to_control(self):
        """The weight as ``control.TransferFunction`` (dt = Ts when discrete)."""
        import control

        if self.domain == "continuous":
            return control.tf(self.numerator, self.denominator)
        return control.tf(self.numerator, self.denominator, self.Ts)

    def poles(self):
        return np.roots(self.denominator)

    def zeros(self):
        return np.roots(self.numerator)

    def describe(self):
        var = "s" if self.domain == "continuous" else "z"
        k = self.magnitude(np.array([self.frequencies[0], self.frequencies[-1]]))
        return (f"{self.kind} W({var}) order {self.order}: |W| {k[0]:.3g} at {self.frequencies[0]:.3g} rad/s, "
                f"{k[1]:.3g} at {self.frequencies[-1]:.3g} rad/s; cover tightness median {self.tightness_median:.2f}, "
                f"max {self.tightness_max:.2f} ({self.n_sampled} sampled + {self.n_refits} refitted models, "
                f"confidence {self.confidence:g})")

    def to_dict(self):
        return {
            "kind": self.kind, "domain": self.domain, "order": self.order,
            "numerator": self.numerator.tolist(), "denominator": self.denominator.tolist(),
            "Ts": self.Ts if self.domain == "discrete" else None,
            "frequencies": self.frequencies.tolist(), "envelope": self.envelope.tolist(),
            "confidence": self.confidence,
            "tightness": {"median": self.tightness_median, "max": self.tightness_max},
            "models": {"sampled": self.n_sampled, "refits": self.n_refits},
        }


def _weight_tf(params, order):
    """k prod (s/z+1)/(s/p+1) from log-parameters [log k, log z_1.., log p_1..] -> (num, den) in s."""
    k = np.exp(params[0])
    zs = np.exp(params[1 : 1 + order])
    ps = np.exp(params[1 + order :])
    num = k * np.atleast_1d(np.real(np.poly(-zs))) / np.prod(zs)
    den = np.atleast_1d(np.real(np.poly(-ps))) / np.prod(ps)
    return num, den


def fit_weight(omega, env, *, order=2, domain="continuous", Ts=None, confidence=0.95, n_sampled=0, n_refits=0,
               kind="multiplicative"):
    """Fit a stable minimum-phase weight of ``order`` to ``env`` and scale it to cover every grid point.

    Parameters
    ----------
    omega, env : ndarray
        Frequencies (rad/s) and the bound to cover (> 0).
    order : {1, 2, 3}
    domain : {"continuous", "discrete"}
    Ts : float
        Needed for ``domain="discrete"``.

    Returns
    -------
    UncertaintyWeight
    """
    check_choice("domain", domain, DOMAINS)
    if order not in (1, 2, 3):
        raise InputError(f"order must be 1, 2 or 3, got {order!r}")
    if domain == "discrete" and not Ts:
        raise InputError("a discrete weight needs Ts")
    omega, env = np.asarray(omega, float), np.asarray(env, float)
    ok = np.isfinite(env) & (env > 0)
    if ok.sum() < 2 * order + 2:
        raise InputError("the envelope has too few positive finite points to fit a weight")
    w, e = omega[ok], env[ok]
    loge = np.log(e)
    # starts: corner frequencies spread over the grid, zeros below the poles (a falling weight),
    # above them (rising), and interleaved; the best fit is kept
    corners = np.log(np.geomspace(w[0] * 3, w[-1] / 3, 2 * order))
    starts = [np.r_[loge[0], corners[order:], corners[:order]],
              np.r_[loge[0], corners[:order], corners[order:]],
              np.r_[np.median(loge), corners[0::2], corners[1::2]]]

    def resid(x):
        num, den = _weight_tf(x, order)
        r = np.log(np.abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w))) - loge
        # one-sided: being below the envelope costs 30x more than being above it, so the fit
        # hugs the envelope from above and the final scaling only closes a small gap
        return np.where(r < 0, 30.0 * r, r)

    lo = np.r_[loge.min() - 20, np.full(2 * order, np.log(w[0] / 100))]
    hi = np.r_[loge.max() + 20, np.full(2 * order, np.log(w[-1] * 100))]
    sols = [optimize.least_squares(resid, np.clip(x0, lo + 1e-9, hi - 1e-9), bounds=(lo, hi), method="trf")
            for x0 in starts]
    sol = min(sols, key=lambda r: r.cost)
    num, den = _weight_tf(sol.x, order)
    if domain == "discrete":
        num, den = signal.bilinear(num, den, fs=1.0 / Ts)
        num, den = np.atleast_1d(num), np.atleast_1d(den)
        x = np.exp(1j * omega * Ts)
    else:
        x = 1j * omega
    mag = np.abs(np.polyval(num, x) / np.polyval(den, x))
    scale = float(np.max(env[ok] / mag[ok]))
    num = num * scale * (1 + 1e-9)
    mag = mag * scale * (1 + 1e-9)
    ratio = mag[ok] / env[ok]
    return UncertaintyWeight(kind=kind, domain=domain, order=order, numerator=num, denominator=den,
                             Ts=float(Ts) if Ts else 0.0, frequencies=omega, envelope=env, confidence=confidence,
                             tightness_median=float(np.median(ratio)), tightness_max=float(np.max(ratio)),
                             n_sampled=n_sampled, n_refits=n_refits)


def uncertainty(result, *, refits=(), order=2, domain="continuous", kind="multiplicative", confidence=0.95,
                n_samples=200, seed=0, input=0, omega=None):
    """The uncertainty weight of an identified model.

    Parameters
    ----------
    result : PEMResult or ProcessResult
        The nominal model with its covariance.
    refits : sequence of PEMResult / ProcessResult
        Models of the same structure fitted on separate logs or segments.
    order : {1, 2, 3}
    domain : {"continuous", "discrete"}
    kind : {"multiplicative", "additive"}
    confidence : float
        Quantile of the sampled errors that the envelope keeps.
    n_samples : int
    seed : int
    input : int
        Input of a multi-input process model.
    omega : ndarray, optional
        Frequency grid (rad/s); default :func:`frequency_grid`.

    Returns
    -------
    weight : UncertaintyWeight
    errors : ndarray (n_models, n_freq)
        The individual relative (or additive) errors, for plots.
    """
    check_choice("kind", kind, KINDS)
    Ts = result.model.Ts
    omega = frequency_grid(Ts) if omega is None else np.asarray(omega, float)
    G0 = nominal_response(result, omega, input=input)
    S = sampled_responses(result, omega, n_samples=n_samples, seed=seed, input=input)
    R = [nominal_response(r, omega, input=input) for r in refits]
    env, errs = envelope(G0, S, R, confidence=confidence, kind=kind)
    w = fit_weight(omega, env, order=order, domain=domain, Ts=Ts, confidence=confidence, n_sampled=n_samples,
                   n_refits=len(R), kind=kind)
    return w, errs
