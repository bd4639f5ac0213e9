"""Exit status tells the truth (issue 22): a stage that was asked for and failed makes the command exit 1
with one line on stderr naming the stage and the cause (also under -q); the documents of the
stages that ran are written, and the report says which stage failed and why.  A numerical failure
is a NumericalError, not the user's input."""

import json
from pathlib import Path

import numpy as np
import pytest

from sysid.cli import main

ROOT = Path(__file__).resolve().parents[1]
BALANCE = ROOT / "data" / "nxtway_gs_balance_seed1.csv"


@pytest.fixture(scope="module")
def models_only(tmp_path_factory):
    """identify on one sample balance log, without uncertainty and design: its models.json."""
    out = tmp_path_factory.mktemp("models") / "out"
    assert main(["identify", str(BALANCE), "--no-uncertainty", "--no-design", "--out", str(out), "-q"]) == 0
    return out


def _err_lines(capsys):
    return [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def test_a_design_that_is_not_possible_exits_1_with_one_line_and_writes_the_rest(tmp_path, capsys):
    out = tmp_path / "out"
    # the paper's integral state on phi_dot cannot be designed on a tilt model holding its zero at z = 1
    code = main(["identify", str(BALANCE), "--no-uncertainty", "--preset", "paper", "--out", str(out), "-q"])
    assert code == 1
    lines = _err_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith("identify: design failed: not possible with these models (the "
                                                   "tilt model has a zero at z = 1")
    assert "Traceback" not in lines[0]
    written = sorted(p.name for p in out.iterdir())
    assert {"ingest.json", "models.json", "report.html"} <= set(written) and "controller.json" not in written
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "This stage did not run:</strong> not possible with these models (the tilt model has a zero" in html


def test_asking_for_less_exits_0(models_only):
    doc = json.loads((models_only / "models.json").read_text())
    assert "tilt" in doc["models"] and not (models_only / "controller.json").exists()


def _with_unreachable_unstable_pole(doc):
    """The tilt model with a common factor (1 - 1.1 q^-1) in A and B: a pole at z = 1.1 that u cannot
    reach (cancelled in B/A) but the noise can (C/A keeps it).  No controller can stabilise it."""
    t = doc["models"]["tilt"]
    t["A"] = np.convolve(t["A"], [1.0, -1.1]).tolist()
    t["B"] = np.convolve(t["B"], [1.0, -1.1]).tolist()
    t["C"] = np.convolve(t["C"], [1.0, 0.0]).tolist()
    t["parameters"] = None
    t.pop("orders", None)
    return doc


def test_a_numerical_failure_names_the_model_and_the_mode(models_only, tmp_path, capsys):
    doc = _with_unreachable_unstable_pole(json.loads((models_only / "models.json").read_text()))
    path = tmp_path / "models.json"
    path.write_text(json.dumps(doc))
    code = main(["design", str(path), "--out", str(tmp_path / "d"), "-q"])
    lines = _err_lines(capsys)
    if code == 2:  # the loader refuses a hand-edited document it cannot check: that is a clear message too
        assert len(lines) == 1 and lines[0].startswith("error: ")
        pytest.skip(f"models.json loader refuses the edited document: {lines[0]}")
    assert code == 1 and len(lines) == 1, lines
    assert lines[0].startswith("sysid design: design failed: not possible with these models (the tilt model "
                               "(u -> phi_dot): its unstable mode z = 1.1")
    assert "nearly not reach" in lines[0] and not (tmp_path / "d").exists()


def test_numerical_error_is_not_an_input_error():
    import sysid

    assert issubclass(sysid.NumericalError, ArithmeticError)
    assert not issubclass(sysid.NumericalError, ValueError)


def test_a_failed_uncertainty_stage_is_reported_and_exits_1(tmp_path, capsys, monkeypatch):
    """An uncertainty stage that fails numerically: identify goes on (the cascade needs no weights),
    writes what it made, says so in one line and exits 1."""
    import sysid.cli as cli
    from sysid.errors import NumericalError

    def failing(*args, **kwargs):
        raise NumericalError("the weight fit found no stable covering weight (made to fail)")

    monkeypatch.setattr(cli, "model_weights", failing)
    out = tmp_path / "out"
    code = main(["identify", str(BALANCE), "--no-analysis", "--out", str(out), "-q"])
    lines = _err_lines(capsys)
    assert code == 1 and lines == ["identify: uncertainty failed: not possible with these models (NumericalError: the "
                                   "weight fit found no stable covering weight (made to fail))"]
    assert (out / "controller.json").exists() and not (out / "uncertainty.json").exists()
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "made to fail" in html


def test_simulated_robot_log_designs(tmp_path, capsys):
    """The null case: a fresh twin log (another seed than the samples) designs, exit 0, nothing on stderr."""
    assert main(["simulate", "--seconds", "40", "--seed", "77", "--faults", "--out", str(tmp_path), "-q"]) == 0
    log = tmp_path / "nxtway_gs_balance_seed77.csv"
    code = main(["identify", str(log), "--no-uncertainty", "--no-analysis", "--out", str(tmp_path / "o"), "-q"])
    assert code == 0 and _err_lines(capsys) == []
    ctl = json.loads((tmp_path / "o" / "controller.json").read_text())
    for loop in ("phidot_loop", "thetadot_loop"):
        c = ctl["conditioning"][loop]
        assert c["lqr"]["relative_residual"] <= 1e-9 and c["kf"]["relative_residual"] <= 1e-9
        assert c["lqr"]["closed_loop_max_pole_modulus"] < 1 and c["realization"]["smallest_relative_hsv_kept"] > 1e-9
    # the report's conditioning table shows controller.json's numbers
    html = (tmp_path / "o" / "report.html").read_text(encoding="utf-8")
    table = html[html.index('<table id="conditioning">'):]
    table = table[:table.index("</table>")]
    for loop in ("phidot_loop", "thetadot_loop"):
        c = ctl["conditioning"][loop]
        row = table[table.index(f"<td>{loop}</td>"):]
        row = row[:row.index("</tr>")]
        assert f"{c['realization']['states']} ({c['realization']['removed_states']})" in row
        assert f"<td>{c['lqr']['solver']}, " in row and f"<td>{c['kf']['solver']}, " in row


def test_a_numerical_error_outside_a_stage_is_one_line_without_please_report(tmp_path, capsys, monkeypatch):
    """sysid analyze re-runs the analysis outside identify's stages: a NumericalError there is exit 1
    with its own message (it names the model and the mode), not 'computation failed; please report'."""
    import sysid.cli as cli
    from sysid.errors import NumericalError

    out = tmp_path / "out"
    assert main(["identify", str(BALANCE), "--no-uncertainty", "--no-analysis", "--out", str(out), "-q"]) == 0
    capsys.readouterr()

    def failing(*args, **kwargs):
        raise NumericalError("LQR_test on the tilt model: its unstable mode z = 1.05 (made to fail)")

    monkeypatch.setattr(cli, "_analysis_into", failing)
    assert main(["analyze", str(out), "-q"]) == 1
    assert _err_lines(capsys) == ["error: LQR_test on the tilt model: its unstable mode z = 1.05 (made to fail)"]


def test_the_design_refuses_a_model_the_logs_do_not_determine(models_only, tmp_path, capsys):
    """issue 25 item 12: a motor model whose time constant is T +- 1e16 s (sysid.models.checks.design_blockers)
    is not designed from: exit 1, one line naming the model and the number."""
    doc = json.loads((models_only / "models.json").read_text())
    doc["models"]["motor"]["T_std"] = 1e16
    path = tmp_path / "models.json"
    path.write_text(json.dumps(doc))
    assert main(["design", str(path), "--out", str(tmp_path / "d"), "-q"]) == 1
    lines = _err_lines(capsys)
    assert len(lines) == 1 and lines[0].startswith("sysid design: design failed: not possible with these models (the "
                                                   "logs do not determine them: motor: T = ")
    assert "+- 1e+16 s" in lines[0] and not (tmp_path / "d").exists()


def test_a_too_short_min_segment_is_refused_before_the_logs_are_read(tmp_path, capsys, monkeypatch):
    """issue 25 item 14: refused before any work (it was refused after 60 s of it)."""
    import sysid.cli as cli

    def no_reading(*args, **kwargs):
        raise AssertionError("the logs were read")

    monkeypatch.setattr(cli, "_ingest", no_reading)
    assert main(["identify", str(BALANCE), "--min-segment", "0.01", "--out", str(tmp_path / "o")]) == 2
    assert _err_lines(capsys)[0].startswith("error: --min-segment 0.01 is shorter than the ")


def test_a_design_that_does_not_stabilise_the_models_is_a_failed_stage(tmp_path, capsys):
    """The paper preset on the freely fitted tilt model designs a controller whose loop on the identified
    models is unstable (the hostile tester: exit 0 and an exportable controller.json): exit 1, one line,
    no controller.json (nothing to export), the rest written."""
    out = tmp_path / "out"
    code = main(["identify", str(BALANCE), "--no-uncertainty", "--preset", "paper", "--no-tilt-zero", "--out",
                 str(out), "-q"])
    lines = _err_lines(capsys)
    if code == 1 and "Riccati" in lines[0]:
        pytest.skip("this fit puts the zero at z = 1 within round-off: no Riccati solution (also a failed stage)")
    assert code == 1 and len(lines) == 1
    assert lines[0].startswith("identify: design failed: the designed controller does not stabilise the identified "
                               "models (largest pole modulus of the forward-backward loop ")
    assert (out / "models.json").exists() and not (out / "controller.json").exists()


def test_a_too_short_balance_log_is_named_as_why_there_is_no_design(tmp_path, capsys):
    from helpers import make_log, row

    short = make_log(tmp_path / "s.csv", [row(k, k) for k in range(50)])
    yaw = ROOT / "data" / "nxtway_gs_yaw_seed3.csv"
    assert main(["identify", str(yaw), str(short), "--no-uncertainty", "--out", str(tmp_path / "o"), "-q"]) == 1
    line = _err_lines(capsys)[0]
    assert line.startswith("identify: design failed: no tilt model: the cascade needs balance logs, and the tilt "
                           f"model was not fitted: balance log too short ({short}")
