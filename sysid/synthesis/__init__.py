"""Robust synthesis beside the cascade (issue 16): H-infinity and mu (D-K iteration) controllers from the
identified models and their uncertainty weights, with the cascade's controller.json contract.

Needs slycot (``pip install slycot``, or the ``synthesis`` extra): python-control's H-infinity
routines call SLICOT through it.  See :mod:`sysid.synthesis.plant` (the generalised plants and the
performance rule), :mod:`sysid.synthesis.hinf` (the w-plane synthesis and its checks),
:mod:`sysid.synthesis.dk` (D-K iteration, D-scaling fits) and :mod:`sysid.synthesis.controller`
(:func:`synthesize`, reduction, anti-windup, the controller object) and :mod:`sysid.synthesis.windup`
(the anti-windup shown under saturation).
"""

from .controller import ALLOWANCE_FORMS, ANTI_WINDUP, METHODS, SynthesizedController, SynthesizedRuntime, synthesize
from .dk import DKResult, dk_iteration, fit_dscale, refine_dscales
from .hinf import HinfResult, hinf_controller, hinf_controllers, optimal_gamma
from .plant import (DesignUncertainty, PerformanceRule, Problem, actuator_weight, covering_weight, design_weights,
                    forward_problem, yaw_problem)
from .windup import WindupDemonstration, plot_windup, windup_demonstration

__all__ = ["ALLOWANCE_FORMS", "ANTI_WINDUP", "METHODS", "SynthesizedController", "SynthesizedRuntime", "synthesize",
           "DKResult", "dk_iteration", "fit_dscale", "refine_dscales", "HinfResult", "hinf_controller",
           "hinf_controllers", "optimal_gamma", "DesignUncertainty", "actuator_weight", "covering_weight",
           "design_weights", "PerformanceRule", "Problem", "forward_problem", "yaw_problem", "WindupDemonstration",
           "plot_windup", "windup_demonstration"]
