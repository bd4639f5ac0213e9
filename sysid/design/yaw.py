r"""KF_psi: the yaw-gyro bias filter of the cascade's yaw channel, in two structures.

Both run in the same form (:class:`~sysid.design.controller.CascadeController`), per sample
``k`` with the yaw gyro ``psi_dot`` and the wheel rates ``w = [theta1_dot, theta2_dot]``:

    ``x_hat = x_bar + L (psi_dot - C x_bar)``,  ``psi_dot_hat = psi_dot - x_hat[BIAS]``,
    ``x_bar+ = A x_hat + B w``,

and the controller integrates ``psi_hat+ = psi_hat + T0 psi_dot_hat`` (21).

``"paper"`` -- eqs. (22)-(26).  The yaw rate is modelled from the wheel rates by the identified
first-order models ``psi_dot = W_psi_theta1 theta1_dot + W_psi_theta2 theta2_dot + b``: state
``[b, m1, m2]`` with ``m_i`` the output of ``W_psi_theta_i`` and the gyro bias ``b`` a random
walk ``b+ = b + b_const T0 v`` (23); output ``psi_dot = b + m1 + m2``; current-estimate form
(:func:`~sysid.design.riccati.kalman_current`).  Whatever the models miss of the yaw rate is taken
for bias: identified on closed-loop logs with quantised wheel rates the models' gains are 2-10 %
low on the simulated robots, and 25 s after a yaw step the yaw angle is 1.5-4.8 % beyond it with
ideal sensors (10-12 % off with the simulator's drifting gyro bias: the bias estimate is slow),
for good (README, "Controller design").

``"odometry"`` -- the wheel odometry ``psi_dot_odo = (r/b)(theta2_dot - theta1_dot)``
(``r`` wheel radius, ``b`` track width; the body's tilt cancels in the difference of the
relative wheel rates) is a second measurement of the same rotation, without the gyro's bias.
Its wheel rates are count differences, so its error is white in the *angle* (the counts'
quantisation), not in the rate; KF_psi therefore measures the angle: the integrated gyro
minus the odometry angle, ``z(k) = T0 sum_{j<k} (psi_dot(j) - psi_dot_odo(j))``, is the
integrated bias ``beta`` plus that noise:

    ``beta+ = beta + T0 b + T0 v_gyro``,  ``b+ = b + b_const T0 v``,  ``z = beta + e``,

``var(v_gyro) = kf_psi_rv``, ``var(e) = (r/b)^2 T0^2 D_theta`` (the odometry angle's variance when
each wheel rate's noise of variance ``D_theta`` comes from differenced counts).  Its steady-state
current-estimate gains ``[K1, K2]`` (:attr:`YawFilter.angle_gain`) give ``beta_hat``, ``b_hat``;
the controller subtracts from the gyro ``c(k) = (beta_hat(k) - beta_hat(k-1)) / T0``, so that its
``psi_hat(k+1) = T0 sum_{j<=k} psi_dot(j) - beta_hat(k)`` is the filter's yaw-angle estimate: held
onto the odometry angle at low frequency, whatever the bias did before.  Everything ``c(k)``
needs was measured at ``k - 1`` (the odometry of sample ``k`` enters through ``B``), so the
filter runs in the form above exactly, with the state
``[c, b_hat, d]`` (``d = z - beta_hat``, the bias-corrected gyro's yaw angle minus the
odometry's, rad), ``C = [1, 0, 0]`` (the innovation ``psi_dot - c`` is the corrected gyro rate),
``L = [0, 0, T0]`` and, with ``E = [T0, -T0, 1]`` (so that ``e+ = E x_hat - T0 psi_dot_odo`` is the
next angle innovation) and the odometry row ``g = (r/b)[-1, 1]``::

    A = [[0, 1, 0] + (K1/T0) E,      B = -[K1,
         [0, 1, 0] + K2 E,                  T0 K2,
         (1 - K1) E]                        T0 (1 - K1)] g

(derivation in :func:`design_odometry_filter`).  The yaw models are not used.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError, check_choice
from .options import YAW_STRUCTURES, CascadeOptions
from .riccati import kalman_current

__all__ = ["YawFilter", "design_yaw_filter", "design_odometry_filter", "with_yaw_structure"]


@dataclass(frozen=True)
class YawFilter:
    """KF_psi: ``x+ = A x_hat + B [theta1_dot, theta2_dot]``, innovation ``psi_dot - C x``, gain ``L``.

    Attributes
    ----------
    A, B, C, L : ndarray
        The filter as :class:`~sysid.design.controller.CascadeController` runs it (module
        docstring); ``L`` is ``(n, 1)``.
    state_names : tuple of str
        Names of the entries of ``x``.  ``"paper"``: ``psi_dot_bias`` (rad/s), then the yaw rate
        each wheel rate's model contributes (``psi_dot_from_theta1_dot``, ...); ``"odometry"``:
        ``psi_dot_correction`` (the rate the controller subtracts from the gyro, rad/s),
        ``psi_dot_bias`` (rad/s) and ``psi_minus_odometry`` (rad).
    structure : {"paper", "odometry"}
    odometry_gain : ndarray (2,) or None
        ``"odometry"``: ``(r/b)[-1, 1]``, the odometry yaw rate per wheel rate ``[theta1_dot,
        theta2_dot]`` (1).
    angle_gain : ndarray (2,) or None
        ``"odometry"``: the angle filter's current-estimate gains ``[K1, K2]`` on
        ``[beta, b]`` (rad/rad and 1/s).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    state_names: tuple[str, ...]
    structure: str = "paper"
    odometry_gain: np.ndarray | None = None
    angle_gain: np.ndarray | None = None
    kf_solution: object = field(default=None, compare=False, repr=False)  # the Riccati record (sysid.lti)

    BIAS = 0  # the entry the controller subtracts from the gyro (the bias estimate; with odometry, c)

    @property
    def order(self) -> int:
        return self.A.shape[0]

    @property
    def bias_index(self) -> int:
        """Index of the gyro-bias estimate in the state (0 ``"paper"``, 1 ``"odometry"``)."""
        return self.state_names.index("psi_dot_bias")

    def poles(self) -> np.ndarray:
        """Poles of the filter, the eigenvalues of ``(I - L C) A`` (``"paper"``: of the estimation
        error; ``"odometry"``: the angle filter's two and 0)."""
        return np.linalg.eigvals((np.eye(self.order) - self.L @ self.C) @ self.A)

    def without_bias_estimate(self) -> YawFilter:
        """The same filter with the gyro correction held at zero: ``psi_hat`` integrates the raw gyro.

        Row :attr:`BIAS` of ``A``, ``B`` and ``L`` is zero, so that entry stays at its initial zero.
        """
        A, B, L = self.A.copy(), self.B.copy(), self.L.copy()
        A[self.BIAS], B[self.BIAS], L[self.BIAS] = 0.0, 0.0, 0.0
        return replace(self, A=A, B=B, L=L)

    def odometry_dict(self) -> dict | None:
        """The odometry structure's own numbers for ``controller.json`` (None for ``"paper"``):
        ``odometry_gain`` (the row ``(r/b)[-1, 1]``), ``K_KF_psi_angle`` (``[K1, K2]``) and the
        angle filter's noise model."""
        if self.structure != "odometry":
            return None
        return {"odometry_gain": self.odometry_gain.tolist(), "K_KF_psi_angle": self.angle_gain.tolist(),
                "angle_measurement": "z = T0 sum (psi_dot - odometry_gain [theta1_dot, theta2_dot]), rad",
                "angle_model": "beta+ = beta + T0 b + T0 v_gyro, b+ = b + bias_b T0 v, z = beta + e"}


def design_yaw_filter(psi_model, T0: float, opts: CascadeOptions) -> YawFilter:
    """KF_psi in the structure ``opts.yaw_structure``.

    Parameters
    ----------
    psi_model : ProcessModel
        The yaw-rate model ``[theta1_dot, theta2_dot] -> psi_dot`` (``"paper"``; the
        ``"odometry"`` structure does not use it).
    T0 : float
        Sampling period, s.
    opts : CascadeOptions
        ``yaw_structure``, ``D_theta``, ``bias_b``, ``kf_psi_rv`` and, for ``"odometry"``,
        ``wheel_radius`` and ``track_width``.
    """
    if opts.yaw_structure == "odometry":
        return design_odometry_filter(T0, opts)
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
    kf = kalman_current(A, C, Qw, opts.kf_psi_rv, problem="KF_psi on the yaw models (paper structure)", Ts=T0)
    names = ("psi_dot_bias",) + tuple(f"psi_dot_from_{name}" for name in psi_model.input_names)
    return YawFilter(A, B, C, kf.L, names, kf_solution=kf.solution)


def design_odometry_filter(T0: float, opts: CascadeOptions) -> YawFilter:
    r"""KF_psi of the ``"odometry"`` structure (module docstring).

    Derivation.  The angle filter on ``[beta, b]`` with ``z(k)`` gives, with the innovation
    ``e(k) = z(k) - beta_bar(k)``: ``beta_hat = beta_bar + K1 e``, ``b_hat = b_bar + K2 e``,
    ``beta_bar+ = beta_hat + T0 b_hat``, ``b_bar+ = b_hat``.  With ``d = z - beta_hat`` and
    ``z+ = z + T0 (psi_dot - psi_dot_odo)``: ``e+ = d + T0 (psi_dot - psi_dot_odo - b_hat)``,
    ``b_hat+ = b_hat + K2 e+``, ``d+ = (1 - K1) e+`` and ``c+ = (beta_hat+ - beta_hat) / T0 =
    b_hat + (K1/T0) e+``.  In the controller's form with ``x = [c, b_hat, d]``, ``C = [1, 0, 0]``
    and ``L = [0, 0, T0]``: ``x_hat = [c, b_hat, d + T0 (psi_dot - c)]``, so ``e+ = E x_hat -
    T0 psi_dot_odo`` with ``E = [T0, -T0, 1]``, which gives ``A`` and ``B`` of the module docstring.

    Raises
    ------
    InputError
        Without ``wheel_radius`` and ``track_width``, or when the angle filter's Riccati equation
        has no stabilising solution (``bias_b = 0``).
    """
    if opts.wheel_radius is None or opts.track_width is None:
        raise InputError("the odometry yaw structure needs the wheel radius and the track width "
                         "(CascadeOptions.wheel_radius, track_width, m)")
    ratio = opts.wheel_radius / opts.track_width
    g = ratio * np.array([-1.0, 1.0])
    Aa = np.array([[1.0, T0], [0.0, 1.0]])
    Ca = np.array([[1.0, 0.0]])
    Q = np.diag([T0**2 * opts.kf_psi_rv, (opts.bias_b * T0) ** 2])
    kf = kalman_current(Aa, Ca, Q, ratio**2 * T0**2 * opts.D_theta, problem="KF_psi on the yaw models (odometry structure)",
                        Ts=T0)
    K1, K2 = kf.L[:, 0]
    E = np.array([T0, -T0, 1.0])
    keep = np.array([0.0, 1.0, 0.0])
    A = np.vstack((keep + (K1 / T0) * E, keep + K2 * E, (1 - K1) * E))
    B = -np.outer([K1, T0 * K2, T0 * (1 - K1)], g)
    C = np.array([[1.0, 0.0, 0.0]])
    L = np.array([[0.0], [0.0], [T0]])
    return YawFilter(A, B, C, L, ("psi_dot_correction", "psi_dot_bias", "psi_minus_odometry"),
                     structure="odometry", odometry_gain=g, angle_gain=np.array([K1, K2]), kf_solution=kf.solution)


def with_yaw_structure(cascade, yaw_structure: str, *, wheel_radius: float | None = None,
                       track_width: float | None = None):
    """The same cascade with KF_psi in another structure (nothing else depends on it).

    Parameters
    ----------
    cascade : Cascade
        A designed cascade with yaw models.
    yaw_structure : {"paper", "odometry"}
    wheel_radius, track_width : float, optional
        m; default the cascade's options' (``"odometry"`` needs both).

    Returns
    -------
    Cascade
        Options, KF_psi and (derived preset) ``derivation`` updated; preset, gains and loops kept.
    """
    check_choice("yaw_structure", yaw_structure, YAW_STRUCTURES)
    if cascade.yaw is None:
        raise InputError("the cascade has no yaw channel (no yaw models): there is no KF_psi to restructure")
    o = replace(cascade.options, yaw_structure=yaw_structure,
                wheel_radius=cascade.options.wheel_radius if wheel_radius is None else wheel_radius,
                track_width=cascade.options.track_width if track_width is None else track_width)
    how = cascade.derivation
    if how is not None:
        how = {**how, "yaw_structure": {"structure": yaw_structure, "rule": "chosen explicitly",
                                        "wheel_radius_m": o.wheel_radius, "track_width_m": o.track_width}}
    return replace(cascade, options=o, yaw=design_yaw_filter(cascade.models["psi"], cascade.T0, o), derivation=how)
