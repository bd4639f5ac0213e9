"""Names, units and derived signals of the canonical robot log.

Conventions (used everywhere in sysid):

- ``u1``, ``u2``: PWM duty sent to the left and right motor (or a voltage,
  when a schema says so).
- ``theta1_dot``, ``theta2_dot``: left and right wheel rate, rad/s.
- ``phi_dot``: body tilt rate, rad/s.  ``psi_dot``: yaw rate, rad/s,
  positive counter-clockwise seen from above (right wheel faster).
- Derived: ``u = (u1 + u2)/2``, ``theta_dot = (theta1_dot + theta2_dot)/2``,
  ``theta[k] = Ts * sum_{j<k} theta_dot[j]`` (forward-Euler integral, as a
  DSP integrates it, starting at 0 in every segment).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CANONICAL_SIGNALS", "DERIVED_SIGNALS", "DEFAULT_UNITS", "EXPERIMENTS", "TS_RANGE", "derive"]

CANONICAL_SIGNALS = ("u1", "u2", "theta1_dot", "theta2_dot", "phi_dot", "psi_dot")
DERIVED_SIGNALS = ("u", "theta_dot", "theta")
EXPERIMENTS = ("balance", "yaw")
DEFAULT_UNITS = {
    "u1": "duty",
    "u2": "duty",
    "u": "duty",
    "theta1_dot": "rad/s",
    "theta2_dot": "rad/s",
    "theta_dot": "rad/s",
    "phi_dot": "rad/s",
    "psi_dot": "rad/s",
    "theta": "rad",
}


def derive(signals, Ts):
    """Return the derived signals of one gap-free segment.

    Parameters
    ----------
    signals : mapping of str -> ndarray
        Must hold the canonical signals.
    Ts : float
        Sampling interval, seconds.

    Returns
    -------
    dict of str -> ndarray
        ``u``, ``theta_dot`` and ``theta``.
    """
    u = 0.5 * (signals["u1"] + signals["u2"])
    theta_dot = 0.5 * (signals["theta1_dot"] + signals["theta2_dot"])
    theta = np.concatenate(([0.0], Ts * np.cumsum(theta_dot[:-1])))
    return {"u": u, "theta_dot": theta_dot, "theta": theta}

TS_RANGE = (1e-6, 10.0)
"""Sampling intervals (s) a log or schema may state: 1 MHz to 0.1 Hz (anything else is a typo or a unit error)."""
