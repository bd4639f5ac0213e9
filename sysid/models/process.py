"""First-order continuous process models K/(T p + 1), optionally with input delay."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..errors import InputError, check_choice
from .frequency import FrequencyResponse, poly_response

__all__ = ["first_order_zoh", "first_order_zoh_derivative", "ProcessModel"]


def first_order_zoh(K, T, delay, Ts):
    """Exact zero-order-hold discretisation of ``K exp(-delay p) / (T p + 1)``.

    With ``delay = (d + eps) Ts``, ``d`` integer and ``0 <= eps < 1``, the
    sampled model is

    ``y(k) = a y(k-1) + K (1 - a^(1-eps)) u(k-d-1) + K (a^(1-eps) - a) u(k-d-2)``,

    ``a = exp(-Ts / T)``.

    Parameters
    ----------
    K : float
        Static gain (output unit per input unit).
    T : float
        Time constant, seconds (> 0).
    delay : float
        Input delay, seconds (>= 0).
    Ts : float
        Sampling interval, seconds.

    Returns
    -------
    B, F : ndarray
        Numerator and denominator in powers of ``q^-1`` (idpoly convention:
        ``B`` starts with ``d + 1`` zeros, ``F = [1, -a]``).
    """
    if not T > 0:
        raise InputError(f"time constant T must be positive seconds, got {T}")
    if not delay >= 0:
        raise InputError(f"delay must be >= 0 seconds, got {delay}")
    Bt, _, a = first_order_zoh_derivative(T, delay, Ts)
    return K * Bt, np.array([1.0, -a])


def first_order_zoh_derivative(T, delay, Ts):
    """Derivatives of the unit-gain ZOH numerator/denominator w.r.t. ``a = exp(-Ts/T)``.

    Returns ``(Btilde, dBtilde_da, a)`` where ``Btilde`` is the numerator of
    :func:`first_order_zoh` with ``K = 1``.
    """
    a = np.exp(-Ts / T)
    n_delay = delay / Ts
    d = int(np.floor(n_delay + 1e-9))
    eps = max(n_delay - d, 0.0)
    a_eps = a ** (1.0 - eps)
    Bt = np.zeros(d + 3)
    dB = np.zeros(d + 3)
    Bt[d + 1], Bt[d + 2] = 1.0 - a_eps, a_eps - a
    g = (1.0 - eps) * a ** (-eps)
    dB[d + 1], dB[d + 2] = -g, g - 1.0
    if eps < 1e-9:
        Bt, dB = Bt[: d + 2], dB[: d + 2]
    return Bt, dB, a


@dataclass(frozen=True)
class ProcessModel:
    """First-order continuous process model ``y = sum_i K_i exp(-delay_i p)/(T_i p + 1) u_i + e``.

    Several inputs may share the output (the yaw rate from both wheel rates).
    ``e`` is white output noise (the process model's noise assumption).

    Attributes
    ----------
    K, T, delay : tuple of float
        Gains (output unit per input unit), time constants (s), delays (s), one per input.
    Ts : float
        Sampling interval used for discrete-time work, s.
    noise_variance : float
    cov : ndarray or None
        Covariance of ``[K_1, T_1, K_2, T_2, ...]``.
    input_names : tuple of str
    output_name : str
    """

    K: tuple
    T: tuple
    delay: tuple
    Ts: float
    noise_variance: float = 0.0
    cov: np.ndarray | None = None
    input_names: tuple = ("u",)
    output_name: str = "y"

    def __post_init__(self):
        K, T, dl = (tuple(float(v) for v in np.atleast_1d(x)) for x in (self.K, self.T, self.delay))
        if len(dl) == 1 and len(K) > 1:
            dl = dl * len(K)
        if not len(K) == len(T) == len(dl):
            raise InputError(f"K, T and delay need one value per input; got {len(K)}, {len(T)}, {len(dl)}")
        if any(t <= 0 for t in T):
            raise InputError(f"time constants must be positive, got {T}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "T", T)
        object.__setattr__(self, "delay", dl)
        names = (self.input_names,) if isinstance(self.input_names, str) else tuple(self.input_names)
        if len(names) != len(K):
            names = tuple(f"u{i + 1}" for i in range(len(K))) if len(K) > 1 else ("u",)
        object.__setattr__(self, "input_names", names)
        if self.cov is not None:
            c = np.array(self.cov, dtype=float)
            if c.shape != (2 * len(K),) * 2:
                raise InputError(f"cov must be {2 * len(K)}x{2 * len(K)} for [K1, T1, ...], got {c.shape}")
            c.setflags(write=False)
            object.__setattr__(self, "cov", c)

    @property
    def nu(self):
        return len(self.K)

    @property
    def K_std(self):
        return tuple(np.sqrt(np.diag(self.cov))[0::2]) if self.cov is not None else (float("nan"),) * self.nu

    @property
    def T_std(self):
        return tuple(np.sqrt(np.diag(self.cov))[1::2]) if self.cov is not None else (float("nan"),) * self.nu

    def discrete(self, i=0):
        """Exact ZOH discretisation of input ``i``: ``(B, F)`` in powers of q^-1."""
        return first_order_zoh(self.K[i], self.T[i], self.delay[i], self.Ts)

    def _inputs(self, u):
        U = np.asarray(u, float)
        U = U.reshape(len(U), -1)
        if U.shape[1] != self.nu:
            raise InputError(f"u must have {self.nu} column(s) (one per input), got shape {U.shape}")
        return U

    def simulate(self, u):
        """Simulated output for inputs ``u`` (N, nu) from rest."""
        U = self._inputs(u)
        y = np.zeros(len(U))
        for i in range(self.nu):
            B, F = self.discrete(i)
            y += signal.lfilter(B, F, U[:, i])
        return y

    def prediction_error(self, y, u):
        """One-step prediction errors; with white output noise they are ``y - G u``."""
        return np.asarray(y, float).ravel() - self.simulate(u)

    def predict(self, y, u, *, horizon):
        """k-step prediction: for an output-error model every horizon gives ``G u``."""
        if not (horizon == np.inf or (float(horizon).is_integer() and horizon >= 1)):
            raise InputError(f"horizon must be a positive integer or numpy.inf, got {horizon!r}")
        return self.simulate(u)

    def freqresp(self, omega, *, input=0, domain="continuous"):
        """Frequency response of input ``input`` at ``omega`` (rad/s), a :class:`FrequencyResponse`.

        ``domain="continuous"`` evaluates ``K e^{-j w delay}/(j w T + 1)``;
        ``"discrete"`` the ZOH model on the unit circle.
        """
        check_choice("domain", domain, ("continuous", "discrete"))
        omega = np.atleast_1d(np.asarray(omega, float))
        if domain == "continuous":
            G = self.K[input] * np.exp(-1j * omega * self.delay[input]) / (1j * omega * self.T[input] + 1)
        else:
            G = poly_response(*self.discrete(input), omega, self.Ts)
        return FrequencyResponse(omega, G)

    def to_control(self, input=0, *, discrete=False):
        """``K/(T s + 1)`` as ``control.TransferFunction`` (the delay is not included: see ``delay``),
        or with ``discrete=True`` the exact ZOH model including the delay (dt = Ts)."""
        import control  # here, not at the top: python-control adds ~0.5 s to importing sysid.models

        if not discrete:
            return control.tf([self.K[input]], [self.T[input], 1.0])
        B, F = self.discrete(input)
        n = max(len(B), len(F))
        return control.tf(np.pad(B, (0, n - len(B))), np.pad(F, (0, n - len(F))), self.Ts)

    def entry(self, i, fit_percent=None):
        """The models.json entry of input ``i``."""
        return {
            "structure": "process_first_order",
            "input": self.input_names[i],
            "output": self.output_name,
            "K": self.K[i], "T": self.T[i], "K_std": self.K_std[i], "T_std": self.T_std[i],
            "delay": self.delay[i], "Ts": self.Ts, "noise_variance": self.noise_variance,
            "fit_percent": fit_percent,
        }

    def to_dict(self):
        return {
            "structure": "process_first_order",
            "inputs": list(self.input_names), "output": self.output_name,
            "K": list(self.K), "T": list(self.T), "delay": list(self.delay), "Ts": self.Ts,
            "noise_variance": self.noise_variance,
            "covariance": None if self.cov is None else self.cov.tolist(),
        }

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict`; also accepts a single-input models.json entry."""
        try:
            if "inputs" in d:
                return cls(K=d["K"], T=d["T"], delay=d["delay"], Ts=d["Ts"], noise_variance=d["noise_variance"],
                           cov=d.get("covariance"), input_names=tuple(d["inputs"]), output_name=d["output"])
            cov = None
            if d.get("K_std") is not None and d.get("T_std") is not None:
                cov = np.diag([d["K_std"] ** 2, d["T_std"] ** 2])
            return cls(K=d["K"], T=d["T"], delay=d.get("delay", 0.0), Ts=d["Ts"],
                       noise_variance=d.get("noise_variance", 0.0), cov=cov, input_names=(d.get("input", "u"),),
                       output_name=d.get("output", "y"))
        except KeyError as exc:
            raise InputError(f"process model JSON lacks the key {exc.args[0]!r}") from None
