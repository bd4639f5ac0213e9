"""Figures (matplotlib).

The library draws; it does not choose matplotlib's backend (the CLI selects its own, to write
files; a notebook keeps the one its user has).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_uncertainty"]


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
    if ax is None:
        import matplotlib.pyplot as plt  # here, not at the top: matplotlib costs ~0.4 s to import

        fig, ax = plt.subplots(figsize=(7, 4.2))
    else:
        fig = ax.figure
    w = weight.frequencies
    errors = weight.errors if weight.errors is not None else ()
    step = max(1, len(errors) // max_lines)
    for i, e in enumerate(errors[::step]):
        ax.loglog(w, np.maximum(e, 1e-12), color="0.75", lw=0.6,
                  label="sampled / refitted models" if i == 0 else None)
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
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
