r"""The full cascade of the paper, designed from identified models.

Outermost first:

- PID_theta: ``r_thetadot = Kp (r_theta - theta) + Ki I_theta - Kd theta_dot``,
  ``I_theta+ = I_theta + T0 (r_theta - theta)`` (the derivative acts on the measured ``theta_dot``).
- LQR_thetadot + KF_thetadot, eqs. (15)-(18), on the series of the reduced tilt loop (14) and the
  wheel model (2): output ``r_phidot``.
- LQR_phidot + KF_phidot, eqs. (3)-(12): output ``u``.
- Yaw: KF_psi, eqs. (22)-(26), estimates the yaw-gyro bias from the first-order models
  ``psi_dot = W_psi_theta1 theta1_dot + W_psi_theta2 theta2_dot`` (state ``[b, m1, m2]``,
  ``b+ = b + b_const T0 v``); ``psi_dot_hat = psi_dot - b_hat`` (26), ``psi_hat+ = psi_hat +
  T0 psi_dot_hat`` (21); PI_psi (20): ``u_t = Kp (r_psi - psi_hat) + Ki I_psi``.
- Duties: ``u1 = u - u_t`` (left), ``u2 = u + u_t`` (right): a positive ``u_t`` turns the robot
  counter-clockwise (positive ``psi_dot``), the convention of :mod:`sysid.sim`. Both are limited to
  ``+-u_limit``.

Kalman filters are in current-estimate form: with the prediction ``x_bar``, at each sample
``x_hat = x_bar + L (y - C x_bar)`` and ``x_bar+ = A x_hat + B w``, which is eq. (10).

Anti-windup (:class:`CascadeController`): conditional integration -- while ``u1`` or ``u2`` is
saturated, no integrator (``x_i`` of both LQRs, ``I_theta``, ``I_psi``) integrates an error that
would drive the saturated duty further.  The exported state space is the unsaturated controller.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError, check_choice
from .realize import realize
from .riccati import kalman_current
from .tilt import design_tilt_loop, integral_lqg

__all__ = ["CascadeOptions", "PRESETS", "Cascade", "design_cascade", "CascadeController", "CONTROLLER_INPUTS",
           "CONTROLLER_OUTPUTS", "forward_plant", "nominal_closed_loop"]

CONTROLLER_INPUTS = ("r_theta", "r_psi", "theta", "theta_dot", "phi_dot", "psi_dot", "theta1_dot", "theta2_dot")
CONTROLLER_OUTPUTS = ("u1", "u2")


@dataclass(frozen=True)
class CascadeOptions:
    """Every weight and gain of the cascade (the defaults are the paper's numbers)."""

    q_phidot_integral: float = 4000.0
    q_phidot_output: float = 2.0
    r_phidot: float = 3.0
    kf_phidot_rv: float = 1e-5
    reduced_order: int = 2
    q_thetadot_integral: float = 30.0
    q_thetadot_output: float = 10.0
    r_thetadot: float = 30.0
    kf_thetadot_rv: float = 1e-5
    pid_kp: float = 1.5
    pid_ki: float = 0.05
    pid_kd: float = 0.07
    pi_psi_kp: float = 2.0
    pi_psi_ki: float = 0.01
    D_theta: float = 9.0
    bias_b: float = 0.02
    kf_psi_rv: float = 1e-5
    u_limit: float = 50.0

    def to_dict(self):
        return asdict(self)


PRESETS = {"paper": CascadeOptions()}


@dataclass(frozen=True)
class Cascade:
    """A designed cascade: every gain and filter matrix by name (see :meth:`to_dict`)."""

    T0: float
    options: CascadeOptions
    preset: str
    tilt: object  # TiltLoop
    wheel_A: np.ndarray
    wheel_B: np.ndarray
    wheel_C: np.ndarray
    K_thetadot: np.ndarray
    K_thetadot_i: float
    K_KF_thetadot: np.ndarray
    A_cl_thetadot: np.ndarray
    yaw: dict | None
    notes: tuple

    @property
    def has_yaw(self):
        return self.yaw is not None

    def controller(self):
        """A step-by-step :class:`CascadeController` (with saturation and anti-windup)."""
        return CascadeController(self)

    def state_space(self):
        """The whole (unsaturated) controller as one discrete state space ``(A, B, C, D)``.

        Inputs ``CONTROLLER_INPUTS``, outputs ``CONTROLLER_OUTPUTS``; obtained from the linear
        controller equations by superposition (each state and input set to one in turn).
        """
        c = CascadeController(self, saturate=False)
        n, m = c.n_states, len(CONTROLLER_INPUTS)
        A, B = np.zeros((n, n)), np.zeros((n, m))
        C, D = np.zeros((2, n)), np.zeros((2, m))
        for j in range(n):
            x = np.zeros(n)
            x[j] = 1.0
            y, xn = c.evaluate(x, np.zeros(m))
            A[:, j], C[:, j] = xn, y
        for j in range(m):
            v = np.zeros(m)
            v[j] = 1.0
            y, xn = c.evaluate(np.zeros(n), v)
            B[:, j], D[:, j] = xn, y
        return A, B, C, D

    def closed_loop_poles(self):
        """Poles of the tilt loop (13), the theta_dot loop (17) and the yaw filter."""
        out = {"phidot_loop": self.tilt.closed_loop_poles(), "thetadot_loop": np.linalg.eigvals(self.A_cl_thetadot)}
        if self.yaw is not None:
            A, L, C = self.yaw["A"], self.yaw["L"], self.yaw["C"]
            out["KF_psi"] = np.linalg.eigvals((np.eye(len(A)) - L @ C) @ A)
        return out

    def to_dict(self):
        red = self.tilt.reduced
        A, B, C, D = self.state_space()
        d = {
            "T0": self.T0, "preset": self.preset, "options": self.options.to_dict(), "notes": list(self.notes),
            "K_phidot": self.tilt.K.tolist(), "K_phidot_i": self.tilt.K_i, "K_KF_phidot": self.tilt.L.tolist(),
            "tilt_realization": {"A": self.tilt.A.tolist(), "B": self.tilt.B.tolist(), "C": self.tilt.C.tolist(),
                                 "J": self.tilt.J.tolist()},
            "reduced_phidot_loop": {"A": red.A.tolist(), "B": red.B.tolist(), "C": red.C.tolist(), "D": red.D.tolist(),
                                    "hankel_singular_values": red.hsv.tolist(),
                                    "max_relative_error": self.tilt.reduction_error,
                                    "error_band_rad_s": self.tilt.error_band},
            "wheel_realization": {"A": self.wheel_A.tolist(), "B": self.wheel_B.tolist(), "C": self.wheel_C.tolist()},
            "K_thetadot": self.K_thetadot.tolist(), "K_thetadot_i": self.K_thetadot_i,
            "K_KF_thetadot": self.K_KF_thetadot.tolist(),
            "PID_theta": {"Kp": self.options.pid_kp, "Ki": self.options.pid_ki, "Kd": self.options.pid_kd},
            "PI_psi": {"Kp": self.options.pi_psi_kp, "Ki": self.options.pi_psi_ki} if self.has_yaw else None,
            "K_KF_psi": self.yaw["L"].tolist() if self.has_yaw else None,
            "yaw_model": {k: self.yaw[k].tolist() for k in ("A", "B", "C")} if self.has_yaw else None,
            "sign_convention": "u1 = u - u_t (left), u2 = u + u_t (right); u_t > 0 turns counter-clockwise",
            "anti_windup": "conditional integration while u1 or u2 is saturated",
            "state_space": {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(), "dt": self.T0,
                            "inputs": list(CONTROLLER_INPUTS), "outputs": list(CONTROLLER_OUTPUTS),
                            "valid": "while no saturation is active"},
            "closed_loop_poles_max_modulus": {k: float(np.abs(v).max()) for k, v in self.closed_loop_poles().items()},
        }
        return d


def _yaw_filter(psi_model, T0, opts):
    """KF_psi of (22)-(25): state [bias, m1, m2], input [theta1_dot, theta2_dot], output psi_dot."""
    if any(d != 0 for d in psi_model.delay):
        raise InputError("KF_psi supports yaw models without input delay (fit them with --yaw-delay 0)")
    nu = psi_model.nu
    A = np.eye(1 + nu)
    B = np.zeros((1 + nu, nu))
    for i in range(nu):
        Bi, Fi = psi_model.discrete(i)
        A[1 + i, 1 + i] = -Fi[1]
        B[1 + i, i] = Bi[1]
    C = np.ones((1, 1 + nu))
    Qw = np.diag([(opts.bias_b * T0) ** 2] + [B[1 + i, i] ** 2 * opts.D_theta for i in range(nu)])
    kf = kalman_current(A, C, Qw, opts.kf_psi_rv)
    return {"A": A, "B": B, "C": C, "L": kf.L}


def design_cascade(models, *, options=None, preset="paper", T0=None):
    """Design the cascade from identified models.

    Parameters
    ----------
    models : dict
        From :func:`sysid.load_models`: ``tilt`` and ``wheel`` (PolynomialModel, required),
        ``psi`` (two-input ProcessModel, optional).
    options : CascadeOptions, optional
        Overrides the preset.
    preset : {"paper"}
    T0 : float, optional
        Defaults to the tilt model's Ts.

    Returns
    -------
    Cascade
    """
    check_choice("preset", preset, tuple(PRESETS))
    o = options or PRESETS[preset]
    missing = [k for k in ("tilt", "wheel") if k not in models]
    if missing:
        raise InputError(f"no design without the {' and '.join(missing)} model(s) (they come from balance logs)")
    tilt_m, wheel_m = models["tilt"], models["wheel"]
    T0 = T0 or tilt_m.Ts
    notes = []
    tilt = design_tilt_loop(tilt_m, q_integral=o.q_phidot_integral, q_output=o.q_phidot_output, r=o.r_phidot,
                            kf_rv=o.kf_phidot_rv, reduced_order=o.reduced_order)
    red = tilt.reduced
    w = realize(wheel_m)
    n2, nw = red.A.shape[0], w.A.shape[0]
    Abar = np.block([[red.A, np.zeros((n2, nw))], [w.B @ red.C, w.A]])
    Bbar = np.vstack((red.B, w.B @ red.D))
    Cbar = np.hstack((np.zeros((1, n2)), w.C))
    Jbar = np.vstack((np.zeros((n2, 1)), w.J))
    K, K_i, L, A_cl, _, _ = integral_lqg(Abar, Bbar, Cbar, Jbar, T0, q_integral=o.q_thetadot_integral,
                                         q_output=o.q_thetadot_output, r=o.r_thetadot, kf_rv=o.kf_thetadot_rv,
                                         Dv=w.Dv)
    if np.abs(np.linalg.eigvals(A_cl)).max() >= 1:
        raise InputError("LQR_thetadot + KF_thetadot do not stabilise the theta_dot plant (15)")
    yaw = None
    if "psi" in models:
        yaw = _yaw_filter(models["psi"], T0, o)
    else:
        notes.append("no yaw models (no yaw logs): the forward-backward cascade alone; u_t = 0 (u1 = u2)")
    return Cascade(T0, o, preset, tilt, Abar, Bbar, Cbar, K, K_i, L, A_cl, yaw, tuple(notes))


class CascadeController:
    """The cascade as a step-by-step discrete controller (what the DSP runs).

    ``step(measurements) -> (u1, u2)`` with ``measurements`` ordered as ``CONTROLLER_INPUTS``.
    """

    def __init__(self, cascade, *, saturate=True):
        self.c = cascade
        self.saturate = saturate
        t = cascade.tilt
        self.n_phi = t.A.shape[0]
        self.n_th = cascade.wheel_A.shape[0]
        self.n_yaw = cascade.yaw["A"].shape[0] if cascade.has_yaw else 0
        # state: [x_i_phi, xbar_phi (n_phi), x_i_theta, xbar_theta (n_th), I_theta, xbar_psi (n_yaw), psi_hat, I_psi]
        self.n_states = 1 + self.n_phi + 1 + self.n_th + 1 + (self.n_yaw + 2 if self.n_yaw else 0)
        self.x = np.zeros(self.n_states)

    def reset(self):
        self.x = np.zeros(self.n_states)

    def _split(self, x):
        i = 0
        parts = {}
        for name, n in (("xi_phi", 1), ("xb_phi", self.n_phi), ("xi_th", 1), ("xb_th", self.n_th), ("I_th", 1),
                        ("xb_psi", self.n_yaw), ("psi_hat", 1 if self.n_yaw else 0), ("I_psi", 1 if self.n_yaw else 0)):
            parts[name] = x[i : i + n]
            i += n
        return parts

    def evaluate(self, x, meas, *, limit=None):
        """Outputs and next state for state ``x`` and inputs ``meas`` (linear unless ``limit``)."""
        c, o = self.c, self.c.options
        T0 = c.T0
        p = self._split(np.asarray(x, float))
        r_theta, r_psi, theta, theta_dot, phi_dot, psi_dot, th1, th2 = meas
        # PID_theta
        r_thetadot = o.pid_kp * (r_theta - theta) + o.pid_ki * p["I_th"][0] - o.pid_kd * theta_dot
        # KF_thetadot (current estimate) and LQR_thetadot
        xh_th = p["xb_th"] + c.K_KF_thetadot[:, 0] * (theta_dot - c.wheel_C[0] @ p["xb_th"])
        r_phidot = c.K_thetadot_i * p["xi_th"][0] - c.K_thetadot[0] @ xh_th
        # KF_phidot and LQR_phidot
        t = c.tilt
        xh_phi = p["xb_phi"] + t.L[:, 0] * (phi_dot - t.C[0] @ p["xb_phi"])
        u = t.K_i * p["xi_phi"][0] - t.K[0] @ xh_phi
        # yaw
        if self.n_yaw:
            y = c.yaw
            xh_psi = p["xb_psi"] + y["L"][:, 0] * (psi_dot - y["C"][0] @ p["xb_psi"])
            psi_dot_hat = psi_dot - xh_psi[0]
            u_t = o.pi_psi_kp * (r_psi - p["psi_hat"][0]) + o.pi_psi_ki * p["I_psi"][0]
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
        q["xi_phi"][0] = p["xi_phi"][0] + integrate * T0 * (r_phidot - t.C[0] @ xh_phi)
        q["xb_phi"][:] = t.A @ xh_phi + t.B[:, 0] * u_applied
        q["xi_th"][0] = p["xi_th"][0] + integrate * T0 * (r_thetadot - c.wheel_C[0] @ xh_th)
        q["xb_th"][:] = c.wheel_A @ xh_th + c.wheel_B[:, 0] * r_phidot
        q["I_th"][0] = p["I_th"][0] + integrate * T0 * (r_theta - theta)
        if self.n_yaw:
            q["xb_psi"][:] = c.yaw["A"] @ xh_psi + c.yaw["B"] @ np.array([th1, th2])
            q["psi_hat"][0] = p["psi_hat"][0] + T0 * psi_dot_hat
            q["I_psi"][0] = p["I_psi"][0] + integrate * T0 * (r_psi - p["psi_hat"][0])
        return np.array([u1, u2]), xn

    def step(self, meas):
        """One DSP period: returns ``(u1, u2)`` and advances the state."""
        y, self.x = self.evaluate(self.x, np.asarray(meas, float),
                                  limit=self.c.options.u_limit if self.saturate else None)
        return y



def forward_plant(tilt_model, wheel_model):
    """Nominal forward-backward plant ``u -> [theta, theta_dot, phi_dot]`` from the two models.

    Tilt model ``u -> phi_dot``, wheel model ``phi_dot -> theta_dot`` and
    ``theta+ = theta + T0 theta_dot``, noise-free, as one discrete state space ``(A, B, C)``.
    """
    t, w = realize(tilt_model), realize(wheel_model)
    T0 = tilt_model.Ts
    nt, nw = t.order, w.order
    A = np.zeros((nt + nw + 1, nt + nw + 1))
    A[:nt, :nt] = t.A
    A[nt:nt + nw, :nt] = w.B @ t.C
    A[nt:nt + nw, nt:nt + nw] = w.A
    A[-1, -1] = 1.0
    A[-1, nt:nt + nw] = T0 * w.C
    B = np.zeros((nt + nw + 1, 1))
    B[:nt] = t.B
    C = np.zeros((3, nt + nw + 1))
    C[0, -1] = 1.0
    C[1, nt:nt + nw] = w.C
    C[2, :nt] = t.C
    return A, B, C


def nominal_closed_loop(cascade, tilt_model, wheel_model):
    """The nominal forward-backward loop closed by the exported controller, ``r_theta -> theta``.

    Both wheel rates equal ``theta_dot`` on this channel and ``r_psi = psi_dot = 0``.

    Returns
    -------
    A, B, C : ndarray
    """
    Ap, Bp, Cp = forward_plant(tilt_model, wheel_model)
    Ac, Bc, Cc, Dc = cascade.state_space()
    idx = [CONTROLLER_INPUTS.index(n) for n in ("theta", "theta_dot", "phi_dot")]
    i1, i2 = CONTROLLER_INPUTS.index("theta1_dot"), CONTROLLER_INPUTS.index("theta2_dot")
    Bm, Dm = Bc[:, idx].copy(), Dc[:, idx].copy()
    Bm[:, 1] += Bc[:, i1] + Bc[:, i2]
    Dm[:, 1] += Dc[:, i1] + Dc[:, i2]
    u_x = 0.5 * (Cc[0] + Cc[1])  # u = (u1 + u2)/2
    u_y = 0.5 * (Dm[0] + Dm[1])
    n_c = Ac.shape[0]
    A = np.block([[Ap + Bp @ u_y[None, :] @ Cp, Bp @ u_x[None, :]], [Bm @ Cp, Ac]])
    B = np.vstack((Bp * 0.5 * (Dc[0, 0] + Dc[1, 0]), Bc[:, [0]]))
    C = np.hstack((Cp[[0]], np.zeros((1, n_c))))
    return A, B, C
