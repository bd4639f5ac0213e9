r"""The full cascade of the paper, designed from identified models.

Outermost first:

- PID_theta: ``r_thetadot = Kp (r_theta - theta) + Ki I_theta - Kd theta_dot``,
  ``I_theta+ = I_theta + T0 (r_theta - theta)`` (the derivative acts on the measured ``theta_dot``).
- LQR_thetadot + KF_thetadot, eqs. (15)-(18), with integral action on ``theta_dot``, output
  ``r_phidot``, designed on one of two ``theta_dot`` plants (``CascadeOptions.thetadot_plant``):
  ``"bj"`` (the paper) -- the series of the reduced tilt loop (14) and the BJ wheel model
  ``phi_dot -> theta_dot`` (2); ``"motor"`` -- the inner loop's ``r_phidot -> u`` (full order,
  from the tilt model) in series with the first-order ``u -> theta_dot`` model of the balance
  logs.
- LQR_phidot + KF_phidot, eqs. (3)-(12), output ``u``: with the paper's integral state on
  ``phi_dot`` (``phidot_integral=True``), or the LQ tracker without it (see
  :mod:`sysid.design.servo`).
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
saturated, no integrator (``x_i`` of both LQRs, ``I_theta``, ``I_psi``) integrates.
The exported state space is the unsaturated controller.  Integrators whose gain is zero
(``x_i`` of LQR_phidot without integral action, ``I_theta`` with ``Ki = 0``) are not states of
the controller.

Presets: ``"paper"`` is the paper's numbers and structure; ``"derived"`` (the default) computes
every weight from the identified models and the signal levels of the logs, see
:mod:`sysid.design.presets`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import InputError, check_choice
from .frequency import bandwidth
from .realize import cancel_common_factors, realize, realize_process
from .reduce import balanced_reduction, hankel_singular_values
from .riccati import kalman_current
from .servo import INTEGRATE, lqg_servo
from .tilt import design_tilt_loop

__all__ = ["CascadeOptions", "THETADOT_PLANTS", "Cascade", "design_cascade", "design_loops", "CascadeController",
           "CONTROLLER_INPUTS", "CONTROLLER_OUTPUTS", "forward_plant", "close_forward_loop", "forward_step",
           "nominal_closed_loop"]

CONTROLLER_INPUTS = ("r_theta", "r_psi", "theta", "theta_dot", "phi_dot", "psi_dot", "theta1_dot", "theta2_dot")
CONTROLLER_OUTPUTS = ("u1", "u2")


THETADOT_PLANTS = ("bj", "motor")


@dataclass(frozen=True)
class CascadeOptions:
    """Every weight, gain and structural choice of the cascade (the defaults are the paper's).

    Units: duty for ``u`` and ``u_t``, rad/s for rates, rad for angles.

    Attributes
    ----------
    phidot_integral : bool
        Integral state on ``phi_dot`` in LQR_phidot (the paper) or the LQ tracker without it.
    q_phidot_integral, q_phidot_output, r_phidot : float
        LQR_phidot: ``Q = diag(q_phidot_integral, q_phidot_output C'C)``, ``R = r_phidot``.
    kf_phidot_rv : float
        KF_phidot measurement-noise variance, (rad/s)^2.
    reduced_order : int
        States of the reduced tilt loop (14).
    tilt_order : int or None
        Reduce the tilt model's realisation (1) to this many states (balanced truncation,
        unstable modes kept) before LQR_phidot and KF_phidot are designed; None: full order (9
        for ARMAX(7,7,7,3), the paper).
    integrate : {"estimate", "measurement"}
        What the integral states of both LQRs integrate: ``r - C x_hat`` (the paper's (9), (16))
        or ``r - y`` with the measured ``phi_dot``/``theta_dot`` (see :mod:`sysid.design.servo`).
    thetadot_plant : {"bj", "motor"}
        The plant LQR_thetadot is designed on (see the module docstring).
    wheel_order : int or None
        ``"bj"`` plant: reduce the wheel model's realisation (2) (order 10 for BJ(3,3,3,7,1),
        noise input included) to this many states by balanced truncation; the paper's 6 give its
        8-state ``theta_dot`` plant (15) and, with the tilt model's 9, its "Kalman filter of 17th
        order".  None keeps the full realisation.
    q_thetadot_integral, q_thetadot_output, r_thetadot : float
        LQR_thetadot weights; ``r_thetadot`` weighs its output ``r_phidot``.
    kf_thetadot_rv : float
        KF_thetadot measurement-noise variance, (rad/s)^2.
    kf_thetadot_qw : float
        ``"motor"`` plant: variance of the process noise at the duty input, duty^2 (the ``"bj"``
        plant takes it from the wheel model's noise model).
    pid_kp, pid_ki, pid_kd : float
        PID_theta, 1/s, 1/s^2, 1 (``r_thetadot`` in rad/s from ``theta`` in rad).
    pi_psi_kp, pi_psi_ki : float
        PI_psi, duty/rad and duty/(rad s).
    D_theta : float
        KF_psi: variance of the wheel-rate inputs' noise, (rad/s)^2.
    bias_b : float
        KF_psi: the bias random walk ``b+ = b + bias_b T0 v`` of (23), rad/s^2.
    kf_psi_rv : float
        KF_psi measurement-noise variance, (rad/s)^2.
    u_limit : float
        Saturation of ``u1`` and ``u2``, duty.
    """

    phidot_integral: bool = True
    q_phidot_integral: float = 4000.0
    q_phidot_output: float = 2.0
    r_phidot: float = 3.0
    kf_phidot_rv: float = 1e-5
    reduced_order: int = 2
    tilt_order: int | None = None
    integrate: str = "estimate"
    thetadot_plant: str = "bj"
    wheel_order: int | None = 6
    q_thetadot_integral: float = 30.0
    q_thetadot_output: float = 10.0
    r_thetadot: float = 30.0
    kf_thetadot_rv: float = 1e-5
    kf_thetadot_qw: float = 1.0
    pid_kp: float = 1.5
    pid_ki: float = 0.05
    pid_kd: float = 0.07
    pi_psi_kp: float = 2.0
    pi_psi_ki: float = 0.01
    D_theta: float = 9.0
    bias_b: float = 0.02
    kf_psi_rv: float = 1e-5
    u_limit: float = 50.0

    def __post_init__(self):
        check_choice("thetadot_plant", self.thetadot_plant, THETADOT_PLANTS)
        check_choice("integrate", self.integrate, INTEGRATE)
        for name in ("q_phidot_output", "r_phidot", "kf_phidot_rv", "q_thetadot_output", "r_thetadot",
                     "kf_thetadot_rv", "kf_thetadot_qw", "D_theta", "kf_psi_rv", "u_limit"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise InputError(f"CascadeOptions.{name} must be a positive number, got {v!r}")
        for name in ("q_phidot_integral", "q_thetadot_integral", "pid_kp", "pid_ki", "pid_kd", "pi_psi_kp",
                     "pi_psi_ki", "bias_b"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InputError(f"CascadeOptions.{name} must be a number >= 0, got {v!r}")
        if not (isinstance(self.reduced_order, int) and self.reduced_order >= 1):
            raise InputError(f"CascadeOptions.reduced_order must be a positive integer, got {self.reduced_order!r}")
        for name in ("wheel_order", "tilt_order"):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, int) and v >= 1):
                raise InputError(f"CascadeOptions.{name} must be a positive integer or None, got {v!r}")

    def to_dict(self):
        return asdict(self)


@dataclass(frozen=True)
class Cascade:
    """A designed cascade: every gain and filter matrix by name (see :meth:`to_dict`).

    ``thetadot_A``, ``thetadot_B``, ``thetadot_C`` are the plant LQR_thetadot and KF_thetadot
    were designed on (input ``r_phidot``, output ``theta_dot``); ``thetadot_loop`` is that loop.
    """

    T0: float
    options: CascadeOptions
    preset: str
    tilt: object  # TiltLoop
    thetadot_A: np.ndarray
    thetadot_B: np.ndarray
    thetadot_C: np.ndarray
    thetadot_loop: object  # Servo
    yaw: dict | None
    notes: tuple
    derivation: dict | None = None  # how the preset's numbers were derived (derived preset)

    @property
    def has_yaw(self):
        return self.yaw is not None

    K_thetadot = property(lambda self: self.thetadot_loop.K)
    K_thetadot_i = property(lambda self: self.thetadot_loop.K_i)
    K_KF_thetadot = property(lambda self: self.thetadot_loop.L)

    def controller(self, *, saturate=True):
        """A step-by-step :class:`CascadeController` (with saturation and anti-windup)."""
        return CascadeController(self, saturate=saturate)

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

    def to_control(self):
        """The exported controller as a ``control.StateSpace`` (``dt = T0``)."""
        import control

        A, B, C, D = self.state_space()
        return control.ss(A, B, C, D, self.T0, inputs=list(CONTROLLER_INPUTS), outputs=list(CONTROLLER_OUTPUTS))

    def closed_loop_poles(self):
        """Poles of the tilt loop (13), the theta_dot loop (17) and the yaw filter."""
        out = {"phidot_loop": self.tilt.closed_loop_poles(), "thetadot_loop": self.thetadot_loop.poles}
        if self.yaw is not None:
            A, L, C = self.yaw["A"], self.yaw["L"], self.yaw["C"]
            out["KF_psi"] = np.linalg.eigvals((np.eye(len(A)) - L @ C) @ A)
        return out

    def thetadot_bandwidth(self):
        """-3 dB bandwidth (rad/s) of the designed theta_dot loop, ``r_thetadot -> theta_dot``."""
        sv = self.thetadot_loop
        return bandwidth(sv.A_cl, sv.G_cl, sv.C_y, self.T0)

    def to_dict(self):
        red = self.tilt.reduced
        A, B, C, D = self.state_space()
        o = self.options
        plant = {"bj": "series of the reduced tilt loop (14) and the BJ wheel model phi_dot -> theta_dot",
                 "motor": "inner loop r_phidot -> u (full order, tilt model) in series with the first-order "
                          "u -> theta_dot model of the balance logs"}[o.thetadot_plant]
        d = {
            "T0": self.T0, "preset": self.preset, "options": o.to_dict(), "notes": list(self.notes),
            "derivation": self.derivation,
            "K_phidot": self.tilt.K.tolist(), "K_phidot_i": self.tilt.K_i, "K_phidot_r": self.tilt.K_r,
            "phidot_control_law": ("u = K_phidot_i x_i - K_phidot x_hat" if self.tilt.integral
                                   else "u = K_phidot_r r_phidot - K_phidot x_hat"),
            "K_KF_phidot": self.tilt.L.tolist(),
            "tilt_realization": {"A": self.tilt.A.tolist(), "B": self.tilt.B.tolist(), "C": self.tilt.C.tolist(),
                                 "J": self.tilt.J.tolist()},
            "reduced_phidot_loop": {"A": red.A.tolist(), "B": red.B.tolist(), "C": red.C.tolist(), "D": red.D.tolist(),
                                    "hankel_singular_values": red.hsv.tolist(),
                                    "max_relative_error": self.tilt.reduction_error,
                                    "error_band_rad_s": self.tilt.error_band,
                                    "used_by_design": o.thetadot_plant == "bj"},
            "thetadot_plant": {"kind": o.thetadot_plant, "description": plant, "A": self.thetadot_A.tolist(),
                               "B": self.thetadot_B.tolist(), "C": self.thetadot_C.tolist()},
            "K_thetadot": self.K_thetadot.tolist(), "K_thetadot_i": self.K_thetadot_i,
            "K_KF_thetadot": self.K_KF_thetadot.tolist(),
            "thetadot_bandwidth_rad_s": self.thetadot_bandwidth(),
            "PID_theta": {"Kp": o.pid_kp, "Ki": o.pid_ki, "Kd": o.pid_kd,
                          "law": "r_thetadot = Kp (r_theta - theta) + Ki I_theta - Kd theta_dot"},
            "PI_psi": {"Kp": o.pi_psi_kp, "Ki": o.pi_psi_ki} if self.has_yaw else None,
            "K_KF_psi": self.yaw["L"].tolist() if self.has_yaw else None,
            "yaw_model": {k: self.yaw[k].tolist() for k in ("A", "B", "C")} if self.has_yaw else None,
            "sign_convention": "u1 = u - u_t (left), u2 = u + u_t (right); u_t > 0 turns counter-clockwise",
            "anti_windup": "conditional integration while u1 or u2 is saturated",
            "state_space": {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(), "dt": self.T0,
                            "inputs": list(CONTROLLER_INPUTS), "outputs": list(CONTROLLER_OUTPUTS),
                            "states": list(CascadeController(self).state_names()),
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


def _series(A1, B1, C1, D1, A2, B2, C2):
    """``G2 G1`` for state spaces (the second without feedthrough)."""
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack((B1, B2 @ D1))
    C = np.hstack((np.zeros((C2.shape[0], n1)), C2))
    return A, B, C


def wheel_realization(wheel_model, order=None):
    """``(A, B, C, J)`` of the wheel model (2), ``Dv = 1``, optionally reduced to ``order`` states.

    The reduction is balanced truncation of the two-input system ``[phi_dot, v] -> theta_dot``
    (truncation, not residualisation, so the model keeps no direct feedthrough).
    """
    w = realize(wheel_model)
    J = w.J * np.sqrt(w.Dv)
    if order is None or order >= w.order:
        return w.A, w.B, w.C, J
    red = balanced_reduction(w.A, np.hstack((w.B, J)), w.C, np.zeros((1, 2)), order, Ts=wheel_model.Ts,
                             method="truncate")
    return red.A, red.B[:, :1], red.C, red.B[:, 1:]


def _thetadot_plant(models, tilt, o):
    """(A, B, C, J) of the plant r_phidot -> theta_dot for LQR_thetadot / KF_thetadot."""
    if o.thetadot_plant == "bj":
        red = tilt.reduced
        Aw, Bw, Cw, Jw = wheel_realization(models["wheel"], o.wheel_order)
        A, B, C = _series(red.A, red.B, red.C, red.D, Aw, Bw, Cw)
        J = np.vstack((np.zeros((red.A.shape[0], 1)), Jw))
        return A, B, C, J
    m = models["motor"]
    Am, Bm, Cm, Dm = realize_process(m)
    if abs(Dm[0, 0]) > 0:
        raise InputError("the u -> theta_dot model must have a lag or a delay (no direct feedthrough)")
    sv = tilt.servo
    Ai, Bi, Ci, Di = _minimal_part(sv.A_cl, sv.G_cl, sv.C_w, sv.D_w, models["tilt"].Ts)
    A, B, C = _series(Ai, Bi, Ci, Di, Am, Bm, Cm)
    J = np.vstack((np.zeros((Ai.shape[0], 1)), Bm)) * np.sqrt(o.kf_thetadot_qw)
    return A, B, C, J


def _minimal_part(A, B, C, D, Ts, *, rtol=1e-7):
    """The stable loop ``(A, B, C, D)`` without its numerically uncontrollable or unobservable states.

    A mode of the identified tilt model that its zeros nearly cancel (a slow pole beside the
    double zero near z = 1 of a balancing robot) stays in the closed inner loop, nearly
    uncontrollable and unobservable; next to the unit circle it makes the outer loop's Riccati
    equation fail.  States whose Hankel singular value is below ``rtol`` times the largest are
    removed by balanced truncation with matched DC gain; the loop is returned unchanged when there
    are none.
    """
    hsv = hankel_singular_values(A, B, C)
    keep = int(np.sum(hsv > rtol * hsv[0]))
    if keep == A.shape[0]:
        return A, B, C, D
    red = balanced_reduction(A, B, C, D, keep, Ts=Ts, method="matchdc")
    return red.A, red.B, red.C, red.D


def _check_models(models, o):
    need = ["tilt"] + (["wheel"] if o.thetadot_plant == "bj" else ["motor"])
    missing = [k for k in need if k not in models]
    if missing:
        what = {"tilt": "tilt (u -> phi_dot)", "wheel": "wheel (phi_dot -> theta_dot)",
                "motor": "motor (u -> theta_dot)"}
        raise InputError(f"no design without the {' and '.join(what[k] for k in missing)} model(s); they come "
                         "from balance logs")


def design_loops(models, o, T0=None):
    """The tilt loop and the theta_dot loop for options ``o``.

    Returns
    -------
    tilt : TiltLoop
    plant : (A, B, C)
        The theta_dot plant.
    thetadot : Servo
    """
    _check_models(models, o)
    tilt_m = models["tilt"]
    T0 = T0 or tilt_m.Ts
    tilt = design_tilt_loop(tilt_m, integral=o.phidot_integral, q_integral=o.q_phidot_integral,
                            q_output=o.q_phidot_output, r=o.r_phidot, kf_rv=o.kf_phidot_rv,
                            reduced_order=o.reduced_order, integrate=o.integrate, model_order=o.tilt_order)
    A, B, C, J = _thetadot_plant(models, tilt, o)
    sv = lqg_servo(A, B, C, J, T0, integral=True, q_integral=o.q_thetadot_integral, q_output=o.q_thetadot_output,
                   r=o.r_thetadot, kf_rv=o.kf_thetadot_rv, integrate=o.integrate)
    if not sv.stable:
        raise InputError("LQR_thetadot + KF_thetadot do not stabilise the theta_dot plant (15)")
    return tilt, (A, B, C), sv


def design_cascade(models, *, preset="derived", options=None, levels=None, u_limit=None, rule=None, T0=None):
    """Design the cascade from identified models.

    Parameters
    ----------
    models : dict
        From :func:`sysid.load_models`: ``tilt`` (PolynomialModel), ``wheel`` (PolynomialModel,
        for ``thetadot_plant="bj"``), ``motor`` (ProcessModel ``u -> theta_dot``, for
        ``"motor"``), and optionally the yaw models ``psi``, ``theta1_u1``, ``theta2_u2``.
    preset : {"derived", "paper"}
        ``"derived"``: weights from the models and ``levels`` (:mod:`sysid.design.presets`);
        ``"paper"``: the paper's numbers.  Ignored when ``options`` is given.
    options : CascadeOptions, optional
        Every number and structural choice explicitly.
    levels : dict, optional
        Signal levels of the balance logs (``models.json`` ``signal_levels``): standard
        deviations of ``u``, ``phi_dot``, ``theta_dot``.  Needed by ``"derived"``.
    u_limit : float, optional
        Saturation of ``u1``, ``u2`` for the presets, in the logs' units (default 50, duty);
        ``options`` carry their own.
    rule : DerivedRule, optional
        The constants of the ``"derived"`` rules (:class:`sysid.design.presets.DerivedRule`).
    T0 : float, optional
        Defaults to the tilt model's Ts.

    Returns
    -------
    Cascade
    """
    from .presets import PRESETS, derived_options

    check_choice("preset", preset, PRESETS)
    # idle common factors of an identified model leave nearly uncontrollable modes (minreal)
    models = {k: cancel_common_factors(m) if k in ("tilt", "wheel") else m for k, m in models.items()}
    how = loops = None
    if options is not None:
        o, preset = options, "custom"
    elif preset == "paper":
        o = CascadeOptions() if u_limit is None else CascadeOptions(u_limit=u_limit)
    else:
        o, how, loops = derived_options(models, levels, u_limit=50.0 if u_limit is None else u_limit, rule=rule)
    if loops is None or T0 not in (None, models["tilt"].Ts):
        loops = design_loops(models, o, T0)
    tilt, (A, B, C), sv = loops
    T0 = T0 or models["tilt"].Ts
    notes = []
    yaw = None
    if "psi" in models:
        yaw = _yaw_filter(models["psi"], T0, o)
    else:
        notes.append("no yaw models (no yaw logs): the forward-backward cascade alone; u_t = 0 (u1 = u2)")
    return Cascade(T0, o, preset, tilt, A, B, C, sv, yaw, tuple(notes), how)


class CascadeController:
    """The cascade as a step-by-step discrete controller (what the DSP runs).

    ``step(measurements) -> (u1, u2)`` with ``measurements`` ordered as ``CONTROLLER_INPUTS``.
    """

    def __init__(self, cascade, *, saturate=True):
        self.c = cascade
        self.saturate = saturate
        t = cascade.tilt
        yaw = cascade.yaw["A"].shape[0] if cascade.has_yaw else 0
        # (name, size): integrators with zero gain are not states
        self._layout = (("xi_phi", 1 if t.integral else 0), ("xb_phi", t.A.shape[0]), ("xi_th", 1),
                        ("xb_th", cascade.thetadot_A.shape[0]), ("I_th", 1 if cascade.options.pid_ki else 0),
                        ("xb_psi", yaw), ("psi_hat", 1 if yaw else 0), ("I_psi", 1 if yaw else 0))
        self.n_states = sum(n for _, n in self._layout)
        self.x = np.zeros(self.n_states)

    def state_names(self):
        """Names of the controller's states, in order (vectors as ``name[i]``)."""
        out = []
        for name, n in self._layout:
            out += [name] if n == 1 else [f"{name}[{i}]" for i in range(n)]
        return tuple(out)

    def reset(self):
        self.x = np.zeros(self.n_states)

    def _split(self, x):
        i = 0
        parts = {}
        for name, n in self._layout:
            parts[name] = x[i : i + n]
            i += n
        return parts

    def evaluate(self, x, meas, *, limit=None):
        """Outputs and next state for state ``x`` and inputs ``meas`` (linear unless ``limit``)."""
        c, o = self.c, self.c.options
        T0 = c.T0
        p = self._split(np.asarray(x, float))
        r_theta, r_psi, theta, theta_dot, phi_dot, psi_dot, th1, th2 = meas
        i_th = p["I_th"][0] if p["I_th"].size else 0.0
        # PID_theta
        r_thetadot = o.pid_kp * (r_theta - theta) + o.pid_ki * i_th - o.pid_kd * theta_dot
        # KF_thetadot (current estimate) and LQR_thetadot
        sv = c.thetadot_loop
        xh_th = p["xb_th"] + sv.L[:, 0] * (theta_dot - c.thetadot_C[0] @ p["xb_th"])
        r_phidot = sv.K_i * p["xi_th"][0] - sv.K[0] @ xh_th
        # KF_phidot and LQR_phidot
        t = c.tilt
        xh_phi = p["xb_phi"] + t.L[:, 0] * (phi_dot - t.C[0] @ p["xb_phi"])
        xi_phi = p["xi_phi"][0] if t.integral else 0.0
        u = t.K_i * xi_phi + t.K_r * r_phidot - t.K[0] @ xh_phi
        # yaw
        if c.has_yaw:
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
        measured = o.integrate == "measurement"
        if t.integral:
            q["xi_phi"][0] = xi_phi + integrate * T0 * (r_phidot - (phi_dot if measured else t.C[0] @ xh_phi))
        q["xb_phi"][:] = t.A @ xh_phi + t.B[:, 0] * u_applied
        q["xi_th"][0] = p["xi_th"][0] + integrate * T0 * (r_thetadot - (theta_dot if measured else c.thetadot_C[0] @ xh_th))
        q["xb_th"][:] = c.thetadot_A @ xh_th + c.thetadot_B[:, 0] * r_phidot
        if q["I_th"].size:
            q["I_th"][0] = i_th + integrate * T0 * (r_theta - theta)
        if c.has_yaw:
            q["xb_psi"][:] = c.yaw["A"] @ xh_psi + c.yaw["B"] @ np.array([th1, th2])
            q["psi_hat"][0] = p["psi_hat"][0] + T0 * psi_dot_hat
            q["I_psi"][0] = p["I_psi"][0] + integrate * T0 * (r_psi - p["psi_hat"][0])
        return np.array([u1, u2]), xn

    def step(self, meas):
        """One DSP period: returns ``(u1, u2)`` and advances the state."""
        y, self.x = self.evaluate(self.x, np.asarray(meas, float),
                                  limit=self.c.options.u_limit if self.saturate else None)
        return y


def forward_plant(models, thetadot_plant="bj", *, wheel_order=None):
    """Nominal forward-backward plant ``u -> [theta, theta_dot, phi_dot]`` from the identified models.

    ``phi_dot`` from the tilt model; ``theta_dot`` from the BJ wheel model driven by the tilt
    model's output (``"bj"``) or from the ``u -> theta_dot`` motor model (``"motor"``);
    ``theta+ = theta + T0 theta_dot``.  Noise-free, one discrete state space ``(A, B, C)``;
    ``wheel_order`` reduces the wheel model as :func:`wheel_realization` does.
    """
    check_choice("thetadot_plant", thetadot_plant, THETADOT_PLANTS)
    t = realize(models["tilt"])
    T0 = models["tilt"].Ts
    nt = t.order
    if thetadot_plant == "bj":
        Aw, Bw, Cw, _ = wheel_realization(models["wheel"], wheel_order)
        Bw_u, Bw_x = np.zeros((Aw.shape[0], 1)), Bw @ t.C  # driven by phi_dot = C_t x_t
    else:
        Aw, Bw_u, Cw, _ = realize_process(models["motor"])
        Bw_x = np.zeros((Aw.shape[0], nt))
    nw = Aw.shape[0]
    A = np.zeros((nt + nw + 1, nt + nw + 1))
    A[:nt, :nt] = t.A
    A[nt:nt + nw, :nt] = Bw_x
    A[nt:nt + nw, nt:nt + nw] = Aw
    A[-1, -1] = 1.0
    A[-1, nt:nt + nw] = T0 * Cw
    B = np.zeros((nt + nw + 1, 1))
    B[:nt] = t.B
    B[nt:nt + nw] = Bw_u
    C = np.zeros((3, nt + nw + 1))
    C[0, -1] = 1.0
    C[1, nt:nt + nw] = Cw
    C[2, :nt] = t.C
    return A, B, C


def close_forward_loop(cascade, Ap, Bp, Cp):
    """The forward-backward loop of a plant ``u -> [theta, theta_dot, phi_dot]`` closed by the controller.

    Both wheel rates equal ``theta_dot`` on this channel and ``r_psi = psi_dot = 0``; the yaw
    part of the controller (``u_t`` cancels in ``u = (u1 + u2)/2``) is left out, so its
    integrators, which this channel neither drives nor sees, are not poles of the loop.

    Returns
    -------
    A, B, C, Cu, Du : ndarray
        ``r_theta -> theta`` (``A``, ``B``, ``C``) and the duty ``u = Cu x + Du r_theta``.
    """
    from dataclasses import replace

    Ac, Bc, Cc, Dc = replace(cascade, yaw=None).state_space()
    idx = [CONTROLLER_INPUTS.index(n) for n in ("theta", "theta_dot", "phi_dot")]
    i1, i2 = CONTROLLER_INPUTS.index("theta1_dot"), CONTROLLER_INPUTS.index("theta2_dot")
    Bm, Dm = Bc[:, idx].copy(), Dc[:, idx].copy()
    Bm[:, 1] += Bc[:, i1] + Bc[:, i2]
    Dm[:, 1] += Dc[:, i1] + Dc[:, i2]
    u_x = 0.5 * (Cc[0] + Cc[1])  # u = (u1 + u2)/2
    u_y = 0.5 * (Dm[0] + Dm[1])
    u_r = 0.5 * (Dc[0, 0] + Dc[1, 0])
    n_c = Ac.shape[0]
    A = np.block([[Ap + Bp @ u_y[None, :] @ Cp, Bp @ u_x[None, :]], [Bm @ Cp, Ac]])
    B = np.vstack((Bp * u_r, Bc[:, [0]]))
    C = np.hstack((Cp[[0]], np.zeros((1, n_c))))
    Cu = np.hstack((u_y[None, :] @ Cp, u_x[None, :]))
    return A, B, C, Cu, np.array([[u_r]])


def forward_step(loop, n, *, amplitude=1.0):
    """Wheel angle and duty of a loop from :func:`close_forward_loop` for a step of ``r_theta``.

    Parameters
    ----------
    loop : (A, B, C, Cu, Du)
    n : int
        Samples, from rest.
    amplitude : float
        Step height, rad.

    Returns
    -------
    theta, u : ndarray (n,)
    """
    A, B, C, Cu, Du = loop
    x = np.zeros(A.shape[0])
    theta, u = np.empty(n), np.empty(n)
    for k in range(n):
        theta[k] = (C @ x)[0] * amplitude
        u[k] = ((Cu @ x)[0] + Du[0, 0]) * amplitude
        x = A @ x + B[:, 0]
    return theta, u


def nominal_closed_loop(cascade, models):
    """The nominal forward-backward loop (the identified models, unreduced), ``r_theta -> theta``.

    Returns
    -------
    A, B, C : ndarray
    """
    A, B, C, _, _ = close_forward_loop(cascade, *forward_plant(models, cascade.options.thetadot_plant))
    return A, B, C
