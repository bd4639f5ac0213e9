"""models.json is checked when it is loaded: types, shapes, finiteness, ranges, one Ts (issue 25)."""

import json

import numpy as np
import pytest
from helpers import changed_document, make_log, row

from sysid.cli import main
from sysid.io.models_json import MAX_DELAY_SAMPLES, read_models_document
from sysid.models import PolynomialModel, ProcessModel


def models_doc(Ts=0.005):
    """A small models.json document (tilt ARMAX, motor, the yaw models), made without identify."""
    tilt = PolynomialModel(A=[1.0, -1.5, 0.56], B=[0.0, 0.02, -0.02], C=[1.0, 0.3], Ts=Ts, noise_variance=1e-4,
                           structure="armax", parameter_names=("a1", "a2", "b1", "b2", "c1"),
                           cov=np.eye(5) * 1e-6, input_name="u", output_name="phi_dot").to_dict()
    motor = ProcessModel(K=0.16, T=0.05, delay=0.01, Ts=Ts, noise_variance=0.8, cov=np.diag([1e-6, 1e-6]),
                         input_names=("u",), output_name="theta_dot").entry(0, fit_percent=60.0)
    yaw = {"theta1_u1": ProcessModel(K=0.1, T=0.04, delay=0.0, Ts=Ts, input_names=("u1",),
                                     output_name="theta1_dot").entry(0),
           "theta2_u2": ProcessModel(K=0.1, T=0.04, delay=0.0, Ts=Ts, input_names=("u2",),
                                     output_name="theta2_dot").entry(0)}
    psi = ProcessModel(K=(0.5, -0.5), T=(0.02, 0.02), delay=(0.0, 0.0), Ts=Ts, noise_variance=0.1,
                       input_names=("theta1_dot", "theta2_dot"), output_name="psi_dot")
    yaw["psi_theta1"], yaw["psi_theta2"] = psi.entry(0), psi.entry(1)
    return {"Ts": Ts, "models": {"tilt": tilt, "motor": motor, "yaw": yaw}, "skipped": [],
            "signal_levels": {"u": 5.0, "phi_dot": 0.2, "theta_dot": 1.0}, "options": {}}


def write(tmp_path, doc, name="models.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def test_a_written_document_loads(tmp_path):
    models, levels, Ts = read_models_document(write(tmp_path, models_doc()))
    assert sorted(models) == ["motor", "psi", "theta1_u1", "theta2_u2", "tilt"] and Ts == 0.005
    assert models["psi"].K == (0.5, -0.5) and levels["u"] == 5.0


BAD = [
    (("models", "motor", "K"), "0.19", "'models.motor.K' must be a finite number, got the string '0.19'"),
    (("models", "motor", "K"), True, "'models.motor.K' must be a finite number, got true"),
    (("models", "motor", "T"), 0.0, "'models.motor.T' must be a finite number > 0, got 0.0"),
    (("models", "motor", "noise_variance"), -1.0, "'models.motor.noise_variance' must be a finite number >= 0"),
    (("models", "tilt", "noise_variance"), -1e-4, "'models.tilt.noise_variance' must be a finite number >= 0"),
    (("models", "motor", "delay"), 1e6, f"'models.motor.delay' is 1e+06 s, more than {MAX_DELAY_SAMPLES} samples"),
    (("models", "tilt", "A", 1), float("nan"), "'models.tilt.A[1]' must be a finite number, got nan"),
    (("models", "tilt", "B", 2), "x", "'models.tilt.B[2]' must be a finite number, got the string 'x'"),
    (("models", "tilt", "A", 0), 2.0, "'models.tilt.A[0]' must be 1 (the polynomial is monic)"),
    (("models", "tilt", "nk"), 100000, "'models.tilt.nk' is 100000 but B starts with 1 zero(s)"),
    (("models", "tilt", "nk"), -3, "'models.tilt.nk' must be a whole number >= 0, got -3"),
    (("models", "tilt", "nk"), 3.5, "'models.tilt.nk' must be a whole number >= 0, got 3.5"),
    (("models", "tilt", "orders", "na"), 7, "'models.tilt.orders.na' is 7 but the polynomials give 2"),
    (("models", "tilt", "parameters", "values", 0), 5.0, "'models.tilt.parameters.values[0]' is 5.0 but a1"),
    (("models", "tilt", "parameters", "covariance", 0, 0), -1.0, "has a negative variance"),
    (("models", "tilt", "input"), "u1", "'models.tilt.input' is 'u1'; the tilt model is u -> phi_dot"),
    (("models", "tilt", "B"), [0.0, 0.0], "'models.tilt.B' is all zero"),
    (("models", "tlit"), {}, "'models.tlit' is not a model of the workbench"),
    (("models", "yaw", "psi_theta2"), KeyError, "the joint psi_theta1,2 fit, but models.yaw.psi_theta2 is missing"),
    (("models", "yaw", "psi_theta2", "noise_variance"), 0.2, "(one joint fit has one noise variance)"),
    (("Ts",), "0.005", "'Ts' must be a finite number >= 1e-06 and <= 10, got the string '0.005'"),
    (("Ts",), KeyError, "'Ts' is missing"),
    (("signal_levels", "u"), -5.0, "'signal_levels.u' must be a finite number > 0, got -5.0"),
    (("models", "motor", "dealy"), 0.5, "'models.motor.dealy' is not a key of a models.json entry (did you mean "
                                        "'delay'?)"),
    (("models", "motor", "delay"), KeyError, "'models.motor' lacks the key 'delay'"),
    (("models", "tilt", "noise_varaince"), 1.0, "(did you mean 'noise_variance'?)"),
    (("TS",), 0.01, "'TS' is not a key of a models.json document (did you mean 'Ts'?)"),
]


@pytest.mark.parametrize("path, value, says", BAD, ids=[".".join(map(str, b[0])) + f"={b[1]!r}" for b in BAD])
def test_a_bad_value_is_refused_naming_its_json_path(tmp_path, path, value, says):
    p = write(tmp_path, changed_document(models_doc(), path, value))
    with pytest.raises(ValueError) as exc:
        read_models_document(p)
    assert str(exc.value).startswith(f"{p}: ") and says in str(exc.value), str(exc.value)


def test_models_of_different_sampling_periods_are_refused_by_name(tmp_path, capsys):
    doc = changed_document(models_doc(), ("models", "tilt", "Ts"), 0.01)
    p = write(tmp_path, doc)
    for command in (["design", str(p)], ["validate", str(p), str(make_log(tmp_path / "l.csv", [
            row(k, k) for k in range(400)]))]):
        assert main(command + ["--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert err == (f"error: {p}: the models do not share the document's Ts = 0.005 s (tilt Ts = 0.01 s): models "
                       "of different sampling periods cannot be validated or designed together\n")
        assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text, says", [
    ("[" * 100000 + "]" * 100000, "nested deeper than 64 levels"),
    ('{"Ts": 0.005, "Ts": 0.01, "models": {}}', "the key 'Ts' is given twice in one object"),
    ('{"Ts": 0.005,\n "models": {,}}', "not valid JSON at line 2, column 13"),
])
def test_unreadable_json_is_bad_input_not_a_crash(tmp_path, capsys, text, says):
    p = tmp_path / "models.json"
    p.write_text(text)
    assert main(["design", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {p}: ") and says in err and err.count("\n") == 1, err


def test_validate_reads_the_logs_at_the_models_ts(tmp_path, capsys):
    p = write(tmp_path, models_doc(Ts=0.01))
    log = make_log(tmp_path / "l.csv", [row(k, k) for k in range(800)])  # 4 s at 5 ms
    out = tmp_path / "o"
    assert main(["validate", str(p), str(log), "--out", str(out), "-q"]) == 0
    doc = json.loads((out / "validation.json").read_text())
    n = {r["model"]: r["N"] for r in doc["rows"] if "N" in r}
    assert n == {"tilt": 400, "motor": 400}, n  # read at 10 ms: 400 samples, not 800
    assert main(["validate", str(p), str(log), "--Ts", "0.005"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --Ts 0.005 differs from the sampling interval of the models") and "0.01" in err
    assert main(["validate", str(p), str(log), "--Ts", "0.01", "-q"]) == 0
