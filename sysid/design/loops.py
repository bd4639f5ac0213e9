"""The two state-feedback loops of the forward-backward cascade: the tilt loop and the theta_dot loop.

LQR_thetadot + KF_thetadot, eqs. (15)-(18), with integral action on ``theta_dot`` and output
``r_phidot``, are designed on one of two ``theta_dot`` plants (``CascadeOptions.thetadot_plant``):

- ``"bj"`` (the paper): the series of the reduced tilt loop (14) and the BJ wheel model
  ``phi_dot -> theta_dot`` (2), its noise model included;
- ``"motor"``: the inner loop's ``r_phidot -> u`` (full order, from the tilt model) in series with
  the first-order ``u -> theta_dot`` model of the balance logs, process noise at the duty.

Both series are composed by python-control (``control.series``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..lti.minimal import MinimalPart, minimal_part
from .options import CascadeOptions
from .realize import realize, realize_process
from ..lti.reduce import balanced_reduction, hankel_singular_values
from .servo import Servo, lqg_servo
from .tilt import TiltLoop, design_tilt_loop

__all__ = ["ThetadotPlant", "Loops", "design_loops", "thetadot_plant", "wheel_realization"]

_DESCRIPTIONS = {
    "bj": "series of the reduced tilt loop (14) and the BJ wheel model phi_dot -> theta_dot",
    "motor": "inner loop r_phidot -> u (full order, tilt model) in series with the first-order u -> theta_dot "
             "model of the balance logs",
}


@dataclass(frozen=True)
class ThetadotPlant:
    """The plant LQR_thetadot and KF_thetadot are designed on: ``r_phidot -> theta_dot``.

    ``x+ = A x + B r_phidot + J v``, ``theta_dot = C x``, ``v`` white with unit variance.
    """

    kind: str  # "bj" or "motor"
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    J: np.ndarray
    realization_record: MinimalPart | None = None  # what was removed to make it minimal

    @property
    def description(self) -> str:
        return _DESCRIPTIONS[self.kind]

    @property
    def order(self) -> int:
        return self.A.shape[0]


@dataclass(frozen=True)
class Loops:
    """The designed tilt loop, the theta_dot plant and the theta_dot loop."""

    tilt: TiltLoop
    plant: ThetadotPlant
    thetadot: Servo


def wheel_realization(wheel_model, order: int | None = None):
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


def thetadot_plant(models: dict, tilt: TiltLoop, o: CascadeOptions) -> ThetadotPlant:
    """The plant ``r_phidot -> theta_dot`` of LQR_thetadot / KF_thetadot for options ``o``."""
    # python-control costs 0.3-0.5 s to import (matplotlib with it); imported here, not with the
    # package, which `sysid simulate` loads for the Riccati solvers alone
    import control

    T0 = tilt.T0
    if o.thetadot_plant == "bj":
        red = tilt.reduced
        first = control.ss(red.A, red.B, red.C, red.D, T0)  # r_phidot -> phi_dot
        Aw, Bw, Cw, noise = wheel_realization(models["wheel"], o.wheel_order)
        second = control.ss(Aw, Bw, Cw, 0.0, T0)  # phi_dot -> theta_dot
    else:
        Am, Bm, Cm, Dm = realize_process(models["motor"])
        if abs(Dm[0, 0]) > 0:
            raise InputError("the u -> theta_dot model must have a lag or a delay (no direct feedthrough)")
        sv = tilt.servo
        first = control.ss(*_minimal_part(sv.A_cl, sv.G_cl, sv.C_w, sv.D_w, T0), T0)  # r_phidot -> u
        second = control.ss(Am, Bm, Cm, 0.0, T0)  # u -> theta_dot
        noise = Bm * np.sqrt(o.kf_thetadot_qw)  # process noise of variance kf_thetadot_qw at the duty
    plant = control.series(first, second)
    J = np.vstack((np.zeros((first.nstates, 1)), noise))  # the noise drives the second system alone
    mp = minimal_part(plant.A, np.hstack((plant.B, J)), plant.C, Ts=T0, controls=1,
                      what=f"the theta_dot plant ({_DESCRIPTIONS[o.thetadot_plant]})")
    return ThetadotPlant(o.thetadot_plant, mp.A, mp.B[:, :1], mp.C, mp.B[:, 1:], mp)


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


def _check_models(models: dict, o: CascadeOptions):
    need = ["tilt"] + (["wheel"] if o.thetadot_plant == "bj" else ["motor"])
    missing = [k for k in need if k not in models]
    if missing:
        what = {"tilt": "tilt (u -> phi_dot)", "wheel": "wheel (phi_dot -> theta_dot)",
                "motor": "motor (u -> theta_dot)"}
        raise InputError(f"no design without the {' and '.join(what[k] for k in missing)} model(s); they come "
                         "from balance logs")


def design_loops(models: dict, o: CascadeOptions, T0: float | None = None) -> Loops:
    """The tilt loop and the theta_dot loop for options ``o`` (``T0`` defaults to the tilt model's Ts)."""
    _check_models(models, o)
    tilt_m = models["tilt"]
    T0 = T0 or tilt_m.Ts
    tilt = design_tilt_loop(tilt_m, o)
    plant = thetadot_plant(models, tilt, o)
    sv = lqg_servo(plant.A, plant.B, plant.C, plant.J, T0, integral=True, q_integral=o.q_thetadot_integral,
                   q_output=o.q_thetadot_output, r=o.r_thetadot, kf_rv=o.kf_thetadot_rv, integrate=o.integrate,
                   names=(f"LQR_thetadot on the theta_dot plant ({plant.description})",
                          f"KF_thetadot on the theta_dot plant ({plant.description})"))
    if not sv.stable:
        raise InputError("LQR_thetadot + KF_thetadot do not stabilise the theta_dot plant (15)")
    return Loops(tilt, plant, sv)
