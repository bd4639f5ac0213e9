"""Controller design from identified models (the building blocks of the paper's cascade).

- :mod:`.realize`: identified models -> state space in the paper's forms (1), (2).
- :mod:`.reduce`: discrete-time square-root balanced truncation with matched DC gain.
- :mod:`.riccati`: discrete LQR and the current-estimate Kalman filter of eqs. (10)-(12).
- :mod:`.tilt`: the inner loop LQR_phidot + KF_phidot, its closed loop (13) and reduction (14).
"""

from .realize import Realization, realize
from .reduce import ReducedModel, balanced_reduction, hankel_singular_values
from .riccati import KalmanFilter, LQRGain, dlqr, kalman_current
from .tilt import TiltLoop, design_tilt_loop

__all__ = ["Realization", "realize", "ReducedModel", "balanced_reduction", "hankel_singular_values", "LQRGain",
           "dlqr", "KalmanFilter", "kalman_current", "TiltLoop", "design_tilt_loop"]
