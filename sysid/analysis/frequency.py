r"""Frequency-domain analysis of the designed loop (the paper's figures 4-6).

On the closed loop of :func:`~sysid.analysis.loop.analysis_loop` (the nominal identified models
closed by the exported controller), :func:`frequency_analysis` computes

- the singular values of the closed loop from the references (``r_theta``, and ``r_psi`` with
  yaw) to what they set (``theta``, ``psi``);
- the output sensitivity ``S`` and complementary sensitivity ``T`` at the measured outputs (the
  controller's measurement inputs): with ``d`` added to the measurements, ``S`` is ``d -> y + d``
  and ``T = -(d -> y)``, so ``S = (I + L)^{-1}``, ``T = L (I + L)^{-1}`` for the output loop
  ``L = -P K`` (``S + T = I``).  With more measurements than duties ``L`` has rank 2 at most: all
  singular values of ``S`` but the two smallest are 1, all of ``T`` but the two largest 0;
- the singular values of the controller's feedback part, measurements -> ``u1, u2``;
- the classical margins of every loop of :data:`~sysid.analysis.loop.LOOPS`, broken at the plant
  input (:func:`loop_margins`): the tilt loop alone, the tilt and theta_dot loops, the whole
  forward-backward loop at the duty ``u``, the yaw loop at ``u_t``, and each motor's duty with
  every other loop closed.

Frequencies are in rad/s, on a log grid up to the Nyquist frequency ``pi/T0``
(:func:`analysis_grid`); responses are evaluated on the unit circle ``z = e^{j w T0}``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from ..errors import InputError
from ..estimate.threads import single_blas_thread
from .loop import AnalysisLoop, StateSpaceResponse, analysis_loop

__all__ = ["analysis_grid", "SingularValues", "singular_values", "LoopMargins", "loop_margins",
           "FrequencyAnalysis", "frequency_analysis"]


def analysis_grid(T0, *, n=500, lowest=1e-3):
    """The analysis' frequency grid: ``n`` log-spaced frequencies (rad/s) from ``lowest`` to the
    Nyquist frequency ``pi / T0`` (``T0`` in seconds)."""
    if not (np.isfinite(T0) and T0 > 0):
        raise InputError(f"T0 must be a positive sampling interval (s); got {T0!r}")
    if not (isinstance(n, (int, np.integer)) and n >= 2):
        raise InputError(f"n must be an integer >= 2; got {n!r}")
    if not (0 < lowest < np.pi / T0):
        raise InputError(f"lowest must lie between 0 and the Nyquist frequency {np.pi / T0:.6g} rad/s; got {lowest!r}")
    return np.geomspace(lowest, np.pi / T0, int(n))


def _finite(x):
    """A float for JSON: None where infinite or NaN."""
    x = float(x)
    return x if np.isfinite(x) else None


# --------------------------------------------------------------------------- singular values


@dataclass(frozen=True)
class SingularValues:
    """Singular values of a frequency response, largest first.

    Attributes
    ----------
    name : str
    inputs, outputs : tuple of str
    frequencies : ndarray (k,)
        rad/s.
    values : ndarray (k, min(p, m))
        Singular values at each frequency, descending (absolute, not dB).
    response : ndarray (k, p, m), complex
        The frequency response itself, outputs by inputs (not in :meth:`to_dict`).
    """

    name: str
    inputs: tuple
    outputs: tuple
    frequencies: np.ndarray
    values: np.ndarray
    response: np.ndarray = field(repr=False, compare=False)

    @property
    def peak(self) -> float:
        """Largest singular value on the grid (the H-infinity norm, for a stable system)."""
        return float(self.values[:, 0].max())

    @property
    def peak_frequency(self) -> float:
        """Frequency (rad/s) of :attr:`peak`."""
        return float(self.frequencies[int(np.argmax(self.values[:, 0]))])

    def summary(self) -> str:
        """One line: what, and the peak of the largest singular value."""
        return (f"{self.name} ({', '.join(self.inputs)} -> {', '.join(self.outputs)}): largest singular value "
                f"peaks at {self.peak:.4g} ({20 * np.log10(self.peak):.1f} dB) at {self.peak_frequency:.4g} rad/s")

    def to_dict(self) -> dict:
        return {"inputs": list(self.inputs), "outputs": list(self.outputs),
                "frequencies": self.frequencies.tolist(), "values": self.values.tolist(),
                "peak": self.peak, "peak_frequency": self.peak_frequency}


def _sv(name, inputs, outputs, omega, G):
    return SingularValues(name, tuple(inputs), tuple(outputs), np.asarray(omega, float).copy(),
                          np.linalg.svd(G, compute_uv=False), G)


def singular_values(system, *, omega=None, name="system") -> SingularValues:
    """Singular values of a discrete python-control system on the unit circle.

    Parameters
    ----------
    system : control.StateSpace or control.TransferFunction
        Discrete-time (``dt > 0``).
    omega : array_like, optional
        Frequencies, rad/s (default :func:`analysis_grid` of its ``dt``).
    name : str, optional

    Returns
    -------
    SingularValues
    """
    A, B, C, D, Ts = _discrete_ss(system)
    w = analysis_grid(Ts) if omega is None else np.asarray(omega, float)
    with single_blas_thread(0):
        G = StateSpaceResponse(A, B, C, D, Ts)(w)
    return _sv(name, getattr(system, "input_labels", ()), getattr(system, "output_labels", ()), w, G)


def _discrete_ss(system):
    """``(A, B, C, D, Ts)`` of a discrete python-control system."""
    import control  # 0.3-0.5 s to import: see sysid.design.loops.thetadot_plant

    if not isinstance(system, control.LTI):
        raise InputError(f"expected a python-control system; got {type(system).__name__}")
    if not system.isdtime(strict=True) or system.dt is True:
        raise InputError("expected a discrete-time system with a sampling interval (dt > 0)")
    ss = system if isinstance(system, control.StateSpace) else control.ss(system)
    return ss.A, ss.B, ss.C, ss.D, float(system.dt)


# --------------------------------------------------------------------------- margins


@dataclass(frozen=True)
class LoopMargins:
    r"""Classical margins of a SISO loop transfer ``L`` (negative feedback: closed loop ``1/(1 + L)``).

    Gain margins are the factors ``k`` by which ``L`` may be multiplied before ``1 + k L``
    vanishes on the unit circle: ``1/|L|`` at each phase crossover (``L`` real and negative,
    DC and the Nyquist frequency included).  For a stable closed loop the gain may move
    anywhere in ``(gain_margin_lower, gain_margin_upper)``; an open-loop unstable loop (the
    tilt plant) has a lower margin above 0.  Phase margins are ``180 deg + arg L`` at each gain
    crossover (``|L| = 1``), and the delay margin is the smallest added delay that puts the loop on
    the boundary, ``(PM mod 360 deg) / w_c`` over the gain crossovers.

    Attributes
    ----------
    name, description : str
    T0 : float
        Sampling interval, seconds.
    gain_margin, gain_margin_frequency : float
        The gain margin closest to 1 (in log) and its frequency (rad/s): what python-control's
        ``stability_margins`` returns.  inf without a phase crossover.
    gain_margin_upper, gain_margin_upper_frequency : float
        The smallest gain margin above 1 (inf if none) and its frequency (NaN if none).
    gain_margin_lower, gain_margin_lower_frequency : float
        The largest gain margin below 1 (0 if none) and its frequency (NaN if none).
    phase_margin, phase_margin_frequency : float
        The phase margin of least modulus (degrees) and its gain-crossover frequency (rad/s);
        inf / NaN without a gain crossover.
    delay_margin, delay_margin_frequency : float
        Seconds, and the gain crossover it comes from (rad/s); inf / NaN without a crossover.
    stability_margin, stability_margin_frequency : float
        ``min |1 + L|`` (the modulus margin, ``1 / ||S||_inf``) and where.
    phase_crossovers : tuple of (float, float)
        Every ``(frequency, gain margin)``.
    gain_crossovers : tuple of (float, float)
        Every ``(frequency, phase margin)``.
    closed_loop_stable : bool
        Whether ``1/(1 + L)`` is stable, judged on the modes ``L`` sees (a PBH test drops the
        states a held measurement leaves hidden, such as the wheel angle's integrator in the tilt
        loop).
    unstable_poles : int
        Poles of ``L`` outside the unit circle (that it sees; integrators on it not counted): the
        Nyquist plot of a stable loop encircles -1 that many times counter-clockwise, so a phase
        margin may be negative in a stable loop (the nearest phase change that destabilises is
        then a lead).
    """

    name: str
    description: str
    T0: float
    gain_margin: float
    gain_margin_frequency: float
    gain_margin_upper: float
    gain_margin_upper_frequency: float
    gain_margin_lower: float
    gain_margin_lower_frequency: float
    phase_margin: float
    phase_margin_frequency: float
    delay_margin: float
    delay_margin_frequency: float
    stability_margin: float
    stability_margin_frequency: float
    phase_crossovers: tuple
    gain_crossovers: tuple
    closed_loop_stable: bool
    unstable_poles: int

    def summary(self) -> str:
        """One line: the gain range, the phase and delay margins, the modulus margin."""
        def db(g):
            return "inf" if not np.isfinite(g) else ("-inf" if g == 0 else f"{20 * np.log10(g):+.1f}")

        def at(w):
            return f" at {w:.4g} rad/s" if np.isfinite(w) else ""

        lo, hi = self.gain_margin_lower, self.gain_margin_upper
        gain = (f"gain x{lo:.3g}{at(self.gain_margin_lower_frequency)} .. "
                f"x{hi:.3g}{at(self.gain_margin_upper_frequency)} ({db(lo)} .. {db(hi)} dB)")
        phase = ("no gain crossover" if not self.gain_crossovers else
                 f"phase margin {self.phase_margin:.1f} deg{at(self.phase_margin_frequency)}, delay margin "
                 f"{1e3 * self.delay_margin:.3g} ms ({self.delay_margin / self.T0:.2f} samples)")
        text = (f"{self.name}: {gain}; {phase}; modulus margin {self.stability_margin:.3g}"
                f"{at(self.stability_margin_frequency)}"
                + (f"; L has {self.unstable_poles} unstable pole(s)" if self.unstable_poles else ""))
        return text if self.closed_loop_stable else text + " (closed loop NOT STABLE: margins meaningless)"

    def to_dict(self) -> dict:
        """JSON-able: frequencies in rad/s, phase in degrees, delay in seconds; null where infinite
        or where there is no crossing."""
        keys = ("gain_margin", "gain_margin_frequency", "gain_margin_upper", "gain_margin_upper_frequency",
                "gain_margin_lower", "gain_margin_lower_frequency", "phase_margin", "phase_margin_frequency",
                "delay_margin", "delay_margin_frequency", "stability_margin", "stability_margin_frequency")
        out = {"description": self.description, **{k: _finite(getattr(self, k)) for k in keys}}
        out["gain_margin_dB"] = _finite(20 * np.log10(self.gain_margin)) if self.gain_margin > 0 else None
        out["delay_margin_samples"] = _finite(self.delay_margin / self.T0)
        out["phase_crossovers"] = [{"frequency": w, "gain_margin": _finite(g)} for w, g in self.phase_crossovers]
        out["gain_crossovers"] = [{"frequency": w, "phase_margin": p} for w, p in self.gain_crossovers]
        out["closed_loop_stable"] = self.closed_loop_stable
        out["unstable_poles"] = self.unstable_poles
        return out


class _Siso:
    """``L(e^{j w Ts})`` of a SISO state space, at a grid (batched) and at single points (exact solve)."""

    def __init__(self, A, B, C, D, Ts):
        self.A, self.B, self.C, self.d = A, B[:, 0], C[0], complex(D[0, 0])
        self.Ts = Ts
        self.grid = StateSpaceResponse(A, B, C, D, Ts)
        self.eye = np.eye(A.shape[0])

    def __call__(self, w):
        if self.A.shape[0] == 0:
            return self.d
        z = np.exp(1j * w * self.Ts)
        try:
            return complex(self.C @ np.linalg.solve(z * self.eye - self.A, self.B) + self.d)
        except np.linalg.LinAlgError:  # a pole on the unit circle at w (an integrator at DC): |L| is infinite
            return complex(np.inf)

    def at_dc(self, lowest):
        """``L(1)``, or None where ``L`` has a pole at z = 1 (an integrator).  When ``I - A`` is
        singular through a mode ``L`` does not see, ``L`` at ``1e-6 lowest`` rad/s stands for it."""
        if self.A.shape[0] == 0:
            return self.d
        M = self.eye - self.A
        if np.linalg.cond(M) < 1e12:
            return complex(self.C @ np.linalg.solve(M, self.B) + self.d)
        value = self(1e-6 * lowest)
        return value if abs(value) < 1e8 else None


def _roots(f, w, values):
    """The roots of the real function ``f`` of frequency bracketed by sign changes of ``values``
    (``f`` on the grid ``w``), refined by Brent's method; a bracket whose ends ``f`` itself does
    not give opposite signs (a touch of zero within round-off) is its end nearer zero."""
    s = np.sign(values)
    out = [float(w[i]) for i in np.nonzero(s == 0)[0]]
    for i in np.nonzero(s[:-1] * s[1:] < 0)[0]:
        a, b = float(w[i]), float(w[i + 1])
        fa, fb = f(a), f(b)
        if fa * fb < 0:
            out.append(float(optimize.brentq(f, a, b, xtol=1e-12 * b, rtol=4 * np.finfo(float).eps)))
        else:
            out.append(a if abs(fa) <= abs(fb) else b)
    return sorted(set(out))


def loop_margins(L, *, omega=None, name="loop", description="") -> LoopMargins:
    """Classical gain, phase, delay and modulus margins of a discrete SISO loop transfer.

    ``L`` in the negative-feedback convention (the loop closes as ``1/(1 + L)``), as python-control's
    ``stability_margins`` takes it.  Crossings are bracketed on the grid ``omega`` (sign changes of
    ``Im L`` with ``Re L < 0``, and of ``|L| - 1``) and refined by Brent's method on ``L`` itself
    (relative tolerance 1e-12); DC (when ``L`` has no integrator) and the Nyquist frequency, where
    ``L`` is real, are phase-crossover candidates too (python-control leaves Nyquist out).  Two
    crossings closer than one grid step may be missed: the grid must resolve the loop (the
    default has 500 points, 2.7 % apart).

    Parameters
    ----------
    L : control.StateSpace or control.TransferFunction
        Discrete-time SISO loop transfer (``dt > 0``).
    omega : array_like, optional
        Frequencies, rad/s, increasing, at most Nyquist (default :func:`analysis_grid`).
    name, description : str, optional
        Stored on the result.

    Returns
    -------
    LoopMargins

    Raises
    ------
    InputError
        ``L`` not a discrete SISO python-control system.

    Examples
    --------
    >>> import control
    >>> m = loop_margins(control.tf([0.5], [1, -0.5], 0.1))   # 0.5/(z - 0.5): |L| <= 1
    >>> m.gain_margin, m.gain_crossovers
    (3.0, ())
    """
    A, B, C, D, Ts = _discrete_ss(L)
    if B.shape[1] != 1 or C.shape[0] != 1:
        raise InputError(f"loop_margins needs a SISO loop transfer; got {C.shape[0]} outputs and {B.shape[1]} inputs")
    nyq = np.pi / Ts
    w = analysis_grid(Ts) if omega is None else np.asarray(omega, float)
    if w.ndim != 1 or w.size < 2 or np.any(np.diff(w) <= 0) or w[0] <= 0 or w[-1] > nyq * (1 + 1e-12):
        raise InputError(f"omega must be increasing positive frequencies (rad/s) up to Nyquist {nyq:.6g}")
    f = _Siso(A, B, C, D, Ts)
    with single_blas_thread(0):
        lw = f.grid(w)[:, 0, 0]
    at_nyquist = abs(w[-1] - nyq) <= 1e-12 * nyq
    inner = slice(0, w.size - 1) if at_nyquist else slice(0, w.size)
    # phase crossovers: L real and negative
    w180 = [x for x in _roots(lambda x: f(x).imag, w[inner], lw.imag[inner]) if f(x).real < 0]
    dc = f.at_dc(w[0])
    if dc is not None and dc.real < 0:
        w180.insert(0, 0.0)
    if f(nyq).real < 0 and (not w180 or w180[-1] < nyq * (1 - 1e-9)):
        w180.append(float(nyq))
    gm = [1.0 / abs(f(x)) if abs(f(x)) > 0 else np.inf for x in w180]
    # gain crossovers: |L| = 1
    wc = _roots(lambda x: abs(f(x)) - 1.0, w, np.abs(lw) - 1.0)
    pm = [float(np.remainder(np.degrees(np.angle(f(x))), 360.0) - 180.0) for x in wc]
    # modulus margin: min |1 + L|, refined around the grid minimum
    dist = np.abs(1.0 + lw)
    i = int(np.argmin(dist))
    a, b = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    res = optimize.minimize_scalar(lambda x: abs(1.0 + f(x)), bounds=(a, b), method="bounded",
                                   options={"xatol": 1e-10 * b})
    sm, wsm = (float(res.fun), float(res.x)) if res.success and res.fun <= dist[i] else (float(dist[i]), float(w[i]))
    # selections
    if gm and not all(np.isinf(gm)):
        with np.errstate(divide="ignore"):  # a gain margin of 0 (|L| infinite at DC) is never the nearest
            k = int(np.argmin(np.abs(np.log(gm))))
        gain, w_gain = gm[k], w180[k]
    else:
        gain, w_gain = np.inf, np.nan
    up = [(g, x) for g, x in zip(gm, w180) if g > 1]
    lo = [(g, x) for g, x in zip(gm, w180) if g < 1]
    g_up, w_up = min(up) if up else (np.inf, np.nan)
    g_lo, w_lo = max(lo) if lo else (0.0, np.nan)
    if pm:
        k = int(np.argmin(np.abs(pm)))
        phase, w_phase = pm[k], wc[k]
        delays = [np.radians(np.remainder(p, 360.0)) / x for p, x in zip(pm, wc)]
        j = int(np.argmin(delays))
        delay, w_delay = float(delays[j]), wc[j]
    else:
        phase, w_phase, delay, w_delay = np.inf, np.nan, np.inf, np.nan
    # the closed loop 1/(1 + L): x+ = (A - B C/(1 + D)) x, judged on the modes L sees
    d = float(D[0, 0])
    if abs(1.0 + d) == 0:
        stable = False
    else:
        Ac = A - np.outer(B[:, 0], C[0]) / (1.0 + d)
        stable = not _visible_outside(Ac, B, C, np.linalg.eigvals(Ac)) if A.shape[0] else True
    poles = np.linalg.eigvals(A) if A.shape[0] else np.zeros(0)
    n_unstable = len(_visible_outside(A, B, C, poles[np.abs(poles) > 1 + 1e-6]))
    return LoopMargins(name, description, Ts, float(gain), float(w_gain), float(g_up), float(w_up), float(g_lo),
                       float(w_lo), float(phase), float(w_phase), delay, float(w_delay), sm, wsm,
                       tuple((float(x), float(g)) for x, g in zip(w180, gm)),
                       tuple((float(x), float(p)) for x, p in zip(wc, pm)), stable, n_unstable)


_ON_CIRCLE = 1e-10  # a pole this close to the unit circle is on it (an integrator, z = 1 to round-off)


def _visible_outside(A, B, C, poles, tol=1e-8):
    """The poles on (within 1e-10) or outside the unit circle that are both controllable from ``B``
    and observable from ``C`` (PBH: ``sigma_min([pI - A, B])`` and ``sigma_min([pI - A; C])``
    above ``tol`` times the matrices' scale); a mode the loop transfer cannot see is no pole of it."""
    scale = max(1.0, float(np.abs(A).max()))
    eye = np.eye(A.shape[0])
    out = []
    for p in poles[np.abs(poles) >= 1.0 - _ON_CIRCLE]:
        ctrb = np.linalg.svd(np.hstack((p * eye - A, B / max(np.abs(B).max(), 1e-300) * scale)), compute_uv=False)[-1]
        obsv = np.linalg.svd(np.vstack((p * eye - A, C / max(np.abs(C).max(), 1e-300) * scale)), compute_uv=False)[-1]
        if min(ctrb, obsv) > tol * scale:
            out.append(p)
    return out


# --------------------------------------------------------------------------- the analysis


@dataclass(frozen=True)
class FrequencyAnalysis:
    """The frequency-domain analysis of the nominal loop (module docstring).

    Attributes
    ----------
    T0 : float
        Sampling interval, seconds.
    frequencies : ndarray
        The grid, rad/s.
    reference : SingularValues
        Closed loop, references -> ``theta`` (and ``psi``).
    sensitivity, complementary : SingularValues
        Output sensitivity ``S`` and complementary sensitivity ``T`` at the measured outputs
        (signals in their own units, unscaled: a tilt-rate disturbance shows up in the wheel rates
        40 times over).
    input_sensitivity, input_complementary : SingularValues
        The same at the plant input, ``u1, u2`` (``d`` added to the duties: ``S_i`` is ``d -> u``
        at the plant, ``T_i = -(d -> u)`` at the controller); its peak is the inverse of the
        smallest modulus margin over every direction of the two duties.
    controller : SingularValues
        The controller's feedback part, measurements -> ``u1, u2``.
    margins : tuple of LoopMargins
        One per loop of :meth:`AnalysisLoop.loops`, in that order.
    dc_gain : float
        Static gain ``r_theta -> theta`` (1: no static error).
    bandwidth : dict
        ``tracked output -> rad/s``: the first frequency where ``|r -> output|`` falls below
        ``1/sqrt 2`` of its value at the grid's lowest frequency (Nyquist if it never does).
    spectral_radius : float
        Largest closed-loop pole modulus.
    loop : AnalysisLoop
        The loop analysed (not in :meth:`to_dict`).
    """

    T0: float
    frequencies: np.ndarray
    reference: SingularValues
    sensitivity: SingularValues
    complementary: SingularValues
    input_sensitivity: SingularValues
    input_complementary: SingularValues
    controller: SingularValues
    margins: tuple
    dc_gain: float
    bandwidth: dict
    spectral_radius: float
    loop: AnalysisLoop = field(repr=False, compare=False)

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1

    def margin(self, name) -> LoopMargins:
        """The :class:`LoopMargins` of loop ``name``."""
        for m in self.margins:
            if m.name == name:
                return m
        raise KeyError(f"no loop {name!r}; loops: {[m.name for m in self.margins]}")

    def summary(self) -> str:
        """What the report prints: stability, static gain, bandwidths, the peaks, every loop's margins."""
        bw = ", ".join(f"{k} {v:.3g} rad/s" for k, v in self.bandwidth.items())
        lines = [
            "frequency analysis of the nominal loop (identified models closed by the controller):",
            f"  closed loop: largest pole modulus {self.spectral_radius:.6f}"
            + ("" if self.stable else "  (NOT STABLE)") + f"; static gain r_theta -> theta {self.dc_gain:.6g}; "
            f"bandwidth {bw}",
            f"  peak |S| {self.sensitivity.peak:.3g} at {self.sensitivity.peak_frequency:.3g} rad/s, peak |T| "
            f"{self.complementary.peak:.3g} at {self.complementary.peak_frequency:.3g} rad/s (measured outputs, "
            f"unscaled); at the plant input {self.input_sensitivity.peak:.3g} at "
            f"{self.input_sensitivity.peak_frequency:.3g} rad/s and {self.input_complementary.peak:.3g} at "
            f"{self.input_complementary.peak_frequency:.3g} rad/s; "
            f"peak |r -> {', '.join(self.reference.outputs)}| {self.reference.peak:.3g} at "
            f"{self.reference.peak_frequency:.3g} rad/s; controller peak {self.controller.peak:.3g} at "
            f"{self.controller.peak_frequency:.3g} rad/s",
            "  margins, each loop broken at the plant input:",
            *(f"    {m.summary()}" for m in self.margins),
        ]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-able: ``singular_values`` (frequencies in rad/s, values absolute) and
        ``stability_margins`` per loop, as analysis.json holds them."""
        return {
            "T0": self.T0, "frequencies": self.frequencies.tolist(),
            "spectral_radius": self.spectral_radius, "stable": self.stable, "dc_gain_theta": self.dc_gain,
            "bandwidth": dict(self.bandwidth),
            "singular_values": {sv.name: sv.to_dict() for sv in
                                (self.reference, self.sensitivity, self.complementary, self.input_sensitivity,
                                 self.input_complementary, self.controller)},
            "stability_margins": {m.name: m.to_dict() for m in self.margins},
        }


def _bandwidth(w, g):
    below = np.nonzero(np.abs(g) < np.abs(g[0]) / np.sqrt(2))[0]
    return float(w[below[0]]) if below.size else float(w[-1])


def frequency_analysis(loop, *, omega=None) -> FrequencyAnalysis:
    """Singular values, sensitivities and classical margins of the nominal loop.

    Parameters
    ----------
    loop : AnalysisLoop or Cascade
        The loop (:func:`~sysid.analysis.loop.analysis_loop`), or a designed cascade to build it
        from its own models.
    omega : array_like, optional
        Frequencies, rad/s, increasing, up to Nyquist (default :func:`analysis_grid`, 500 points
        from 1e-3 rad/s).

    Returns
    -------
    FrequencyAnalysis
    """
    if not isinstance(loop, AnalysisLoop):
        loop = analysis_loop(loop)
    w = analysis_grid(loop.T0) if omega is None else np.asarray(omega, float)
    with single_blas_thread(0):
        y, refs, tracked = loop.measured, loop.references, loop.tracked
        d = [f"d_{n}" for n in y]
        outs = ["theta", "psi_dot"][:len(tracked)] + [f"{n}_meas" for n in y] + list(y) \
            + ["u1", "u2", "u1_ctrl", "u2_ctrl"]
        G = loop.evaluator(list(refs) + d + ["d_u1", "d_u2"], outs)(w)
        nt, ny, nr = len(tracked), len(y), len(refs)
        R = G[:, :nt, :nr]
        if "psi" in tracked:
            z = np.exp(1j * w * loop.T0)
            R[:, 1, :] *= (loop.T0 / (z - 1.0))[:, None]
        S = G[:, nt:nt + ny, nr:nr + ny]
        T = -G[:, nt + ny:nt + 2 * ny, nr:nr + ny]
        Si = G[:, nt + 2 * ny:nt + 2 * ny + 2, nr + ny:]
        Ti = -G[:, nt + 2 * ny + 2:, nr + ny:]
        ctl = loop.controller
        cols = [list(ctl.input_labels).index(n) for n in y]
        K = StateSpaceResponse(ctl.A, ctl.B[:, cols], ctl.C, ctl.D[:, cols], loop.T0)(w)
        margins = tuple(loop_margins(loop.loop_transfer(b.name), omega=w, name=b.name,
                                     description=b.description) for b in loop.loops())
    return FrequencyAnalysis(
        T0=loop.T0, frequencies=w.copy(),
        reference=_sv("reference", refs, tracked, w, R),
        sensitivity=_sv("sensitivity", [f"d_{n}" for n in y], y, w, S),
        complementary=_sv("complementary_sensitivity", [f"d_{n}" for n in y], y, w, T),
        input_sensitivity=_sv("input_sensitivity", ["d_u1", "d_u2"], ("u1", "u2"), w, Si),
        input_complementary=_sv("input_complementary_sensitivity", ["d_u1", "d_u2"], ("u1", "u2"), w, Ti),
        controller=_sv("controller", y, tuple(ctl.output_labels), w, K),
        margins=margins, dc_gain=float(loop.dc_gain()[0, 0]),
        bandwidth={name: _bandwidth(w, R[:, i, i]) for i, name in enumerate(tracked)},
        spectral_radius=loop.spectral_radius, loop=loop)
