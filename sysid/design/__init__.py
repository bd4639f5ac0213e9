"""Controller design from identified models: the paper's cascade and its building blocks.

- :mod:`.realize`: identified models -> state space in the paper's forms (1), (2).
- :mod:`sysid.lti.reduce` (also as :mod:`.reduce`): discrete-time square-root balanced truncation with matched DC gain.
- :mod:`.riccati`: discrete LQR and the current-estimate Kalman filter of eqs. (10)-(12).
- :mod:`.frequency`: frequency responses, peak gain and bandwidth of discrete loops.
- :mod:`.servo`: one loop, LQR (with or without integral action) + Kalman filter, and its closed loop.
- :mod:`.options`: :class:`CascadeOptions`, every number and choice of the design (the paper's by default).
- :mod:`.tilt`: the inner loop LQR_phidot + KF_phidot, its closed loop (13) and reduction (14).
- :mod:`.loops`: the theta_dot plant (``bj`` | ``motor``) and the tilt and theta_dot loops.
- :mod:`.yaw`: KF_psi, the yaw-gyro bias filter.
- :mod:`.presets`: the ``paper`` numbers and the ``derived`` rules.
- :mod:`.controller`: the cascade as the DSP runs it (saturation, anti-windup) and its
  one-state-space export.
- :mod:`.closed_loop`: the forward-backward loop closed on any plant.
- :mod:`.cascade`: :func:`design_cascade` and the designed :class:`Cascade` (controller.json,
  summary).
"""

from .cascade import Cascade, design_cascade
from .closed_loop import PLANT_OUTPUTS, ForwardLoop, close_forward_loop, forward_plant
from .controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, CascadeController
from .loops import Loops, ThetadotPlant, design_loops
from .options import PAPER, YAW_STRUCTURES, CascadeOptions
from .presets import PRESETS, Derived, DerivedRule, derived_options
from .realize import Realization, realize, realize_process
from ..lti.reduce import ReducedModel, balanced_reduction, hankel_singular_values
from .riccati import KalmanFilter, LQRGain, dlqr, kalman_current
from .servo import Servo, lqg_servo
from .tilt import TiltLoop, design_tilt_loop
from .yaw import YawFilter, design_odometry_filter, design_yaw_filter, with_yaw_structure

__all__ = ["Realization", "realize", "realize_process", "ReducedModel", "balanced_reduction",
           "hankel_singular_values", "LQRGain", "dlqr", "KalmanFilter", "kalman_current", "Servo", "lqg_servo",
           "CascadeOptions", "PAPER", "TiltLoop", "design_tilt_loop", "ThetadotPlant", "Loops", "design_loops",
           "YawFilter", "design_yaw_filter", "design_odometry_filter", "with_yaw_structure", "YAW_STRUCTURES", "PRESETS", "DerivedRule", "Derived", "derived_options",
           "CONTROLLER_INPUTS", "CONTROLLER_OUTPUTS", "CascadeController", "PLANT_OUTPUTS", "ForwardLoop",
           "forward_plant", "close_forward_loop", "Cascade", "design_cascade"]
