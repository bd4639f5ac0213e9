"""Robust synthesis beside the cascade (issue 16): H-infinity and mu (D-K iteration) controllers from the
identified models and their uncertainty weights, with the cascade's controller.json contract.

Needs slycot (``pip install slycot``, or the ``synthesis`` extra): python-control's H-infinity
routines call SLICOT through it.  See :mod:`sysid.synthesis.plant` (the generalised plants and the
performance rule), :mod:`sysid.synthesis.hinf` (the w-plane synthesis and its checks),
:mod:`sysid.synthesis.dk` (D-K iteration, D-scaling fits) and :mod:`sysid.synthesis.controller`
(:func:`synthesize`, reduction, anti-windup, the controller object).
"""

from .controller import ANTI_WINDUP, METHODS, SynthesizedController, SynthesizedRuntime, synthesize
from .dk import DKResult, dk_iteration, fit_dscale
from .hinf import HinfResult, hinf_controller, optimal_gamma
from .plant import DesignUncertainty, PerformanceRule, Problem, actuator_weight, forward_problem, yaw_problem

__all__ = ["ANTI_WINDUP", "METHODS", "SynthesizedController", "SynthesizedRuntime", "synthesize", "DKResult",
           "dk_iteration", "fit_dscale", "HinfResult", "hinf_controller", "optimal_gamma", "DesignUncertainty", "actuator_weight", "PerformanceRule",
           "Problem", "forward_problem", "yaw_problem"]
