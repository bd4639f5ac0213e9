r"""Polynomial input-output models in MATLAB's ``idpoly`` convention (single input, single output).

.. math::  A(q) y(t) = \frac{B(q)}{F(q)} u(t) + \frac{C(q)}{D(q)} e(t)

Coefficient arrays are in increasing powers of ``q^-1``: ``A = [1, a1, ..., a_na]``,
``B = [0]*nk + [b1, ..., b_nb]``, ``C = [1, c1, ...]``, ``D``, ``F`` likewise.
``G = B / (A F)`` is the plant, ``H = C / (A D)`` the noise model and
``e`` white with variance ``noise_variance``.

The one-step prediction error is ``eps = (D / C) (A y - (B / F) u)``; the
k-step predictor is ``y_hat(t|t-k) = y(t) - Hbar_k eps(t)`` with ``Hbar_k`` the
first ``k`` impulse-response terms of ``H`` (``k = inf`` is simulation,
``y_hat = G u``).  This form needs only ``C`` and ``F`` stable, so it also
predicts with an unstable ``A`` (a balancing robot's tilt).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy import signal, stats

from ..errors import DataError, InputError
from .frequency import FrequencyResponse, poly_values, unit_delay

__all__ = ["PolynomialModel", "Orders", "check_siso"]


def _arr(p):
    a = np.atleast_1d(np.asarray(p, dtype=float)).copy()
    a.setflags(write=False)
    return a


def _z_form(num, den):
    """Polynomials in q^-1 -> equal-length coefficient lists in descending powers of z."""
    n = max(len(num), len(den))
    return np.pad(num, (0, n - len(num))), np.pad(den, (0, n - len(den)))


def _siso(x, name):
    """A 1-D signal from (N,) or (N, 1); anything else is an error."""
    x = np.asarray(x, float)
    if x.ndim == 2 and x.shape[1] == 1:
        x = x[:, 0]
    if x.ndim != 1:
        raise DataError(f"{name} must have shape (N,) or (N, 1) for a single-input single-output model, got {x.shape}")
    return x


def _impulse(num, den, k):
    x = np.zeros(k)
    x[0] = 1.0
    return signal.lfilter(num, den, x)


@dataclass(frozen=True)
class Orders:
    """Orders of a polynomial model as MATLAB counts them.

    Attributes
    ----------
    na, nc, nd, nf : int
        Coefficients of A, C, D, F after their leading 1.
    nb : int
        Coefficients of B after its ``nk`` leading zeros.
    nk : int
        Input delay, samples.
    """

    na: int
    nb: int
    nc: int
    nd: int
    nf: int
    nk: int

    def to_dict(self):
        """``{"na": .., "nb": .., "nc": .., "nd": .., "nf": .., "nk": ..}`` (models.json)."""
        return asdict(self)


@dataclass(frozen=True, kw_only=True)
class PolynomialModel:
    """An identified (or given) SISO polynomial model.

    Attributes
    ----------
    A, B, C, D, F : ndarray
        idpoly coefficient arrays (read-only).
    Ts : float
        Sampling interval, seconds.
    noise_variance : float
        Variance of ``e``.
    structure : str
        ``"arx"``, ``"armax"``, ``"oe"``, ``"bj"`` or ``"poly"``.
    parameter_names : tuple of str
        Names of the free parameters, e.g. ``("a1", ..., "b1", ..., "c1", ...)``.
    cov : ndarray or None
        Covariance of the free parameters (same order).
    input_name, output_name : str
    """

    A: np.ndarray = field(default_factory=lambda: _arr([1.0]))
    B: np.ndarray
    C: np.ndarray = field(default_factory=lambda: _arr([1.0]))
    D: np.ndarray = field(default_factory=lambda: _arr([1.0]))
    F: np.ndarray = field(default_factory=lambda: _arr([1.0]))
    Ts: float = 1.0
    noise_variance: float = 1.0
    structure: str = "poly"
    parameter_names: tuple = ()
    cov: np.ndarray | None = None
    input_name: str = "u"
    output_name: str = "y"

    def __post_init__(self):
        for name in "ABCDF":
            object.__setattr__(self, name, _arr(getattr(self, name)))
        for name in "ACDF":
            p = getattr(self, name)
            if p[0] != 1.0:
                raise InputError(f"{name} must be monic (first coefficient 1), got {p[0]}")
        if self.cov is not None:
            c = _arr(self.cov)
            if c.shape != (len(self.parameter_names),) * 2:
                raise InputError(f"cov must be {len(self.parameter_names)}x{len(self.parameter_names)}, got {c.shape}")
            object.__setattr__(self, "cov", c)
        object.__setattr__(self, "parameter_names", tuple(self.parameter_names))

    nu = 1

    # --- orders -------------------------------------------------------------------
    @property
    def nk(self):
        nz = np.flatnonzero(self.B)
        return int(nz[0]) if len(nz) else len(self.B)

    @property
    def orders(self):
        """The model's :class:`Orders` (``na, nb, nc, nd, nf, nk``)."""
        return Orders(na=len(self.A) - 1, nb=len(self.B) - self.nk, nc=len(self.C) - 1, nd=len(self.D) - 1,
                      nf=len(self.F) - 1, nk=self.nk)

    @property
    def parameters(self):
        """Values of the free parameters, in the order of ``parameter_names``."""
        return np.array([self._coefficient(n) for n in self.parameter_names])

    @property
    def std(self):
        """Standard errors of the free parameters (NaN without covariance)."""
        if self.cov is None:
            return np.full(len(self.parameter_names), np.nan)
        return np.sqrt(np.clip(np.diag(self.cov), 0, None))

    def _coefficient(self, name):
        poly, i = name[0].upper(), int(name[1:])
        if poly == "B":
            return self.B[self.nk + i - 1]
        return getattr(self, poly)[i]

    # --- dynamics -----------------------------------------------------------------
    def prediction_error(self, y, u):
        """One-step prediction errors ``(D/C)(A y - (B/F) u)`` with zero initial conditions."""
        y, u = _siso(y, "y"), _siso(u, "u")
        if len(y) != len(u):
            raise DataError(f"y has {len(y)} samples but u has {len(u)}")
        w = signal.lfilter(self.B, self.F, u)
        v = signal.lfilter(self.A, [1.0], y) - w
        return signal.lfilter(self.D, self.C, v)

    def simulate(self, u):
        """Noise-free simulated output ``G u`` (zero initial conditions).

        Raises
        ------
        InputError
            If ``A F`` is unstable: a simulation would diverge.
        """
        if not self.is_stable():
            raise InputError("the model is unstable (A F has roots outside the unit circle): "
                             "simulation diverges; use predict(..., horizon=k) with a finite k")
        return signal.lfilter(self.B, np.convolve(self.A, self.F), _siso(u, "u"))

    def predict(self, y, u, *, horizon):
        """k-step-ahead prediction ``y_hat(t | t - horizon)``.

        Parameters
        ----------
        y, u : ndarray (N,)
            Measured output and input of one experiment.
        horizon : int or numpy.inf
            Prediction horizon in samples, ``>= 1``; ``numpy.inf`` means pure
            simulation (``G u``).

        Returns
        -------
        ndarray (N,)
        """
        if horizon == np.inf:
            return self.simulate(u)
        if not (float(horizon).is_integer() and horizon >= 1):
            raise InputError(f"horizon must be a positive integer or numpy.inf, got {horizon!r}")
        y = _siso(y, "y")
        eps = self.prediction_error(y, u)
        hbar = _impulse(self.C, np.convolve(self.A, self.D), int(horizon))
        return y - signal.lfilter(hbar, [1.0], eps)

    def is_stable(self):
        """True if ``G`` is stable (roots of ``A F`` inside the unit circle)."""
        return bool(np.all(np.abs(self.poles()) < 1.0))

    def poles(self):
        """Poles of ``G`` (roots of ``A F`` in z)."""
        return np.roots(np.convolve(self.A, self.F)) if len(self.A) + len(self.F) > 2 else np.array([])

    def zeros(self):
        """Zeros of ``G`` (roots of ``B`` without the delay, in z)."""
        b = np.trim_zeros(self.B, "f")
        return np.roots(b) if len(b) > 1 else np.array([])

    # --- frequency response ---------------------------------------------------------
    def freqresp(self, omega, *, confidence=None):
        """Frequency response of ``G`` at ``omega`` (rad/s), with optional confidence bounds.

        Parameters
        ----------
        omega : array_like
            Frequencies, rad/s (up to the Nyquist frequency pi/Ts).
        confidence : float, optional
            Confidence level, e.g. 0.99; needs ``cov``.

        Returns
        -------
        FrequencyResponse
            ``response`` (complex), ``magnitude``, ``phase`` (rad), and with ``confidence``:
            ``magnitude_std``, ``phase_std``, ``magnitude_bounds`` (2, n) and ``phase_bounds``
            (2, n), from the linearised parameter covariance (first-order delta method).
        """
        omega = np.atleast_1d(np.asarray(omega, float))
        Aw, Bw, Fw = (poly_values(p, omega, self.Ts) for p in (self.A, self.B, self.F))
        G = Bw / (Aw * Fw)
        out = FrequencyResponse(omega, G)
        if confidence is None:
            return out
        if self.cov is None:
            raise InputError("confidence bounds need a parameter covariance (the model has none)")
        if not 0 < confidence < 1:
            raise InputError(f"confidence must be in (0, 1), got {confidence}")
        z1 = unit_delay(omega, self.Ts)
        dG = np.zeros((len(self.parameter_names), len(omega)), dtype=complex)
        for j, name in enumerate(self.parameter_names):
            poly, i = name[0], int(name[1:])
            if poly == "a":
                dG[j] = -G * z1**i / Aw
            elif poly == "b":
                dG[j] = z1 ** (self.nk + i - 1) / (Aw * Fw)
            elif poly == "f":
                dG[j] = -G * z1**i / Fw
        mag, phase = out.magnitude, out.phase
        gm = np.real(np.conj(G) * dG) / np.where(mag > 0, mag, 1.0)
        gp = np.imag(dG / np.where(G != 0, G, 1.0))
        ms = np.sqrt(np.einsum("in,ij,jn->n", gm, self.cov, gm).clip(0))
        ps = np.sqrt(np.einsum("in,ij,jn->n", gp, self.cov, gp).clip(0))
        zq = stats.norm.ppf(0.5 + confidence / 2)
        return FrequencyResponse(omega, G, confidence=confidence, magnitude_std=ms, phase_std=ps,
                                 magnitude_bounds=np.vstack((np.clip(mag - zq * ms, 0, None), mag + zq * ms)),
                                 phase_bounds=np.vstack((phase - zq * ps, phase + zq * ps)))

    # --- conversions ----------------------------------------------------------------
    def to_control(self):
        """The plant ``G = B/(A F)`` as a discrete ``control.TransferFunction`` (dt = Ts)."""
        import control  # here, not at the top: python-control adds ~0.5 s to importing sysid.models

        num, den = _z_form(self.B, np.convolve(self.A, self.F))
        return control.tf(num, den, self.Ts, inputs=self.input_name, outputs=self.output_name)

    def noise_tf(self):
        """The noise model ``H = C/(A D)`` as a discrete ``control.TransferFunction``."""
        import control  # here, not at the top: python-control adds ~0.5 s to importing sysid.models

        num, den = _z_form(self.C, np.convolve(self.A, self.D))
        return control.tf(num, den, self.Ts)

    def innovations_form(self):
        """Matrices of the innovations form ``x+ = Ao x + Bo u + K e``, ``y = Co x + e``.

        The model is first written as ``Abar y = Bbar u + Cbar e`` with
        ``Abar = A F D``, ``Bbar = B D``, ``Cbar = C F``, then realised in
        observer canonical form of order ``n = max(deg Abar, deg Bbar, deg Cbar)``
        (for ARMAX(7,7,7,3): ``max(7, 9, 7) = 9``, the paper's form (1) with
        ``J = K`` and ``H = 1``).  Requires ``nk >= 1``.

        Returns
        -------
        Ao (n, n), Bo (n, 1), Co (1, n), K (n, 1)
        """
        if self.B[0] != 0:
            raise InputError("the innovations form needs a delay nk >= 1 (B[0] = 0)")
        Ab = np.convolve(np.convolve(self.A, self.F), self.D)
        Bb = np.convolve(self.B, self.D)
        Cb = np.convolve(self.C, self.F)
        n = max(len(Ab), len(Bb), len(Cb)) - 1
        a, b, c = (np.pad(p, (0, n + 1 - len(p))) for p in (Ab, Bb, Cb))
        Ao = np.zeros((n, n))
        Ao[:, 0] = -a[1:]
        Ao[:-1, 1:] = np.eye(n - 1)
        Bo = b[1:, None].copy()
        K = (c[1:] - a[1:])[:, None]
        Co = np.zeros((1, n))
        Co[0, 0] = 1.0
        return Ao, Bo, Co, K

    def to_statespace(self):
        """Innovations form as ``control.StateSpace`` with inputs ``[u, e]`` and output ``y``."""
        import control  # here, not at the top: python-control adds ~0.5 s to importing sysid.models

        Ao, Bo, Co, K = self.innovations_form()
        return control.ss(Ao, np.hstack((Bo, K)), Co, np.array([[0.0, 1.0]]), self.Ts,
                          inputs=[self.input_name, "e"], outputs=[self.output_name])

    # --- JSON -------------------------------------------------------------------------
    def to_dict(self):
        return {
            "structure": self.structure,
            "input": self.input_name,
            "output": self.output_name,
            "Ts": self.Ts,
            "nk": self.nk,
            "orders": self.orders.to_dict(),
            "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(),
            "D": self.D.tolist(), "F": self.F.tolist(),
            "noise_variance": float(self.noise_variance),
            "parameters": {
                "names": list(self.parameter_names),
                "values": self.parameters.tolist(),
                "covariance": None if self.cov is None else self.cov.tolist(),
            },
        }

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict` (extra keys such as ``fit_percent`` are ignored)."""
        try:
            par = d.get("parameters") or {}
            cov = par.get("covariance")
            return cls(A=d["A"], B=d["B"], C=d["C"], D=d["D"], F=d["F"], Ts=float(d["Ts"]),
                       noise_variance=float(d["noise_variance"]), structure=d.get("structure", "poly"),
                       parameter_names=tuple(par.get("names", ())),
                       cov=None if cov is None else np.asarray(cov, float),
                       input_name=d.get("input", "u"), output_name=d.get("output", "y"))
        except KeyError as exc:
            raise InputError(f"polynomial model JSON lacks the key {exc.args[0]!r}") from None


def check_siso(data, what):
    """Raise unless ``data`` (IOData) has one input and one output."""
    if data.ny != 1 or data.nu != 1:
        raise DataError(f"{what} takes one input and one output; got {data.nu} input(s) and {data.ny} output(s)")
