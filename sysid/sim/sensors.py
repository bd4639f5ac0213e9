"""Sensor models of the robot's DSP: gyros with bias drift, quantised encoders, delay."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

__all__ = ["SensorParams", "Sensors"]


@dataclass(frozen=True)
class SensorParams:
    """Sensor noise and resolution.

    Attributes
    ----------
    gyro_noise_std : float
        White noise of each gyro, rad/s.
    gyro_bias_b : float
        Bias random walk of eq. (23): ``b(k+1) = b(k) + gyro_bias_b * T0 * v(k)``,
        ``v ~ N(0, 1)``; rad/s^2 per root-sample.
    gyro_bias_init_std : float
        Standard deviation of the initial gyro bias, rad/s.
    tilt_noise_std : float
        Noise of the DSP's tilt-angle estimate used by its own stabiliser, rad.
    encoder_cpr : int or None
        Encoder counts per wheel revolution (None: the robot's).
    delay_steps : int
        Transport delay of every measurement, in DSP periods.
    gyro_lowpass_hz : float or None
        Cut-off of the gyros' internal first-order low-pass filter, Hz (MEMS
        gyros filter before sampling; the Mini Segway's runs at 60 Hz).  None:
        no filter.
    """

    gyro_noise_std: float = 0.004
    gyro_bias_b: float = 0.02
    gyro_bias_init_std: float = 0.005
    tilt_noise_std: float = 0.001
    encoder_cpr: int | None = None
    delay_steps: int = 0
    gyro_lowpass_hz: float | None = 60.0

    def to_dict(self):
        return asdict(self)

    @classmethod
    def ideal(cls):
        """No noise, no bias, effectively unquantised encoders (2^24 counts); the gyro filter stays."""
        return cls(gyro_noise_std=0.0, gyro_bias_b=0.0, gyro_bias_init_std=0.0, tilt_noise_std=0.0,
                   encoder_cpr=2**24)


class Sensors:
    """Stateful sensor chain (one instance per simulation run).

    ``measure(x)`` returns what the DSP reads at a sampling instant: wheel
    rates from encoder differences over the last period (relative to the
    body, as motor-shaft encoders measure), gyro tilt and yaw rates
    (low-passed inside the gyro, see :meth:`track`) with bias and noise, and
    the tilt estimate.
    """

    def __init__(self, params, robot, rng, T0):
        self.p = params
        self.robot = robot
        self.rng = rng
        self.T0 = T0
        self.cpr = params.encoder_cpr or robot.encoder_cpr
        self.bias = [rng.normal(0, params.gyro_bias_init_std), rng.normal(0, params.gyro_bias_init_std)]
        self.prev_counts = None
        self.queue = deque()
        self.gyro = None  # filtered (phi_dot, psi_dot), continuous-time first order

    def track(self, x, h):
        """Advance the gyros' low-pass filters over an integration sub-step of ``h`` seconds."""
        if self.gyro is None:
            self.gyro = [x[4], x[5]]
            return
        if self.p.gyro_lowpass_hz is None:
            self.gyro = [x[4], x[5]]
            return
        a = math.exp(-2 * math.pi * self.p.gyro_lowpass_hz * h)
        self.gyro = [a * self.gyro[0] + (1 - a) * x[4], a * self.gyro[1] + (1 - a) * x[5]]

    def _counts(self, x):
        theta, phi, psi = x[0], x[1], x[2]
        k = self.robot.W / (2 * self.robot.R)
        left = theta - k * psi - phi
        right = theta + k * psi - phi
        scale = self.cpr / (2 * math.pi)
        return math.floor(left * scale), math.floor(right * scale)

    def measure(self, x):
        p, rng = self.p, self.rng
        counts = self._counts(x)
        if self.gyro is None or self.p.gyro_lowpass_hz is None:
            self.gyro = [x[4], x[5]]
        if self.prev_counts is None:
            self.prev_counts = counts
        step = 2 * math.pi / self.cpr / self.T0
        rates = ((counts[0] - self.prev_counts[0]) * step, (counts[1] - self.prev_counts[1]) * step)
        self.prev_counts = counts
        meas = {
            "theta1_dot": rates[0],
            "theta2_dot": rates[1],
            "phi_dot": self.gyro[0] + self.bias[0] + rng.normal(0, p.gyro_noise_std),
            "psi_dot": self.gyro[1] + self.bias[1] + rng.normal(0, p.gyro_noise_std),
            "theta_enc": 0.5 * (counts[0] + counts[1]) * 2 * math.pi / self.cpr,
            "theta_diff_enc": (counts[1] - counts[0]) * 2 * math.pi / self.cpr,
            "phi_est": x[1] + rng.normal(0, p.tilt_noise_std),
        }
        for i in range(2):
            self.bias[i] += p.gyro_bias_b * self.T0 * rng.normal()
        self.queue.append(meas)
        if len(self.queue) > p.delay_steps:
            return self.queue.popleft()
        return self.queue[0]
