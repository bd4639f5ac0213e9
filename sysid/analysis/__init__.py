"""Analysis of designed loops.

- :mod:`.mu`: the structured singular value for block-diagonal complex uncertainty (one complex
  scalar per uncertain model, or full complex blocks): :func:`mu_upper` (D-scaling),
  :func:`mu_lower` (power iteration, with the destabilising perturbation) and
  :func:`mu_frequency` (both over frequency, the peak refined, a :class:`MuResult`).
"""

from .mu import LowerBound, MuResult, UpperBound, mu_frequency, mu_lower, mu_upper

__all__ = ["mu_upper", "mu_lower", "mu_frequency", "UpperBound", "LowerBound", "MuResult"]
