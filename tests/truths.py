"""Known systems for estimator tests (polynomials in q^-1, idpoly convention)."""

import numpy as np

from sysid.sim.generators import lqg_controller

TS = 0.005
# ARMAX(7, 7, 7, 3) with one unstable pole (1.04, like a balancing robot's tilt mode)
# Poles, zeros and noise roots well apart (no near pole-zero cancellation), so that every
# coefficient is identifiable at N ~ 1e4; a near cancellation makes coefficients wander along the
# cancellation direction while the transfer function stays put.
_P = lambda r: np.real(np.poly(r))  # noqa: E731
ARMAX_A = _P([1.04, 0.95, 0.85, 0.7, 0.55 + 0.25j, 0.55 - 0.25j, 0.3])
ARMAX_B = np.r_[0, 0, 0, 0.1 * _P([-0.5, -0.3 + 0.6j, -0.3 - 0.6j, 1.5, -0.8, -0.1])]
ARMAX_C = _P([-0.6, -0.3 + 0.4j, -0.3 - 0.4j, 0.15, 0.5 + 0.5j, 0.5 - 0.5j, 0.0])
ARMAX_CONTROLLER = lqg_controller(ARMAX_A, ARMAX_B)

# BJ(nb=3, nc=3, nd=3, nf=7, nk=1)
BJ_B = np.r_[0, 0.5, -0.2, 0.1]
BJ_F = _P([0.92, 0.8, 0.6 + 0.3j, 0.6 - 0.3j, 0.35, -0.4, -0.1])
BJ_C = _P([-0.5, 0.3 + 0.5j, 0.3 - 0.5j])
BJ_D = _P([0.9, 0.5, -0.1])
BJ_CONTROLLER = lqg_controller(np.r_[1.0], BJ_B, BJ_F, rho=10.0)
