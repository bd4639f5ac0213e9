r"""The full cascade of the paper, designed from identified models: :func:`design_cascade`.

Outermost first: PID_theta -> LQR_thetadot + KF_thetadot (:mod:`sysid.design.loops`) ->
LQR_phidot + KF_phidot (:mod:`sysid.design.tilt`) -> the duty ``u``; the yaw channel's KF_psi
(:mod:`sysid.design.yaw`) and PI_psi give ``u_t``; ``u1 = u - u_t``, ``u2 = u + u_t``.  The
equations the DSP runs are in :mod:`sysid.design.controller`; every number and structural choice
is a field of :class:`~sysid.design.options.CascadeOptions`.

Presets: ``"paper"`` is the paper's numbers and structure; ``"derived"`` (the default) computes
every weight from the identified models and the signal levels of the logs, see
:mod:`sysid.design.presets`.

A :class:`Cascade` holds every gain and filter matrix by name, exports the controller
(:meth:`~Cascade.to_dict` is ``controller.json``, :meth:`~Cascade.to_control`), closes its
forward-backward channel on a plant (:meth:`~Cascade.close_on`, :attr:`~Cascade.nominal_loop`) and
describes itself (:meth:`~Cascade.summary`, what ``identify`` and ``sysid design`` print).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from ..errors import check_choice
from .closed_loop import ForwardLoop, close_forward_loop, forward_plant
from .controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS, CascadeController
from .frequency import bandwidth
from .loops import ThetadotPlant, design_loops
from .options import CascadeOptions
from .presets import PRESETS, DerivedRule, derived_options
from .realize import cancel_common_factors
from .servo import Servo
from .tilt import TiltLoop
from .yaw import YawFilter, design_yaw_filter

__all__ = ["Cascade", "design_cascade"]


@dataclass(frozen=True)
class Cascade:
    """A designed cascade: every gain and filter matrix by name (see :meth:`to_dict`).

    Attributes
    ----------
    T0 : float
    options : CascadeOptions
    preset : str
        ``"derived"``, ``"paper"`` or ``"custom"`` (explicit options).
    models : dict
        The identified models as given to :func:`design_cascade` (the nominal plant of
        :attr:`nominal_loop`).
    tilt : TiltLoop
        LQR_phidot + KF_phidot, their closed loop (13) and its reduction (14).
    thetadot_plant : ThetadotPlant
        The plant LQR_thetadot and KF_thetadot were designed on (``r_phidot -> theta_dot``).
    thetadot_loop : Servo
        LQR_thetadot + KF_thetadot and their closed loop (17).
    yaw : YawFilter or None
        KF_psi (None without yaw models: ``u_t = 0``).
    notes : tuple of str
    derivation : dict or None
        How the preset's numbers were derived (derived preset).
    """

    T0: float
    options: CascadeOptions
    preset: str
    models: dict = field(repr=False, compare=False)
    tilt: TiltLoop
    thetadot_plant: ThetadotPlant
    thetadot_loop: Servo
    yaw: YawFilter | None
    notes: tuple[str, ...]
    derivation: dict | None = None

    @property
    def has_yaw(self) -> bool:
        return self.yaw is not None

    K_thetadot = property(lambda self: self.thetadot_loop.K)
    K_thetadot_i = property(lambda self: self.thetadot_loop.K_i)
    K_KF_thetadot = property(lambda self: self.thetadot_loop.L)

    def controller(self, *, saturate: bool = True) -> CascadeController:
        """A step-by-step :class:`CascadeController` (with saturation and anti-windup unless ``saturate=False``)."""
        return CascadeController(self, saturate=saturate)

    def state_space(self):
        """The whole (unsaturated) controller as one discrete state space ``(A, B, C, D)``.

        Inputs ``CONTROLLER_INPUTS``, outputs ``CONTROLLER_OUTPUTS``, states
        ``controller().state_names`` (:meth:`CascadeController.state_space`).
        """
        return CascadeController(self, saturate=False).state_space()

    def to_control(self):
        """The exported controller as a ``control.StateSpace`` (``dt = T0``)."""
        import control  # 0.3-0.5 s to import: see sysid.design.loops.thetadot_plant

        A, B, C, D = self.state_space()
        return control.ss(A, B, C, D, self.T0, inputs=list(CONTROLLER_INPUTS), outputs=list(CONTROLLER_OUTPUTS))

    def close_on(self, plant) -> ForwardLoop:
        """The forward-backward loop of ``plant`` (``u -> [theta, theta_dot, phi_dot]``, a
        ``control.StateSpace``) closed by this controller without its yaw part, ``r_theta -> [theta, u]``
        (:func:`~sysid.design.closed_loop.close_forward_loop`)."""
        return close_forward_loop(replace(self, yaw=None).to_control(), plant)

    @cached_property
    def nominal_loop(self) -> ForwardLoop:
        """The nominal forward-backward loop: the identified models (unreduced) closed by the controller."""
        return self.close_on(forward_plant(self.models, self.options.thetadot_plant))

    def closed_loop_poles(self) -> dict[str, np.ndarray]:
        """Poles of the tilt loop (13), the theta_dot loop (17) and the yaw filter."""
        out = {"phidot_loop": self.tilt.closed_loop_poles(), "thetadot_loop": self.thetadot_loop.poles}
        if self.yaw is not None:
            out["KF_psi"] = self.yaw.poles()
        return out

    def conditioning(self) -> dict:
        """Per loop, how close to the edge its design is (controller.json ``conditioning``,
        :meth:`~sysid.design.servo.Servo.conditioning`): the Riccati solutions (solver, relative
        residual), the realisation designed on (states, what was removed below which Hankel
        singular value, the eigenvector condition number) and the feedback's peak gain in
        physical units."""
        unit = "duty (u)"
        out = {"phidot_loop": self.tilt.servo.conditioning(self.T0, realization=self.tilt.realization_record,
                                                           units=("rad/s of phi_dot", unit)),
               "thetadot_loop": self.thetadot_loop.conditioning(self.T0, realization=self.thetadot_plant.realization_record,
                                                                units=("rad/s of theta_dot", "rad/s of r_phidot"))}
        if self.yaw is not None and self.yaw.kf_solution is not None:
            out["KF_psi"] = {"kf": self.yaw.kf_solution.to_dict()}
        return out

    def thetadot_bandwidth(self) -> float:
        """-3 dB bandwidth (rad/s) of the designed theta_dot loop, ``r_thetadot -> theta_dot``."""
        sv = self.thetadot_loop
        return bandwidth(sv.A_cl, sv.G_cl, sv.C_y, self.T0)

    def summary(self) -> str:
        """What ``identify`` and ``sysid design`` print of the design: structure, key gains, the
        loops' bandwidth and largest pole moduli, the nominal forward-backward loop, the notes."""
        o, t = self.options, self.tilt
        law = f"K_phidot_i = {t.K_i:.4g}" if t.integral else f"K_phidot_r = {t.K_r:.4g}"
        if o.thetadot_plant == "bj":
            red = (f"reduced phi_dot loop (14): {t.reduced.order} states, largest relative error "
                   f"{t.reduction_error:.3g} below {t.error_band:.3g} rad/s")
        else:
            red = "the theta_dot plant holds the whole phi_dot loop (no reduction (14))"
        rho = self.nominal_loop.spectral_radius
        k_thd = float(abs(self.K_thetadot).max())
        lines = [
            f"controller design (preset {self.preset}; theta_dot plant '{o.thetadot_plant}', "
            f"{'with' if o.phidot_integral else 'no'} integral state on phi_dot):",
            f"  LQR_phidot: {law}, |K_phidot| = {float(abs(t.K).max()):.4g}; "
            f"LQR_thetadot: K_thetadot_i = {self.K_thetadot_i:.4g}, |K_thetadot| = {k_thd:.4g}",
            f"  PID_theta: Kp = {o.pid_kp:.4g}, Ki = {o.pid_ki:.4g}, Kd = {o.pid_kd:.4g}"
            + (f"; PI_psi: Kp = {o.pi_psi_kp:.4g}, Ki = {o.pi_psi_ki:.4g}" if self.has_yaw else ""),
            f"  theta_dot loop bandwidth {self.thetadot_bandwidth():.3g} rad/s; {red}",
            *(f"  {name}: largest pole modulus {abs(poles).max():.6f}"
              for name, poles in self.closed_loop_poles().items()),
            f"  whole forward-backward loop on the identified models: largest pole modulus {rho:.6f}"
            + ("" if rho < 1 else "  (NOT STABLE)"),
            *(f"  note: {note}" for note in self.notes),
        ]
        if rho >= 1:
            lines.append(f"  caution: preset '{self.preset}' does not stabilise the cascade on these models; "
                         "see the README ('Controller design') for why")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """``controller.json``: every gain and filter matrix, the options, the exported state space."""
        red = self.tilt.reduced
        ctl = CascadeController(self, saturate=False)
        A, B, C, D = ctl.state_space()
        o, plant = self.options, self.thetadot_plant
        return {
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
            "thetadot_plant": {"kind": plant.kind, "description": plant.description, "A": plant.A.tolist(),
                               "B": plant.B.tolist(), "C": plant.C.tolist()},
            "K_thetadot": self.K_thetadot.tolist(), "K_thetadot_i": self.K_thetadot_i,
            "K_KF_thetadot": self.K_KF_thetadot.tolist(),
            "thetadot_bandwidth_rad_s": self.thetadot_bandwidth(),
            "PID_theta": {"Kp": o.pid_kp, "Ki": o.pid_ki, "Kd": o.pid_kd,
                          "law": "r_thetadot = Kp (r_theta - theta) + Ki I_theta - Kd theta_dot"},
            "PI_psi": {"Kp": o.pi_psi_kp, "Ki": o.pi_psi_ki} if self.has_yaw else None,
            "K_KF_psi": self.yaw.L.tolist() if self.has_yaw else None,
            "KF_psi_odometry": self.yaw.odometry_dict() if self.has_yaw else None,
            "yaw_model": {"A": self.yaw.A.tolist(), "B": self.yaw.B.tolist(), "C": self.yaw.C.tolist()}
            if self.has_yaw else None,
            "sign_convention": "u1 = u - u_t (left), u2 = u + u_t (right); u_t > 0 turns counter-clockwise",
            "anti_windup": "conditional integration while u1 or u2 is saturated",
            "state_space": {"A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(), "dt": self.T0,
                            "inputs": list(CONTROLLER_INPUTS), "outputs": list(CONTROLLER_OUTPUTS),
                            "states": list(ctl.state_names), "valid": "while no saturation is active"},
            "closed_loop_poles_max_modulus": {k: float(np.abs(v).max()) for k, v in self.closed_loop_poles().items()},
            "conditioning": self.conditioning(),
            "nominal_forward_loop_max_pole_modulus": self.nominal_loop.spectral_radius,
        }


def design_cascade(models: dict, *, preset: str = "derived", options: CascadeOptions | None = None,
                   levels: dict | None = None, u_limit: float | None = None, rule: DerivedRule | None = None,
                   T0: float | None = None, yaw_structure: str | None = None, wheel_radius: float | None = None,
                   track_width: float | None = None) -> Cascade:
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
        Saturation of ``u1``, ``u2`` for the presets, in the logs' units (default
        ``CascadeOptions.u_limit``, 50 duty); ``options`` carry their own.
    rule : DerivedRule, optional
        The constants of the ``"derived"`` rules (:class:`sysid.design.presets.DerivedRule`).
    T0 : float, optional
        Defaults to the tilt model's Ts.
    yaw_structure : {"paper", "odometry"}, optional
        KF_psi's structure for the ``"derived"`` preset (default: ``"odometry"`` when
        ``wheel_radius`` and ``track_width`` are given, else ``"paper"``; see
        :func:`sysid.design.presets.derived_options`).
    wheel_radius, track_width : float, optional
        Wheel radius r and track width b, metres (the odometry's yaw rate is
        ``(r/b)(theta2_dot - theta1_dot)``).

    Returns
    -------
    Cascade
    """
    check_choice("preset", preset, PRESETS)
    given = models
    # idle common factors of an identified model leave nearly uncontrollable modes (minreal)
    models = {k: cancel_common_factors(m) if k in ("tilt", "wheel") else m for k, m in models.items()}
    how = loops = None
    if options is not None:
        o, preset = options, "custom"
    elif preset == "paper":
        o = CascadeOptions() if u_limit is None else CascadeOptions(u_limit=u_limit)
    else:
        derived = derived_options(models, levels, u_limit=u_limit, rule=rule, yaw_structure=yaw_structure,
                                  wheel_radius=wheel_radius, track_width=track_width)
        o, how, loops = derived.options, derived.derivation, derived.loops
    if loops is None or T0 not in (None, models["tilt"].Ts):
        loops = design_loops(models, o, T0)
    T0 = T0 or models["tilt"].Ts
    notes = []
    yaw = None
    if "psi" in models:
        yaw = design_yaw_filter(models["psi"], T0, o)
    else:
        notes.append("no yaw models (no usable yaw logs): the forward-backward cascade alone; u_t = 0 (u1 = u2)")
    return Cascade(T0, o, preset, given, loops.tilt, loops.plant, loops.thetadot, yaw, tuple(notes), how)
