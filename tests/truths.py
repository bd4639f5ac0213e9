"""Known systems for estimator tests (polynomials in q^-1, idpoly convention)."""

import numpy as np

from sysid.sim.generators import lqg_controller

TS = 0.005
# ARMAX(7, 7, 7, 3) with one unstable pole (1.04, like a balancing robot's tilt mode)
ARMAX_A = np.real(np.poly([1.04, 0.96, 0.85, 0.6, 0.3, 0.5 + 0.3j, 0.5 - 0.3j]))
ARMAX_B = np.r_[0, 0, 0, 0.08, 0.05, -0.03, 0.02, 0.01, -0.01, 0.005]
ARMAX_C = np.real(np.poly([0.7, -0.5, 0.4 + 0.4j, 0.4 - 0.4j, 0.2, -0.3, 0.6]))
ARMAX_CONTROLLER = lqg_controller(ARMAX_A, ARMAX_B)

# BJ(nb=3, nc=3, nd=3, nf=7, nk=1)
BJ_B = np.r_[0, 0.5, -0.3, 0.15]
BJ_F = np.real(np.poly([0.9, 0.8, 0.7 + 0.2j, 0.7 - 0.2j, 0.5, 0.3, -0.2]))
BJ_C = np.real(np.poly([0.5, -0.4 + 0.3j, -0.4 - 0.3j]))
BJ_D = np.real(np.poly([0.95, 0.6, -0.3]))
BJ_CONTROLLER = lqg_controller(np.r_[1.0], BJ_B, BJ_F, rho=10.0)
