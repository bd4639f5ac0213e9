"""Figures (matplotlib).

The library draws; it does not choose matplotlib's backend (the CLI selects its own, to write
files; a notebook keeps the one its user has).
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["plot_uncertainty", "fixed_margins", "grid"]


def fixed_margins(fig, *, left=0.85, right=0.2, bottom=0.5, top=0.35, gap=0.5):
    """Place a figure's axes with fixed margins in inches, instead of a layout engine.

    ``tight_layout`` (and ``constrained``) measure every text by drawing the whole figure once more:
    that doubled the cost of a figure.  Fixed margins fit the figures here, whose labels are short.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    left, right, bottom, top : float
        Margins, inches (top: room for a one-line title).
    gap : float
        Vertical space between stacked axes, inches (room for the upper one's x label or the lower
        one's title).
    """
    w, h = fig.get_size_inches()
    rows = max(1, len({round(ax.get_position().y0, 6) for ax in fig.axes}))
    axis = (h - top - bottom - gap * (rows - 1)) / rows
    fig.subplots_adjust(left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h,
                        hspace=gap / axis if rows > 1 else 0.2)
    return fig


_SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def _plain_log_label(label):
    """A log axis' mathtext label as plain text: ``$\\mathdefault{2\\times10^{-3}}$`` -> ``2×10⁻³``."""
    if not label.startswith("$\\mathdefault{"):
        return label
    label = label[len("$\\mathdefault{"):-2].replace("\\times", "\u00d7")
    return re.sub(r"\^\{(-?\d+)\}", lambda m: m.group(1).translate(_SUPERSCRIPT), label)


_LAZY = ("LogFormatter", "InView", "MinorLogGrid")


def __getattr__(name):
    """The classes of :func:`grid`, made on first use (matplotlib is imported only when something
    is drawn) as module attributes, so that the figures holding them pickle (a process map sends
    figures to its workers to render)."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if name not in globals():
        for cls in _classes():
            cls.__module__, cls.__qualname__ = __name__, cls.__name__
            globals()[cls.__name__] = cls
    return globals()[name]


def _classes():
    """Make :data:`_LAZY`'s classes (subclasses of matplotlib's)."""
    from matplotlib import ticker
    from matplotlib.collections import LineCollection

    class LogFormatter(ticker.LogFormatterSciNotation):
        """matplotlib's labels of a log axis (``10³``, ``2×10⁻¹``) as plain text rather than
        mathtext, whose parser cost more than the rest of a label."""

        def __call__(self, x, pos=None):
            return _plain_log_label(super().__call__(x, pos))

    class InView(ticker.Locator):
        """A locator's ticks inside the view only.  matplotlib makes a tick (two lines and two
        texts) for every location its locator returns, a decade or a step beyond the view
        included, and then draws those inside: a third of the ticks were made for nothing.

        On a log axis (``log``) a view holding fewer than two decades is ticked at the multiples
        of the decades matplotlib would label as minor ticks (there are none, see :func:`grid`)
        and, with fewer than two of those either, linearly."""

        def __init__(self, locator, *, log):
            self.locator, self.log = locator, log

        def set_axis(self, axis):
            super().set_axis(axis)
            self.locator.set_axis(axis)

        def __call__(self):
            lo, hi = sorted(self.axis.get_view_interval())
            locs = np.asarray(self.locator(), float)
            if self.log and lo > 0 and self._shown(locs, lo, hi).sum() < 2:
                subs = (1.0, 2.0, 3.0, 4.0, 6.0) if np.log10(hi / lo) > 0.4 else np.arange(1.0, 10.0)
                locs = ticker.LogLocator(subs=subs).tick_values(lo, hi)
                if self._shown(locs, lo, hi).sum() < 2:
                    locs = ticker.AutoLocator().tick_values(lo, hi)
            return locs[self._shown(locs, lo, hi)]

        def _shown(self, locs, lo, hi):
            """Where ``locs`` lie within [lo, hi] up to rounding, in the axis' scale (as matplotlib
            picks the ticks it draws)."""
            with np.errstate(invalid="ignore", divide="ignore"):
                t = self.axis.get_transform()
                a, b = t.transform(np.array([lo, hi]))
                v = t.transform(locs)
            tol = 1e-6 * abs(b - a)
            return (v >= a - tol) & (v <= b + tol)

        def tick_values(self, vmin, vmax):
            return self.locator.tick_values(vmin, vmax)

        def view_limits(self, vmin, vmax):
            return self.locator.view_limits(vmin, vmax)

        def nonsingular(self, v0, v1):
            return self.locator.nonsingular(v0, v1)

    class MinorLogGrid(LineCollection):
        """Lines across the axes at 2 .. 9 times each decade of ``axis``' view (placed when drawn)."""

        def __init__(self, axis, **kwargs):
            super().__init__([], **kwargs)
            self.axis = axis

        def draw(self, renderer):
            lo, hi = sorted(self.axis.get_view_interval())
            if lo > 0 and np.isfinite(hi):
                decades = 10.0 ** np.arange(np.floor(np.log10(lo)), np.ceil(np.log10(hi)) + 1)
                at = (decades[:, None] * np.arange(2, 10)).ravel()
                at = at[(at > lo) & (at < hi)]
                x = self.axis.axis_name == "x"
                self.set_segments([[(v, 0.0), (v, 1.0)] if x else [(0.0, v), (1.0, v)] for v in at])
                super().draw(renderer)

    return LogFormatter, InView, MinorLogGrid


def _minor_log_grid(ax, axis, style):
    """The minor grid lines of a log axis (2 .. 9 times each decade) as one line collection placed
    at draw time from the view limits: the same lines as matplotlib's minor grid, without its
    minor ticks (each made of two lines and two texts, made and drawn one by one: the larger part
    of a log axis' cost)."""
    import matplotlib as mpl

    rc = mpl.rcParams
    lines = __getattr__("MinorLogGrid")(
        axis, transform=ax.get_xaxis_transform() if axis is ax.xaxis else ax.get_yaxis_transform(),
        colors=style.get("color", rc["grid.color"]), linestyles=style.get("ls", rc["grid.linestyle"]),
        linewidths=style.get("lw", rc["grid.linewidth"]), alpha=style.get("alpha", rc["grid.alpha"]),
        zorder=1.5 if rc["axes.axisbelow"] == "line" else 0.5, snap=True)
    ax.add_collection(lines, autolim=False)


def grid(ax, **style):
    """``ax.grid(True, which="both", **style)``, at a fraction of its cost, the same lines and labels.

    Every axis is ticked inside its view only; a log axis gets no minor ticks (its minor grid
    lines are one collection, :func:`_minor_log_grid`) and plain-text labels rather than mathtext
    (:class:`LogFormatter`).  Call it once the axes' scales are set (setting a scale brings
    back matplotlib's ticks); a linear axis has no minor ticks, so only its major grid is drawn,
    as by ``ax.grid``.

    Parameters
    ----------
    ax : matplotlib Axes
    **style
        Line properties of the grid: ``lw``, ``alpha``, ``color``, ``ls``.

    Returns
    -------
    ax
    """
    from matplotlib import ticker

    in_view = __getattr__("InView")
    ax.grid(True, which="major", **style)
    for axis in (ax.xaxis, ax.yaxis):
        log = axis.get_scale() == "log"
        if not isinstance(axis.get_major_locator(), in_view):  # else an axis shared with one done
            axis.set_major_locator(in_view(axis.get_major_locator(), log=log))
        if log:
            axis.set_major_formatter(__getattr__("LogFormatter")())
            axis.set_minor_locator(ticker.NullLocator())
            _minor_log_grid(ax, axis, style)
    return ax


def plot_uncertainty(weight, *, title="", ax=None, max_lines=60):
    """Relative (or additive) model errors, their envelope and |W| over frequency.

    With a structural part (a weight from estimation data) the plot shows the variance part,
    the model error model's estimate and bound, their sum (the covered envelope) and |W|.

    Parameters
    ----------
    weight : UncertaintyWeight
        From :func:`sysid.uncertainty.uncertainty`; its ``errors`` (the sampled and refitted
        models' errors, one row each) are drawn when it has them.
    title : str
    ax : matplotlib Axes, optional
    max_lines : int
        At most this many individual error curves are drawn.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if ax is None:  # without pyplot (no backend), as the model figures: it may be drawn in a worker process
        from matplotlib.figure import Figure  # here, not at the top: matplotlib costs ~0.4 s to import

        fig = Figure(figsize=(7, 4.2))
        ax = fig.subplots()
    else:
        fig = ax.figure
    own = ax is fig.axes[0] and len(fig.axes) == 1
    w = weight.frequencies
    errors = weight.errors if weight.errors is not None else ()
    step = max(1, len(errors) // max_lines)
    if len(errors):  # one collection, drawn in one pass (60 separate lines cost a third of the figure)
        from matplotlib.collections import LineCollection

        ax.set_xscale("log")
        ax.set_yscale("log")
        curves = [np.column_stack((w, np.maximum(e, 1e-12))) for e in errors[::step]]
        ax.add_collection(LineCollection(curves, colors="0.75", linewidths=0.6, label="sampled / refitted models"),
                          autolim=False)
        ax.update_datalim(np.vstack(curves))  # the curves' own points: no limits carried from other figures
    structure = weight.structure_envelope
    if structure is None:
        ax.loglog(w, weight.envelope, color="C0", lw=1.8, label=f"envelope ({weight.confidence:g} quantile)")
    else:
        ax.loglog(w, weight.variance_envelope, color="C0", lw=1.2,
                  label=f"variance part ({weight.confidence:g} quantile)")
        ax.loglog(w, np.maximum(weight.model_error, 1e-12), color="C2", lw=0.9, ls=":",
                  label="model error model |G_err|")
        ax.loglog(w, np.maximum(structure, 1e-12), color="C2", lw=1.2, ls="-.",
                  label=f"structural part (|G_err| + {weight.confidence:g} bound)")
        ax.loglog(w, weight.envelope, color="k", lw=1.8, label="envelope = variance + structure")
    ax.loglog(w, weight.magnitude(w), color="C3", lw=1.8, ls="--",
              label=f"|W| ({weight.domain}, order {weight.order})")
    ax.set_xlabel("frequency [rad/s]")
    ax.set_ylabel("|G - G0| / |G0|" if weight.kind == "multiplicative" else "|G - G0|")
    ax.set_title(title or f"{weight.kind} uncertainty")
    ax.autoscale_view()
    grid(ax, alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    if own:
        fixed_margins(fig)
    return fig
