"""identify's figures as the work units of a process map (:mod:`sysid.parallel`): each unit draws
its figures and renders them to PNG bytes where the map runs it, a worker of ``--jobs`` or this
process, so that neither the drawing nor the figures travel between processes.

A unit takes one picklable task and returns ``{file name: PNG bytes}``; the bytes are the same
wherever it runs.
"""

from __future__ import annotations

from ..io.output import figure_png
from .figures import plot_uncertainty
from .model_figures import figures_of_model

__all__ = ["model_pngs", "uncertainty_pngs"]


def model_pngs(task):
    """One model's residual, Bode and pole-zero figures (task: :func:`~sysid.report.model_figures.model_figure_task`)."""
    return {name: figure_png(fig) for name, fig in figures_of_model(task).items()}


def uncertainty_pngs(task):
    """One uncertainty weight's figure; task: ``(file name, UncertaintyWeight, title)``."""
    name, weight, title = task
    return {name: figure_png(plot_uncertainty(weight, title=title))}
