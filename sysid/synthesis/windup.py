r"""The anti-windup of a controller shown under saturation: a wheel-angle step beyond the duty limit.

Scenario (:func:`windup_demonstration`): the controller closed on the identified models
(:func:`sysid.analysis.time.identified_plant`, the ``thetadot_plant`` of its options) by
:func:`sysid.analysis.time.simulate_loop`, the duties clipped at ``u_limit`` at the plant's input.
The linear loop's peak duty grows in proportion to the step, so the largest step it takes without
saturating is ``s_lin = u_limit / peak|u|(unit step)`` (from one unsaturated run).  Each scenario
is a step of ``overdrive x s_lin`` at ``t_step``, run twice:

- anti-windup **on**: the controller's own runtime with saturation (``controller(saturate=True)``;
  for a synthesised controller the observer-based law ``x+ = A x + B y + L (v_applied - v)``, for the
  cascade its held integrators);
- anti-windup **off**: the linear controller (``controller(saturate=False)``), which never learns
  that the plant's duty was clipped -- its state winds up.

Both see the same clipped plant.  Metrics per run: overshoot (fraction of the step), 2 % settling
time (None: not settled in the run), peak ``|u|`` (applied, so at most ``u_limit``), the time
spent at the limit, the final error (fraction of the step) and whether the loop stayed bounded
(every output finite and no duty at the limit in the last second: a balancing robot whose linear
model diverges has fallen, and its duty stays at the limit).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError

__all__ = ["WindupRun", "WindupScenario", "WindupDemonstration", "windup_demonstration", "plot_windup"]


@dataclass(frozen=True)
class WindupRun:
    """One run of a scenario (module docstring).

    Attributes
    ----------
    anti_windup : bool
    overshoot : float or None
        Fraction of the step; None when the loop diverged.
    settling_time : float or None
        s after the step (2 % band); None when not settled within the run.
    peak_u : float
        Largest applied ``|u1|``, ``|u2|``, duty.
    time_saturated : float
        Time with a duty at the limit, s.
    final_error : float or None
        ``(r - theta) / step`` at the end; None when the loop diverged.
    bounded : bool
        Every output finite and no duty at the limit in the run's last second.
    t, theta, u : ndarray
        s, rad, duty (``u1``): the trajectory, for the figure.
    """

    anti_windup: bool
    overshoot: float | None
    settling_time: float | None
    peak_u: float
    time_saturated: float
    final_error: float | None
    bounded: bool
    t: np.ndarray
    theta: np.ndarray
    u: np.ndarray

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if k not in ("t", "theta", "u")}


@dataclass(frozen=True)
class WindupScenario:
    """A step of ``overdrive`` times the largest unsaturated one, with anti-windup on and off.

    Attributes
    ----------
    overdrive : float
    step : float
        rad.
    on, off : WindupRun
    """

    overdrive: float
    step: float
    on: WindupRun
    off: WindupRun

    @property
    def helps(self) -> bool:
        """Anti-windup on keeps the loop bounded and settles where off does not, or settles sooner with
        no more overshoot."""
        on, off = self.on, self.off
        if not on.bounded or on.settling_time is None:
            return False
        if not off.bounded or off.settling_time is None:
            return True
        return on.settling_time < off.settling_time and on.overshoot <= off.overshoot + 1e-9

    def to_dict(self) -> dict:
        return {"overdrive": self.overdrive, "step_rad": self.step, "anti_windup_on": self.on.to_dict(),
                "anti_windup_off": self.off.to_dict(), "anti_windup_helps": self.helps}


@dataclass(frozen=True)
class WindupDemonstration:
    """:func:`windup_demonstration`'s result.

    Attributes
    ----------
    linear_step_limit : float
        ``s_lin``: the largest step (rad) the linear loop takes with ``|u| <= u_limit``.
    u_limit : float
        duty.
    scenarios : tuple of WindupScenario
    anti_windup : str
        The controller's anti-windup law.
    """

    linear_step_limit: float
    u_limit: float
    scenarios: tuple
    anti_windup: str

    def to_dict(self) -> dict:
        return {"linear_step_limit_rad": self.linear_step_limit, "u_limit": self.u_limit,
                "anti_windup": self.anti_windup, "scenarios": [s.to_dict() for s in self.scenarios],
                "rule": "steps of overdrive x the largest unsaturated step on the identified models, the duty "
                        "clipped at u_limit; anti-windup off = the linear controller fed the same plant"}

    def summary(self) -> str:
        lines = [f"anti-windup under saturation (identified models, u_limit {self.u_limit:g}; steps beyond "
                 f"the largest unsaturated one, {self.linear_step_limit:.3g} rad):"]
        for s in self.scenarios:
            for r in (s.on, s.off):
                st = "not settled" if r.settling_time is None else f"settles in {r.settling_time:.2f} s"
                ov = "diverged" if r.overshoot is None else f"overshoot {100 * r.overshoot:.1f} %"
                lines.append(f"  {s.overdrive:g} x ({s.step:.3g} rad), anti-windup {'on ' if r.anti_windup else 'off'}: "
                             f"{ov}, {st}, saturated {r.time_saturated:.2f} s, peak |u| {r.peak_u:.3g}")
        return "\n".join(lines)


def _peak(u, u_limit):
    """Largest ``|u|`` over the finite samples: a diverged run's controller state overflows to NaN
    (its duty then sat at the limit), and analysis.json holds no NaN."""
    finite = np.isfinite(u)
    return float(np.max(np.abs(u[finite]))) if finite.any() else float(u_limit)


def _run(plant, controller, ref, *, u_limit, T0, t_step, step, anti_windup):
    from ..analysis.time import overshoot, settling_time, simulate_loop

    with np.errstate(over="ignore", invalid="ignore"):
        out = simulate_loop(plant, controller, ref, u_limit=u_limit)
    t = np.arange(len(ref)) * T0
    th, u = out["theta"], out["u1"]
    sig = np.stack([out[k] for k in ("theta", "theta_dot", "phi_dot")])
    sat = np.maximum(np.abs(out["u1"]), np.abs(out["u2"])) >= u_limit * (1 - 1e-12)
    tail = t >= t[-1] - 1.0
    bounded = bool(np.all(np.isfinite(sig)) and not np.any(sat[tail]))
    k = t >= t_step
    return WindupRun(
        anti_windup=anti_windup,
        overshoot=float(overshoot(th[k], start=0.0, target=step)) if bounded else None,
        settling_time=(settling_time(t, th, t_step=t_step, target=step, size=step) if bounded else None),
        peak_u=_peak(np.concatenate((out["u1"], out["u2"])), u_limit),
        time_saturated=float(np.sum(sat) * T0), final_error=float((step - th[-1]) / step) if bounded else None,
        bounded=bounded, t=t, theta=th, u=u)


def windup_demonstration(design, *, overdrive=(1.02, 1.05, 1.1), seconds: float = 20.0,
                         t_step: float = 0.5) -> WindupDemonstration:
    """Wheel-angle steps beyond the duty limit on the identified models, anti-windup on and off (module
    docstring).

    Parameters
    ----------
    design : SynthesizedController or Cascade
        Anything with ``models``, ``options`` (``u_limit``, ``thetadot_plant``), ``T0`` and
        ``controller(saturate=...)``.
    overdrive : sequence of float
        Each scenario's step in units of the largest unsaturated step (> 1).
    seconds : float
        Length of each run, s.
    t_step : float
        Instant of the step, s (``0 <= t_step < seconds``).

    Returns
    -------
    WindupDemonstration
    """
    from ..analysis.time import identified_plant, simulate_loop

    overdrive = tuple(float(x) for x in np.atleast_1d(overdrive))
    if not overdrive or not all(np.isfinite(x) and x > 1 for x in overdrive):
        raise InputError(f"overdrive must be numbers above 1 (steps beyond the largest unsaturated one), got "
                         f"{overdrive!r}")
    for name, v in (("seconds", seconds), ("t_step", t_step)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise InputError(f"{name} must be a number, got {v!r}")
    if not 0 <= t_step < seconds:
        raise InputError(f"need 0 <= t_step < seconds, got t_step = {t_step!r}, seconds = {seconds!r}")
    T0, u_limit = float(design.T0), float(design.options.u_limit)
    plant = identified_plant(design.models, thetadot_plant=getattr(design.options, "thetadot_plant", "motor"))
    n = int(round(seconds / T0))
    ref = np.zeros((n, 2))
    ref[int(round(t_step / T0)):, 0] = 1.0
    unit = simulate_loop(plant, design.controller(saturate=False), ref, u_limit=None)
    peak = float(np.max(np.abs(np.concatenate((unit["u1"], unit["u2"])))))
    if not peak > 0:
        raise InputError("the controller does not respond to a wheel-angle step: nothing saturates")
    s_lin = u_limit / peak
    scenarios = []
    for od in overdrive:
        step = od * s_lin
        runs = {aw: _run(plant, design.controller(saturate=aw), ref * step, u_limit=u_limit, T0=T0, t_step=t_step,
                         step=step, anti_windup=aw) for aw in (True, False)}
        scenarios.append(WindupScenario(od, step, runs[True], runs[False]))
    law = getattr(design, "anti_windup", None)
    if law is None:
        from .controller import ANTI_WINDUP

        law = ANTI_WINDUP if hasattr(design, "forward") else "the controller's own saturation handling"
    return WindupDemonstration(s_lin, u_limit, tuple(scenarios), law)


def plot_windup(demo: WindupDemonstration, *, scenario: int | None = None, axes=None):
    """Wheel angle and duty of one scenario, anti-windup on and off (matplotlib).

    Parameters
    ----------
    demo : WindupDemonstration
    scenario : int, optional
        Index into ``demo.scenarios``; default the first where anti-windup helps, else the first.
    axes : pair of matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    if axes is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(7.0, 4.8))
        axes = fig.subplots(2, 1, sharex=True)
    else:
        fig = axes[0].figure
    if scenario is None:
        scenario = next((i for i, s in enumerate(demo.scenarios) if s.helps), 0)
    if not 0 <= scenario < len(demo.scenarios):
        raise InputError(f"scenario must index the {len(demo.scenarios)} scenarios, got {scenario!r}")
    s = demo.scenarios[scenario]
    ax_t, ax_u = axes
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    for r, c in ((s.on, colors[0]), (s.off, colors[1])):
        label = f"anti-windup {'on' if r.anti_windup else 'off'}" + ("" if r.bounded else " (diverged)")
        keep = np.abs(r.theta) < 3 * abs(s.step)
        th = np.where(keep, r.theta, np.nan)
        ax_t.plot(r.t, th, color=c, label=label)
        ax_u.plot(r.t, np.where(keep, r.u, np.nan), color=c, label=label)
    ax_t.axhline(s.step, color="0.5", ls="--", lw=0.8, label="reference")
    ax_u.axhline(demo.u_limit, color="0.5", ls=":", lw=0.8)
    ax_u.axhline(-demo.u_limit, color="0.5", ls=":", lw=0.8)
    ax_t.set_ylabel("theta (rad)")
    ax_u.set_ylabel("u1 (duty)")
    ax_u.set_xlabel("time (s)")
    ax_t.set_title(f"Step of {s.overdrive:g} x the largest unsaturated one ({s.step:.3g} rad), limit "
                   f"+-{demo.u_limit:g}")
    ax_t.legend(loc="best", fontsize="small")
    ax_t.grid(True, alpha=0.3)
    ax_u.grid(True, alpha=0.3)
    return fig
