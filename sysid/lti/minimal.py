"""A plant's realisation made minimal before a design solves on it, with a stated tolerance.

An identified model of a balancing robot may hold modes that its input and its noise nearly
cannot reach, or that its output nearly does not see (a slow pole beside the double zero near
``z = 1``, a mode the fit cancels): they change no transfer function but make the design's
Riccati and Lyapunov equations ill posed.  :func:`minimal_part` removes the stable ones whose
Hankel singular value is below ``rtol`` times the largest (or times the unstable part's size
``|B_u| |C_u|`` when that is larger; balanced truncation of the stable part,
:func:`sysid.design.reduce.balanced_reduction`; the unstable modes are kept as they are) and
refuses, with :class:`~sysid.errors.NumericalError`, a plant whose unstable mode the input
nearly cannot reach (no controller can stabilise it reliably).  What it removed is reported
(:class:`MinimalPart`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import NumericalError
from .modes import WEAK, modes
from .reduce import _split_unstable, balanced_reduction, hankel_singular_values

__all__ = ["MinimalPart", "minimal_part", "RTOL_HSV"]

RTOL_HSV = 1e-9  # stable states with a relative Hankel singular value below this are removed
GAP = 100.0  # ... when the kept ones are at least this factor above them (otherwise they are kept)


@dataclass(frozen=True)
class MinimalPart:
    """The realisation a design solves on and what was removed to get it.

    Attributes
    ----------
    A, B, C : ndarray
        The (minimal) realisation; ``B`` holds every input the design uses (control and noise).
    removed : int
        Stable states removed (relative Hankel singular value below ``tolerance``).
    tolerance : float
    smallest_hsv_kept : float
        Smallest relative Hankel singular value of the stable part that was kept (1 with no stable part).
    n_unstable : int
        Modes on or outside the unit circle, kept unchanged.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    removed: int
    tolerance: float
    smallest_hsv_kept: float
    n_unstable: int

    def to_dict(self) -> dict:
        return {"states": int(self.A.shape[0]), "removed_states": self.removed, "removal_tolerance": self.tolerance,
                "smallest_relative_hsv_kept": self.smallest_hsv_kept, "unstable_modes": self.n_unstable}


def minimal_part(A, B, C, *, Ts, controls=1, rtol=RTOL_HSV, what="the plant") -> MinimalPart:
    """``(A, B, C)`` without its numerically uncontrollable or unobservable stable states.

    Parameters
    ----------
    A, B, C : array_like
        ``(n, n)``, ``(n, m)`` (all inputs: the first ``controls`` columns are the control
        inputs, the rest noise), ``(p, n)``; no feedthrough.
    Ts : float
        Sampling period, s.
    controls : int
        Leading columns of ``B`` that are control inputs: every unstable mode must be reachable
        from them.
    rtol : float
        Relative Hankel singular value below which a stable state is removed.
    what : str
        The plant's name, for the message.

    Raises
    ------
    NumericalError
        An unstable mode that the control input nearly cannot reach (relative PBH measure below
        :data:`sysid.lti.modes.WEAK`), or that the output nearly does not see.
    """
    A, B, C = (np.atleast_2d(np.asarray(x, float)) for x in (A, B, C))
    (As, Bs, Cs), (Au, Bu, Cu) = _split_unstable(A, B, C)
    nu = Au.shape[0]
    if nu:
        for m in modes(Au, Bu[:, :controls], Cu, Ts=Ts):
            if m.controllability < WEAK or m.observability < WEAK:
                lost = "reach" if m.controllability < WEAK else "see"
                raise NumericalError(
                    f"{what}: its unstable mode {m.describe()} is one the input can nearly not {lost}, so no "
                    "controller stabilises it reliably. The model is unlikely to be the robot's: refit it (a lower "
                    "order, or without the held zero: --no-tilt-zero) from longer or better excited logs.",
                    problem=what, details={"mode": m.to_dict()})
    hsv = hankel_singular_values(As, Bs, Cs) if As.shape[0] else np.zeros(0)
    # the scale the stable states are measured against: the stable part's largest Hankel singular
    # value, or the unstable part's input-output size when that is larger (a stable part that is
    # all unobservable has no Hankel singular value above zero)
    scale = max(float(hsv[0]) if hsv.size else 0.0,
                float(np.linalg.norm(Bu, 2) * np.linalg.norm(Cu, 2)) if nu else 0.0)
    if not hsv.size or scale <= 0:
        return MinimalPart(A, B, C, 0, rtol, 1.0, nu)
    keep = int(np.sum(hsv > rtol * scale))
    # only across a clear gap: a Hankel singular value near the tolerance (without a gap of GAP to the
    # next) is kept with everything above it, so that round-off cannot decide whether a state is removed
    while 0 < keep < hsv.size and hsv[keep] > 0 and hsv[keep - 1] < GAP * hsv[keep]:
        keep += 1
    smallest = float(hsv[keep - 1] / scale) if keep else 1.0
    if keep == As.shape[0]:
        return MinimalPart(A, B, C, 0, rtol, smallest, nu)
    red = balanced_reduction(A, B, C, np.zeros((C.shape[0], B.shape[1])), keep + nu, Ts=Ts, method="truncate")
    return MinimalPart(red.A, red.B, red.C, As.shape[0] - keep, rtol, smallest, nu)
