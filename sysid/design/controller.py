r"""The designed cascade as the DSP runs it: one step per sample, saturation and anti-windup.

Per sample, with the measurements ordered as :data:`CONTROLLER_INPUTS`:

- PID_theta: ``r_thetadot = Kp (r_theta - theta) + Ki I_theta - Kd theta_dot``,
  ``I_theta+ = I_theta + T0 (r_theta - theta)`` (the derivative acts on the measured ``theta_dot``).
- KF_thetadot and LQR_thetadot, eqs. (15)-(18): ``r_phidot = K_thetadot_i x_i - K_thetadot x_hat``.
- KF_phidot and LQR_phidot, eqs. (3)-(12): ``u = K_phidot_i x_i + K_phidot_r r_phidot - K_phidot x_hat``.
- Yaw: KF_psi (22)-(26) (:mod:`sysid.design.yaw`), ``psi_dot_hat = psi_dot - b_hat``,
  ``psi_hat+ = psi_hat + T0 psi_dot_hat`` (21); PI_psi (20): ``u_t = Kp (r_psi - psi_hat) + Ki I_psi``.
- Duties: ``u1 = u - u_t`` (left), ``u2 = u + u_t`` (right): a positive ``u_t`` turns the robot
  counter-clockwise (positive ``psi_dot``), the convention of :mod:`sysid.sim`.  Both are limited to
  ``+-u_limit``.

Kalman filters are in current-estimate form: the state holds the prediction ``x_bar``; at each
sample ``x_hat = x_bar + L (y - C x_bar)`` and ``x_bar+ = A x_hat + B w``, which is eq. (10).

Anti-windup: conditional integration -- while ``u1`` or ``u2`` is saturated, no integrator
(both LQRs' integral states, ``I_theta``, ``I_psi``) integrates.  Integrators whose gain is zero
(LQR_phidot's without integral action, ``I_theta`` with ``Ki = 0``) are not states of the
controller.

The controller's states, in order (:attr:`CascadeController.state_names`; vectors as ``name[i]``):

========================================  ===================================================
``phidot_integral``                       LQR_phidot's integral state (the paper's preset only)
``tilt_prediction[i]``                    KF_phidot's prediction of the tilt model's state
``thetadot_integral``                     LQR_thetadot's integral state
``thetadot_prediction[i]``                KF_thetadot's prediction of the theta_dot plant's state
``theta_integral``                        PID_theta's integral ``I_theta`` (only with ``Ki > 0``)
``psi_dot_bias_prediction``               KF_psi's prediction of the yaw-gyro bias ``b``
``psi_dot_from_theta1_dot_prediction``    KF_psi's prediction of the yaw rate due to
``psi_dot_from_theta2_dot_prediction``    each wheel rate (the yaw models' states ``m_i``)
``psi_dot_correction_prediction``         (``yaw_structure="odometry"``, instead of the three
``psi_dot_bias_prediction``               above) KF_psi's prediction of the rate subtracted from
``psi_minus_odometry_prediction``         the gyro, of the bias, and of psi minus the odometry angle
``psi_estimate``                          the yaw angle ``psi_hat`` from the corrected gyro
``psi_integral``                          PI_psi's integral ``I_psi``
========================================  ===================================================

The yaw states exist only with yaw models.  :meth:`CascadeController.state_space` exports the
unsaturated controller as one discrete state space.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # for annotations only: the cascade module builds controllers
    from .cascade import Cascade

__all__ = ["CONTROLLER_INPUTS", "CONTROLLER_OUTPUTS", "CascadeController"]

CONTROLLER_INPUTS = ("r_theta", "r_psi", "theta", "theta_dot", "phi_dot", "psi_dot", "theta1_dot", "theta2_dot")
CONTROLLER_OUTPUTS = ("u1", "u2")


def _entry_names(block, n):
    return (block,) if n == 1 else tuple(f"{block}[{i}]" for i in range(n))


class CascadeController:
    """The cascade as a step-by-step discrete controller (what the DSP runs).

    ``step(measurements) -> (u1, u2)`` with ``measurements`` ordered as :data:`CONTROLLER_INPUTS`.

    Parameters
    ----------
    cascade : Cascade
    saturate : bool
        Limit ``u1`` and ``u2`` to ``+-options.u_limit`` with conditional-integration anti-windup
        (True), or run the linear controller that :meth:`state_space` exports.
    """

    def __init__(self, cascade: Cascade, *, saturate: bool = True):
        self._cascade = cascade
        self._saturate = bool(saturate)
        t, yaw = cascade.tilt, cascade.yaw
        # (block, names of its entries): integrators with zero gain are not states
        layout = (
            ("phidot_integral", ("phidot_integral",) if t.integral else ()),
            ("tilt_prediction", _entry_names("tilt_prediction", t.A.shape[0])),
            ("thetadot_integral", ("thetadot_integral",)),
            ("thetadot_prediction", _entry_names("thetadot_prediction", cascade.thetadot_plant.order)),
            ("theta_integral", ("theta_integral",) if cascade.options.pid_ki else ()),
            ("psi_dot_prediction", tuple(f"{n}_prediction" for n in yaw.state_names) if yaw else ()),
            ("psi_estimate", ("psi_estimate",) if yaw else ()),
            ("psi_integral", ("psi_integral",) if yaw else ()),
        )
        self._blocks, i = {}, 0
        for block, names in layout:
            self._blocks[block] = slice(i, i + len(names))
            i += len(names)
        self._names = tuple(name for _, names in layout for name in names)
        self.n_states = i
        self._x = np.zeros(self.n_states)
        self._linear = None  # state_space(), made by the first step

    @property
    def saturate(self) -> bool:
        """Whether :meth:`step` limits the duties (set at construction)."""
        return self._saturate

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the controller's states, in order (module docstring)."""
        return self._names

    @property
    def x(self) -> np.ndarray:
        """The state vector (a copy), ordered as :attr:`state_names`."""
        return self._x.copy()

    @property
    def state(self) -> dict[str, np.ndarray]:
        """The state by block (copies): ``phidot_integral``, ``tilt_prediction``,
        ``thetadot_integral``, ``thetadot_prediction``, ``theta_integral``, ``psi_dot_prediction``
        (KF_psi's ``[b, m1, m2]``), ``psi_estimate``, ``psi_integral``; a block that is not a state
        of this controller is empty."""
        return self._split(self._x.copy())

    def reset(self):
        """Every state to zero."""
        self._x = np.zeros(self.n_states)

    def _split(self, x):
        return {block: x[s] for block, s in self._blocks.items()}

    def evaluate(self, x, meas, *, limit: float | None = None):
        """Outputs ``(u1, u2)`` and next state for state ``x`` and inputs ``meas`` (linear unless ``limit``)."""
        c, o = self._cascade, self._cascade.options
        T0 = c.T0
        p = self._split(np.asarray(x, float))
        r_theta, r_psi, theta, theta_dot, phi_dot, psi_dot, th1, th2 = meas
        i_th = p["theta_integral"][0] if p["theta_integral"].size else 0.0
        # PID_theta
        r_thetadot = o.pid_kp * (r_theta - theta) + o.pid_ki * i_th - o.pid_kd * theta_dot
        # KF_thetadot (current estimate) and LQR_thetadot
        sv, plant = c.thetadot_loop, c.thetadot_plant
        xh_th = p["thetadot_prediction"] + sv.L[:, 0] * (theta_dot - plant.C[0] @ p["thetadot_prediction"])
        r_phidot = sv.K_i * p["thetadot_integral"][0] - sv.K[0] @ xh_th
        # KF_phidot and LQR_phidot
        t = c.tilt
        xh_phi = p["tilt_prediction"] + t.L[:, 0] * (phi_dot - t.C[0] @ p["tilt_prediction"])
        xi_phi = p["phidot_integral"][0] if t.integral else 0.0
        u = t.K_i * xi_phi + t.K_r * r_phidot - t.K[0] @ xh_phi
        # yaw
        y = c.yaw
        if y is not None:
            xh_psi = p["psi_dot_prediction"] + y.L[:, 0] * (psi_dot - y.C[0] @ p["psi_dot_prediction"])
            psi_dot_hat = psi_dot - xh_psi[y.BIAS]
            u_t = o.pi_psi_kp * (r_psi - p["psi_estimate"][0]) + o.pi_psi_ki * p["psi_integral"][0]
        else:
            u_t = 0.0
        u1, u2 = u - u_t, u + u_t
        integrate = 1.0
        if limit is not None and (abs(u1) > limit or abs(u2) > limit):
            integrate = 0.0  # conditional integration: hold every integrator while saturated
            u1, u2 = np.clip(u1, -limit, limit), np.clip(u2, -limit, limit)
        u_applied = 0.5 * (u1 + u2)
        xn = np.empty_like(np.asarray(x, float))
        q = self._split(xn)
        measured = o.integrate == "measurement"
        if t.integral:
            q["phidot_integral"][0] = xi_phi + integrate * T0 * (r_phidot - (phi_dot if measured else t.C[0] @ xh_phi))
        q["tilt_prediction"][:] = t.A @ xh_phi + t.B[:, 0] * u_applied
        q["thetadot_integral"][0] = p["thetadot_integral"][0] + integrate * T0 * (
            r_thetadot - (theta_dot if measured else plant.C[0] @ xh_th))
        q["thetadot_prediction"][:] = plant.A @ xh_th + plant.B[:, 0] * r_phidot
        if q["theta_integral"].size:
            q["theta_integral"][0] = i_th + integrate * T0 * (r_theta - theta)
        if y is not None:
            q["psi_dot_prediction"][:] = y.A @ xh_psi + y.B @ np.array([th1, th2])
            q["psi_estimate"][0] = p["psi_estimate"][0] + T0 * psi_dot_hat
            q["psi_integral"][0] = p["psi_integral"][0] + integrate * T0 * (r_psi - p["psi_estimate"][0])
        return np.array([u1, u2]), xn

    def step(self, meas):
        """One DSP period: returns ``(u1, u2)`` and advances the state.

        A step that does not saturate is the linear map of :meth:`state_space` (the same map as
        :meth:`evaluate`'s, up to the order of rounding; its matrices are made once, so a
        simulation runs at matrix-product speed); one that saturates is :meth:`evaluate`'s, with
        the limits and the held integrators.
        """
        m = np.asarray(meas, float)
        if self._linear is None:
            self._linear = self.state_space()
        A, B, C, D = self._linear
        y = C @ self._x + D @ m
        limit = self._cascade.options.u_limit if self._saturate else None
        if limit is not None and np.abs(y).max() > limit:
            y, self._x = self.evaluate(self._x, m, limit=limit)
        else:
            self._x = A @ self._x + B @ m
        return y

    def state_space(self):
        """The unsaturated controller as one discrete state space ``(A, B, C, D)``.

        Inputs :data:`CONTROLLER_INPUTS`, outputs :data:`CONTROLLER_OUTPUTS`, states
        :attr:`state_names`; obtained from :meth:`evaluate` by superposition (each state and input
        set to one in turn).
        """
        n, m = self.n_states, len(CONTROLLER_INPUTS)
        A, B = np.zeros((n, n)), np.zeros((n, m))
        C, D = np.zeros((2, n)), np.zeros((2, m))
        for j in range(n):
            x = np.zeros(n)
            x[j] = 1.0
            y, xn = self.evaluate(x, np.zeros(m))
            A[:, j], C[:, j] = xn, y
        for j in range(m):
            v = np.zeros(m)
            v[j] = 1.0
            y, xn = self.evaluate(np.zeros(n), v)
            B[:, j], D[:, j] = xn, y
        return A, B, C, D
