"""The C export of a synthesised controller (issue 16: ``sysid export-c`` of a ``--synthesis hinf|mu``
controller.json), compiled and driven by ctypes.

Truths: the Python runtime :class:`sysid.synthesis.SynthesizedRuntime` (each part ``v = C x + D y``,
the duties limited to ``+-u_limit``, the observer-based anti-windup ``x+ = A x + B y + L (v_applied -
v)``), the ``state_space`` of ``controller.json`` (the unsaturated controller), and the nonlinear twin
(:func:`sysid.sim.simulate`).

Tolerance: :func:`sysid.export.c.rounding_error_bound` (the same first-order bound as the cascade's,
derived from the same statements the C is generated from), the C's arithmetic plus the Python
reference's own in float64; the harness, the recorder and the per-step comparison are those of
``tests/test_export_c.py``.

Design: the H-infinity controller (``method="hinf"``, the fastest to synthesise) of the twin
nxtway_gs, identified from seeded simulated logs (60 s balance, 30 s yaw, the sample link faults) as
``tests/test_synthesis.py`` builds it; its recording is taken with a tight limit (35 duty; the
synthesis' own matrices do not depend on it) so that the duties saturate in several episodes and the
anti-windup acts.
"""

import shutil
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.errors import InputError
from sysid.export import c as cexp
from sysid.export import c_source, operation_count, rounding_error_bound, write_c
from sysid.identify import identify
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, SensorParams, simulate
from sysid.weights import model_weights

sys.path.insert(0, str(Path(__file__).parent))
from test_export_c import FLAGS, GCC, STRICT, Compiled, compiled_once, Recorder, document, episodes, gcc, per_step, worst  # noqa: E402
from helpers import changed_document  # noqa: E402

pytest.importorskip("slycot")
pytestmark = pytest.mark.skipif(GCC is None, reason="no gcc on this machine: the generated C cannot be compiled")

ROBOT = "nxtway_gs"
TIGHT_LIMIT = 35.0  # the yaw step saturates the duties
TIGHT_LIMIT_FORWARD = 25.0  # without yaw the recovery from the initial tilt and the wheel-angle step must


def twin_recording(design, seconds=8.0):
    """The reference closed on the nonlinear twin with the simulator's sensors: 0.1 rad initial tilt, a
    2 rad wheel-angle step at 2 s and a 2.6 rad yaw step at 4 s."""
    rec = Recorder(design)
    simulate(ExperimentConfig(experiment="balance", seconds=seconds, robot=ROBOT, excitation="none",
                              sensors=SensorParams(), initial_tilt=0.1), seed=5, controller=rec,
             reference=lambda t: (2.0 if t >= 2.0 else 0.0, 2.6 if t >= 4.0 else 0.0))
    return rec.arrays()


@pytest.fixture(scope="module")
def synth(tmp_path_factory):
    """name -> (design, controller.json document, recording): the H-infinity controller with the tight
    limit ("hinf"), the same without its yaw part and a tighter limit ("forward_only"), and the design
    as synthesised (limit 50: "as_designed", no recording)."""
    from sysid.synthesis import synthesize

    d = tmp_path_factory.mktemp("synthesis_logs")
    logs = [simulate(ExperimentConfig(experiment="balance", seconds=60, robot=ROBOT, link=SAMPLE_FAULTS),
                     seed=21).write(d / "balance.csv"),
            simulate(ExperimentConfig(experiment="yaw", seconds=30, robot=ROBOT, link=SAMPLE_FAULTS),
                     seed=22).write(d / "yaw.csv")]
    ds = sysid.read_logs(logs)
    ident = identify(ds)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        s = synthesize(sysid.load_models_from_identification(ident), model_weights(ident, ds), method="hinf",
                       levels=ident.levels)
    tight = replace(s, options=replace(s.options, u_limit=TIGHT_LIMIT))
    # without yaw at 25 duty the recovery from the 0.1 rad tilt falls (t = 0.66 s) with the searched forward gain
    # (choose_anti_windup: chosen on wheel-angle steps at 50 duty, and re-chosen for this variant: L = 0)
    # and with L = 0; the dual-LQR gain (the former rule: it resets the unstable, stabilising mode) recovers
    # (measured), so this variant carries that gain
    from sysid.synthesis.controller import _observer_gain

    f = replace(s.forward, L=_observer_gain(s.forward.A, s.forward.C), anti_windup=None)
    forward = replace(s, forward=f, yaw=None, options=replace(s.options, u_limit=TIGHT_LIMIT_FORWARD))
    return {"as_designed": (s, document(s), None),
            "hinf": (tight, document(tight), twin_recording(tight)),
            "forward_only": (forward, document(forward), twin_recording(forward))}


@pytest.fixture(scope="module")
def compiled(synth, tmp_path_factory):
    return compiled_once(synth, tmp_path_factory.mktemp("c_synthesis"))


# ---------------------------------------------------------------------------------------------
# compiling, the text


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_compiles_strictly_and_holds_no_mutable_data(synth, tmp_path, precision):
    # the flags and the stricter ones at three levels; nm: the three functions, nothing
    # undefined (no libc), only code and read-only data
    nm = shutil.which("nm")
    for name in ("hinf", "forward_only"):
        folder = tmp_path / name
        write_c(synth[name][1], folder, precision=precision)
        for opt in ("-O0", "-O2", "-O3"):
            gcc(*FLAGS, *STRICT, opt, "-c", "sysid_controller.c", "-o", f"ctrl{opt}.o", cwd=folder)
        if nm is None:
            continue
        rows = [ln.split() for ln in subprocess.run([nm, "ctrl-O2.o"], cwd=folder, capture_output=True, text=True,
                                                    check=True).stdout.splitlines()]
        kinds = {r[-1]: r[-2] for r in rows}
        assert {k for k, v in kinds.items() if v.isupper()} == {"sysid_ctrl_init", "sysid_ctrl_step",
                                                                "sysid_ctrl_get_state"}, rows
        assert set(kinds.values()) <= {"T", "t", "r"}, rows


def test_header_and_source_describe_the_synthesised_controller(synth):
    s, doc, _ = synth["hinf"]
    h, c = c_source(doc, source_name="out/controller.json")
    nf, no, ny = s.forward.order, s.yaw.odometry.nstates, s.yaw.part.order
    assert "synthesised (hinf) controller" in h and "out/controller.json" in h
    assert f"#define SYSID_CTRL_N_STATES {nf + no + ny}" in h and "#define SYSID_CTRL_U_LIMIT 3.5e+01f" in h
    assert "void sysid_ctrl_step(sysid_ctrl_state *s, const float in[8], float out[2]);" in h
    for member in (f"float forward[{nf}];", f"float psi_odometry[{no}];", f"float yaw[{ny}];"):
        assert member in h
    for key, shape in (("forward_A", f"[{nf}][{nf}]"), ("forward_B", f"[{nf}][4]"), ("forward_C", f"[{nf}]"),
                       ("forward_D", "[4]"), ("forward_L", f"[{nf}]"), ("odometry_A", f"[{no}][{no}]"),
                       ("odometry_B", f"[{no}][2]"), ("yaw_A", f"[{ny}][{ny}]"), ("yaw_L", f"[{ny}]")):
        assert f"static const float {key}{shape} = " in c
    assert "malloc" not in c and "#include <" not in c and "static float" not in c and "hold" not in c
    # the constants are the document's matrices, rounded to float
    assert cexp._literal(doc["synthesis"]["forward"]["L"][0][0], "float32") in c


def test_operation_count_follows_the_equations(synth):
    # by hand from SynthesizedRuntime.evaluate: each sum of n products n multiplications, n - 1 additions
    s, doc, _ = synth["hinf"]
    nf, no, ny = s.forward.order, s.yaw.odometry.nstates, s.yaw.part.order
    dot = lambda n: 2 * n - 1  # noqa: E731
    forward = (dot(nf) + dot(4) + 1) + 1 + nf * (dot(nf) + dot(4) + 2 + 1)  # u; u_applied - u; x+ (+ L aw)
    odometry = no * (dot(no) + dot(2) + 1)
    yaw = (dot(ny) + dot(2) + 1) + 1 + ny * (dot(ny) + dot(2) + 2 + 1)
    duties = 2 + 2 + 2  # u1, u2; u_sum, u_applied; u_diff, u_t_applied
    ops = operation_count(doc)
    assert ops.by_block == {"forward part K_f": forward, "odometry filter": odometry, "yaw part K_y": yaw,
                            "duties": duties}
    assert ops.flops == forward + odometry + yaw + duties and ops.comparisons == 4
    assert f"per step: {ops.flops} floating-point operations" in c_source(doc)[0]
    # without yaw u1 = u2 = u are copies: the duties cost u_sum and u_applied
    assert operation_count(synth["forward_only"][1]).by_block == {"forward part K_f": forward, "duties": 2}


def test_bad_synthesis_documents_are_refused_naming_the_key(synth):
    _, doc, _ = synth["hinf"]

    def changed(path, value):
        return changed_document(doc, path, value)

    no = len(doc["synthesis"]["yaw"]["odometry"]["A"])
    for path, value, message in (
            (("synthesis", "forward", "L"), KeyError, "missing key 'synthesis.forward.L'"),
            (("synthesis", "yaw", "B"), [[1.0]], "'synthesis.yaw.B' must be"),
            (("synthesis", "method"), "lqg", "'synthesis.method' is 'lqg'"),
            (("preset",), "mu", "'preset' 'mu' differs from 'synthesis.method' 'hinf'"),
            (("synthesis", "yaw", "odometry", "C"), [[1.0] + [0.0] * (no - 1)], "must output its last state"),
            (("state_space", "states"), ["x"], "'state_space.states' is")):
        with pytest.raises(InputError, match=message.replace("(", r"\(").replace("[", r"\[")):
            c_source(changed(path, value))


# ---------------------------------------------------------------------------------------------
# against the Python runtime


@pytest.mark.parametrize("name,precision", [("hinf", "float32"), ("hinf", "float64"), ("forward_only", "float32")])
def test_every_step_agrees_with_the_python_runtime(synth, compiled, name, precision):
    # truth: SynthesizedRuntime.evaluate on the same state and inputs (what its step runs), saturated
    # steps included; tolerance: the C's rounding bound plus the reference's own (float64)
    s, doc, (IN, X, _) = synth[name]
    r = per_step(compiled(name, precision), s, doc, IN, X)
    sat = r["saturated"]
    # forward only: the default design (with its actuation allowance) saturates in two episodes at 25 duty
    # (51 steps, measured) and falls at 22, so two episodes are asked of it
    assert sat.sum() >= 10 and len(episodes(sat)) >= (2 if name == "forward_only" else 3) and (~sat).sum() > 500, \
        (sat.sum(), len(IN))
    assert r["certain"], "a duty within its bound of the limit: the comparison would not be defined"
    assert worst(r["out_err"], r["out_tol"]) <= 1, worst(r["out_err"], r["out_tol"])
    assert worst(r["state_err"], r["state_tol"]) <= 1, worst(r["state_err"], r["state_tol"])
    assert r["out_tol"].max() < (1e-3 if precision == "float32" else 1e-11) * s.options.u_limit
    # the anti-windup acted: on the saturated steps the next state is not the unsaturated state space's
    ss = doc["state_space"]
    linear = r["x"] @ np.array(ss["A"]).T + IN @ np.array(ss["B"]).T
    # (by far more than the rounding) and off them it is (state_space was obtained by superposition of
    # the same runtime in float64: within the reference's rounding and numpy's own of the product)
    moved = np.abs(r["xn"] - linear)
    # the correction is proportional to how far the free duty exceeds the limit: on a step that exceeds it
    # by a hair it is a hair (measured: a step 1e-4 of the limit beyond it moved the state by 8.5 times
    # the rounding bound; which steps land there depends on round-off, issue 22); asked where it exceeds
    # the limit by more than 1e-3 of it -- most saturated steps
    lim = s.options.u_limit
    free = r["x"] @ np.array(ss["C"]).T + IN @ np.array(ss["D"]).T
    deep = sat & ((np.abs(free) - lim).max(axis=1) > 1e-3 * lim)
    assert deep.sum() >= 0.9 * sat.sum()
    bad = np.flatnonzero(deep & ~(moved > 10 * r["state_tol"]).any(axis=1))
    assert not bad.size, ("a saturated step without the correction", bad, (np.abs(free) - lim).max(axis=1)[bad],
                          (moved / np.maximum(r["state_tol"], 1e-300)).max(axis=1)[bad], sat.sum())
    assert worst(moved[~sat], r["state_tol"][~sat] + 1e-9 * np.abs(linear[~sat])) <= 1


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_unsaturated_step_is_the_exported_state_space(synth, compiled, precision):
    # truth: state_space A, B, C, D of controller.json; the C step from s e_j and s e_i (s a power of
    # two keeping the duties inside the limit: the scaling is exact), divided by s, is each column
    s_, doc, _ = synth["hinf"]
    comp = compiled("hinf", precision)
    ss = {k: np.array(doc["state_space"][k]) for k in "ABCD"}
    n, m = ss["B"].shape
    gain = max(np.abs(ss["C"]).max(), np.abs(ss["D"]).max())
    sc = 2.0 ** np.floor(np.log2(0.5 * s_.options.u_limit / gain))
    X = np.vstack((sc * np.eye(n), np.zeros((m, n))))
    IN = np.vstack((np.zeros((n, m)), sc * np.eye(m)))
    out, xn = comp.one_steps(X, IN)
    mine = rounding_error_bound(doc, IN, X, precision=precision)
    unit = rounding_error_bound(doc, IN / sc, X / sc, precision="float64")
    assert not mine.saturated.any()
    assert worst(np.abs(out / sc - np.vstack((ss["C"].T, ss["D"].T))),
                 mine.local_outputs / sc + unit.local_outputs) <= 1
    assert worst(np.abs(xn / sc - np.vstack((ss["A"].T, ss["B"].T))), mine.local_states / sc + unit.local_states) <= 1
    if precision == "float32":
        assert np.abs(out / sc - np.vstack((ss["C"].T, ss["D"].T))).max() < 1e-5 * gain


def test_free_running_double_windows_agree_with_the_python_runtime(synth, compiled):
    # truth: the runtime stepping on from the same state over 60 steps; tolerance: the bound carried by
    # the controller's own piecewise-linear dynamics (the anti-windup's correction in each pattern)
    s, doc, (IN, X, _) = synth["hinf"]
    comp = compiled("hinf", "float64")
    sat = rounding_error_bound(doc, IN, X).saturated.any(axis=1)
    starts = sorted({max(k - 10, 0) for k in episodes(sat)} | {0, 1200})
    ctl = s.controller()
    for k0 in starts:
        seq = IN[k0:k0 + 60]
        out, _ = comp.run_from(X[k0], seq)
        x, ys, xr = X[k0], [], []
        for m in seq:
            xr.append(x)
            y, x = ctl.evaluate(x, m, limit=s.options.u_limit)
            ys.append(y)
        mine = rounding_error_bound(doc, seq, np.array(xr), precision="float64", free_running=True)
        assert mine.decisions_certain(mine, local=False)
        assert worst(np.abs(out - np.array(ys)), 2 * mine.outputs) <= 1, k0


def _without_anti_windup(monkeypatch):
    real = cexp._synthesis_program

    def broken(sp):  # the next state without the L (v_applied - v) term
        prog = [replace(st, terms=tuple(t for t in st.terms if t.coef not in ("forward_L", "yaw_L")))
                if isinstance(st, cexp._Assign) else st for st in real(sp)]
        return tuple(cexp._without_dead_locals(prog))

    monkeypatch.setattr(cexp, "_synthesis_program", broken)


def test_c_without_the_anti_windup_fails_the_agreement(synth, tmp_path, monkeypatch):
    # the agreement above, on C generated without the observer correction: it must see the difference,
    # on exactly the saturated steps
    s, doc, (IN, X, _) = synth["hinf"]
    _without_anti_windup(monkeypatch)
    comp = Compiled(doc, "float32", tmp_path)
    monkeypatch.undo()
    r = per_step(comp, s, doc, IN, X)
    bad = (r["state_err"] > r["state_tol"]).any(axis=1)
    assert bad.any() and np.array_equal(np.flatnonzero(bad), np.flatnonzero(r["saturated"]))
    assert worst(r["state_err"], r["state_tol"]) > 1e3


# ---------------------------------------------------------------------------------------------
# closed loop on the twin


def test_the_c_controller_balances_the_twin_and_tracks_a_wheel_angle_step(synth, compiled):
    # truth: the nonlinear simulator; the float C controller (as synthesised: limit 50) through ctypes
    # closes the loop, and the same loop with the Python runtime for comparison
    s, doc, _ = synth["as_designed"]
    comp = compiled("as_designed", "float32")
    step = 0.5

    def run(controller, sensors):
        return simulate(ExperimentConfig(experiment="balance", seconds=12.0, robot=ROBOT, excitation="none",
                                         sensors=sensors), seed=3, controller=controller,
                        reference=lambda t: (step if t >= 1.0 else 0.0, 0.0))

    res = run(comp.controller(), SensorParams.ideal())  # raises RobotFell if it falls
    theta = res.states[:, 0] - res.states[:, 1]  # the encoder angle the controller regulates
    assert np.abs(res.states[:, 1]).max() < 0.05  # upright
    assert abs(theta[-1] - step) < 0.02 * step
    assert np.abs(np.r_[res.signals["u1"], res.signals["u2"]]).max() <= s.options.u_limit
    ref = run(s.controller(), SensorParams.ideal())
    assert np.abs(theta - (ref.states[:, 0] - ref.states[:, 1])).max() < 1e-3
    res = run(comp.controller(), SensorParams())  # the simulator's sensors: up and about the step
    theta = res.states[:, 0] - res.states[:, 1]
    assert np.abs(res.states[:, 1]).max() < 0.05
    assert abs(theta[int(8 / s.T0):].mean() - step) < 0.1 * step
