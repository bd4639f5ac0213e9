"""Analysis of designed loops.

- :mod:`.mu`: the structured singular value for block-diagonal complex uncertainty (one complex
  scalar per uncertain model, or full complex blocks): :func:`mu_upper` (D-scaling),
  :func:`mu_lower` (power iteration, with the destabilising perturbation) and
  :func:`mu_frequency` (both over frequency, the peak refined, a :class:`MuResult`).
- :mod:`.time`: time responses of the cascade (saturation and anti-windup included) on the
  identified models and on the nonlinear twin, with their metrics (:func:`time_responses`).
"""

from .mu import LowerBound, MuResult, UpperBound, mu_frequency, mu_lower, mu_upper
from .time import (ResponseMetrics, TimeAnalysis, TimeOptions, TimeResponse, identified_plant, overshoot,
                   plot_response, plot_time_responses, profile, settling_time, simulate_loop, simulate_twin,
                   step_metrics, time_responses)

__all__ = ["mu_upper", "mu_lower", "mu_frequency", "UpperBound", "LowerBound", "MuResult",
           "time_responses", "TimeOptions", "TimeAnalysis", "TimeResponse", "ResponseMetrics", "plot_response",
           "plot_time_responses", "simulate_loop", "simulate_twin", "identified_plant", "step_metrics",
           "overshoot", "settling_time", "profile"]
