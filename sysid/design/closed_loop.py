"""The forward-backward loop: a controller of the cascade's signals closed on any plant.

A plant here is a discrete ``control.StateSpace`` from the duty ``u`` (both wheels) to the
measurements :data:`PLANT_OUTPUTS` -- the nominal plant of the identified models
(:func:`forward_plant`) or the simulator's linearised robot
(:func:`sysid.sim.linear.planar_measurement_model`); the controller is a state space with the
inputs and outputs of :class:`~sysid.design.controller.CascadeController`
(:meth:`sysid.design.Cascade.to_control`).  Both loops are composed by python-control's
``interconnect`` on the signals' names.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import check_choice
from .controller import CONTROLLER_OUTPUTS
from .loops import wheel_realization
from .options import THETADOT_PLANTS
from .realize import realize, realize_process

__all__ = ["PLANT_OUTPUTS", "ForwardLoop", "forward_plant", "close_forward_loop"]

PLANT_OUTPUTS = ("theta", "theta_dot", "phi_dot")


@dataclass(frozen=True)
class ForwardLoop:
    """The closed forward-backward loop ``r_theta -> [theta, u]``.

    ``x+ = A x + B r_theta``, ``[theta, u] = C x + D r_theta`` with ``u = (u1 + u2)/2`` the duty;
    the plant's states come first, then the controller's.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    T0: float

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    @property
    def spectral_radius(self) -> float:
        """The largest pole modulus (below one: the loop is stable)."""
        return float(np.abs(self.poles()).max())

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1

    def dc_gain(self) -> float:
        """Static gain ``r_theta -> theta`` (1: no static error)."""
        return float((self.C[0] @ np.linalg.solve(np.eye(len(self.A)) - self.A, self.B[:, 0])) + self.D[0, 0])

    def step(self, n: int, *, amplitude: float = 1.0):
        """Wheel angle and duty for a step of ``r_theta`` of ``amplitude`` rad, ``n`` samples from rest.

        Returns
        -------
        theta, u : ndarray (n,)
        """
        x = np.zeros(self.A.shape[0])
        out = np.empty((n, 2))
        for k in range(n):
            out[k] = (self.C @ x + self.D[:, 0]) * amplitude
            x = self.A @ x + self.B[:, 0]
        return out[:, 0], out[:, 1]


def forward_plant(models: dict, thetadot_plant: str = "bj", *, wheel_order: int | None = None):
    """Nominal forward-backward plant ``u -> [theta, theta_dot, phi_dot]`` from the identified models.

    ``phi_dot`` from the tilt model; ``theta_dot`` from the BJ wheel model driven by the tilt
    model's output (``"bj"``) or from the ``u -> theta_dot`` motor model (``"motor"``);
    ``theta+ = theta + T0 theta_dot``.  Noise-free; ``wheel_order`` reduces the wheel model as
    :func:`~sysid.design.loops.wheel_realization` does.

    Returns
    -------
    control.StateSpace
        Input ``u``, outputs :data:`PLANT_OUTPUTS`; states: the tilt model's, the wheel or
        motor model's, ``theta``.
    """
    # python-control costs 0.3-0.5 s to import (matplotlib with it); imported here, not with the
    # package, which `sysid simulate` loads for the Riccati solvers alone
    import control

    check_choice("thetadot_plant", thetadot_plant, THETADOT_PLANTS)
    t = realize(models["tilt"])
    T0 = models["tilt"].Ts
    tilt = control.ss(t.A, t.B, t.C, 0.0, T0, inputs=["u"], outputs=["phi_dot"], name="tilt")
    if thetadot_plant == "bj":
        Aw, Bw, Cw, _ = wheel_realization(models["wheel"], wheel_order)
        wheel = control.ss(Aw, Bw, Cw, 0.0, T0, inputs=["phi_dot"], outputs=["theta_dot"], name="wheel")
    else:
        Am, Bm, Cm, Dm = realize_process(models["motor"])
        wheel = control.ss(Am, Bm, Cm, Dm, T0, inputs=["u"], outputs=["theta_dot"], name="motor")
    angle = control.ss([[1.0]], [[T0]], [[1.0]], 0.0, T0, inputs=["theta_dot"], outputs=["theta"], name="theta")
    return control.interconnect([tilt, wheel, angle], inplist=["u"], inputs=["u"], outlist=list(PLANT_OUTPUTS),
                                outputs=list(PLANT_OUTPUTS), name="forward_plant")


def close_forward_loop(controller, plant) -> ForwardLoop:
    """The forward-backward loop of ``plant`` closed by ``controller``, ``r_theta -> [theta, u]``.

    Both wheel rates equal ``theta_dot`` on this channel and ``r_psi = psi_dot = 0``; give the
    controller without its yaw part (:meth:`sysid.design.Cascade.close_on` does), whose
    integrators this channel neither drives nor sees (they would be poles at ``z = 1``).

    Parameters
    ----------
    controller : control.StateSpace
        Inputs ``r_theta``, ``theta``, ``theta_dot``, ``phi_dot``, ``theta1_dot``, ``theta2_dot``
        (``r_psi`` and ``psi_dot`` are held at zero), outputs ``u1``, ``u2``.
    plant : control.StateSpace
        Input ``u``, outputs :data:`PLANT_OUTPUTS`.
    """
    import control  # see forward_plant

    ctl = controller.copy(name="controller")
    pl = plant.copy(name="plant")
    duty = control.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[0.5, 0.5]], ctl.dt,
                      inputs=list(CONTROLLER_OUTPUTS), outputs=["u"], name="duty")  # u = (u1 + u2)/2
    loop = control.interconnect(
        [pl, ctl, duty],
        connections=[["plant.u", "duty.u"], ["duty.u1", "controller.u1"], ["duty.u2", "controller.u2"],
                     *(["controller." + y, "plant." + y] for y in PLANT_OUTPUTS),
                     ["controller.theta1_dot", "plant.theta_dot"], ["controller.theta2_dot", "plant.theta_dot"]],
        inplist=["controller.r_theta"], inputs=["r_theta"],
        outlist=["plant.theta", "duty.u"], outputs=["theta", "u"],
        ignore_inputs=["controller.r_psi", "controller.psi_dot"])
    return ForwardLoop(loop.A, loop.B, loop.C, loop.D, float(ctl.dt))
