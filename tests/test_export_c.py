"""The C export of the cascade (``sysid export-c``, :mod:`sysid.export.c`) compiled and driven by ctypes.

Truths: the Python runtime controller :class:`sysid.design.CascadeController` (the reference the
C must match: every loop, saturation, anti-windup), the ``state_space`` of ``controller.json``
(the unsaturated controller), and the nonlinear twin (:func:`sysid.sim.simulate`).

Tolerance: :func:`sysid.export.c.rounding_error_bound`, a first-order bound from the standard
model of floating-point arithmetic (``gamma_k`` times the statement evaluated on absolute
values), for the C code's arithmetic plus the same bound in float64 for the Python reference's
own rounding.  Every controller here is open-loop unstable (largest eigenvalue modulus of
``state_space.A``: 1.11 for the sample design, 2.17 for the paper preset on the test models), so
two implementations replaying a recorded input sequence free-running drift apart by that factor
per step, whatever their precision (in float64 a 1e-12 relative change of the inputs grows to 15
duty in 1.5 s).  The recorded sequences are therefore replayed step by step from the
reference's recorded state (every step, saturated ones included), free-running in windows of
60 steps in float64 (where the propagated bound stays below 1e-4 duty), and closed on the twin.

Designs: the sample design (``identify`` on ``data/*.csv``, derived preset: motor plant, no
integral on ``phi_dot``, the measured ``theta_dot`` integrated, KF_psi's paper structure), the
same with KF_psi's odometry structure, the same without its yaw channel, and the paper preset on
the test models of ``tests/test_cascade.py`` (integral state on ``phi_dot``, BJ plant, PID with
Ki and Kd, the estimate integrated), and the sample design with PID_theta's Kd alone and a limit
of 45.7 (not a float).
"""

import argparse
import ctypes
import io
import json
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.design import design_cascade
from sysid.design.yaw import with_yaw_structure
from sysid.errors import InputError, OptionError
from sysid.export import c as cexp
from sysid.export import c_source, document_hash, operation_count, rounding_error_bound, write_c
from sysid.export.command import add_export_parser
from sysid.io.output import to_jsonable
from sysid.sim import ExperimentConfig, SensorParams, get_robot, simulate
from helpers import changed_document

GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="no gcc on this machine: the generated C cannot be compiled")

FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
# beyond the flags: no silent double arithmetic in the float build (the DSP has a
# single-precision FPU), no implicit conversions, no shadowing
STRICT = ["-Wdouble-promotion", "-Wconversion", "-Wshadow", "-Wstrict-prototypes", "-Wmissing-prototypes"]
DATA = Path(__file__).resolve().parents[1] / "data"
TS = 0.005
ROBOT = get_robot("nxtway_gs")
CTYPES = {"float32": (ctypes.c_float, np.float32), "float64": (ctypes.c_double, np.float64)}

# test-only C: run the generated step from given states (the struct's members are the states in
# order, all of one type: checked at compile time) or free-running from one state
HARNESS = r"""
#include <string.h>
#include "sysid_controller.h"
typedef char sysid_layout_check[(sizeof(sysid_ctrl_state) == SYSID_CTRL_N_STATES * sizeof(sysid_ctrl_real)) ? 1 : -1];
void one_steps(const sysid_ctrl_real *x, const sysid_ctrl_real *in, int n, sysid_ctrl_real *out, sysid_ctrl_real *xn);
void run_from(const sysid_ctrl_real *x0, const sysid_ctrl_real *in, int n, sysid_ctrl_real *out, sysid_ctrl_real *xs);
void one_steps(const sysid_ctrl_real *x, const sysid_ctrl_real *in, int n, sysid_ctrl_real *out, sysid_ctrl_real *xn)
{
    sysid_ctrl_state s;
    int k;
    for (k = 0; k < n; ++k) {
        memcpy(&s, x + (long)k * SYSID_CTRL_N_STATES, sizeof s);
        sysid_ctrl_step(&s, in + 8L * k, out + 2L * k);
        sysid_ctrl_get_state(&s, xn + (long)k * SYSID_CTRL_N_STATES);
    }
}
void run_from(const sysid_ctrl_real *x0, const sysid_ctrl_real *in, int n, sysid_ctrl_real *out, sysid_ctrl_real *xs)
{
    sysid_ctrl_state s;
    int k;
    memcpy(&s, x0, sizeof s);
    for (k = 0; k < n; ++k) {
        sysid_ctrl_get_state(&s, xs + (long)k * SYSID_CTRL_N_STATES);
        sysid_ctrl_step(&s, in + 8L * k, out + 2L * k);
    }
}
"""


def gcc(*args, cwd):
    """Run gcc; fail on any diagnostic (a warning is an error under -Werror, but say what it was)."""
    res = subprocess.run([GCC, *args], cwd=cwd, capture_output=True, text=True)
    assert res.returncode == 0 and not res.stderr.strip(), res.stderr
    return res


class Compiled:
    """The generated C of ``doc`` with the harness, as a shared library driven by ctypes."""

    def __init__(self, doc, precision, folder):
        folder.mkdir(parents=True, exist_ok=True)
        write_c(doc, folder, precision=precision)
        (folder / "harness.c").write_text(HARNESS)
        gcc(*FLAGS, "-O2", "-fPIC", "-shared", "sysid_controller.c", "harness.c", "-o", "libctrl.so", cwd=folder)
        self.lib = ctypes.CDLL(str(folder / "libctrl.so"))
        self.ctype, self.dtype = CTYPES[precision]
        self.precision = precision
        self.n = len(doc["state_space"]["states"])
        self.u_limit = doc["options"]["u_limit"]

    def _p(self, a):
        return a.ctypes.data_as(ctypes.POINTER(self.ctype))

    def _arr(self, a):
        return np.ascontiguousarray(a, self.dtype)

    def one_steps(self, X, IN):
        """One step from each state ``X[k]`` with input ``IN[k]``: outputs (N, 2), next states (N, n)."""
        X, IN = self._arr(X), self._arr(IN)
        out, xn = np.zeros((len(X), 2), self.dtype), np.zeros((len(X), self.n), self.dtype)
        self.lib.one_steps(self._p(X), self._p(IN), len(X), self._p(out), self._p(xn))
        return out.astype(float), xn.astype(float)

    def run_from(self, x0, IN):
        """Free-running from ``x0``: outputs (N, 2) and the state before each step (N, n)."""
        x0, IN = self._arr(x0), self._arr(IN)
        out, xs = np.zeros((len(IN), 2), self.dtype), np.zeros((len(IN), self.n), self.dtype)
        self.lib.run_from(self._p(x0), self._p(IN), len(IN), self._p(out), self._p(xs))
        return out.astype(float), xs.astype(float)

    def controller(self):
        """The C controller with ``step(measurements) -> (u1, u2)``, for the simulator."""
        return CController(self)


class CController:
    """``sysid_ctrl_init`` then ``sysid_ctrl_step`` per call, through ctypes; the state in a buffer the
    size of the struct (the harness checks that size at compile time)."""

    def __init__(self, compiled):
        self.c = compiled
        self.state = (compiled.ctype * compiled.n)()
        self.inp, self.out = (compiled.ctype * 8)(), (compiled.ctype * 2)()
        compiled.lib.sysid_ctrl_init(ctypes.byref(self.state))

    def step(self, meas):
        self.inp[:] = [float(v) for v in meas]
        self.c.lib.sysid_ctrl_step(ctypes.byref(self.state), self.inp, self.out)
        return float(self.out[0]), float(self.out[1])


class Recorder:
    """The Python reference in a loop, recording what it is given: the inputs rounded to float32 (what
    the float C is given; the reference gets the very same numbers) and its state before each step."""

    def __init__(self, cascade):
        self.ctl = cascade.controller()
        self.inputs, self.states, self.outputs = [], [], []

    def step(self, meas):
        m = np.asarray(meas, float).astype(np.float32).astype(float)
        self.inputs.append(m)
        self.states.append(self.ctl.x)
        y = self.ctl.step(m)
        self.outputs.append(y)
        return y

    def arrays(self):
        return np.array(self.inputs), np.array(self.states), np.array(self.outputs)


def document(cas):
    """controller.json of ``cas`` as identify writes and the export reads it (a JSON round trip)."""
    return json.loads(json.dumps(to_jsonable(cas.to_dict())))


def twin_recording(cas, seconds=8.0):
    """The reference closed on the nonlinear twin with the simulator's sensors: 0.17 rad initial tilt
    (the duties saturate several times while it recovers), a 1 rad wheel-angle step at 2 s and a
    2.6 rad yaw step at 4 s (PI_psi saturates both duties)."""
    rec = Recorder(cas)
    simulate(ExperimentConfig(experiment="balance", seconds=seconds, robot=ROBOT.name, excitation="none",
                              sensors=SensorParams(), initial_tilt=0.17), seed=5, controller=rec,
             reference=lambda t: (1.0 if t >= 2.0 else 0.0, 2.6 if t >= 4.0 else 0.0))
    return rec.arrays()


def model_recording(cas, models):
    """The paper preset closed on its own test models (:func:`sysid.analysis.time.simulate_loop`): a
    1 rad wheel-angle step, a 0.5 rad yaw step, a 2-duty pulse at 4 s that saturates the duties;
    this design does not recover from saturation (its controller is open-loop unstable, a
    saturated loop an open one), so the recording ends when its states pass 1e3."""
    from sysid.analysis.time import identified_plant, simulate_loop

    n = 1000
    ref = np.zeros((n, 2))
    ref[100:, 0], ref[200:, 1] = 1.0, 0.5
    pulse = np.zeros(n)
    pulse[800] = 2.0
    rec = Recorder(cas)
    simulate_loop(identified_plant(models, thetadot_plant=cas.options.thetadot_plant), rec, ref,
                  u_limit=cas.options.u_limit, disturbance=pulse)
    IN, X, Y = rec.arrays()
    end = int(np.argmax(np.abs(X).max(axis=1) > 1e3))
    return IN[:end], X[:end], Y[:end]


@pytest.fixture(scope="module")
def designs():
    """name -> (cascade, controller.json document, recording (inputs, states, outputs))."""
    sys.path.insert(0, str(Path(__file__).parent))
    import test_cascade as tc

    ident = sysid.identify(sysid.read_logs(sorted(DATA.glob("*.csv"))))
    sample = design_cascade(sysid.load_models_from_identification(ident), levels=ident.levels)
    odometry = with_yaw_structure(sample, "odometry", wheel_radius=ROBOT.R, track_width=ROBOT.W)
    forward = replace(sample, yaw=None)
    test_models = {**tc.FORWARD, "psi": tc.PSI, **tc.YAW_MOTORS}
    paper = design_cascade(test_models, preset="paper")
    out = {}
    for name, cas in (("sample", sample), ("odometry", odometry), ("forward_only", forward)):
        out[name] = (cas, document(cas), twin_recording(cas))
    out["paper"] = (paper, document(paper), model_recording(paper, test_models))
    # PID_theta with Kd alone (r_thetadot = -Kd theta_dot: a statement that starts with a minus) and a
    # limit float cannot hold exactly, stepped from the sample design's recorded states
    variant = replace(sample, options=replace(sample.options, pid_kp=0.0, pid_kd=0.3, u_limit=45.7))
    out["kd_only"] = (variant, document(variant), out["sample"][2])
    return out


def compiled_once(documents, root):
    """``get(name, precision)`` -> the :class:`Compiled` C of ``documents[name][1]``, built once."""
    cache = {}

    def get(name, precision):
        if (name, precision) not in cache:
            cache[name, precision] = Compiled(documents[name][1], precision, root / f"{name}_{precision}")
        return cache[name, precision]

    return get


@pytest.fixture(scope="module")
def compiled(designs, tmp_path_factory):
    """(design, precision) -> Compiled, built once."""
    return compiled_once(designs, tmp_path_factory.mktemp("c_export"))


def per_step(comp, cas, doc, IN, X):
    """Each recorded step run by the C from the recorded state (rounded to the C's precision) and by
    the reference from the same numbers: errors and tolerances of the outputs and next states."""
    X = X.astype(comp.dtype).astype(float)
    out, xn = comp.one_steps(X, IN)
    ctl = cas.controller()
    ref = [ctl.evaluate(x, m, limit=cas.options.u_limit) for x, m in zip(X, IN)]
    y, x_next = np.array([r[0] for r in ref]), np.array([r[1] for r in ref])
    mine = rounding_error_bound(doc, IN, X, precision=comp.precision)
    python = rounding_error_bound(doc, IN, X, precision="float64")
    return dict(out_err=np.abs(out - y), out_tol=mine.local_outputs + python.local_outputs,
                state_err=np.abs(xn - x_next), state_tol=mine.local_states + python.local_states,
                certain=mine.decisions_certain(python), saturated=mine.saturated.any(axis=1), x=X, xn=xn)


def worst(err, tol):
    """Largest error / tolerance (inf where an error meets a zero tolerance)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(tol > 0, err / tol, np.where(err > 0, np.inf, 0.0))
    return float(r.max())


def episodes(mask):
    """Start indices of the runs of True in ``mask``."""
    m = np.r_[False, mask]
    return np.flatnonzero(m[1:] & ~m[:-1])


# ---------------------------------------------------------------------------------------------
# compiling


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_compiles_without_a_diagnostic_under_strict_flags(designs, tmp_path, precision):
    # the flags and stricter ones, at three optimisation levels, for every design structure
    for name in ("sample", "odometry", "forward_only", "paper"):
        folder = tmp_path / name
        write_c(designs[name][1], folder, precision=precision)
        for opt in ("-O0", "-O2", "-O3"):
            gcc(*FLAGS, *STRICT, opt, "-c", "sysid_controller.c", "-o", f"ctrl{opt}.o", cwd=folder)
        # the header alone is a valid translation unit (self-contained)
        (folder / "only_header.c").write_text('#include "sysid_controller.h"\nint main(void) { return 0; }\n')
        gcc(*FLAGS, *STRICT, "-c", "only_header.c", "-o", "only_header.o", cwd=folder)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_object_exports_three_functions_and_holds_no_mutable_data(designs, tmp_path, precision):
    # nm on the -O2 (and -O3) object: the only global symbols are the three functions; nothing is
    # undefined (no libc: no malloc, no memset/memcpy, no math library); no .data/.bss/common symbols
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("no nm (binutils) on this machine")
    write_c(designs["sample"][1], tmp_path, precision=precision)
    for opt in ("-O2", "-O3"):
        gcc(*FLAGS, opt, "-c", "sysid_controller.c", "-o", "ctrl.o", cwd=tmp_path)
        rows = [ln.split() for ln in subprocess.run([nm, "ctrl.o"], cwd=tmp_path, capture_output=True, text=True,
                                                    check=True).stdout.splitlines()]
        kinds = {r[-1]: r[-2] for r in rows}
        assert {s for s, k in kinds.items() if k.isupper()} == {"sysid_ctrl_init", "sysid_ctrl_step",
                                                                "sysid_ctrl_get_state"}, rows
        assert all(kinds[s] == "T" for s in ("sysid_ctrl_init", "sysid_ctrl_step", "sysid_ctrl_get_state"))
        # only code (T, t) and read-only data (r: the static const matrices, or constants the compiler
        # made of them); no undefined (U), data (D, d), bss (B, b), common (C) or small-data symbols
        assert set(kinds.values()) <= {"T", "t", "r"}, rows


def test_init_zeroes_every_state(designs, compiled):
    comp = compiled("sample", "float32")
    ctl = comp.controller()
    ctl.state[:] = [7.0] * comp.n
    comp.lib.sysid_ctrl_init(ctypes.byref(ctl.state))
    x = (comp.ctype * comp.n)(*([3.0] * comp.n))
    comp.lib.sysid_ctrl_get_state(ctypes.byref(ctl.state), x)
    assert list(x) == [0.0] * comp.n


# ---------------------------------------------------------------------------------------------
# against the Python reference


@pytest.mark.parametrize("name,precision", [("sample", "float32"), ("odometry", "float32"),
                                            ("forward_only", "float32"), ("paper", "float32"),
                                            ("kd_only", "float32"),
                                            ("sample", "float64"), ("paper", "float64")])
def test_every_step_agrees_with_the_python_reference(designs, compiled, name, precision):
    # truth: CascadeController.evaluate (what its step runs) on the same state and inputs; tolerance:
    # the C's first-order rounding bound plus the reference's own (float64)
    cas, doc, (IN, X, _) = designs[name]
    r = per_step(compiled(name, precision), cas, doc, IN, X)
    sat = r["saturated"]
    # the recording holds saturating episodes; the anti-windup holds the integrators in them
    assert sat.sum() >= 10 and len(episodes(sat)) >= 1 and (~sat).sum() > 500, (sat.sum(), len(IN))
    assert r["certain"], "a duty within its bound of the limit: the comparison would not be defined"
    assert worst(r["out_err"], r["out_tol"]) <= 1, worst(r["out_err"], r["out_tol"])
    assert worst(r["state_err"], r["state_tol"]) <= 1, worst(r["state_err"], r["state_tol"])
    held = [doc["state_space"]["states"].index(s) for s in
            ("phidot_integral", "thetadot_integral", "theta_integral", "psi_integral")
            if s in doc["state_space"]["states"]]
    # held integrators are copied: exactly their value before the step
    assert np.array_equal(r["xn"][np.ix_(sat, held)], r["x"][np.ix_(sat, held)])
    # and the tolerance is a float32 (float64) one: far below the duty's scale
    assert r["out_tol"].max() < (1e-3 if precision == "float32" else 1e-11) * cas.options.u_limit


def test_free_running_double_windows_agree_with_the_python_reference(designs, compiled):
    # truth: the reference stepping on from the same state; tolerance: the first-order bound carried
    # by the controller's own dynamics over 60 steps (0.3 s) from a state 10 steps before each
    # saturating episode and a few without
    cas, doc, (IN, X, _) = designs["sample"]
    comp = compiled("sample", "float64")
    sat = (np.abs(X @ np.array(doc["state_space"]["C"]).T + IN @ np.array(doc["state_space"]["D"]).T)
           > cas.options.u_limit).any(axis=1)
    starts = sorted({max(k - 10, 0) for k in episodes(sat)} | {0, 600, 1200})
    assert len(starts) >= 5
    ctl = cas.controller()
    for k0 in starts:
        seq = IN[k0:k0 + 60]
        out, xs = comp.run_from(X[k0], seq)
        x, ys, xr = X[k0], [], []
        for m in seq:
            xr.append(x)
            y, x = ctl.evaluate(x, m, limit=cas.options.u_limit)
            ys.append(y)
        mine = rounding_error_bound(doc, seq, np.array(xr), precision="float64", free_running=True)
        tol = 2 * mine.outputs  # the C's rounding and the reference's, the same statements
        assert mine.decisions_certain(mine, local=False)
        assert worst(np.abs(out - np.array(ys)), tol) <= 1, (k0, worst(np.abs(out - np.array(ys)), tol))
        assert tol.max() < 1e-4  # duty: 2e-6 of the limit after 60 steps


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_unsaturated_step_is_the_exported_state_space(designs, compiled, precision):
    # truth: state_space A, B, C, D of controller.json; the C step from s e_j (a state) and s e_i (an
    # input), s a power of two that keeps the duties inside the limit (scaling by it is exact in
    # floating point), divided by s, is each column; tolerance: the C's one-step bound plus the
    # reference's (state_space was obtained by the same superposition in float64)
    for name in ("sample", "paper"):
        cas, doc, _ = designs[name]
        comp = compiled(name, precision)
        ss = {k: np.array(doc["state_space"][k]) for k in "ABCD"}
        n, m = ss["B"].shape
        gain = max(np.abs(ss["C"]).max(), np.abs(ss["D"]).max())
        s = 2.0 ** np.floor(np.log2(0.5 * cas.options.u_limit / gain))
        X = np.vstack((s * np.eye(n), np.zeros((m, n))))
        IN = np.vstack((np.zeros((n, m)), s * np.eye(m)))
        out, xn = comp.one_steps(X, IN)
        mine = rounding_error_bound(doc, IN, X, precision=precision)
        unit = rounding_error_bound(doc, IN / s, X / s, precision="float64")
        assert not mine.saturated.any()
        tol_y = mine.local_outputs / s + unit.local_outputs
        tol_x = mine.local_states / s + unit.local_states
        assert worst(np.abs(out / s - np.vstack((ss["C"].T, ss["D"].T))), tol_y) <= 1
        assert worst(np.abs(xn / s - np.vstack((ss["A"].T, ss["B"].T))), tol_x) <= 1
        if precision == "float32":  # and it is a float32 agreement: relative to the entries' scale
            assert np.abs(out / s - np.vstack((ss["C"].T, ss["D"].T))).max() < 1e-5 * gain


# ---------------------------------------------------------------------------------------------
# closed loop on the twin


def test_the_c_controller_balances_the_twin_and_tracks_a_wheel_angle_step(designs, compiled):
    # truth: the nonlinear simulator (its robot, which the design never saw); the C float controller
    # through ctypes closes the loop; the same loop with the Python reference for comparison
    cas, _, _ = designs["sample"]
    comp = compiled("sample", "float32")
    step = 0.5

    def run(controller, sensors, seconds):
        return simulate(ExperimentConfig(experiment="balance", seconds=seconds, robot=ROBOT.name, excitation="none",
                                         sensors=sensors), seed=3, controller=controller,
                        reference=lambda t: (step if t >= 1.0 else 0.0, 0.3 if t >= 1.0 else 0.0))

    res = run(comp.controller(), SensorParams.ideal(), 10.0)  # raises RobotFell if it falls
    theta = res.states[:, 0] - res.states[:, 1]  # the encoder angle the controller regulates
    assert np.abs(res.states[:, 1]).max() < 0.05  # upright: tilt below 3 degrees throughout
    assert abs(theta[-1] - step) < 0.02 * step  # the wheel-angle step, settled within 2 %
    assert abs(res.states[-1, 2] - 0.3) < 0.1 * 0.3  # and the yaw step (KF_psi's paper structure)
    duties = np.r_[res.signals["u1"], res.signals["u2"]]
    assert np.abs(duties).max() <= cas.options.u_limit
    ref = run(cas.controller(), SensorParams.ideal(), 10.0)
    assert np.abs(theta - (ref.states[:, 0] - ref.states[:, 1])).max() < 1e-3  # the Python loop's
    # the simulator's sensors (noise, gyro bias drift, quantised encoders): up and about the step
    res = run(comp.controller(), SensorParams(), 10.0)
    theta = res.states[:, 0] - res.states[:, 1]
    assert np.abs(res.states[:, 1]).max() < 0.05
    assert abs(theta[int(6 / TS):].mean() - step) < 0.1 * step


# ---------------------------------------------------------------------------------------------
# the tests can fail


def _without(monkeypatch, what):
    real = cexp._program

    def broken(sp):
        prog = real(sp)
        if what == "anti-windup":
            return tuple(replace(st, held=False) if isinstance(st, cexp._Assign) else st for st in prog)
        return prog

    monkeypatch.setattr(cexp, "_program", broken)
    if what == "limit":
        monkeypatch.setattr(cexp, "_saturation_lines", lambda indent: [f"{indent}hold = 0;"])


@pytest.mark.parametrize("what", ["anti-windup", "limit"])
def test_a_generator_without_the_anti_windup_or_the_limit_fails_the_agreement(designs, tmp_path, monkeypatch, what):
    # the agreement test above, on C generated without conditional integration (or without the
    # limit): it must see the difference, on the saturated steps
    cas, doc, (IN, X, _) = designs["sample"]
    _without(monkeypatch, what)
    r = per_step(Compiled(doc, "float32", tmp_path), cas, doc, IN, X)
    bad = ((r["out_err"] > r["out_tol"]).any(axis=1)) | ((r["state_err"] > r["state_tol"]).any(axis=1))
    assert bad.any() and np.array_equal(np.flatnonzero(bad), np.flatnonzero(bad & r["saturated"]))
    assert worst(r["state_err"] if what == "anti-windup" else r["out_err"],
                 r["state_tol"] if what == "anti-windup" else r["out_tol"]) > 1e3


# ---------------------------------------------------------------------------------------------
# the text, the counts, the errors, the command


def test_header_names_the_document_and_its_options_deterministically(designs):
    cas, doc, _ = designs["sample"]
    h, s = c_source(doc, source_name="out/controller.json")
    assert (h, s) == c_source(document(cas), source_name="out/controller.json")  # deterministic
    assert document_hash(doc) == document_hash(cas.to_dict())  # the document's, not its formatting
    assert document_hash(doc) in h and document_hash(doc) in s and "out/controller.json" in h
    assert "precision float32" in h and '"u_limit": 50.0' in h and "preset derived" in h
    assert "#define SYSID_CTRL_TS 5.0e-03f" in h and "#define SYSID_CTRL_U_LIMIT 5.0e+01f" in h
    assert f"#define SYSID_CTRL_N_STATES {len(doc['state_space']['states'])}" in h
    assert "void sysid_ctrl_step(sysid_ctrl_state *s, const float in[8], float out[2]);" in h
    assert "void sysid_ctrl_init(sysid_ctrl_state *s);" in h
    h64, s64 = c_source(doc, precision="float64")
    assert "const double in[8], double out[2]" in h64 and "float" not in s64.replace("float64", "")
    # one block per loop, its matrices as static const arrays named after the controller.json keys
    nt, nd = len(doc["tilt_realization"]["A"]), len(doc["thetadot_plant"]["A"])  # 6 and 7 states on the samples
    for key, shape in (("thetadot_plant_A", f"[{nd}][{nd}]"), ("K_KF_thetadot", f"[{nd}]"),
                       ("tilt_realization_A", f"[{nt}][{nt}]"), ("K_phidot", f"[{nt}]"), ("yaw_model_B", "[3][2]"),
                       ("K_KF_psi", "[3]")):
        assert f"static const float {key}{shape} = " in s
    assert "malloc" not in s and "#include <" not in s and "static float" not in s


def test_operation_count_follows_the_equations(designs):
    # the sample design's step by hand from CascadeController's equations (nt tilt states, nd theta_dot
    # plant states -- 6 and 7 on the sample logs --, 3 KF_psi states; PID with Kp only; no integral on
    # phi_dot; measured theta_dot integrated): each sum of n products n multiplications and n - 1 additions
    _, doc, _ = designs["sample"]
    nt, nd, ny = len(doc["tilt_realization"]["A"]), len(doc["thetadot_plant"]["A"]), 3
    dot = lambda n: 2 * n - 1  # noqa: E731
    pid = 1 + 1  # e_theta, Kp e_theta
    thd = (dot(nd) + 1) + 2 * nd + (dot(nd) + 2) + 1 + 2 + (nd * dot(nd) + 2 * nd)
    phi = (dot(nt) + 1) + 2 * nt + (dot(nt) + 2) + (nt * dot(nt) + 2 * nt)
    yaw = (dot(ny) + 1) + 2 * ny + 1 + 1 + 3 + (ny * dot(ny) + ny * dot(2) + ny) + 2 + 2
    duties = 2 + 1 + 1
    ops = operation_count(doc)
    assert ops.by_block == {"PID_theta": pid, "LQR_thetadot + KF_thetadot": thd, "LQR_phidot + KF_phidot": phi,
                            "KF_psi + PI_psi": yaw, "duties": duties}
    assert ops.flops == pid + thd + phi + yaw + duties
    assert f"per step: {ops.flops} floating-point operations" in c_source(doc)[0]


def test_bad_documents_are_refused_naming_the_key(designs):
    _, doc, _ = designs["sample"]

    def changed(path, value):
        return changed_document(doc, path, value)

    with pytest.raises(OptionError, match="precision must be one of 'float32', 'float64'; got 'half'"):
        c_source(doc, precision="half")
    cases = [
        (("K_KF_thetadot",), KeyError, "missing key 'K_KF_thetadot'"),
        (("thetadot_plant", "A"), KeyError, "missing key 'thetadot_plant.A'"),
        (("options", "yaw_structure"), "magnetometer", "'options.yaw_structure' is 'magnetometer'; the C export "
                                                       "knows 'paper', 'odometry'"),
        (("options", "integrate"), "both", "'options.integrate' is 'both'"),
        (("anti_windup",), "back-calculation", "'anti_windup' is 'back-calculation'"),
        (("K_thetadot",), [[1.0, 2.0]], f"'K_thetadot' must be 1x{len(doc['thetadot_plant']['A'])}, got shape 1x2"),
        (("tilt_realization", "A"), [[float("nan")] * 6] * 6, "'tilt_realization.A' holds a value that is not finite"),
        (("state_space", "states"), ["x"] * 23, "'state_space.states' is"),
        (("PID_theta", "Kp"), 2.0, "'PID_theta.Kp' differs from the options' value"),
        (("options", "u_limit"), -1, "'options.u_limit' must be a finite positive number"),
        (("K_thetadot",), [["1e3"] * len(doc["thetadot_plant"]["A"])], "'K_thetadot' is not a numeric matrix"),  # numpy reads "1e3"
        # finite, but beyond a float: the C said 'inff' and did not compile (the hostile tester's)
        (("options", "u_limit"), 1e300, "options.u_limit holds 1e.300, beyond float32's range"),
    ]
    for path, value, message in cases:
        with pytest.raises(InputError, match=message.replace("(", r"\(").replace("[", r"\[")):
            c_source(changed(path, value))
    with pytest.raises(InputError, match="controller.json: controller document: 'KF_psi_odometry' does not fit"):
        write_c(changed(("KF_psi_odometry",), {"odometry_gain": [1, 2]}), "/nonexistent/never",
                source_name="controller.json")
    with pytest.raises(InputError, match="expected a JSON object"):
        c_source([1, 2])
    big = changed(("K_thetadot",), (np.asarray(doc["K_thetadot"]) * 0 + 1e39).tolist())
    with pytest.raises(InputError, match="the document describes two controllers"):
        c_source(big)  # its state_space is still the design's
    from sysid.export.c import _parse, _program, _unsaturated_state_space

    sp = _parse(big)
    big["state_space"] = {**big["state_space"], **dict(zip("ABCD", (m.tolist() for m in _unsaturated_state_space(
        sp, _program(sp)))))}  # one controller again, with gains beyond float32
    with pytest.raises(InputError, match="K_thetadot holds 1e\\+39, beyond float32's range .*--double"):
        c_source(big)
    assert "1.0e+39" in c_source(big, precision="float64")[1]  # a double holds it


def _cli(argv):
    parser = argparse.ArgumentParser(prog="sysid")
    add_export_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    out = io.StringIO()
    return args.func(args, out), out.getvalue()


def test_export_c_command(designs, tmp_path):
    # `sysid export-c DIR/controller.json --out OUTDIR [--double]`: both files written and reported,
    # the header naming the file and its hash, compilable; bad input is an InputError naming the file
    _, doc, _ = designs["odometry"]
    src = tmp_path / "res" / "controller.json"
    src.parent.mkdir()
    src.write_text(json.dumps(doc, indent=2))
    out_dir = tmp_path / "c"
    rc, printed = _cli(["export-c", str(src), "--out", str(out_dir)])
    assert rc == 0 and printed == f"wrote {out_dir / 'sysid_controller.h'}\nwrote {out_dir / 'sysid_controller.c'}\n"
    h = (out_dir / "sysid_controller.h").read_text()
    assert str(src) in h and document_hash(doc) in h and "'odometry' structure" in h and "precision float32" in h
    gcc(*FLAGS, "-O2", "-c", "sysid_controller.c", cwd=out_dir)
    rc, _ = _cli(["export-c", str(src), "--out", str(out_dir), "--double"])
    assert rc == 0 and "const double in[8]" in (out_dir / "sysid_controller.h").read_text()
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(InputError, match=r"bad\.json: not valid JSON at line 1, column 2"):
        _cli(["export-c", str(tmp_path / "bad.json"), "--out", str(out_dir)])
    with pytest.raises(InputError, match=r"missing\.json: no such file"):
        _cli(["export-c", str(tmp_path / "missing.json"), "--out", str(out_dir)])
    (tmp_path / "models.json").write_text(json.dumps({"models": {}}))
    with pytest.raises(InputError, match=r"models\.json: controller document: missing key 'T0'"):
        _cli(["export-c", str(tmp_path / "models.json"), "--out", str(out_dir)])
    with pytest.raises(InputError, match="--out .*: is a file"):
        _cli(["export-c", str(src), "--out", str(src)])
    with pytest.raises(InputError, match="export-c needs --out DIR"):  # required (exit 2 in the CLI)
        _cli(["export-c", str(src)])
