"""Controller design from identified models: the paper's cascade and its building blocks.

- :mod:`.realize`: identified models -> state space in the paper's forms (1), (2).
- :mod:`.reduce`: discrete-time square-root balanced truncation with matched DC gain.
- :mod:`.riccati`: discrete LQR and the current-estimate Kalman filter of eqs. (10)-(12).
- :mod:`.frequency`: frequency responses, peak gain and bandwidth of discrete loops.
- :mod:`.servo`: one loop, LQR (with or without integral action) + Kalman filter, and its closed loop.
- :mod:`.tilt`: the inner loop LQR_phidot + KF_phidot, its closed loop (13) and reduction (14).
- :mod:`.cascade`: the whole cascade (PID_theta, LQR_thetadot + KF_thetadot, the tilt loop,
  PI_psi + KF_psi), the step-by-step controller and its one-state-space export.
- :mod:`.presets`: the ``paper`` numbers and the ``derived`` rules.
"""

from .cascade import Cascade, CascadeController, CascadeOptions, design_cascade
from .presets import PRESETS, derived_options
from .realize import Realization, realize, realize_process
from .reduce import ReducedModel, balanced_reduction, hankel_singular_values
from .riccati import KalmanFilter, LQRGain, dlqr, kalman_current
from .servo import Servo, lqg_servo
from .tilt import TiltLoop, design_tilt_loop

__all__ = ["Realization", "realize", "realize_process", "ReducedModel", "balanced_reduction",
           "hankel_singular_values", "LQRGain", "dlqr", "KalmanFilter", "kalman_current", "Servo", "lqg_servo",
           "TiltLoop", "design_tilt_loop", "Cascade", "CascadeController", "CascadeOptions", "design_cascade",
           "PRESETS", "derived_options"]
