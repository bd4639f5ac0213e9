"""Linear time-invariant numerics shared by the design, the analysis, the synthesis and the simulator.

- :mod:`.riccati`: the discrete Riccati equation, scaled, solved by a chain of solvers, refined
  by Newton's method and checked (:func:`solve_dare`).
- :mod:`.reduce`: discrete square-root balanced truncation with matched DC gain, unstable modes kept.
- :mod:`.minimal`: a plant made minimal before a design solves on it (stated tolerance, reported).
- :mod:`.modes`: PBH controllability and observability of each mode; the modes that make a
  Riccati problem ill posed, named in a failure's message.
"""

from .minimal import RTOL_HSV, MinimalPart, minimal_part
from .modes import Mode, describe_edge_modes, edge_modes, eigenvector_condition, modes
from .reduce import ReducedModel, balanced_reduction, hankel_singular_values
from .riccati import RTOL, SOLVERS, DareSolution, riccati_residual, solve_dare

__all__ = ["DareSolution", "solve_dare", "riccati_residual", "SOLVERS", "RTOL", "Mode", "modes", "edge_modes",
           "describe_edge_modes", "eigenvector_condition", "MinimalPart", "minimal_part", "RTOL_HSV", "ReducedModel",
           "balanced_reduction", "hankel_singular_values"]
