"""Figures of the frequency-domain and robust-stability analysis (the paper's figures 4-7).

Every function returns a :class:`matplotlib.figure.Figure` and leaves the backend alone (the CLI
selects ``Agg``; a notebook keeps its own).  Frequencies are in rad/s on a log axis, gains in dB
(``20 log10`` of the absolute singular value or ``|L|``), phases in degrees, mu unitless.

- :func:`plot_singular_values`: the closed loop from the references and the controller (figure 4);
- :func:`plot_sensitivity`: the largest singular values of ``S`` and ``T`` at the measured
  outputs and at the plant input (figures 5-6);
- :func:`plot_margins`: each loop broken at the plant input, ``|L|`` and its phase with the gain
  and phase crossovers marked;
- :func:`plot_mu`: the upper and lower bound of mu, the line mu = 1, the peak, the bands where
  mu >= 1 shaded (figure 7).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .loop import StateSpaceResponse

__all__ = ["plot_singular_values", "plot_sensitivity", "plot_margins", "plot_mu", "loop_responses", "db"]


def db(x):
    """``20 log10 |x|`` (dB); -inf where ``x`` is 0."""
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(np.abs(np.asarray(x)))


def _subplots(*args, **kwargs):
    import matplotlib.pyplot as plt  # here, not at the top: matplotlib costs ~0.4 s to import

    return plt.subplots(*args, **kwargs)


def _finish(fig, axes):
    from ..report.figures import fixed_margins, grid

    for ax in axes:
        grid(ax, lw=0.3)
        ax.legend(fontsize=7, loc="best")
    return fixed_margins(fig, gap=0.6)


def _nyquist(ax, T0):
    ax.axvline(np.pi / T0, color="0.5", lw=0.8, ls=":", label=f"Nyquist {np.pi / T0:.4g} rad/s")


def _sv_lines(ax, sv, what):
    """Every singular value of ``sv`` in dB, the largest solid and labelled."""
    for i in range(sv.values.shape[1]):
        ax.semilogx(sv.frequencies, db(sv.values[:, i]), color=f"C{i}", lw=1.4 if i == 0 else 1.0,
                    label=f"sigma_{i + 1}({what})", gid=f"{sv.name}:{i}")


def plot_singular_values(fa):
    """Singular values of the closed loop from the references to the tracked outputs and of the
    controller's feedback part, in dB against frequency (rad/s).

    Parameters
    ----------
    fa : FrequencyAnalysis

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: references, controller.  Each curve's ``gid`` is ``"<name>:<index>"`` with
        ``name`` the :class:`SingularValues` name (``reference``, ``controller``).
    """
    fig, (ax_r, ax_k) = _subplots(2, 1, sharex=True, figsize=(7.5, 6.5))
    ref, ctl = fa.reference, fa.controller
    _sv_lines(ax_r, ref, f"{', '.join(ref.inputs)} -> {', '.join(ref.outputs)}")
    ax_r.axhline(0.0, color="k", lw=0.8, ls="--", label="0 dB")
    ax_r.set_ylabel("singular value [dB]")
    ax_r.set_title(f"closed loop from the references ({', '.join(ref.inputs)} -> {', '.join(ref.outputs)}); "
                   f"static gain r_theta -> theta {fa.dc_gain:.4g}", fontsize=9)
    _sv_lines(ax_k, ctl, "K")
    ax_k.set_ylabel("singular value [dB]")
    ax_k.set_xlabel("frequency [rad/s]")
    ax_k.set_title(f"controller, measurements ({', '.join(ctl.inputs)}) -> {', '.join(ctl.outputs)}", fontsize=9)
    for ax in (ax_r, ax_k):
        _nyquist(ax, fa.T0)
    return _finish(fig, (ax_r, ax_k))


def plot_sensitivity(fa):
    """Largest singular values of the sensitivity ``S`` and the complementary sensitivity ``T``
    at the measured outputs and at the plant input (``u1, u2``), in dB against rad/s.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: outputs, plant input.  Curve ``gid``: ``sensitivity``, ``complementary_sensitivity``,
        ``input_sensitivity``, ``input_complementary_sensitivity``.
    """
    fig, (ax_o, ax_i) = _subplots(2, 1, sharex=True, figsize=(7.5, 6.5))
    for ax, (s, t), where in ((ax_o, (fa.sensitivity, fa.complementary), "measured outputs"),
                              (ax_i, (fa.input_sensitivity, fa.input_complementary), "plant input u1, u2")):
        for sv, sym, c in ((s, "S", "C0"), (t, "T", "C1")):
            ax.semilogx(sv.frequencies, db(sv.values[:, 0]), color=c, lw=1.4, gid=sv.name,
                        label=f"max sigma({sym}), peak {sv.peak:.3g} ({db(sv.peak):.1f} dB) at "
                              f"{sv.peak_frequency:.3g} rad/s")
            ax.plot([sv.peak_frequency], [db(sv.peak)], "o", color=c, ms=4)
        ax.axhline(0.0, color="k", lw=0.8, ls="--", label="0 dB")
        _nyquist(ax, fa.T0)
        ax.set_ylabel("largest singular value [dB]")
        ax.set_title(f"sensitivity S and complementary sensitivity T at the {where}", fontsize=9)
    ax_i.set_xlabel("frequency [rad/s]")
    return _finish(fig, (ax_o, ax_i))


def loop_responses(fa) -> dict:
    """Loop name -> ``L(e^{j w T0})`` on ``fa.frequencies`` (complex), for each loop of ``fa.margins``
    broken at the plant input (negative-feedback convention)."""
    from .frequency import _discrete_ss

    out = {}
    for m in fa.margins:
        A, B, C, D, Ts = _discrete_ss(fa.loop.loop_transfer(m.name))
        out[m.name] = StateSpaceResponse(A, B, C, D, Ts)(fa.frequencies)[:, 0, 0]
    return out


def plot_margins(fa):
    """Bode plot of every loop broken at the plant input: ``|L|`` in dB and its phase in degrees
    (wrapped to [-360, 0), so a phase crossover is at -180), gain crossovers (``|L| = 1``) marked
    ``o`` with their phase margin, phase crossovers marked ``x`` at ``1 / gain margin``.

    Returns
    -------
    matplotlib.figure.Figure
        Two axes: magnitude, phase.  Curve ``gid``: ``"<loop>:magnitude"``, ``"<loop>:phase"``;
        the markers ``"<loop>:gain_crossovers"`` and ``"<loop>:phase_crossovers"``.
    """
    if not fa.margins:
        raise InputError("plot_margins: the analysis has no loop margins")
    responses = loop_responses(fa)
    fig, (ax_m, ax_p) = _subplots(2, 1, sharex=True, figsize=(7.5, 7.0))
    w = fa.frequencies
    for i, m in enumerate(fa.margins):
        c = f"C{i}"
        L = responses[m.name]
        phase = np.remainder(np.degrees(np.angle(L)), 360.0) - 360.0
        shown = phase.copy()
        shown[1:][np.abs(np.diff(phase)) > 180.0] = np.nan  # no vertical stroke where the phase wraps
        pm = "; ".join(f"PM {p:.0f} deg" for _, p in m.gain_crossovers) or "no gain crossover"
        ax_m.semilogx(w, db(L), color=c, lw=1.2, gid=f"{m.name}:magnitude", label=f"{m.name}: {pm}")
        ax_p.semilogx(w, shown, color=c, lw=1.2, gid=f"{m.name}:phase", label=m.name)
        gc = [(x, p) for x, p in m.gain_crossovers if x > 0]
        pc = [(x, g) for x, g in m.phase_crossovers if x > 0 and 0 < g < np.inf]
        ax_m.plot([x for x, _ in gc], [0.0] * len(gc), "o", color=c, ms=5, gid=f"{m.name}:gain_crossovers")
        ax_m.plot([x for x, _ in pc], [-db(g) for _, g in pc], "x", color=c, ms=6, gid=f"{m.name}:phase_crossovers")
        ax_p.plot([x for x, _ in gc], [p - 180.0 for _, p in gc], "o", color=c, ms=5)
        ax_p.plot([x for x, _ in pc], [-180.0] * len(pc), "x", color=c, ms=6)
    ax_m.axhline(0.0, color="k", lw=0.8, ls="--", label="|L| = 1 (0 dB)")
    ax_p.axhline(-180.0, color="k", lw=0.8, ls="--", label="-180 deg")
    ax_m.set_ylabel("|L| [dB]")
    ax_p.set_ylabel("phase of L [deg]")
    ax_p.set_yticks(np.arange(-360, 1, 90))
    ax_p.set_xlabel("frequency [rad/s]")
    ax_m.set_title("loops broken at the plant input: o gain crossover (phase margin), x phase crossover "
                   "(gain margin)", fontsize=9)
    return _finish(fig, (ax_m, ax_p))


def plot_mu(rs):
    """Upper and lower bound of the structured singular value against frequency, the line mu = 1,
    the peak of the upper bound annotated, and the bands where mu >= 1 shaded.

    Parameters
    ----------
    rs : RobustStability

    Returns
    -------
    matplotlib.figure.Figure
        One axis; curve ``gid``: ``mu_upper``, ``mu_lower``, ``mu_one`` (the line mu = 1),
        ``mu_peak`` (the marker).
    """
    fig, ax = _subplots(figsize=(7.5, 4.5))
    w = rs.frequencies
    ax.semilogx(w, rs.upper, color="C0", lw=1.4, gid="mu_upper", label="mu upper bound (D-scaling)")
    ax.semilogx(w, rs.lower, color="C1", lw=1.0, ls="--", gid="mu_lower", label="mu lower bound (power iteration)")
    ax.axhline(1.0, color="k", lw=0.9, ls=":", gid="mu_one", label="mu = 1")
    for k, (lo, hi) in enumerate(rs.mu_band):
        ax.axvspan(lo, hi, color="C3", alpha=0.15, lw=0, label="mu >= 1" if k == 0 else None)
    ax.plot([rs.mu_peak_frequency], [rs.mu_peak], "o", color="C0", ms=6, gid="mu_peak",
            label=f"peak {rs.mu_peak:.3g} at {rs.mu_peak_frequency:.3g} rad/s")
    ax.annotate(f"mu peak {rs.mu_peak:.3g}\nat {rs.mu_peak_frequency:.3g} rad/s", (rs.mu_peak_frequency, rs.mu_peak),
                xytext=(12, 6), textcoords="offset points", fontsize=8)
    ax.set_ylim(bottom=0.0, top=max(1.1, 1.15 * float(np.nanmax(rs.upper))))
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("mu [-]")
    ax.set_title(f"robust stability for the identified uncertainty: robust margin 1/peak = {rs.robust_margin:.3g}"
                 f"\nuncertain models: {', '.join(rs.channels)}", fontsize=9)
    return _finish(fig, (ax,))
