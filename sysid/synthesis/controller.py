r"""The synthesised controller: :func:`synthesize` and :class:`SynthesizedController`.

Structure (:mod:`sysid.synthesis.plant`): a forward part ``K_f`` (``[r_theta, theta, theta_dot,
phi_dot] -> u``) and, with yaw models, a yaw part: the odometry filter ``O`` (``[theta1_dot,
theta2_dot] -> psi_odo`` through the identified yaw-rate model, its last state the yaw angle
``psi_estimate``) followed by ``K_y`` (``[r_psi, psi_odo] -> u_t``).  ``u1 = u - u_t``,
``u2 = u + u_t``, both limited to ``+-u_limit``.  Without yaw models ``u_t = 0``.

``method``: ``"hinf"`` -- each part the H-infinity controller of its generalised plant
(:func:`~sysid.synthesis.hinf.hinf_controller`, the D-K iteration's first step); ``"mu"`` -- the
D-K iteration's best (:func:`~sysid.synthesis.dk.dk_iteration`).

Design uncertainty: the forward part is designed robust to the identified weights and to the
actuation allowance of :class:`~sysid.synthesis.plant.DesignUncertainty` (``delay_allowance``
periods of extra delay with a gain within ``1 +- gain_allowance``; by default 2 samples and +-40 %,
max-ed into the tilt and motor weights); the yaw part to its identified weights.  The analysis' mu is
computed with the identified weights alone.

Anti-windup under saturation is shown by :func:`sysid.synthesis.windup.windup_demonstration`.

Reduction: each part is reduced by the discrete balanced truncation with matched DC gain
(:func:`sysid.design.balanced_reduction`, unstable modes kept) to the lowest order whose loop on
its generalised plant is stable, and whose robust-stability mu peak (the channels alone) and
robust-performance mu peak on the D-K grid exceed the full-order controller's by at most
``reduction_tolerance`` (relative).  Both losses are reported (:attr:`SynthesizedController.synthesis`).

Anti-windup: observer-based (Astrom and Rundqwist): each part runs
``x+ = A x + B y + L (v_applied - v)``, ``v = C x + D y`` its output (``u`` or ``u_t``) and
``v_applied`` what reached the motors after the limit (``u = (u1 + u2)/2``, ``u_t = (u2 - u1)/2``
of the clipped duties).  While a duty is saturated the part runs ``A - L C``.  ``L`` is chosen per
design by :func:`choose_anti_windup` (rule :data:`AW_RULE`, recorded in controller.json as
``synthesis.forward.anti_windup`` and ``synthesis.yaw.anti_windup``): a small search over ``L = 0``, the
dual-LQR gain and single-mode placements, on the identified models with the duties clipped, keeping only
gains no worse than the linear controller.  Unsaturated, ``v_applied = v`` and the controller is exactly
:meth:`SynthesizedController.state_space` whatever ``L``.

Why not the dual-LQR gain alone (the former rule, ``dlqr`` on ``(A', C')``, ``Q = I``, ``R = 1e-4 C C'``):
the reduced forward parts carry one unstable mode whose output weight ``|C v|`` is ~1e4 (the tilt
stabilisation: 1.19 for hinf, 1.027 for mu on the NXTway) against 0.01-1 for the others; the dual LQR puts
the whole correction into that mode (to ~1e-4) and leaves every other one, the wheel-angle integrator
(1 - 3e-6) included, where it was (any R >> 1e-12 C C' gives the same).  Resetting the stabilising mode
while saturated made the NXTway's mu loop fall at 2 % beyond the largest unsaturated step where the linear
controller recovers; on hinf the forward correction did nothing (L = 0 gives the same run) and the help came
from the yaw part, whose only slow mode is its integrator (the duties clip at different instants: u_t winds
up while both are at the limit).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from ..errors import InputError, check_choice
from .dk import DKResult, closed_loop_mu, dk_grid, dk_iteration
from .hinf import HinfResult, hinf_norm, lft
from .plant import (FORWARD_MEASUREMENTS, DesignUncertainty, PerformanceRule, Problem, actuator_weight,
                    forward_problem, yaw_odometry, yaw_problem)

__all__ = ["METHODS", "ALLOWANCE_FORMS", "ANTI_WINDUP", "ANTI_WINDUP_GAINS", "choose_anti_windup", "SynthesisPart", "YawPart", "SynthesizedController", "SynthesizedRuntime",
           "synthesize"]

METHODS = ("hinf", "mu")
ALLOWANCE_FORMS = ("max", "channel")
ANTI_WINDUP = ("observer-based (Astrom-Rundqwist): x+ = A x + B y + L (v_applied - v) for each part, v = u or "
               "u_t, v_applied from the clipped duties; L per part chosen by a search on the identified models "
               "(synthesis.forward.anti_windup, synthesis.yaw.anti_windup)")
ANTI_WINDUP_GAINS = ("search", "dual_lqr")
AW_RULE = ("candidates per part: L = 0, the dual-LQR gain (Q = I, R = 1e-4 C C') and each stable controller mode "
           "moved alone to 0.9, 0.5 or 0 times its eigenvalue (the others left in place); every forward x yaw pair "
           "run on the identified models with the duties clipped, wheel-angle steps of 1.02 and 1.05 x the largest "
           "unsaturated one (20 s, as the anti-windup demonstration); eligible: the pairs no worse than the linear "
           "controller (L = 0) on any step (bounded where it is, settled no later, no more overshoot), so L = 0 always "
           "is; chosen among them: the fewest runs not bounded, then the least sum of 2 % settling times (a run not "
           "bounded or not settled counts its length), then the least overshoot, then the least mean squared error "
           "((r - theta)/step)^2; the first listed on ties (L = 0 first)")
_YAW_MODELS = ("theta1_u1", "theta2_u2", "psi")


@dataclass(frozen=True)
class SynthesisPart:
    """One synthesised part (forward or yaw), full order and as used.

    Attributes
    ----------
    problem : Problem
    full : HinfResult
        The synthesised controller (full order).
    A, B, C, D : ndarray
        The controller used (reduced), ``y -> v``.
    L : ndarray
        The anti-windup gain (module docstring), ``(n, 1)``.
    dk : DKResult or None
        The D-K iteration (``"mu"``).
    reduction : dict
        Orders and the mu and norm of both controllers on the generalised plant.
    anti_windup : dict or None
        How ``L`` was chosen (:func:`choose_anti_windup`; None: the dual-LQR gain, not searched).
    """

    problem: Problem = field(repr=False)
    full: HinfResult = field(repr=False)
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    dk: DKResult | None = field(repr=False)
    reduction: dict
    anti_windup: dict | None = None

    @property
    def order(self) -> int:
        return self.A.shape[0]

    def to_dict(self) -> dict:
        f = self.full
        return {"measurements": list(self.problem.measurements), "control": self.problem.control,
                "channels": list(self.problem.channels), "performance_weights": self.problem.weights,
                "generalised_plant_order": self.problem.P.nstates,
                "gamma_optimal": f.gamma_optimal, "gamma": f.gamma, "achieved_norm": f.achieved,
                "achieved_norm_frequency_rad_s": f.achieved_frequency, "full_order": f.order, "order": self.order,
                "reduction": self.reduction, "dk": self.dk.to_dict() if self.dk is not None else None,
                "A": self.A.tolist(), "B": self.B.tolist(), "C": self.C.tolist(), "D": self.D.tolist(),
                "L": self.L.tolist(), "anti_windup": self.anti_windup}


@dataclass(frozen=True)
class YawPart:
    """The yaw channel: the odometry filter and the synthesised ``K_y`` (module docstring)."""

    odometry: object = field(repr=False)  # control.StateSpace [theta1_dot, theta2_dot] -> psi_odo
    part: SynthesisPart = field(repr=False)

    def without_bias_estimate(self):
        """This yaw channel has no gyro-bias estimate (it does not feed back the gyro): itself."""
        return self


def _observer_gain(A, C):
    from ..design import dlqr

    n = A.shape[0]
    if n == 0:
        return np.zeros((0, C.shape[0]))
    # R relative to the size of C: with R = 1 the gain came out ~1e-5 for controllers whose C is ~1e3,
    # and the observer term did nothing
    return dlqr(A.T, C.T, np.eye(n), 1e-4 * (C @ C.T)).K.T


def _part_mu(problem, K, w):
    cl = lft((problem.P.A, problem.P.B, problem.P.C, problem.P.D), K, ncon=1, nmeas=problem.nmeas)
    rho = float(np.abs(np.linalg.eigvals(cl[0])).max())
    rp, _, rs = closed_loop_mu(problem, K, w)
    return rho, float(rp.max()), float(rs.max()), hinf_norm(*cl, problem.T0)[0]


def _reduce(problem, full: HinfResult, tolerance, min_order):
    """The lowest order within ``tolerance`` of the full controller's mu peaks (module docstring)."""
    from ..design import balanced_reduction
    from ..lti.reduce import _split_unstable

    w = dk_grid(problem.T0)
    K = full.system
    _, rp0, rs0, n0 = _part_mu(problem, K, w)
    (_, _, _), (Au, _, _) = _split_unstable(full.A, full.B, full.C)
    start = max(Au.shape[0], min_order, 1)
    chosen, tried = None, []
    for order in range(start, full.order):
        try:
            r = balanced_reduction(*K, order, Ts=problem.T0)
        except InputError:
            continue
        rho, rp, rs, nrm = _part_mu(problem, (r.A, r.B, r.C, r.D), w)
        tried.append(order)
        if rho < 1 and rp <= (1 + tolerance) * rp0 and rs <= (1 + tolerance) * rs0:
            chosen = (r.A, r.B, r.C, r.D, rp, rs, nrm, float(r.error_bound))
            break
    if chosen is None:
        return K, {"full_order": full.order, "order": full.order, "rp_mu_full": rp0, "rs_mu_full": rs0,
                   "rp_mu": rp0, "rs_mu": rs0, "norm_full": n0, "norm": n0, "tolerance": tolerance,
                   "note": "no lower order within the tolerance: the full controller is used"}
    A, B, C, D, rp, rs, nrm, bound = chosen
    return (A, B, C, D), {"full_order": full.order, "order": A.shape[0], "rp_mu_full": rp0, "rs_mu_full": rs0,
                          "rp_mu": rp, "rs_mu": rs, "norm_full": n0, "norm": nrm, "tolerance": tolerance,
                          "hankel_error_bound": bound,
                          "rule": "lowest order whose loop is stable and whose mu peaks are within the tolerance"}


def _part(problem, method, *, reduce, tolerance, min_order, dscale_order, max_iter, gamma_factor):
    if method == "hinf":
        from .hinf import hinf_controller

        full, dk = hinf_controller(problem.P, ncon=1, nmeas=problem.nmeas, gamma_factor=gamma_factor), None
    else:
        dk = dk_iteration(problem, max_iter=max_iter, order=dscale_order, gamma_factor=gamma_factor)
        full = dk.controller
    if reduce:
        (A, B, C, D), red = _reduce(problem, full, tolerance, min_order)
    else:
        A, B, C, D = full.system
        red = {"full_order": full.order, "order": full.order, "note": "not reduced"}
    return SynthesisPart(problem, full, A, B, C, D, _observer_gain(A, C), dk, red)


@dataclass(frozen=True)
class SynthesizedController:
    """A controller synthesised by :func:`synthesize`, with the protocol of :class:`sysid.design.Cascade`
    that the analysis, the time responses and the family use (``T0``, ``options``, ``models``,
    ``has_yaw``, ``yaw``, ``controller()``, ``state_space()``, ``to_control()``, ``close_on()``,
    ``to_dict()``, ``summary()``).

    Attributes
    ----------
    T0 : float
    preset : str
        ``"hinf"`` or ``"mu"`` (controller.json's ``preset``).
    options : CascadeOptions
        ``u_limit`` and ``thetadot_plant`` (``"motor"``: the plant the forward part was designed on);
        the other fields are the derived preset's and unused.
    models : dict
    forward : SynthesisPart
    yaw : YawPart or None
    rule : PerformanceRule
    derivation : dict
        The targets and maxima used.
    """

    T0: float
    preset: str
    options: object
    models: dict = field(repr=False, compare=False)
    forward: SynthesisPart = field(repr=False)
    yaw: YawPart | None = field(repr=False)
    rule: PerformanceRule
    derivation: dict

    @property
    def method(self) -> str:
        return self.preset

    @property
    def has_yaw(self) -> bool:
        return self.yaw is not None

    def controller(self, *, saturate: bool = True) -> SynthesizedRuntime:
        """The step-by-step controller (with saturation and observer-based anti-windup unless ``saturate=False``)."""
        return SynthesizedRuntime(self, saturate=saturate)

    def state_space(self):
        """The unsaturated controller as one discrete state space ``(A, B, C, D)`` (inputs
        ``CONTROLLER_INPUTS``, outputs ``u1, u2``, states :attr:`SynthesizedRuntime.state_names`)."""
        return SynthesizedRuntime(self, saturate=False).state_space()

    def to_control(self):
        import control

        from ..design import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS

        A, B, C, D = self.state_space()
        return control.ss(A, B, C, D, self.T0, inputs=list(CONTROLLER_INPUTS), outputs=list(CONTROLLER_OUTPUTS))

    def close_on(self, plant):
        """The forward-backward loop of ``plant`` closed by the forward part (as :meth:`Cascade.close_on`)."""
        from ..design import close_forward_loop

        return close_forward_loop(replace(self, yaw=None).to_control(), plant)

    @cached_property
    def nominal_loop(self):
        from ..design import forward_plant

        return self.close_on(forward_plant(self.models, "motor"))

    @property
    def order(self) -> int:
        return self.controller().n_states

    def summary(self) -> str:
        lines = [f"controller synthesis ({self.preset}; {self.order} states, forward part {self.forward.order}"
                 + (f", yaw part {self.yaw.part.order} + odometry {self.yaw.odometry.nstates}" if self.yaw else "")
                 + "):"]
        for name, p in (("forward", self.forward), ("yaw", self.yaw.part if self.yaw else None)):
            if p is None:
                continue
            r = p.reduction
            line = (f"  {name}: gamma {p.full.gamma:.4g} (optimum {p.full.gamma_optimal:.4g}, achieved "
                    f"{p.full.achieved:.4g} on the grid), order {r['full_order']} -> {r['order']}")
            if "rs_mu" in r:
                line += (f"; mu (robust stability) {r['rs_mu_full']:.3g} -> {r['rs_mu']:.3g}, robust performance "
                         f"{r['rp_mu_full']:.3g} -> {r['rp_mu']:.3g}")
            lines.append(line)
            if p.dk is not None:
                lines.append(f"    D-K: mu peaks {', '.join(f'{v:.3g}' for v in p.dk.peaks)} (best iteration "
                             f"{p.dk.best}; {p.dk.stop})")
        rho = self.nominal_loop.spectral_radius
        lines.append(f"  whole forward-backward loop on the identified models: largest pole modulus {rho:.6f}"
                     + ("" if rho < 1 else "  (NOT STABLE)"))
        lines.append(f"  anti-windup: {ANTI_WINDUP}")
        if not self.has_yaw:
            lines.append("  note: no yaw models: u_t = 0 (u1 = u2)")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """``controller.json``: the ``state_space`` contract of the cascade, ``preset`` = the method, and the
        synthesis (parts, gammas, D-K iterations, reduction, weights)."""
        from ..design import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS

        ctl = SynthesizedRuntime(self, saturate=False)
        A, B, C, D = ctl.state_space()
        yaw = None
        if self.yaw is not None:
            o = self.yaw.odometry
            yaw = {**self.yaw.part.to_dict(), "odometry": {"A": o.A.tolist(), "B": o.B.tolist(), "C": o.C.tolist(),
                                                           "D": o.D.tolist(),
                                                           "inputs": ["theta1_dot", "theta2_dot"]}}
        return {
            "T0": self.T0, "preset": self.preset, "synthesis": {
                "method": self.preset, "rule": self.rule.to_dict(), "derivation": self.derivation,
                "forward": self.forward.to_dict(), "yaw": yaw,
                "discretisation": "bilinear (w-plane) transform at T0, exact for norms and stability"},
            "options": self.options.to_dict(), "has_yaw": self.has_yaw, "K_KF_psi": None,
            "notes": [] if self.has_yaw else ["no yaw models: u_t = 0 (u1 = u2)"],
            "sign_convention": "u1 = u - u_t (left), u2 = u + u_t (right); u_t > 0 turns counter-clockwise",
            "anti_windup": ANTI_WINDUP,
            "state_space": {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(), "dt": self.T0,
                            "inputs": list(CONTROLLER_INPUTS), "outputs": list(CONTROLLER_OUTPUTS),
                            "states": list(ctl.state_names), "valid": "while no saturation is active"},
            "nominal_forward_loop_max_pole_modulus": self.nominal_loop.spectral_radius,
        }


class SynthesizedRuntime:
    """The synthesised controller step by step: ``step(measurements) -> (u1, u2)`` (measurements as
    :data:`sysid.design.CONTROLLER_INPUTS`), saturation and observer-based anti-windup (module docstring).

    States (:attr:`state_names`): ``forward[i]``, then with yaw ``psi_odometry[i]`` (the yaw-rate model's
    filter states), ``psi_estimate`` (the odometry yaw angle) and ``yaw[i]`` (``K_y``'s).
    """

    def __init__(self, design: SynthesizedController, *, saturate: bool = True):
        from ..design import CONTROLLER_INPUTS

        self._d, self._saturate = design, bool(saturate)
        f = design.forward
        self._fi = [CONTROLLER_INPUTS.index(m) for m in FORWARD_MEASUREMENTS]
        names = [f"forward[{i}]" for i in range(f.order)]
        if design.yaw is not None:
            o = design.yaw.odometry
            self._oi = [CONTROLLER_INPUTS.index(m) for m in ("theta1_dot", "theta2_dot")]
            self._ri = CONTROLLER_INPUTS.index("r_psi")
            no = o.nstates
            names += [f"psi_odometry[{i}]" for i in range(no - 1)] + ["psi_estimate"]
            names += [f"yaw[{i}]" for i in range(design.yaw.part.order)]
            if not (np.allclose(o.C[0, :-1], 0) and o.C[0, -1] == 1 and np.allclose(o.D, 0)):
                raise InputError("the odometry filter's output must be its last state (psi_estimate)")
        self._names = tuple(names)
        self.n_states = len(names)
        self._x = np.zeros(self.n_states)

    @property
    def saturate(self) -> bool:
        return self._saturate

    @property
    def state_names(self) -> tuple:
        return self._names

    @property
    def x(self) -> np.ndarray:
        return self._x.copy()

    def reset(self):
        self._x = np.zeros(self.n_states)

    def evaluate(self, x, meas, *, limit: float | None = None):
        """Outputs ``(u1, u2)`` and the next state for state ``x`` and inputs ``meas`` (linear unless ``limit``)."""
        d, x, meas = self._d, np.asarray(x, float), np.asarray(meas, float)
        f = d.forward
        nf = f.order
        xf = x[:nf]
        yf = meas[self._fi]
        u = float(f.C[0] @ xf + f.D[0] @ yf)
        xn = np.empty_like(x)
        if d.yaw is not None:
            o, p = d.yaw.odometry, d.yaw.part
            no = o.nstates
            xo, xy = x[nf:nf + no], x[nf + no:]
            yy = np.array([meas[self._ri], xo[-1]])  # [r_psi, psi_odo]
            u_t = float(p.C[0] @ xy + p.D[0] @ yy)
        else:
            u_t = 0.0
        u1, u2 = u - u_t, u + u_t
        if limit is not None:
            u1, u2 = float(np.clip(u1, -limit, limit)), float(np.clip(u2, -limit, limit))
        ua, uta = 0.5 * (u1 + u2), 0.5 * (u2 - u1)
        xn[:nf] = f.A @ xf + f.B @ yf + f.L[:, 0] * (ua - u)
        if d.yaw is not None:
            xn[nf:nf + no] = o.A @ xo + o.B @ meas[self._oi]
            xn[nf + no:] = p.A @ xy + p.B @ yy + p.L[:, 0] * (uta - u_t)
        return np.array([u1, u2]), xn

    def step(self, meas):
        """One DSP period: returns ``(u1, u2)`` and advances the state."""
        y, self._x = self.evaluate(self._x, meas, limit=self._d.options.u_limit if self._saturate else None)
        return y

    def state_space(self):
        """The unsaturated controller as ``(A, B, C, D)``, by superposition of :meth:`evaluate`."""
        from ..design import CONTROLLER_INPUTS

        n, m = self.n_states, len(CONTROLLER_INPUTS)
        A, B, C, D = np.zeros((n, n)), np.zeros((n, m)), np.zeros((2, n)), np.zeros((2, m))
        for j in range(n):
            e = np.zeros(n)
            e[j] = 1.0
            C[:, j], A[:, j] = self.evaluate(e, np.zeros(m))
        for j in range(m):
            e = np.zeros(m)
            e[j] = 1.0
            D[:, j], B[:, j] = self.evaluate(np.zeros(n), e)
        return A, B, C, D


def synthesize(models: dict, weights, *, method: str, levels: dict, u_limit: float | None = None,
               rule: PerformanceRule | None = None, reduce: bool = True, reduction_tolerance: float = 0.05,
               min_order: int = 1, dscale_order: int = 2, max_iter: int = 6,
               gamma_factor: float = 1.1, delay_allowance: float = 2.0, gain_allowance: float = 0.4,
               allowance_order: int = 3, allowance_form: str = "max",
               anti_windup: str = "search") -> SynthesizedController:
    """Synthesise an H-infinity or mu controller from the identified models and their uncertainty weights.

    Parameters
    ----------
    models : dict
        From :func:`sysid.load_models`: ``tilt``, ``motor`` and optionally the yaw models
        ``theta1_u1``, ``theta2_u2``, ``psi`` (all three for a yaw part).
    weights : Mapping
        The uncertainty weights (:class:`~sysid.weights.ModelWeights` or uncertainty.json): ``tilt``,
        ``motor`` and, with yaw, ``theta1_u1``, ``theta2_u2``.
    method : {"hinf", "mu"}
    levels : dict
        Signal levels of the balance logs (models.json ``signal_levels``: standard deviations of ``u``,
        ``phi_dot``, ``theta_dot``).
    u_limit : float, optional
        Duty limit (default ``CascadeOptions.u_limit``, 50).
    rule : PerformanceRule, optional
    reduce : bool
        Reduce each part (module docstring).
    reduction_tolerance : float
        Relative mu loss allowed by the reduction.
    min_order : int
        Lowest order tried by the reduction.
    dscale_order : int
        Order of the D-scaling fits (``"mu"``; 0-4).
    max_iter : int
        Most D-K iterations (``"mu"``).
    gamma_factor : float
        Sub-optimality of each H-infinity step (> 1).
    delay_allowance : float
        Unmodelled actuation delay the forward part is designed robust to, periods of ``T0`` (>= 0;
        :class:`~sysid.synthesis.plant.DesignUncertainty`).  Default 2: the physical family's copies
        have one or two samples more than the identified models.
    gain_allowance : float
        Relative gain spread of the actuation allowed with it (0 <= r < 1).  Default 0.4: the
        family's +-40 % parameter spread (it moves the models' gain by 0.3 for the median copy).
    allowance_order : int
        Order of the rational overbound of the design weights (1-4).
    allowance_form : {"max", "channel"}
        ``"max"`` (default): the allowance is max-ed into the identified tilt and motor weights
        (:func:`~sysid.synthesis.plant.design_weights`: two output-form channels, each covering its
        identified weight and the allowance).  ``"channel"``: a separate input-multiplicative actuator
        channel at the duty beside the identified channels (:func:`~sysid.synthesis.plant.actuator_weight`;
        SB10AD finds no controller for it with the tilt channel, SB10DD does, badly conditioned).
        With both allowances 0 the identified weights alone are used.
    anti_windup : {"search", "dual_lqr"}
        How each part's anti-windup gain ``L`` is chosen: ``"search"`` (default; :func:`choose_anti_windup`,
        about 1-2 s) or the dual-LQR gain (the former rule; ``SynthesisPart.anti_windup`` None).

    Returns
    -------
    SynthesizedController
        ``derivation["design_uncertainty"]`` states the allowance asked, the one achieved (the
        back-off: when no controller exists for the full allowance, it is scaled by 1/2, 1/4 and 0
        in turn) and the actuator weight with its check.

    Raises
    ------
    InputError
        A model, weight or level is missing, or an option is out of range.
    ArithmeticError
        The synthesis found no stabilising controller.
    """
    from ..design import derived_options
    from ..design.presets import DerivedRule
    from ..design.realize import cancel_common_factors

    from .plant import design_weights

    check_choice("method", method, METHODS)
    check_choice("allowance_form", allowance_form, ALLOWANCE_FORMS)
    check_choice("anti_windup", anti_windup, ANTI_WINDUP_GAINS)
    design = DesignUncertainty(delay_allowance, gain_allowance, allowance_order)
    rule = rule or PerformanceRule()
    if not 0 <= reduction_tolerance < 1:
        raise InputError(f"reduction_tolerance must be in [0, 1), got {reduction_tolerance!r}")
    for k in ("tilt", "motor"):
        if k not in models:
            raise InputError(f"the synthesis needs the {k} model (balance logs)")
    derived = derived_options({k: cancel_common_factors(m) if k == "tilt" else m for k, m in models.items()}, levels,
                              u_limit=u_limit)
    o = derived.options
    dr = DerivedRule()
    sigma = rule.sigma_factor or dr.sigma_factor
    w_theta = rule.theta_bandwidth or o.pid_kp
    w_psi = rule.psi_bandwidth or dr.yaw_bandwidth
    opts = dict(reduce=reduce, tolerance=reduction_tolerance, min_order=min_order, dscale_order=dscale_order,
                max_iter=max_iter, gamma_factor=gamma_factor)
    forward, failures = None, []
    for scale in ((1.0, 0.5, 0.25, 0.0) if design.active else (0.0,)):
        du = design.scaled(scale)
        act, fw = None, weights
        if du.active and allowance_form == "channel":
            act = actuator_weight(du, models["tilt"].Ts)
        elif du.active:
            fw = design_weights(weights, du, models["tilt"].Ts)
        fp = forward_problem(models, fw, levels=derived.derivation["signal_levels"], u_limit=o.u_limit,
                             bandwidth=w_theta, rule=rule, sigma_factor=sigma, actuator=act)
        try:
            forward = _part(fp, method, **opts)
        except ArithmeticError as exc:
            failures.append({"scale": scale, "error": str(exc)})
            continue
        break
    if forward is None:
        raise ArithmeticError(f"the synthesis found no controller: {failures[-1]['error']}")
    yaw = None
    if all(k in models for k in _YAW_MODELS):
        yp = yaw_problem(models, weights, u_limit=o.u_limit, bandwidth=w_psi, rule=rule)
        yaw = YawPart(yaw_odometry(models, fp.T0), _part(yp, method, **opts))
    how = {"theta_bandwidth_rad_s": w_theta,
           "theta_bandwidth_rule": ("given" if rule.theta_bandwidth else
                                    "the derived cascade's wheel-angle crossover: Kp of PID_theta"),
           "psi_bandwidth_rad_s": w_psi if yaw else None, "sigma_factor": sigma,
           "signal_levels": derived.derivation["signal_levels"], "u_limit": o.u_limit,
           "design_uncertainty": {
               "asked": design.to_dict(), "achieved": du.to_dict(), "scale": scale, "backoff": failures,
               "form": allowance_form,
               "weight": None if act is None else {k: act[k] for k in ("numerator", "denominator", "check")},
               "design_weights": (None if fw is weights else
                                  {c: {k: fw[c][k] for k in ("numerator", "denominator", "check")}
                                   for c in ("tilt", "motor")}),
               "rule": ("the forward part is robust to the identified tilt and motor weights and, at the same "
                        "time, to an input-multiplicative perturbation of the duty covering a gain within "
                        "1 +- gain_spread with up to delay_samples periods of extra delay ('max': max-ed into "
                        "the tilt and motor channels' weights; 'channel': a separate channel at the duty); when "
                        "no controller exists, the allowance is scaled by 1/2, 1/4, 0 in turn"),
               "robust_stability_mu": forward.reduction.get("rs_mu")}}
    design = SynthesizedController(fp.T0, method, o, models, forward, yaw, rule, how)
    return choose_anti_windup(design) if anti_windup == "search" else design


# ---------------------------------------------------------------------------------------------- anti-windup gain

AW_FACTORS = (0.9, 0.5, 0.0)
AW_OVERDRIVE = (1.02, 1.05)
AW_SECONDS = 20.0
AW_T_STEP = 0.5


def _mode_groups(A):
    """The controller's modes with ``|lambda| < 1``, each real one alone and each complex pair together:
    ``(lambda, V)`` with ``V`` a real basis (``n x k``) of the mode's invariant subspace."""
    lam, V = np.linalg.eig(A)
    groups = []
    for i in np.argsort(-np.abs(lam), kind="stable"):
        if abs(lam[i]) >= 1 or lam[i].imag < -1e-12 * max(1.0, abs(lam[i])):
            continue
        v = V[:, i]
        if abs(lam[i].imag) > 1e-12 * max(1.0, abs(lam[i])):
            groups.append((complex(lam[i]), np.column_stack((v.real, v.imag))))
        else:
            groups.append((complex(lam[i].real), np.real(v)[:, None]))
    return groups


def _mode_gain(A, C, Vs, lam, z):
    """``L`` (``n``) moving the mode ``lam`` (real basis ``Vs`` of its invariant subspace) of ``A - L C`` to ``z``
    (``z``'s conjugate too for a pair) and leaving every other eigenvalue of ``A`` where it is (``L`` in the
    mode's subspace, which the other modes' left eigenvectors annihilate)."""
    W = np.linalg.pinv(Vs)
    As, Cs = W @ A @ Vs, C @ Vs
    if Vs.shape[1] == 1:
        return (Vs[:, 0] * (lam.real - z.real) / Cs[0, 0])
    # 2x2: Ackermann, char poly of A_s - L_s C_s = (s - z)(s - conj z)
    a1, a0 = -2 * z.real, abs(z) ** 2
    obs = np.vstack((Cs, Cs @ As))
    phi = As @ As + a1 * As + a0 * np.eye(2)
    return Vs @ (phi @ np.linalg.solve(obs, np.array([0.0, 1.0])))


def _aw_candidates(part):
    """The candidate gains of one part: ``L = 0``, the dual-LQR gain and each stable mode moved alone to
    ``factor x lambda`` (:data:`AW_FACTORS`)."""
    n = part.order
    cands = [({"kind": "none"}, np.zeros(n)), ({"kind": "dual_lqr"}, _observer_gain(part.A, part.C)[:, 0])]
    for lam, Vs in _mode_groups(part.A):
        for fac in AW_FACTORS:
            z = fac * lam
            try:
                L = _mode_gain(part.A, part.C, Vs, lam, z)
            except np.linalg.LinAlgError:
                continue
            if not np.all(np.isfinite(L)):
                continue
            cands.append(({"kind": "mode", "pole": [lam.real, lam.imag], "moved_to": [z.real, z.imag],
                           "factor": fac}, np.real(L)))
    return cands


def _aw_costs(design, Lf, Ly, *, overdrive=AW_OVERDRIVE, seconds=AW_SECONDS, t_step=AW_T_STEP):
    """The saturated wheel-angle steps of :func:`sysid.synthesis.windup.windup_demonstration` (same plant,
    steps, clipping and bounded-ness rule), for ``K`` candidate gains at once (``Lf`` ``(K, n_f)``, ``Ly``
    ``(K, n_y)``).  Per candidate and step (arrays ``(K, len(overdrive))``): not bounded; the 2 % settling time
    (the run's length after the step when not bounded or not settled); the overshoot and the mean squared error
    ``((r - theta) / step)^2`` after the step (0 when not bounded)."""
    from ..analysis.time import PLANT_SIGNALS, identified_plant, simulate_loop

    T0, lim = design.T0, float(design.options.u_limit)
    plant = identified_plant(design.models, thetadot_plant=getattr(design.options, "thetadot_plant", "motor"))
    n = int(round(seconds / T0))
    k0 = int(round(t_step / T0))
    ref = np.zeros((n, 2))
    ref[k0:, 0] = 1.0
    unit = simulate_loop(plant, design.controller(saturate=False), ref, u_limit=None)
    s_lin = lim / float(np.max(np.abs(np.concatenate((unit["u1"], unit["u2"])))))
    Ap, Bp = np.asarray(plant.A), np.asarray(plant.B)
    Cp = np.zeros((len(PLANT_SIGNALS), Ap.shape[0]))
    for i, s in enumerate(plant.output_labels):
        Cp[PLANT_SIGNALS.index(s)] = plant.C[i]
    rt = design.controller()
    f, K = design.forward, Lf.shape[0]
    yw = design.yaw
    tail = n - int(round(1.0 / T0))
    diverged, settle, over, cost = [], [], [], []
    horizon = (n - k0) * T0
    for od in overdrive:
        step = od * s_lin
        x = np.zeros((K, Ap.shape[0]))
        xf = np.zeros((K, f.order))
        if yw is not None:
            xo, xy = np.zeros((K, yw.odometry.nstates)), np.zeros((K, yw.part.order))
        dead, sat_tail, ise = np.zeros(K, bool), np.zeros(K, bool), np.zeros(K)
        last_out, peak = np.full(K, -1), np.zeros(K)
        with np.errstate(all="ignore"):
            for k in range(n):
                y = x @ Cp.T
                r = step if k >= k0 else 0.0
                meas = np.column_stack((np.full(K, r), np.zeros(K), y[:, :6]))
                yf = meas[:, rt._fi]
                u = xf @ f.C[0] + yf @ f.D[0]
                if yw is not None:
                    yy = np.column_stack((meas[:, rt._ri], xo[:, -1]))
                    ut = xy @ yw.part.C[0] + yy @ yw.part.D[0]
                else:
                    ut = 0.0
                u1, u2 = np.clip(u - ut, -lim, lim), np.clip(u + ut, -lim, lim)
                xf = xf @ f.A.T + yf @ f.B.T + Lf * (0.5 * (u1 + u2) - u)[:, None]
                if yw is not None:
                    xo = xo @ yw.odometry.A.T + meas[:, rt._oi] @ yw.odometry.B.T
                    xy = xy @ yw.part.A.T + yy @ yw.part.B.T + Ly * (0.5 * (u2 - u1) - ut)[:, None]
                x = x @ Ap.T + np.column_stack((u1, u2)) @ Bp.T
                e = (step - y[:, 0]) / step if k >= k0 else y[:, 0] / step
                bad = ~np.isfinite(y).all(axis=1) | (np.abs(e) > 3)
                dead |= bad
                if k >= tail:
                    sat_tail |= np.maximum(np.abs(u1), np.abs(u2)) >= lim * (1 - 1e-12)
                if k >= k0:
                    ise += np.where(dead, 0.0, e * e)
                    last_out = np.where(np.abs(e) > 0.02, k - k0, last_out)
                    peak = np.maximum(peak, np.where(dead, 0.0, -e))
                if dead.any():  # keep the fallen runs finite
                    x[dead], xf[dead] = 0.0, 0.0
                    if yw is not None:
                        xo[dead], xy[dead] = 0.0, 0.0
        out = dead | sat_tail
        diverged.append(out)
        settled = ~out & (last_out < n - 1 - k0)
        settle.append(np.where(settled, (last_out + 1) * T0, horizon))
        over.append(np.where(out, 0.0, peak))
        cost.append(np.where(out, 0.0, ise / (n - k0)))
    return tuple(np.column_stack(v) for v in (diverged, settle, over, cost))


def choose_anti_windup(design):
    """The anti-windup gains of ``design``'s parts, chosen by a small search (module docstring): every pair of
    a forward candidate and a yaw candidate (:func:`_aw_candidates`), ranked by the saturated steps of
    :func:`_aw_costs` (fewest not bounded, then the least error; the first listed on ties, ``L = 0`` first).
    Returns ``design`` with the chosen ``L`` and each part's record (``SynthesisPart.anti_windup``)."""
    fc = _aw_candidates(design.forward)
    yc = _aw_candidates(design.yaw.part) if design.yaw is not None else [({"kind": "none"}, np.zeros(0))]
    pairs = [(i, j) for i in range(len(fc)) for j in range(len(yc))]
    Lf = np.array([fc[i][1] for i, _ in pairs]).reshape(len(pairs), design.forward.order)
    Ly = np.array([yc[j][1] for _, j in pairs]).reshape(len(pairs), -1)
    div, settle, over, cost = _aw_costs(design, Lf, Ly)
    linear = 0  # (none, none): the linear controller
    # no worse than the linear controller on any step: bounded where it is, settled no later, no more overshoot
    ok = np.all((~div | div[linear]) & (settle <= settle[linear] + 1e-9)
                & ((over <= over[linear] + 1e-9) | div[linear]), axis=1)
    rank = np.lexsort((cost.sum(1), over.sum(1), settle.sum(1), div.sum(1), ~ok))
    best = int(rank[0])
    old = pairs.index((1, 1 if design.yaw is not None else 0))

    def rec(idx):
        return {"not_bounded": div[idx].astype(bool).tolist(), "settling_time_s": settle[idx].tolist(),
                "overshoot": over[idx].tolist(), "mean_squared_error": cost[idx].tolist()}

    search = {"rule": AW_RULE, "overdrive": list(AW_OVERDRIVE), "seconds": AW_SECONDS, "candidates": len(pairs),
              "chosen": rec(best), "linear_controller": rec(linear), "dual_lqr": rec(old)}
    i, j = pairs[best]
    fwd = replace(design.forward, L=Lf[best][:, None], anti_windup={**search, "gain": fc[i][0]})
    yaw = design.yaw
    if yaw is not None:
        yaw = replace(yaw, part=replace(yaw.part, L=Ly[best][:, None], anti_windup={**search, "gain": yc[j][0]}))
    return replace(design, forward=fwd, yaw=yaw)
