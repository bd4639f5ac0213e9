r"""The designed cascade as portable C99: :func:`c_source`, :func:`write_c`, :func:`rounding_error_bound`.

The generated ``sysid_controller.c`` runs, per sample, exactly the equations of the Python
runtime controller :class:`sysid.design.CascadeController` (its module docstring), in its order
and with its expression structure, read from a ``controller.json`` document
(:meth:`sysid.design.Cascade.to_dict`): PID_theta, KF_thetadot + LQR_thetadot, KF_phidot +
LQR_phidot, KF_psi + PI_psi (either yaw structure, ``"paper"`` or ``"odometry"``: both run in
the same form, only the matrices differ), the duties ``u1 = u - u_t``, ``u2 = u + u_t`` limited
to ``+-u_limit``, and conditional-integration anti-windup (no integrator moves while a duty is
saturated).  Every loop is one block with its matrices as ``static const`` arrays named after
their keys in ``controller.json``; the state lives in one struct whose members are the
controller's state blocks in the order of ``state_space.states``.

A synthesised controller's document (:meth:`sysid.synthesis.SynthesizedController.to_dict`, ``preset``
``"hinf"`` or ``"mu"``, told apart by its ``anti_windup``) is exported the same way, running
:meth:`sysid.synthesis.SynthesizedRuntime.evaluate`: one generic discrete state-space block per part
(``forward``: ``u = C x + D y`` with ``y = [r_theta, theta, theta_dot, phi_dot]``; with yaw the
odometry filter on ``[theta1_dot, theta2_dot]`` and ``yaw``: ``u_t = C x + D [r_psi, psi_odo]``), the same
duties and limit, and the observer-based anti-windup ``x+ = A x + B y + L (v_applied - v)`` with
``v_applied`` from the limited duties (``(u1 + u2)/2`` forward, ``(u2 - u1)/2`` yaw); its matrices are
named after their keys (``forward_A`` is ``synthesis.forward.A``, ``odometry_B`` is
``synthesis.yaw.odometry.B``).  Nothing is held: in the rounding bound below the saturated steps' state
matrices carry the correction ``L`` instead.

The program is built once as a list of statements (:class:`_Assign`: a target and a sum of
terms, each a constant matrix, vector or scalar times a variable), and three things are derived
from that one list: the C text, the floating-point operation count per step
(:func:`operation_count`) and the rounding-error bound (:func:`rounding_error_bound`).

Rounding-error bound (first order, the standard model of floating-point arithmetic,
``fl(a op b) = (a op b)(1 + e)``, ``|e| <= u``; Higham, *Accuracy and Stability of Numerical
Algorithms*, 2nd ed., sec. 3.1-3.5).  Every value the step computes is a sum of products of
inputs, states and constants; a term that passes through ``k`` roundings (constant rounding, the
multiplication, the additions that follow) carries a relative error of at most
``gamma_k = k u / (1 - k u)``.  Evaluating the same statements on absolute values (constants and
operands) gives ``m``, and the computed value is within ``gamma_k m`` of the exact one, ``k`` the
statement's depth (the longest chain of roundings into it, counted conservatively: two for every
constant times a variable, ``n - 1`` for a sum of ``n`` products, one per further term).  The
local error ``d_j`` of the next state at step ``j`` is bounded this way along a reference
trajectory; it propagates through the controller's own piecewise-linear dynamics, ``e(k+1) =
J(k) e(k) + d(k)`` with ``J(k)`` the state matrix of the step's saturation pattern (the
exported ``state_space.A`` when no duty is saturated; integrators held and the applied duty's
dependence on the state changed while one is), so the duty's error at step ``k`` is at most
``sum_j |C(k) J(k-1) ... J(j+1)| d(j) + gamma_k m_y(k)``; a saturated duty is the limit itself
(error ``u |u_limit|``).  The bound holds while both implementations take the same saturation
decisions, i.e. while the unsaturated duty stays farther from the limit than its own bound
(:attr:`RoundingBound.decisions_certain`).  Agreement of two implementations (the C code in
``float32`` and the float64 Python reference, each with its own rounding) is within the sum of
the two bounds.
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..design.controller import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
from ..design.yaw import YawFilter
from ..errors import InputError, OptionError, check_choice
from ..io.output import to_jsonable, write_results

__all__ = ["PRECISIONS", "YAW_STRUCTURES", "HEADER_NAME", "SOURCE_NAME", "c_source", "write_c", "document_hash",
           "check_controller_document",
           "operation_count", "OperationCount", "rounding_error_bound", "RoundingBound", "unit_roundoff"]

PRECISIONS = ("float32", "float64")
# the yaw structures whose runtime form the generator knows (sysid.design.yaw); another one is refused
YAW_STRUCTURES = ("paper", "odometry")
INTEGRATE = ("estimate", "measurement")
ANTI_WINDUP = "conditional integration while u1 or u2 is saturated"
HEADER_NAME, SOURCE_NAME = "sysid_controller.h", "sysid_controller.c"
_CTYPE = {"float32": "float", "float64": "double"}
_YAW_STATES = {
    "paper": ("psi_dot_bias", "psi_dot_from_theta1_dot", "psi_dot_from_theta2_dot"),
    "odometry": ("psi_dot_correction", "psi_dot_bias", "psi_minus_odometry"),
}


def unit_roundoff(precision: str) -> float:
    """Unit roundoff ``u`` of round-to-nearest arithmetic: ``2**-24`` (float32) or ``2**-53`` (float64)."""
    check_choice("precision", precision, PRECISIONS)
    return 2.0**-24 if precision == "float32" else 2.0**-53


# ---------------------------------------------------------------------------------------------
# reading controller.json


def _get(doc, key):
    """``doc[a][b]...`` for ``key = "a.b..."``; InputError naming the key when it is missing."""
    node = doc
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise InputError(f"controller document: missing key '{key}'")
        node = node[part]
    return node


def _number(doc, key, *, positive=False):
    v = _get(doc, key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or (positive and v <= 0):
        raise InputError(f"controller document: '{key}' must be a finite {'positive ' if positive else ''}number, "
                         f"got {v!r}")
    return float(v)


def _array(doc, key, shape):
    """The matrix at ``key`` as a float array of ``shape`` (None in ``shape``: any length)."""
    v = _get(doc, key)
    try:
        if np.asarray(v).dtype.kind not in "fiu":  # numbers only: numpy would read "1e3" as 1000
            raise TypeError
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"controller document: '{key}' is not a numeric matrix") from None
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape)):
        want = "x".join("n" if s is None else str(s) for s in shape)
        raise InputError(f"controller document: '{key}' must be {want}, got shape {'x'.join(map(str, a.shape))}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"controller document: '{key}' holds a value that is not finite")
    return a


def _choice(doc, key, choices):
    v = _get(doc, key)
    if v not in choices:
        listed = ", ".join(repr(c) for c in choices)
        raise InputError(f"controller document: '{key}' is {v!r}; the C export knows {listed}")
    return v


def _square(doc, key, *, size=None):
    """The square matrix at ``key`` (of ``size`` if given)."""
    a = _array(doc, key, (size, size))
    if a.shape[0] != a.shape[1] or a.shape[0] < 1:
        raise InputError(f"controller document: '{key}' must be square, got shape {'x'.join(map(str, a.shape))}")
    return a


def _loop(doc, consts, plant, name, scalars):
    """Read one LQR + Kalman filter loop into ``consts``: ``{plant}.A/B/C``, ``K_KF_{name}``,
    ``K_{name}`` and the ``scalars``; returns its order."""
    A = _square(doc, f"{plant}.A")
    n = A.shape[0]
    consts[f"{plant}_A"] = A
    consts[f"{plant}_B"] = _array(doc, f"{plant}.B", (n, 1))[:, 0]
    consts[f"{plant}_C"] = _array(doc, f"{plant}.C", (1, n))[0]
    consts[f"K_KF_{name}"] = _array(doc, f"K_KF_{name}", (n, 1))[:, 0]
    consts[f"K_{name}"] = _array(doc, f"K_{name}", (1, n))[0]
    for key in scalars:
        consts[key] = _number(doc, key)
    return n


def _entry_names(block, n):
    return (block,) if n == 1 else tuple(f"{block}[{i}]" for i in range(n))


@dataclass(frozen=True)
class _Block:
    """A state block: the struct member ``name`` of ``size`` entries (the controller's states ``names``)."""

    name: str
    size: int
    names: tuple[str, ...]
    what: str
    vector: bool  # an array member (prediction blocks), else a scalar


@dataclass(frozen=True)
class _Spec:
    """What the generator reads of a controller.json: every constant by name, the structure, the layout."""

    T0: float
    u_limit: float
    consts: dict  # name -> float or ndarray, named after the controller.json keys
    tilt_integral: bool
    theta_integral: bool
    measured: bool  # the integrators take the measured theta_dot / phi_dot (options.integrate)
    yaw: str | None  # the yaw structure, None without yaw
    n_tilt: int
    n_thetadot: int
    n_yaw: int
    blocks: tuple[_Block, ...]
    A: np.ndarray  # state_space of the document (the unsaturated controller)
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    digest: str
    summary: tuple[str, ...]  # what the header says of the design
    kind: str = "cascade"  # "cascade" or "synthesis" (a controller.json of sysid.synthesis)
    parts: tuple = ()  # synthesis: the parts ("forward", "yaw") that are present

    @property
    def n_states(self) -> int:
        return sum(b.size for b in self.blocks)

    def slice(self, block: str) -> slice:
        i = 0
        for b in self.blocks:
            if b.name == block:
                return slice(i, i + b.size)
            i += b.size
        raise KeyError(block)

    @property
    def integrators(self) -> tuple[int, ...]:
        """State indices of the integrators the anti-windup holds."""
        held = ("phidot_integral", "thetadot_integral", "theta_integral", "psi_integral")
        return tuple(self.slice(b.name).start for b in self.blocks if b.name in held)


def document_hash(controller_doc: dict) -> str:
    """SHA-256 (hex) of the document's canonical JSON: keys sorted, separators ``","`` and ``":"``.

    Parameters
    ----------
    controller_doc : dict
        A ``controller.json`` document (as loaded by :func:`json.load`, or
        :meth:`~sysid.design.Cascade.to_dict`; numpy values are converted first).

    Returns
    -------
    str
        64 hex digits; the same for a document and its JSON round trip.
    """
    text = json.dumps(to_jsonable(controller_doc), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _parse(doc) -> _Spec:
    if not isinstance(doc, dict):
        raise InputError(f"controller document: expected a JSON object, got {type(doc).__name__}")
    T0 = _number(doc, "T0", positive=True)
    u_limit = _number(doc, "options.u_limit", positive=True)
    from ..synthesis.controller import ANTI_WINDUP as SYNTHESIS_ANTI_WINDUP  # scipy; only here

    if _get(doc, "anti_windup") == SYNTHESIS_ANTI_WINDUP:
        return _parse_synthesis(doc, T0, u_limit)
    if _get(doc, "anti_windup") != ANTI_WINDUP:
        raise InputError(f"controller document: 'anti_windup' is {_get(doc, 'anti_windup')!r}; the C export knows "
                         f"{ANTI_WINDUP!r} (the cascade) and {SYNTHESIS_ANTI_WINDUP!r} (sysid.synthesis)")
    measured = _choice(doc, "options.integrate", INTEGRATE) == "measurement"
    tilt_integral = _get(doc, "options.phidot_integral")
    if not isinstance(tilt_integral, bool):
        raise InputError(f"controller document: 'options.phidot_integral' must be true or false, got {tilt_integral!r}")
    c = {}
    # the two LQR + Kalman filter loops: realisation (A, B, C), filter gain, state feedback, scalar gains
    nt = _loop(doc, c, "tilt_realization", "phidot", ("K_phidot_i", "K_phidot_r"))
    nd = _loop(doc, c, "thetadot_plant", "thetadot", ("K_thetadot_i",))
    # the runtime controller takes its PID and PI gains from the options; the blocks must say the same
    for block, keys in (("PID_theta", (("Kp", "pid_kp"), ("Ki", "pid_ki"), ("Kd", "pid_kd"))),
                        ("PI_psi", (("Kp", "pi_psi_kp"), ("Ki", "pi_psi_ki")))):
        for short, opt in keys:
            c[f"{block}_{short}"] = _number(doc, f"options.{opt}")
    for short in ("Kp", "Ki", "Kd"):
        if _number(doc, f"PID_theta.{short}") != c[f"PID_theta_{short}"]:
            raise InputError(f"controller document: 'PID_theta.{short}' differs from the options' value")
    yaw = None
    ny = 0
    if _get(doc, "yaw_model") is not None:
        yaw = _choice(doc, "options.yaw_structure", YAW_STRUCTURES)
        if (_get(doc, "KF_psi_odometry") is not None) != (yaw == "odometry"):
            raise InputError(f"controller document: 'KF_psi_odometry' does not fit 'options.yaw_structure' {yaw!r}")
        ny = len(_YAW_STATES[yaw])
        c["yaw_model_A"] = _square(doc, "yaw_model.A", size=ny)
        c["yaw_model_B"] = _array(doc, "yaw_model.B", (ny, 2))
        c["yaw_model_C"] = _array(doc, "yaw_model.C", (1, ny))[0]
        c["K_KF_psi"] = _array(doc, "K_KF_psi", (ny, 1))[:, 0]
        pi = _get(doc, "PI_psi")
        if not isinstance(pi, dict):
            raise InputError("controller document: 'PI_psi' must be an object with a yaw channel")
        for short in ("Kp", "Ki"):
            if _number(doc, f"PI_psi.{short}") != c[f"PI_psi_{short}"]:
                raise InputError(f"controller document: 'PI_psi.{short}' differs from the options' value")
    theta_integral = c["PID_theta_Ki"] != 0
    c["T0"] = T0
    c["u_limit"] = u_limit
    blocks = [
        _Block("phidot_integral", 1, ("phidot_integral",), "LQR_phidot's integral state x_i", False)
        if tilt_integral else None,
        _Block("tilt_prediction", nt, _entry_names("tilt_prediction", nt), "KF_phidot's prediction x_bar", True),
        _Block("thetadot_integral", 1, ("thetadot_integral",), "LQR_thetadot's integral state", False),
        _Block("thetadot_prediction", nd, _entry_names("thetadot_prediction", nd),
               "KF_thetadot's prediction x_bar", True),
        _Block("theta_integral", 1, ("theta_integral",), "PID_theta's integral I_theta", False)
        if theta_integral else None,
    ]
    if yaw:
        blocks += [
            _Block("psi_dot_prediction", ny, tuple(f"{n}_prediction" for n in _YAW_STATES[yaw]),
                   f"KF_psi's prediction x_bar ({yaw} structure)", True),
            _Block("psi_estimate", 1, ("psi_estimate",), "the yaw angle psi_hat", False),
            _Block("psi_integral", 1, ("psi_integral",), "PI_psi's integral I_psi", False),
        ]
    blocks = tuple(b for b in blocks if b is not None)
    (A, B, C, D), digest = _state_space(doc, T0, blocks, "options, tilt_realization, thetadot_plant, yaw_model")
    o = _get(doc, "options")
    summary = (
        f"preset {doc.get('preset', '?')}; T0 = {T0:g} s; u_limit = {u_limit:g} (the logs' duty units)",
        f"theta_dot plant '{_get(doc, 'thetadot_plant').get('kind', '?')}'; integral state on phi_dot: "
        f"{'yes' if tilt_integral else 'no'}; integrators take the {o['integrate']}",
        f"PID_theta Kp = {c['PID_theta_Kp']:.6g}, Ki = {c['PID_theta_Ki']:.6g}, Kd = {c['PID_theta_Kd']:.6g}; "
        + (f"yaw: KF_psi '{yaw}' structure, PI_psi Kp = {c['PI_psi_Kp']:.6g}, Ki = {c['PI_psi_Ki']:.6g}"
           if yaw else "no yaw channel (u_t = 0, u1 = u2)"),
        "design options: " + json.dumps(to_jsonable(o), sort_keys=True),
    )
    return _Spec(T0, u_limit, c, tilt_integral, theta_integral, measured, yaw, nt, nd, ny, blocks, A, B, C, D,
                 digest, summary)


def _state_space(doc, T0, blocks, described_by):
    """The document's ``state_space`` (A, B, C, D), checked against the state ``blocks``, and its hash."""
    names = [n for b in blocks for n in b.names]
    if _get(doc, "state_space.states") != names:
        raise InputError(f"controller document: 'state_space.states' is {_get(doc, 'state_space.states')!r}; the "
                         f"structure of the document ({described_by}) gives {names!r}")
    if list(_get(doc, "state_space.inputs")) != list(CONTROLLER_INPUTS):
        raise InputError(f"controller document: 'state_space.inputs' must be {list(CONTROLLER_INPUTS)}")
    if list(_get(doc, "state_space.outputs")) != list(CONTROLLER_OUTPUTS):
        raise InputError(f"controller document: 'state_space.outputs' must be {list(CONTROLLER_OUTPUTS)}")
    if _number(doc, "state_space.dt", positive=True) != T0:
        raise InputError("controller document: 'state_space.dt' differs from 'T0'")
    n, m = len(names), len(CONTROLLER_INPUTS)
    ss = tuple(_array(doc, f"state_space.{k}", shape) for k, shape in
               (("A", (n, n)), ("B", (n, m)), ("C", (2, n)), ("D", (2, m))))
    try:  # after the keys the export reads were checked: a NaN among them is named by its key above
        digest = document_hash(doc)
    except (TypeError, ValueError) as exc:
        raise InputError(f"controller document: not JSON data ({exc})") from None
    return ss, digest


def _synthesis_part(doc, consts, key, name, n_in):
    """Read one synthesised part ``synthesis.{key}`` (``A, B, C, D, L``; ``n_in`` measurements) into
    ``consts`` as ``{name}_A`` ... ``{name}_L``; returns its order."""
    A = _square(doc, f"{key}.A")
    n = A.shape[0]
    consts[f"{name}_A"] = A
    consts[f"{name}_B"] = _array(doc, f"{key}.B", (n, n_in))
    consts[f"{name}_C"] = _array(doc, f"{key}.C", (1, n))[0]
    consts[f"{name}_D"] = _array(doc, f"{key}.D", (1, n_in))[0]
    consts[f"{name}_L"] = _array(doc, f"{key}.L", (n, 1))[:, 0]
    return n


def _parse_synthesis(doc, T0, u_limit) -> _Spec:
    """The spec of a synthesised controller (:meth:`sysid.synthesis.SynthesizedController.to_dict`):
    the forward part ``K_f`` and, with yaw, the odometry filter and ``K_y`` (module docstring)."""
    from ..synthesis.controller import METHODS
    from ..synthesis.plant import FORWARD_MEASUREMENTS, YAW_MEASUREMENTS

    method = _choice(doc, "synthesis.method", METHODS)
    if _get(doc, "preset") != method:
        raise InputError(f"controller document: 'preset' {_get(doc, 'preset')!r} differs from 'synthesis.method' "
                         f"{method!r}")
    if list(_get(doc, "synthesis.forward.measurements")) != list(FORWARD_MEASUREMENTS):
        raise InputError(f"controller document: 'synthesis.forward.measurements' must be {list(FORWARD_MEASUREMENTS)}")
    c = {"u_limit": u_limit}
    nf = _synthesis_part(doc, c, "synthesis.forward", "forward", len(FORWARD_MEASUREMENTS))
    blocks = [_Block("forward", nf, tuple(f"forward[{i}]" for i in range(nf)), "K_f's state (forward part)", True)]
    no = ny = 0
    has_yaw = _get(doc, "synthesis.yaw") is not None
    if has_yaw:
        if list(_get(doc, "synthesis.yaw.measurements")) != list(YAW_MEASUREMENTS):
            raise InputError(f"controller document: 'synthesis.yaw.measurements' must be {list(YAW_MEASUREMENTS)}")
        ny = _synthesis_part(doc, c, "synthesis.yaw", "yaw", len(YAW_MEASUREMENTS))
        c["odometry_A"] = _square(doc, "synthesis.yaw.odometry.A")
        no = c["odometry_A"].shape[0]
        c["odometry_B"] = _array(doc, "synthesis.yaw.odometry.B", (no, 2))
        oc = _array(doc, "synthesis.yaw.odometry.C", (1, no))[0]
        od = _array(doc, "synthesis.yaw.odometry.D", (1, 2))[0]
        # as the runtime: the filter's output psi_odo is its last state (psi_estimate)
        if np.any(oc[:-1] != 0) or oc[-1] != 1 or np.any(od != 0):
            raise InputError("controller document: 'synthesis.yaw.odometry' must output its last state "
                             "(C = [0 ... 0 1], D = 0)")
        blocks += [_Block("psi_odometry", no, tuple(f"psi_odometry[{i}]" for i in range(no - 1)) + ("psi_estimate",),
                          "the odometry filter's states (the yaw-rate model's), the last the yaw angle psi_estimate",
                          True),
                   _Block("yaw", ny, tuple(f"yaw[{i}]" for i in range(ny)), "K_y's state (yaw part)", True)]
    for b in blocks:
        if b.size < 1:
            raise InputError(f"controller document: the {b.name} part has no state; the C export needs at least one")
    blocks = tuple(blocks)
    (A, B, C, D), digest = _state_space(doc, T0, blocks, "synthesis.forward, synthesis.yaw")
    fwd = _get(doc, "synthesis.forward")
    summary = (
        f"preset {method} (sysid.synthesis); T0 = {T0:g} s; u_limit = {u_limit:g} (the logs' duty units)",
        f"forward part K_f: {nf} states (full order {fwd.get('full_order', '?')}), gamma {fwd.get('gamma', '?')}"
        + (f"; yaw: odometry filter {no} states, K_y {ny} states" if has_yaw
           else "; no yaw channel (u_t = 0, u1 = u2)"),
        "anti-windup: observer-based, x+ = A x + B y + L (v_applied - v) per part (no integrator is held)",
        "anti_windup of the document: " + str(_get(doc, "anti_windup")),
    )
    parts = ("forward", "yaw") if has_yaw else ("forward",)
    return _Spec(T0, u_limit, c, False, False, False, None, 0, 0, 0, blocks, A, B, C, D, digest, summary,
                 kind="synthesis", parts=parts)


# ---------------------------------------------------------------------------------------------
# the program: one list of statements, from which the C text, the operation count and the
# rounding-error bound are derived


@dataclass(frozen=True)
class _Term:
    """``sign * coef * var``.  ``kind``: ``"mat"`` (matrix times vector), ``"row"`` (row times vector,
    a scalar), ``"vec"`` (vector times scalar), ``"scalar"`` (scalar times scalar), ``"var"`` (the
    variable alone; ``coef`` None)."""

    kind: str
    coef: str | None
    var: str
    sign: int = 1


@dataclass(frozen=True)
class _Assign:
    """``target = sum(terms)`` (``size`` entries; None: a scalar).  ``held``: an integrator, left as it
    is while a duty is saturated.  ``state``: the target is a state block (struct member)."""

    target: str
    size: int | None
    terms: tuple[_Term, ...]
    comment: str = ""
    held: bool = False
    state: bool = False


@dataclass(frozen=True)
class _Saturate:
    """``u1 = u - u_t``, ``u2 = u + u_t`` given; limit both and (``hold``) set ``hold`` (conditional
    integration: the cascade; the synthesised controller's anti-windup needs no flag)."""

    hold: bool = True


@dataclass(frozen=True)
class _Gather:
    """``target[i] = sources[i]``: values collected into a local vector (copies: no arithmetic, no
    rounding), e.g. a synthesised part's measurements ``y``."""

    target: str
    sources: tuple[str, ...]

    @property
    def size(self) -> int:
        return len(self.sources)


@dataclass(frozen=True)
class _Section:
    """A comment heading the statements of one loop."""

    title: str


def _t(kind, coef, var, sign=1):
    return _Term(kind, coef, var, sign)


def _program(sp: _Spec) -> tuple:
    """The step as statements, in the order (and with the expression structure) of
    :meth:`sysid.design.CascadeController.evaluate` (of :meth:`sysid.synthesis.SynthesizedRuntime.evaluate`
    for a synthesised controller, :func:`_synthesis_program`).  Terms with an exactly zero scalar gain are left
    out."""
    if sp.kind == "synthesis":
        return _synthesis_program(sp)
    c = sp.consts
    nz = lambda name: c[name] != 0  # noqa: E731
    V = lambda *ts: tuple(t for t in ts if t is not None)  # noqa: E731
    prog = [_Section("PID_theta: r_thetadot = Kp (r_theta - theta) + Ki I_theta - Kd theta_dot")]
    prog.append(_Assign("e_theta", None, V(_t("var", None, "r_theta"), _t("var", None, "theta", -1))))
    prog.append(_Assign("r_thetadot", None, V(
        _t("scalar", "PID_theta_Kp", "e_theta") if nz("PID_theta_Kp") else None,
        _t("scalar", "PID_theta_Ki", "s->theta_integral") if sp.theta_integral else None,
        _t("scalar", "PID_theta_Kd", "theta_dot", -1) if nz("PID_theta_Kd") else None)))
    prog.append(_Section("KF_thetadot (current estimate, (10)) and LQR_thetadot, eqs. (15)-(18): "
                         "r_phidot = K_thetadot_i x_i - K_thetadot x_hat"))
    prog.append(_Assign("innov_thetadot", None, (_t("var", None, "theta_dot"),
                                                 _t("row", "thetadot_plant_C", "s->thetadot_prediction", -1))))
    prog.append(_Assign("xh_thetadot", sp.n_thetadot, (_t("var", None, "s->thetadot_prediction"),
                                                       _t("vec", "K_KF_thetadot", "innov_thetadot"))))
    prog.append(_Assign("r_phidot", None, V(
        _t("scalar", "K_thetadot_i", "s->thetadot_integral") if nz("K_thetadot_i") else None,
        _t("row", "K_thetadot", "xh_thetadot", -1))))
    law = "K_phidot_i x_i" if sp.tilt_integral else "K_phidot_r r_phidot"
    prog.append(_Section(f"KF_phidot (current estimate, (10)-(12)) and LQR_phidot, (3)-(9): "
                         f"u = {law} - K_phidot x_hat"))
    prog.append(_Assign("innov_phidot", None, (_t("var", None, "phi_dot"),
                                               _t("row", "tilt_realization_C", "s->tilt_prediction", -1))))
    prog.append(_Assign("xh_phidot", sp.n_tilt, (_t("var", None, "s->tilt_prediction"),
                                                 _t("vec", "K_KF_phidot", "innov_phidot"))))
    prog.append(_Assign("u", None, V(
        _t("scalar", "K_phidot_i", "s->phidot_integral") if sp.tilt_integral and nz("K_phidot_i") else None,
        _t("scalar", "K_phidot_r", "r_phidot") if nz("K_phidot_r") else None,
        _t("row", "K_phidot", "xh_phidot", -1))))
    if sp.yaw:
        prog.append(_Section(f"KF_psi ({sp.yaw} structure, current estimate) and PI_psi (20): "
                             "u_t = Kp (r_psi - psi_hat) + Ki I_psi"))
        prog.append(_Assign("innov_psi", None, (_t("var", None, "psi_dot"),
                                                _t("row", "yaw_model_C", "s->psi_dot_prediction", -1))))
        prog.append(_Assign("xh_psi", sp.n_yaw, (_t("var", None, "s->psi_dot_prediction"),
                                                 _t("vec", "K_KF_psi", "innov_psi"))))
        prog.append(_Assign("psi_dot_hat", None, (_t("var", None, "psi_dot"),
                                                  _t("var", None, f"xh_psi[{YawFilter.BIAS}]", -1))))
        prog.append(_Assign("e_psi", None, (_t("var", None, "r_psi"), _t("var", None, "s->psi_estimate", -1))))
        prog.append(_Assign("u_t", None, V(
            _t("scalar", "PI_psi_Kp", "e_psi") if nz("PI_psi_Kp") else None,
            _t("scalar", "PI_psi_Ki", "s->psi_integral") if nz("PI_psi_Ki") else None)))
        prog.append(_Section("duties u1 = u - u_t (left), u2 = u + u_t (right), limited to +-u_limit; while one "
                             "is limited no integrator integrates (conditional integration)"))
        prog.append(_Assign("u1", None, (_t("var", None, "u"), _t("var", None, "u_t", -1))))
        prog.append(_Assign("u2", None, (_t("var", None, "u"), _t("var", None, "u_t"))))
    else:
        prog.append(_Section("no yaw channel: u1 = u2 = u, limited to +-u_limit; while limited no integrator "
                             "integrates (conditional integration)"))
        prog.append(_Assign("u1", None, (_t("var", None, "u"),)))
        prog.append(_Assign("u2", None, (_t("var", None, "u"),)))
    prog.append(_Saturate())
    prog.append(_Assign("u_sum", None, (_t("var", None, "u1"), _t("var", None, "u2"))))
    prog.append(_Assign("u_applied", None, (_t("scalar", "half", "u_sum"),), "the duty applied, (u1 + u2) / 2"))
    # what the integrators integrate, before any state is overwritten
    prog.append(_Section("next state: every value is computed from the state before the step (integrands "
                         "first)"))
    if sp.tilt_integral:
        y = _t("var", None, "phi_dot", -1) if sp.measured else _t("row", "tilt_realization_C", "xh_phidot", -1)
        prog.append(_Assign("e_phidot", None, (_t("var", None, "r_phidot"), y)))
    y = _t("var", None, "theta_dot", -1) if sp.measured else _t("row", "thetadot_plant_C", "xh_thetadot", -1)
    prog.append(_Assign("e_thetadot", None, (_t("var", None, "r_thetadot"), y)))
    held = ", held while saturated"
    what = "phi_dot" if sp.measured else "C x_hat"
    if sp.tilt_integral:
        prog.append(_integrator("phidot_integral", "e_phidot", f"x_i+ = x_i + T0 (r_phidot - {what}){held}"))
    prog.append(_prediction("tilt_prediction", sp.n_tilt, "tilt_realization_A", "xh_phidot",
                            _t("vec", "tilt_realization_B", "u_applied"), "x_bar+ = A x_hat + B u_applied"))
    what = "theta_dot" if sp.measured else "C x_hat"
    prog.append(_integrator("thetadot_integral", "e_thetadot", f"x_i+ = x_i + T0 (r_thetadot - {what}){held}"))
    prog.append(_prediction("thetadot_prediction", sp.n_thetadot, "thetadot_plant_A", "xh_thetadot",
                            _t("vec", "thetadot_plant_B", "r_phidot"), "x_bar+ = A x_hat + B r_phidot"))
    if sp.theta_integral:
        prog.append(_integrator("theta_integral", "e_theta", f"I_theta+ = I_theta + T0 (r_theta - theta){held}"))
    if sp.yaw:
        prog.append(_prediction("psi_dot_prediction", sp.n_yaw, "yaw_model_A", "xh_psi",
                                _t("mat", "yaw_model_B", "wheel_rates"),
                                "x_bar+ = A x_hat + B [theta1_dot, theta2_dot]"))
        prog.append(_integrator("psi_integral", "e_psi", f"I_psi+ = I_psi + T0 (r_psi - psi_hat){held}"))
        prog.append(_integrator("psi_estimate", "psi_dot_hat", "psi_hat+ = psi_hat + T0 (psi_dot - b_hat), (21)",
                                held=False))
    prog = _without_dead_locals(prog)
    _check_program(prog)
    return tuple(prog)


def _synthesis_program(sp: _Spec) -> tuple:
    """The synthesised controller's step as statements, in the order and with the expression structure of
    :meth:`sysid.synthesis.SynthesizedRuntime.evaluate`: each part ``v = C x + D y``, the duties and their
    limit, then ``x+ = A x + B y + L (v_applied - v)`` (observer-based anti-windup) computed into locals from
    the state before the step, and only then copied into the state."""
    from ..synthesis.plant import FORWARD_MEASUREMENTS

    yaw = "yaw" in sp.parts
    prog = [_Section("forward part K_f: u = C x + D y, y = [r_theta, theta, theta_dot, phi_dot]"),
            _Gather("y_forward", FORWARD_MEASUREMENTS),
            _Assign("u", None, (_t("row", "forward_C", "s->forward"), _t("row", "forward_D", "y_forward")))]
    if yaw:
        last = sp.slice("psi_odometry").stop - sp.slice("psi_odometry").start - 1
        prog += [_Section("yaw part K_y: u_t = C x + D [r_psi, psi_odo], psi_odo the odometry filter's last state "
                          "(psi_estimate)"),
                 _Gather("y_yaw", ("r_psi", f"s->psi_odometry[{last}]")),
                 _Assign("u_t", None, (_t("row", "yaw_C", "s->yaw"), _t("row", "yaw_D", "y_yaw"))),
                 _Section("duties u1 = u - u_t (left), u2 = u + u_t (right), limited to +-u_limit"),
                 _Assign("u1", None, (_t("var", None, "u"), _t("var", None, "u_t", -1))),
                 _Assign("u2", None, (_t("var", None, "u"), _t("var", None, "u_t")))]
    else:
        prog += [_Section("no yaw channel: u1 = u2 = u, limited to +-u_limit"),
                 _Assign("u1", None, (_t("var", None, "u"),)),
                 _Assign("u2", None, (_t("var", None, "u"),))]
    prog += [_Saturate(hold=False),
             _Section("next state, observer-based anti-windup: x+ = A x + B y + L (v_applied - v), v_applied what "
                      "the limited duties apply (zero correction while no duty is limited); computed from the state "
                      "before the step, then stored"),
             _Assign("u_sum", None, (_t("var", None, "u1"), _t("var", None, "u2"))),
             _Assign("u_applied", None, (_t("scalar", "half", "u_sum"),), "the duty applied, (u1 + u2) / 2"),
             _Assign("aw_forward", None, (_t("var", None, "u_applied"), _t("var", None, "u", -1))),
             _Assign("xn_forward", sp.slice("forward").stop - sp.slice("forward").start,
                     (_t("mat", "forward_A", "s->forward"), _t("mat", "forward_B", "y_forward"),
                      _t("vec", "forward_L", "aw_forward")), "K_f: x+ = A x + B y + L (u_applied - u)")]
    if yaw:
        n_o = sp.slice("psi_odometry").stop - sp.slice("psi_odometry").start
        n_y = sp.slice("yaw").stop - sp.slice("yaw").start
        prog += [_Assign("u_diff", None, (_t("var", None, "u2"), _t("var", None, "u1", -1))),
                 _Assign("u_t_applied", None, (_t("scalar", "half", "u_diff"),),
                         "the turning duty applied, (u2 - u1) / 2"),
                 _Assign("aw_yaw", None, (_t("var", None, "u_t_applied"), _t("var", None, "u_t", -1))),
                 _Assign("xn_odometry", n_o, (_t("mat", "odometry_A", "s->psi_odometry"),
                                              _t("mat", "odometry_B", "wheel_rates")),
                         "odometry filter: x+ = A x + B [theta1_dot, theta2_dot]"),
                 _Assign("xn_yaw", n_y, (_t("mat", "yaw_A", "s->yaw"), _t("mat", "yaw_B", "y_yaw"),
                                         _t("vec", "yaw_L", "aw_yaw")), "K_y: x+ = A x + B y + L (u_t_applied - u_t)")]
    for block, local in (("forward", "xn_forward"), ("psi_odometry", "xn_odometry"), ("yaw", "xn_yaw")):
        if block == "forward" or yaw:
            size = sp.slice(block).stop - sp.slice(block).start
            prog.append(_Assign(f"s->{block}", size, (_t("var", None, local),), state=True))
    prog = _without_dead_locals(prog)
    _check_program(prog)
    return tuple(prog)


def _unsaturated_state_space(sp: _Spec, prog) -> tuple:
    """The state space ``(A, B, C, D)`` of the step ``prog`` computes while no duty is limited,
    evaluated from the statements themselves (on the unit states and inputs, in float64): what the
    generated C does with the document's gains and realisations."""
    n, m = sp.n_states, len(CONTROLLER_INPUTS)
    X = np.vstack([np.eye(n), np.zeros((m, n))])
    IN = np.vstack([np.zeros((n, m)), np.eye(m)])
    consts = {**sp.consts, "half": 0.5}
    env = {name: IN[:, i] for i, name in enumerate(CONTROLLER_INPUTS)}
    env["wheel_rates"] = IN[:, 6:8]
    for b in sp.blocks:
        block = X[:, sp.slice(b.name)]
        env[f"s->{b.name}"] = block if b.vector else block[:, 0]
    nxt = np.zeros((n + m, n))

    def operand(var):
        found = re.fullmatch(r"(.+)\[(\d+)\]", var)
        return env[found.group(1)][:, int(found.group(2))] if found else env[var]

    for st in prog:
        if isinstance(st, _Gather):
            env[st.target] = np.column_stack([operand(v) for v in st.sources])
        if not isinstance(st, _Assign):
            continue  # a _Saturate changes nothing while no duty is limited
        total = np.zeros(n + m) if st.size is None else np.zeros((n + m, st.size))
        for t in st.terms:
            a = operand(t.var)
            c = None if t.coef is None else np.asarray(consts[t.coef], float)
            if t.kind == "var":
                v = a
            elif t.kind == "scalar":
                v = c * a
            elif t.kind == "vec":
                v = c[None, :] * a[:, None]
            elif t.kind == "row":
                v = a @ c
            else:  # mat
                v = a @ c.T
            total = total + t.sign * v
        if st.state:
            nxt[:, sp.slice(st.target[3:])] = total if total.ndim == 2 else total[:, None]
        else:
            env[st.target] = total
    U = np.column_stack([env["u1"], env["u2"]])
    return nxt[:n].T, nxt[n:].T, U[:n].T, U[n:].T


def _check_state_space(sp: _Spec, prog):
    """The document's ``state_space`` must be what its gains and realisations make (the exported step):
    one controller, whichever part of the document a reader takes."""
    parts = ("options, tilt_realization, thetadot_plant, yaw_model and the gains K_..." if sp.kind == "cascade"
             else "synthesis.forward and synthesis.yaw")
    for key, doc_m, prog_m in zip("ABCD", (sp.A, sp.B, sp.C, sp.D), _unsaturated_state_space(sp, prog)):
        scale = max(1.0, float(np.max(np.abs(doc_m), initial=0.0)), float(np.max(np.abs(prog_m), initial=0.0)))
        off = ~np.isclose(doc_m, prog_m, rtol=1e-7, atol=1e-9 * scale)
        if off.any():
            i, j = map(int, np.argwhere(off)[0])
            raise InputError(f"controller document: 'state_space.{key}[{i}][{j}]' is {doc_m[i, j]:.6g} but the "
                             f"document's {parts} give {prog_m[i, j]:.6g} ({int(off.sum())} of the {off.size} entries "
                             f"of state_space.{key} differ): the document describes two controllers (was it edited?)")


def check_controller_document(controller_doc: dict) -> None:
    """Raise :class:`~sysid.errors.InputError` unless ``controller_doc`` is a controller document the
    export reads (every key it needs, of the right type and shape, finite) whose ``state_space`` is the
    controller its gains and realisations make: what ``sysid analyze`` and ``sysid export-c`` take."""
    _checked_program(controller_doc)


def _checked_program(controller_doc) -> tuple:
    """``(spec, program)`` of a controller document, its state space checked against its gains."""
    sp = _parse(controller_doc)
    prog = _program(sp)
    _check_state_space(sp, prog)
    return sp, prog


def _integrator(block, integrand, comment, *, held=True):
    """``s->block = s->block + T0 integrand``; ``held``: not while a duty is saturated (anti-windup)."""
    return _Assign(f"s->{block}", None, (_t("var", None, f"s->{block}"), _t("scalar", "T0", integrand)), comment,
                   held=held, state=True)


def _prediction(block, size, A, xh, drive, comment):
    """A Kalman filter's prediction ``s->block = A xh + drive``."""
    return _Assign(f"s->{block}", size, (_t("mat", A, xh), drive), comment, state=True)


def _without_dead_locals(prog):
    """``prog`` without the local values nothing reads (``e_theta`` when PID_theta has neither Kp nor
    Ki); the duties are read by the output."""
    while True:
        read = {"u1", "u2"} | {re.sub(r"\[\d+\]$", "", t.var) for st in prog if isinstance(st, _Assign)
                               for t in st.terms}
        dead = [st for st in prog if isinstance(st, _Assign) and not st.state and st.target not in read]
        if not dead:
            return prog
        prog = [st for st in prog if not any(st is d for d in dead)]


def _check_program(prog):
    """Every state is written once, after every local value, and reads no other state than its own."""
    written = set()
    for st in prog:
        if isinstance(st, _Gather):
            assert not written, f"local {st.target} gathered after a state was overwritten"
            continue
        if not isinstance(st, _Assign):
            continue
        if st.state:
            written.add(st.target)
            others = {t.var for t in st.terms if t.var.startswith("s->") and t.var != st.target}
            assert not others, (st.target, others)
        else:
            assert not written, f"local {st.target} computed after a state was overwritten"


# ---------------------------------------------------------------------------------------------
# the C text


_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _literal(v: float, precision: str, *, name: str = "a constant") -> str:
    """A C floating constant that converts to exactly ``v`` rounded to the precision (``name``:
    what it is, for the error when a float cannot hold it)."""
    if precision == "float32" and abs(v) > _FLOAT32_MAX:
        raise InputError(f"controller document: {name} holds {v:g}, beyond float32's range "
                         f"({_FLOAT32_MAX:.3g}): export with --double")
    x = np.float32(v) if precision == "float32" else np.float64(v)
    text = np.format_float_scientific(x, unique=True, exp_digits=2).replace(".e", ".0e")
    return text + ("f" if precision == "float32" else "")


def _const_decl(name, value, ctype, precision, indent="    "):
    v = np.asarray(value, float)
    if v.ndim == 0:
        return [f"static const {ctype} {name} = {_literal(float(v), precision, name=name)};"]
    if v.ndim == 1:
        body = ", ".join(_literal(x, precision, name=name) for x in v)
        return [f"static const {ctype} {name}[{v.size}] = {{{body}}};"]
    lines = [f"static const {ctype} {name}[{v.shape[0]}][{v.shape[1]}] = {{"]
    for row in v:
        lines.append(f"{indent}{{{', '.join(_literal(x, precision, name=name) for x in row)}}},")
    lines.append("};")
    return lines


def _ref(var, index):
    """The C expression of ``var`` (entry ``index`` if given and ``var`` is a vector)."""
    return var if index is None or var.endswith("]") else f"{var}[{index}]"


def _emit_assign(st: _Assign, consts, precision, indent):
    """C lines of one statement; row and matrix terms are accumulated in ``acc``, ``acc1``, ... ."""
    zero = _literal(0.0, precision)
    lines = []
    if st.comment:
        lines.append(f"{indent}/* {st.comment} */")
    if st.size is None:
        inner, i = indent, None
    else:
        lines.append(f"{indent}for (i = 0; i < {st.size}; ++i) {{")
        inner, i = indent + "    ", "i"
    parts = []
    n_acc = 0
    for term in st.terms:
        if term.kind in ("row", "mat"):
            acc = "acc" if n_acc == 0 else f"acc{n_acc}"
            n_acc += 1
            m = np.asarray(consts[term.coef]).shape[-1]
            row = term.coef if term.kind == "row" else f"{term.coef}[i]"
            lines.append(f"{inner}{acc} = {row}[0] * {term.var}[0];")
            if m > 1:
                lines.append(f"{inner}for (j = 1; j < {m}; ++j) {acc} += {row}[j] * {term.var}[j];")
            expr = acc
        elif term.kind == "vec":
            expr = f"{term.coef}[i] * {term.var}"
        elif term.kind == "scalar":
            expr = f"{term.coef} * {_ref(term.var, i)}"
        else:
            expr = _ref(term.var, i)
        parts.append(("-" if term.sign < 0 else "+", expr))
    if parts:  # a leading minus is a sign change (exact, as the reference's 0 * x - y = -y)
        rhs = ("-" if parts[0][0] == "-" else "") + parts[0][1] + "".join(f" {sg} {e}" for sg, e in parts[1:])
    else:
        rhs = zero
    target = _ref(st.target, i)
    lines.append(f"{inner}{target} = {rhs};")
    if st.size is not None:
        lines.append(f"{indent}}}")
    if st.held:
        body = [ln[len(indent):] for ln in lines]
        lines = [f"{indent}if (!hold) {{"] + [indent + "    " + ln for ln in body] + [f"{indent}}}"]
    return lines


def _limit_lines(indent):
    """``u1`` and ``u2`` limited to ``+-SYSID_CTRL_U_LIMIT`` (two comparisons each at most)."""
    L = "SYSID_CTRL_U_LIMIT"
    return [f"{indent}if (u1 > {L}) u1 = {L}; else if (u1 < -{L}) u1 = -{L};",
            f"{indent}if (u2 > {L}) u2 = {L}; else if (u2 < -{L}) u2 = -{L};"]


def _saturation_lines(indent):
    """The cascade's limit: ``hold`` (a duty is limited: conditional integration), then the limit."""
    L = "SYSID_CTRL_U_LIMIT"
    return [f"{indent}hold = u1 > {L} || u1 < -{L} || u2 > {L} || u2 < -{L};", f"{indent}if (hold) {{",
            *_limit_lines(indent + "    "), f"{indent}}}"]


def _emit_gather(st: _Gather, indent):
    return [f"{indent}{st.target}[{i}] = {src};" for i, src in enumerate(st.sources)]


def _locals(prog):
    """Local variables of the step: (name, size) in order of first assignment."""
    out = {}
    for st in prog:
        if isinstance(st, (_Assign, _Gather)) and not getattr(st, "state", False) and st.target not in out:
            out[st.target] = st.size
    return out


def _comment_text(text):
    """``text`` safe inside a C comment: printable ASCII, no comment terminator."""
    text = "".join(ch if 32 <= ord(ch) < 127 else "?" for ch in str(text))
    return text.replace("*/", "* /").replace("/*", "/ *")


def _block_comment(text, width=100):
    text = _comment_text(text)
    words, lines, line = text.split(), [], ""
    for w in words:
        if len(line) + len(w) + 1 > width - 3:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    lines.append(line)
    return lines


def c_source(controller_doc: dict, *, precision: str = "float32", source_name: str | None = None) -> tuple[str, str]:
    """The cascade of a ``controller.json`` document as C99: ``(header_text, source_text)``.

    Parameters
    ----------
    controller_doc : dict
        A ``controller.json`` document (:meth:`sysid.design.Cascade.to_dict`, or the file loaded
        with :func:`json.load`).  Either yaw structure (``"paper"``, ``"odometry"``) and a design
        without yaw are supported; an unknown structure is refused.
    precision : {"float32", "float64"}
        The C type of every value (``float`` or ``double``); constants are rounded to it.
    source_name : str, optional
        The file the document came from, named in the header.

    Returns
    -------
    header_text, source_text : str
        ``sysid_controller.h`` and ``sysid_controller.c``.  Interface:
        ``sysid_ctrl_state`` (the controller's states, struct members in the order of
        ``state_space.states``), ``sysid_ctrl_init(s)`` (all states zero),
        ``sysid_ctrl_step(s, in[8], out[2])`` (inputs ``state_space.inputs``, outputs ``u1, u2``),
        ``sysid_ctrl_get_state(s, x)`` (the state vector in the order of ``state_space.states``),
        ``SYSID_CTRL_TS`` (s), ``SYSID_CTRL_U_LIMIT`` (duty), ``SYSID_CTRL_N_STATES``.

    Raises
    ------
    InputError
        A key missing or malformed (the message names it), a structure the generator does not
        know, or ``precision`` not one of :data:`PRECISIONS` (an :class:`~sysid.errors.OptionError`).
    """
    check_choice("precision", precision, PRECISIONS)
    sp, prog = _checked_program(controller_doc)
    origin = [f"controller document sha256 {sp.digest}",
              "  (of its canonical JSON: keys sorted, separators ',' and ':'; sysid.export.c.document_hash)"]
    if source_name:
        origin.insert(0, f"generated from {_comment_text(source_name)}")
    return _header(sp, _count(sp, prog), precision, origin), _source(sp, prog, precision, origin)


def _header(sp: _Spec, ops: OperationCount, precision: str, origin: list) -> str:
    ctype = _CTYPE[precision]
    h = [f"/* sysid_controller.h -- the {_what(sp)} designed by sysid, as C99.",
         " *",
         f" * Generated by sysid {__version__} (sysid export-c); do not edit, export again instead.",
         *[f" * {ln}" for ln in origin],
         f" * export options: precision {precision} ({ctype}); no dynamic memory, no global mutable state,",
         " *   nothing from the C library; deterministic.",
         *[f" * design: {ln}" if k == 0 else f" *   {ln}" for k, ln in enumerate(sp.summary[:3])],
         *[f" * {ln}" for ln in _block_comment(sp.summary[3])],
         f" * per step: {ops.flops} floating-point operations ({ops.multiplications} multiplications, "
         f"{ops.additions} additions/subtractions) and {ops.comparisons} comparisons.",
         " *",
         " * Use: sysid_ctrl_state s; sysid_ctrl_init(&s); then every SYSID_CTRL_TS seconds",
         " *   sysid_ctrl_step(&s, in, out)  with  in = {r_theta, r_psi, theta, theta_dot, phi_dot, psi_dot,",
         " *   theta1_dot, theta2_dot} (rad, rad/s; state_space.inputs of controller.json) and",
         " *   out = {u1, u2} (duty: u1 left, u2 right, each limited to +-SYSID_CTRL_U_LIMIT).",
         " */",
         "#ifndef SYSID_CONTROLLER_H",
         "#define SYSID_CONTROLLER_H",
         "",
         "#ifdef __cplusplus",
         'extern "C" {',
         "#endif",
         "",
         f"#define SYSID_CTRL_TS {_literal(sp.T0, precision, name='T0')} /* sampling period, s */",
         f"#define SYSID_CTRL_U_LIMIT {_literal(sp.u_limit, precision, name='options.u_limit')} "
         "/* saturation of u1 and u2, duty */",
         f"#define SYSID_CTRL_N_STATES {sp.n_states} /* states of the controller (state_space.states) */",
         f"#define SYSID_CTRL_N_INPUTS {len(CONTROLLER_INPUTS)}",
         f"#define SYSID_CTRL_N_OUTPUTS {len(CONTROLLER_OUTPUTS)}",
         f"#define SYSID_CTRL_DOUBLE {1 if precision == 'float64' else 0} /* 1: double, 0: float */",
         "",
         f"typedef {ctype} sysid_ctrl_real;",
         "",
         "/* The controller's states, in the order of state_space.states of controller.json. */",
         "typedef struct {"]
    k = 0
    for b in sp.blocks:
        span = f"state {k}" if b.size == 1 else f"states {k}-{k + b.size - 1}"
        decl = f"{ctype} {b.name}[{b.size}];" if b.vector else f"{ctype} {b.name};"
        h.append(f"    {decl} /* {span}: {b.what} */")
        k += b.size
    h += ["} sysid_ctrl_state;",
          "",
          "/* Every state to zero. */",
          "void sysid_ctrl_init(sysid_ctrl_state *s);",
          "",
          "/* One period: in[8] as above, out[2] = {u1, u2}; advances the state. */",
          f"void sysid_ctrl_step(sysid_ctrl_state *s, const {ctype} in[8], {ctype} out[2]);",
          "",
          "/* The state vector x (the order of state_space.states), e.g. for logging. */",
          f"void sysid_ctrl_get_state(const sysid_ctrl_state *s, {ctype} x[SYSID_CTRL_N_STATES]);",
          "",
          "#ifdef __cplusplus",
          "}",
          "#endif",
          "",
          "#endif /* SYSID_CONTROLLER_H */",
          ""]
    return "\n".join(h)


# the constants of each loop, in the order they are declared (titles formatted with the _Spec `sp`)
_CONST_GROUPS = (
    ("PID_theta", ("PID_theta_Kp", "PID_theta_Ki", "PID_theta_Kd")),
    ("LQR_thetadot + KF_thetadot on the theta_dot plant, {sp.n_thetadot} states",
     ("thetadot_plant_A", "thetadot_plant_B", "thetadot_plant_C", "K_KF_thetadot", "K_thetadot", "K_thetadot_i")),
    ("LQR_phidot + KF_phidot on the tilt model's realisation (1), {sp.n_tilt} states",
     ("tilt_realization_A", "tilt_realization_B", "tilt_realization_C", "K_KF_phidot", "K_phidot", "K_phidot_i",
      "K_phidot_r")),
    ("KF_psi ({sp.yaw} structure) and PI_psi",
     ("yaw_model_A", "yaw_model_B", "yaw_model_C", "K_KF_psi", "PI_psi_Kp", "PI_psi_Ki")),
    ("sampling period and the applied duty's factor", ("T0", "half")),
)
_SYNTHESIS_CONST_GROUPS = (
    ("forward part K_f (synthesis.forward): u = C x + D y, x+ = A x + B y + L (u_applied - u)",
     ("forward_A", "forward_B", "forward_C", "forward_D", "forward_L")),
    ("odometry filter (synthesis.yaw.odometry): [theta1_dot, theta2_dot] -> psi_odo, its last state",
     ("odometry_A", "odometry_B")),
    ("yaw part K_y (synthesis.yaw): u_t = C x + D y, x+ = A x + B y + L (u_t_applied - u_t)",
     ("yaw_A", "yaw_B", "yaw_C", "yaw_D", "yaw_L")),
    ("the applied duty's factor", ("half",)),
)


def _what(sp: _Spec) -> str:
    """What the generated code is, for its comments."""
    return "cascade controller" if sp.kind == "cascade" else f"synthesised ({sp.summary[0].split()[1]}) controller"


def _source(sp: _Spec, prog: tuple, precision: str, origin: list) -> str:
    ctype = _CTYPE[precision]
    consts = {**sp.consts, "half": 0.5}
    assigns = [st for st in prog if isinstance(st, _Assign)]
    if sp.kind == "synthesis":
        runs = [f" * precision {precision}.  The step runs the equations of sysid.synthesis.SynthesizedRuntime, in its",
                " * order; each array is named after its key in controller.json (forward_A: 'synthesis.forward.A',",
                " * yaw_L: 'synthesis.yaw.L', odometry_B: 'synthesis.yaw.odometry.B', ...)."]
    else:
        runs = [f" * precision {precision}.  The step runs the equations of sysid.design.CascadeController, in its",
                " * order; each array is named after its key in controller.json (K_thetadot: 'K_thetadot',",
                " * thetadot_plant_A: 'thetadot_plant.A', ...)."]
    s = [f"/* sysid_controller.c -- the {_what(sp)} designed by sysid, as C99 (see sysid_controller.h).",
         " *",
         f" * Generated by sysid {__version__} (sysid export-c); do not edit, export again instead.",
         *[f" * {ln}" for ln in origin],
         *runs,
         " */",
         f'#include "{HEADER_NAME}"',
         ""]
    coefs = {t.coef for st in assigns for t in st.terms if t.coef}
    for title, names in (_SYNTHESIS_CONST_GROUPS if sp.kind == "synthesis" else _CONST_GROUPS):
        names = [nm for nm in names if nm in coefs]
        if names:
            s.append(f"/* ---- {title.format(sp=sp)} ---- */")
            for nm in names:
                s += _const_decl(nm, consts[nm], ctype, precision)
            s.append("")
    # init and get_state: written out entry by entry (a loop may become a call to memset/memcpy)
    zero = _literal(0.0, precision)
    s += ["void sysid_ctrl_init(sysid_ctrl_state *s)", "{"]
    for b in sp.blocks:
        s += [f"    s->{b.name}[{i}] = {zero};" for i in range(b.size)] if b.vector else [f"    s->{b.name} = {zero};"]
    s += ["}", "", f"void sysid_ctrl_get_state(const sysid_ctrl_state *s, {ctype} x[SYSID_CTRL_N_STATES])", "{"]
    k = 0
    for b in sp.blocks:
        s += ([f"    x[{k + i}] = s->{b.name}[{i}];" for i in range(b.size)] if b.vector
              else [f"    x[{k}] = s->{b.name};"])
        k += b.size
    s += ["}", ""]
    # the step: inputs, locals, then the statements
    s += [f"void sysid_ctrl_step(sysid_ctrl_state *s, const {ctype} in[8], {ctype} out[2])", "{"]
    read = {t.var for st in assigns for t in st.terms} | {v for st in prog if isinstance(st, _Gather)
                                                          for v in st.sources}
    s += [f"    const {ctype} {name} = in[{i}];" for i, name in enumerate(CONTROLLER_INPUTS) if name in read]
    if "wheel_rates" in read:
        s.append(f"    const {ctype} *const wheel_rates = in + 6; /* theta1_dot, theta2_dot */")
    s += [f"    {ctype} {nm}[{size}];" if size else f"    {ctype} {nm};" for nm, size in _locals(prog).items()]
    n_acc = max(sum(t.kind in ("row", "mat") for t in st.terms) for st in assigns)
    s += [f"    {ctype} acc{'' if a == 0 else a};" for a in range(n_acc)]
    uses_i = any(st.size is not None for st in assigns)
    uses_j = any(t.kind in ("row", "mat") and np.asarray(consts[t.coef]).shape[-1] > 1 for st in assigns
                 for t in st.terms)
    uses_hold = any(isinstance(st, _Saturate) and st.hold for st in prog)
    ints = [v for v, used in (("i", uses_i), ("j", uses_j), ("hold", uses_hold)) if used]
    s += ([f"    int {', '.join(ints)};"] if ints else []) + [""]
    for st in prog:
        if isinstance(st, _Section):
            text = _block_comment(st.title, 96)
            s += [("    /* ---- " if k == 0 else "     *      ") + ln + (" */" if k == len(text) - 1 else "")
                  for k, ln in enumerate(text)]
        elif isinstance(st, _Gather):
            s += _emit_gather(st, "    ")
        elif isinstance(st, _Saturate):
            s += _saturation_lines("    ") if st.hold else _limit_lines("    ")
        else:
            s += _emit_assign(st, consts, precision, "    ")
    s += ["", "    out[0] = u1;", "    out[1] = u2;", "}", ""]
    return "\n".join(s)


def write_c(controller_doc: dict, out_dir, *, precision: str = "float32", source_name: str | None = None) -> list:
    """Write ``sysid_controller.h`` and ``sysid_controller.c`` of :func:`c_source` into ``out_dir``.

    Parameters
    ----------
    controller_doc : dict
        A ``controller.json`` document.
    out_dir : str or Path
        Created if needed; other files in it are left alone; both files are moved into place only
        after both are written (:func:`sysid.io.output.write_results`, mode ``"update"``).
    precision : {"float32", "float64"}
    source_name : str, optional
        The document's file, named in the header and in the message of an error of the document.

    Returns
    -------
    list of Path
        The two files written.

    Raises
    ------
    InputError
        As :func:`c_source` (prefixed by ``source_name``), or ``out_dir`` cannot take the files.
    """
    try:
        header, source = c_source(controller_doc, precision=precision, source_name=source_name)
    except InputError as exc:
        if source_name is None or isinstance(exc, OptionError):
            raise
        raise InputError(f"{source_name}: {exc}") from None
    return write_results(Path(out_dir), {HEADER_NAME: header, SOURCE_NAME: source}, mode="update")


# ---------------------------------------------------------------------------------------------
# operation count


@dataclass(frozen=True)
class OperationCount:
    """Floating-point operations of one ``sysid_ctrl_step``, counted from the statements the C is
    generated from: each multiplication and each addition or subtraction of the emitted code is one
    operation (a sum of ``n`` products: ``n`` multiplications, ``n - 1`` additions); the saturation's
    comparisons are counted apart.

    Attributes
    ----------
    multiplications, additions, comparisons : int
    by_block : dict
        Operations (multiplications + additions) per loop of the cascade (``"PID_theta"``,
        ``"LQR_thetadot + KF_thetadot"``, ``"LQR_phidot + KF_phidot"``, ``"KF_psi + PI_psi"``,
        ``"duties"``: the limit's arithmetic), next-state updates included.
    """

    multiplications: int
    additions: int
    comparisons: int
    by_block: dict = field(default_factory=dict)

    @property
    def flops(self) -> int:
        """Multiplications plus additions."""
        return self.multiplications + self.additions


def _term_ops(term, consts, size):
    """(multiplications, additions) of one term, per statement of ``size`` entries."""
    n = 1 if size is None else size
    if term.kind in ("row", "mat"):
        m = np.asarray(consts[term.coef]).shape[-1]
        return n * m, n * (m - 1)
    if term.kind in ("vec", "scalar"):
        return n, 0
    return 0, 0


def operation_count(controller_doc: dict) -> OperationCount:
    """The floating-point operations per step of the generated C (:class:`OperationCount`).

    Parameters
    ----------
    controller_doc : dict
        A ``controller.json`` document.
    """
    return _count(*_checked_program(controller_doc))


_LOOPS = {
    "PID_theta": ("e_theta", "r_thetadot", "s->theta_integral"),
    "LQR_thetadot + KF_thetadot": ("innov_thetadot", "xh_thetadot", "r_phidot", "e_thetadot", "s->thetadot_integral",
                                   "s->thetadot_prediction"),
    "LQR_phidot + KF_phidot": ("innov_phidot", "xh_phidot", "u", "e_phidot", "s->phidot_integral",
                               "s->tilt_prediction"),
    "KF_psi + PI_psi": ("innov_psi", "xh_psi", "psi_dot_hat", "e_psi", "u_t", "s->psi_dot_prediction",
                        "s->psi_integral", "s->psi_estimate"),
    "duties": ("u1", "u2", "u_sum", "u_applied"),
}
_LOOP_OF = {target: loop for loop, targets in _LOOPS.items() for target in targets}
_SYNTHESIS_LOOPS = {
    "forward part K_f": ("u", "aw_forward", "xn_forward", "s->forward"),
    "odometry filter": ("xn_odometry", "s->psi_odometry"),
    "yaw part K_y": ("u_t", "aw_yaw", "xn_yaw", "s->yaw"),
    "duties": ("u1", "u2", "u_sum", "u_applied", "u_diff", "u_t_applied"),
}
_SYNTHESIS_LOOP_OF = {target: loop for loop, targets in _SYNTHESIS_LOOPS.items() for target in targets}


def _count(sp, prog) -> OperationCount:
    consts = {**sp.consts, "half": 0.5}
    loop_of = _SYNTHESIS_LOOP_OF if sp.kind == "synthesis" else _LOOP_OF
    mul = add = 0
    by_block = {}
    for st in prog:
        if not isinstance(st, _Assign):
            continue
        title = loop_of[st.target]
        m = a = 0
        for t in st.terms:
            tm, ta = _term_ops(t, consts, st.size)
            m, a = m + tm, a + ta
        a += max(len(st.terms) - 1, 0) * (1 if st.size is None else st.size)
        mul, add = mul + m, add + a
        by_block[title] = by_block.get(title, 0) + m + a
    # saturation: four comparisons decide `hold` (the cascade); up to four more limit u1 and u2
    hold = any(isinstance(st, _Saturate) and st.hold for st in prog)
    return OperationCount(mul, add, 8 if hold else 4, by_block)


# ---------------------------------------------------------------------------------------------
# rounding-error bound


@dataclass(frozen=True)
class RoundingBound:
    """First-order bounds on the rounding error of the generated step along a trajectory (module docstring).

    Attributes
    ----------
    precision : str
    unit_roundoff : float
    local_outputs : ndarray (N, 2)
        Bound on ``|u1, u2|`` computed minus exact for one step from the exact state at each
        step, duty.
    local_raw : ndarray (N, 2)
        The same for the duties before the limit.
    local_states : ndarray (N, n)
        Bound on the next state computed minus exact for one step from the exact state
        (``state_space.states`` order; zero for an integrator held by the anti-windup).
    outputs, raw : ndarray (N, 2) or None
        Bounds on the duties (after, before the limit) when the steps run one after the other
        from the exact state at step 0, the error propagated through the controller's own dynamics
        (None unless asked for).  An open-loop unstable controller (an eigenvalue of
        ``state_space.A`` outside the unit circle) amplifies them by that eigenvalue per step.
    u_raw : ndarray (N, 2)
        The exact duties before the limit (from the trajectory), duty.
    saturated : ndarray (N, 2) of bool
        Whether each duty is limited at each step.
    depth : int
        The deepest statement's rounding count ``k`` (``gamma_k`` of the module docstring).
    u_limit : float
    """

    precision: str
    unit_roundoff: float
    local_outputs: np.ndarray
    local_raw: np.ndarray
    local_states: np.ndarray
    outputs: np.ndarray | None
    raw: np.ndarray | None
    u_raw: np.ndarray
    saturated: np.ndarray
    depth: int
    u_limit: float

    def margin(self, other: RoundingBound | None = None, *, local: bool = True) -> np.ndarray:
        """Distance (N, 2) of ``|u_raw|`` from the limit, less this bound (and ``other``'s) on the raw
        duties: the one-step bound (``local``) or the propagated one."""
        def raw(b):
            return b.local_raw if local else b.raw
        extra = 0.0 if other is None else raw(other)
        return np.abs(np.abs(self.u_raw) - self.u_limit) - raw(self) - extra

    def decisions_certain(self, other: RoundingBound | None = None, *, local: bool = True) -> bool:
        """True when at every step both duties are farther from the limit than the bounds on them, so
        that implementations within the bounds take the reference's saturation decisions."""
        return bool(np.all(self.margin(other, local=local) > 0))


def _gamma(k, u):
    return k * u / (1.0 - k * u)


def _magnitudes(sp: _Spec, prog, X, IN, clipped):
    """Absolute-value evaluation of the statements along the trajectory (vectorised over the N steps).

    Returns ``(state_abs, state_depth, raw_abs, raw_depth)``: per state entry the absolute
    evaluation of its update (N, n) with its depth (n,), zero where an integrator is held; the same
    for the duties before the limit (N, 2), (2,).
    """
    N = X.shape[0]
    consts = {**sp.consts, "half": 0.5}
    env = {}
    for name, i in zip(CONTROLLER_INPUTS, range(len(CONTROLLER_INPUTS))):
        env[name] = (np.abs(IN[:, i]), 0)
    env["wheel_rates"] = (np.abs(IN[:, 6:8]), 0)
    k = 0
    for b in sp.blocks:
        a = np.abs(X[:, k:k + b.size])
        env[f"s->{b.name}"] = (a if b.vector else a[:, 0], 0)
        k += b.size
    hold = clipped.any(axis=1)
    state_abs = np.zeros((N, sp.n_states))
    state_depth = np.zeros(sp.n_states, int)
    raw = {}

    def operand(var):
        m = re.fullmatch(r"(.+)\[(\d+)\]", var)
        if m:
            a, d = env[m.group(1)]
            return a[:, int(m.group(2))], d
        return env[var]

    for st in prog:
        if isinstance(st, _Gather):  # copies: exact
            env[st.target] = (np.column_stack([operand(v)[0] for v in st.sources]), 0)
            continue
        if isinstance(st, _Saturate):
            for name, col in (("u1", 0), ("u2", 1)):
                a, d = env[name]
                raw[name] = (a, d)
                # a limited duty is the limit itself (one rounding: the limit's constant)
                env[name] = (np.where(clipped[:, col], sp.u_limit, a), max(d, 1))
            continue
        if not isinstance(st, _Assign):
            continue
        total, depth = None, 0
        for t in st.terms:
            a, d = operand(t.var)
            c = np.abs(np.asarray(consts[t.coef], float)) if t.coef else None
            if t.kind == "var":
                v = a
            elif t.kind == "scalar":
                v, d = c * a, d + 2
            elif t.kind == "vec":
                v, d = c[None, :] * a[:, None], d + 2
            elif t.kind == "row":
                v, d = a @ c, d + 2 + c.size - 1
            else:  # mat
                v, d = a @ c.T, d + 2 + c.shape[1] - 1
            total = v if total is None else total + v
            depth = max(depth, d)
        depth += max(len(st.terms) - 1, 0)
        if total is None:
            total = np.zeros(N) if st.size is None else np.zeros((N, st.size))
        if st.state:
            sl = sp.slice(st.target[3:])
            a = total if total.ndim == 2 else total[:, None]
            if st.held:
                a = np.where(hold[:, None], 0.0, a)  # held: the state is copied, exactly
            state_abs[:, sl] = a
            state_depth[sl] = depth
        else:
            env[st.target] = (total, depth)
    r = np.column_stack((raw["u1"][0], raw["u2"][0]))
    return state_abs, state_depth, r, np.array([raw["u1"][1], raw["u2"][1]])


def rounding_error_bound(controller_doc: dict, inputs, states, *, precision: str = "float32",
                         free_running: bool = False) -> RoundingBound:
    """Bounds on the rounding error of the generated step along a trajectory (module docstring).

    Parameters
    ----------
    controller_doc : dict
        A ``controller.json`` document.
    inputs : array_like (N, 8)
        The input sequence (``state_space.inputs`` order).
    states : array_like (N, n)
        The exact (reference) state before each step, ``state_space.states`` order, e.g.
        :attr:`sysid.design.CascadeController.x` before each :meth:`~sysid.design.CascadeController.step`.
    precision : {"float32", "float64"}
        The arithmetic whose rounding is bounded (float64 also bounds the float64 Python
        reference's own rounding: its statements have the same structure).
    free_running : bool
        Also propagate the errors from step to step (:attr:`RoundingBound.outputs`); costs
        ``O(N^2 n^2)`` operations, for windows of a few hundred steps.

    Returns
    -------
    RoundingBound
    """
    check_choice("precision", precision, PRECISIONS)
    sp, prog = _checked_program(controller_doc)
    u = unit_roundoff(precision)
    IN = np.asarray(inputs, float)
    X = np.asarray(states, float)
    N, n = X.shape
    if IN.shape != (N, len(CONTROLLER_INPUTS)) or n != sp.n_states:
        raise InputError(f"inputs must be (N, {len(CONTROLLER_INPUTS)}) and states (N, {sp.n_states}); got "
                         f"{IN.shape} and {X.shape}")
    u_raw = X @ sp.C.T + IN @ sp.D.T
    clipped = np.abs(u_raw) > sp.u_limit
    sabs, sdepth, rabs, rdepth = _magnitudes(sp, prog, X, IN, clipped)
    delta = sabs * _gamma(sdepth, u)[None, :]  # local error of the next state, per step
    eta_raw = rabs * _gamma(rdepth, u)[None, :]
    limited = u * sp.u_limit  # a limited duty is the limit's constant
    outputs = raw_bound = None
    if free_running:
        raw_bound = _propagate(sp, delta, clipped) + eta_raw
        outputs = np.where(clipped, limited, raw_bound)
    return RoundingBound(precision, u, np.where(clipped, limited, eta_raw), eta_raw, delta, outputs, raw_bound,
                         u_raw, clipped, int(max(sdepth.max(), rdepth.max())), sp.u_limit)


def _propagate(sp: _Spec, delta, clipped):
    """``sum_j |C J(k-1) ... J(j+1)| delta(j)`` for every step ``k`` (N, 2): the local errors carried
    by the step's state matrix of each saturation pattern."""
    N, n = delta.shape
    # what the applied duties drive: the cascade's applied duty (u1 + u2)/2 enters the tilt filter's
    # prediction through tilt_realization.B (held integrators copy themselves); a synthesised part's
    # correction L (v_applied - v) with v_applied = (u1 + u2)/2 (forward) or (u2 - u1)/2 (yaw)
    drives = []  # (b, sign): b times (u2 + sign u1)/2 applied
    for block, key, sign in (("tilt_prediction", "tilt_realization_B", 1), ("forward", "forward_L", 1),
                             ("yaw", "yaw_L", -1)):
        if key in sp.consts:
            b = np.zeros(n)
            b[sp.slice(block)] = sp.consts[key]
            drives.append((b, sign))

    def applied(pat, sign):  # the applied duty's dependence on the state for a saturation pattern
        return 0.5 * ((0.0 if pat[1] else sp.C[1]) + sign * (0.0 if pat[0] else sp.C[0]))

    J = {}
    for pat in ((False, False), (True, False), (False, True), (True, True)):
        Jp = sp.A + sum((np.outer(b, applied(pat, sg) - applied((False, False), sg)) for b, sg in drives),
                        np.zeros((n, n)))
        if any(pat):
            for i in sp.integrators:
                Jp[i] = 0.0
                Jp[i, i] = 1.0
        J[pat] = Jp
    pattern = [tuple(map(bool, p)) for p in clipped]
    W = np.zeros((2 * N, n))  # rows C J(k-1) ... J(j+1) of every k > j
    prop = np.zeros(2 * N)
    for j in range(N - 2, -1, -1):
        W[2 * (j + 1):2 * (j + 2)] = sp.C
        active = W[2 * (j + 1):]
        prop[2 * (j + 1):] += np.abs(active) @ delta[j]
        if j > 0:
            W[2 * (j + 1):] = active @ J[pattern[j]]
    return prop.reshape(N, 2)
