"""Model structure specifications and estimation options, validated once."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import OptionError, check_choice

__all__ = ["PolySpec", "PEMOptions", "INITIAL", "FOCUS", "OFFSETS"]

INITIAL = ("zero", "estimate")
FOCUS = ("prediction", "simulation")
OFFSETS = ("none", "estimate")


def _order(name, value, minimum=0):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise OptionError(f"order {name} must be an integer, got {value!r}")
    if value < minimum:
        raise OptionError(f"order {name} must be >= {minimum}, got {value}")
    return int(value)


@dataclass(frozen=True)
class PolySpec:
    """Orders of a polynomial model structure (idpoly convention).

    Parameters
    ----------
    structure : {"arx", "armax", "oe", "bj"}
    na, nb, nc, nd, nf : int
        Numbers of free coefficients of A, B, C, D, F (0 for polynomials the
        structure does not have).
    nk : int
        Input delay in samples (B has nk leading zeros).
    b_factor : tuple of float
        A known factor of B (coefficients in powers of q^-1, first one nonzero), e.g.
        ``(1.0, -1.0)`` for a zero at z = 1.  ``nb`` then counts the free coefficients of the
        other factor ``B'`` (B = q^-nk B' b_factor); :func:`~sysid.estimate.pem` fits ``B'`` on
        the input filtered by the factor and reports the model with the whole ``B``.  The
        default ``(1.0,)``: no known factor.
    """

    structure: str
    na: int = 0
    nb: int = 1
    nc: int = 0
    nd: int = 0
    nf: int = 0
    nk: int = 1
    b_factor: tuple = (1.0,)

    def __post_init__(self):
        check_choice("structure", self.structure, ("arx", "armax", "oe", "bj"))
        for name in ("na", "nb", "nc", "nd", "nf", "nk"):
            object.__setattr__(self, name, _order(name, getattr(self, name), 1 if name == "nb" else 0))
        allowed = {"arx": ("na", "nb"), "armax": ("na", "nb", "nc"), "oe": ("nb", "nf"),
                   "bj": ("nb", "nc", "nd", "nf")}[self.structure]
        for name in ("na", "nc", "nd", "nf"):
            if name not in allowed and getattr(self, name) != 0:
                raise OptionError(f"{self.structure.upper()} has no {name} (got {name}={getattr(self, name)})")
        try:
            f = tuple(float(c) for c in self.b_factor)
        except (TypeError, ValueError):
            raise OptionError(f"b_factor must be a sequence of numbers, got {self.b_factor!r}") from None
        if not f or not np.all(np.isfinite(f)) or f[0] == 0:
            raise OptionError(f"b_factor must be finite numbers with a nonzero first coefficient, got {self.b_factor!r}")
        object.__setattr__(self, "b_factor", f)

    @property
    def n_params(self):
        return self.na + self.nb + self.nc + self.nd + self.nf

    @property
    def max_lag(self):
        """Largest lag in the predictor's regressors."""
        return max(self.na, self.nb + self.nk - 1, self.nc, self.nd, self.nf, 1)

    # --- the parameter vector's layout: every method below follows slices() --------------------
    def slices(self):
        """dict polynomial letter -> slice of the parameter vector: ``[a, b, c, d, f]`` in that order.

        The one definition of the layout; :meth:`names`, :meth:`unpack` and :meth:`pack` follow it.
        """
        out, i = {}, 0
        for letter, n in zip("abcdf", (self.na, self.nb, self.nc, self.nd, self.nf)):
            out[letter] = slice(i, i + n)
            i += n
        return out

    def names(self):
        """Parameter names in the layout's order: ``("a1", ..., "b1", ..., "f<nf>")``."""
        return tuple(f"{letter}{i}" for letter, s in self.slices().items() for i in range(1, s.stop - s.start + 1))

    def unpack(self, theta):
        """Parameter vector -> ``(A, B, C, D, F)`` (B with its ``nk`` leading zeros, the others monic)."""
        theta = np.asarray(theta, float)
        return tuple(np.r_[np.zeros(self.nk) if letter == "b" else 1.0, theta[s]]
                     for letter, s in self.slices().items())

    def pack(self, A, B, C, D, F):
        """``(A, B, C, D, F)`` -> parameter vector (their free coefficients; the inverse of :meth:`unpack`)."""
        free = []
        for (letter, s), p in zip(self.slices().items(), (A, B, C, D, F)):
            first = self.nk if letter == "b" else 1  # after B's delay, after the others' leading 1
            free.append(np.asarray(p, float)[first : first + s.stop - s.start])
        return np.concatenate(free)


@dataclass(frozen=True)
class PEMOptions:
    """Options of the prediction-error search (in the spirit of MATLAB's ``armaxOptions``).

    Parameters
    ----------
    max_iter : int
        Maximum Levenberg-Marquardt iterations (default 50).
    tol : float or None
        Stop when a Gauss-Newton step predicts a relative loss decrease below
        ``tol``.  Default None: ``0.01 / N``, so the search stops when the step
        still to go is below 0.1 standard deviations of the estimate.  A given
        ``tol`` also stops the search when an iteration's actual relative
        decrease falls below it.
    initial : {"zero", "estimate"}
        Initial conditions of every segment: ``"zero"`` takes pre-sample
        signals and filter states as zero; ``"estimate"`` removes, in every
        iteration, the part of the prediction errors that the predictor's
        unknown initial state could explain (a least-squares estimate per
        segment, projected out of residuals and Jacobian).
    focus : {"prediction", "simulation"}
        ``"prediction"`` minimises one-step prediction errors of the whole
        model.  ``"simulation"`` first fits ``G`` by the output-error
        criterion, then the noise model with ``G`` fixed (not possible for an
        unstable ``G``).
    display : callable, optional
        Called with a one-line progress message each iteration (the library
        never prints).
    offsets : {"none", "estimate"}
        ``"estimate"``: every segment has unknown constant offsets (operating point),
        estimated jointly with the model and projected out like the initial states, i.e.
        the model is ``A (y - y0) = B/F (u - u0) + C/D e`` per segment.  With estimated
        initial states one output offset per segment holds them all (an input offset's
        response differs from an output offset's only by a transient that the initial
        states already hold); with ``initial="zero"`` both are estimated.  Unlike
        subtracting each segment's sample mean (``IOData.detrend``), this costs no accuracy
        on short closed-loop segments of an unstable plant, whose means are partly response.
        ``"none"`` (default, as MATLAB's estimators): the data are taken as they are.
    restarts : int
        At most this many restarts of the search from the converged model without a near
        pole-zero cancellation (default 2; 0 for a warm-started refit, whose start is already
        a good minimum).
    """

    max_iter: int = 50
    tol: float | None = None
    initial: str = "estimate"
    focus: str = "prediction"
    display: Callable[[str], None] | None = None
    offsets: str = "none"
    restarts: int = 2

    def __post_init__(self):
        check_choice("initial", self.initial, INITIAL)
        check_choice("focus", self.focus, FOCUS)
        check_choice("offsets", self.offsets, OFFSETS)
        if isinstance(self.restarts, bool) or not (isinstance(self.restarts, int) and self.restarts >= 0):
            raise OptionError(f"restarts must be a non-negative integer, got {self.restarts!r}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 0):
            raise OptionError(f"max_iter must be a non-negative integer, got {self.max_iter!r}")
        if self.tol is not None and not (isinstance(self.tol, (int, float)) and self.tol >= 0):
            raise OptionError(f"tol must be None or a non-negative number, got {self.tol!r}")
        if self.display is not None and not callable(self.display):
            raise OptionError("display must be a callable taking one string, or None")
