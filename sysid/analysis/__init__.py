"""Analysis of designed loops.

- :mod:`.mu`: the structured singular value for block-diagonal complex uncertainty (one complex
  scalar per uncertain model, or full complex blocks): :func:`mu_upper` (D-scaling),
  :func:`mu_lower` (power iteration, with the destabilising perturbation) and
  :func:`mu_frequency` (both over frequency, the peak refined, a :class:`MuResult`).
- :mod:`.loop`: the closed loop of the identified models and the controller with named signals
  (perturbation channels for every uncertain model), loops broken at the plant input.
- :mod:`.frequency`: singular values (references, S, T, the controller) and classical margins.
- :mod:`.robust`: the M-Delta form with the uncertainty weights and mu over frequency.
- :mod:`.family`: the controller closed on perturbed copies of a twin robot (every physical
  parameter scaled by U[1 - s, 1 + s], a longer actuation delay): fractions stable.
- :mod:`.time`: time responses of the cascade (saturation and anti-windup included) on the
  identified models and on the nonlinear twin, with their metrics (:func:`time_responses`).
"""

from .document import analysis_document
from .family import PHYSICAL_PARAMETERS, FamilyRobustness, SpreadResult, family_robustness, perturbed_robot
from .frequency import (FrequencyAnalysis, LoopMargins, SingularValues, analysis_grid, frequency_analysis,
                        loop_margins, singular_values)
from .loop import LOOPS, AnalysisLoop, LoopBreak, StateSpaceResponse, analysis_loop, controller_system, ss_response
from .mu import LowerBound, MuResult, UpperBound, mu_frequency, mu_lower, mu_upper
from .robust import MuGroup, RobustStability, robust_stability, weight_response
from .time import (ResponseMetrics, TimeAnalysis, TimeOptions, TimeResponse, identified_plant, overshoot,
                   plot_response, plot_time_responses, profile, settling_time, simulate_loop, simulate_twin,
                   step_metrics, time_responses)

__all__ = ["analysis_document", "family_robustness", "FamilyRobustness", "SpreadResult", "perturbed_robot",
           "PHYSICAL_PARAMETERS", "analysis_loop", "AnalysisLoop", "LoopBreak", "LOOPS", "StateSpaceResponse", "ss_response",
           "controller_system", "frequency_analysis", "FrequencyAnalysis", "LoopMargins", "SingularValues",
           "analysis_grid", "loop_margins", "singular_values", "robust_stability", "RobustStability", "MuGroup",
           "weight_response",
           "mu_upper", "mu_lower", "mu_frequency", "UpperBound", "LowerBound", "MuResult",
           "time_responses", "TimeOptions", "TimeAnalysis", "TimeResponse", "ResponseMetrics", "plot_response",
           "plot_time_responses", "simulate_loop", "simulate_twin", "identified_plant", "step_metrics",
           "overshoot", "settling_time", "profile"]
