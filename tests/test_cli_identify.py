"""identify / validate end to end on simulated logs: models.json contract, skipped models, exit codes."""

import json

import numpy as np
import pytest

from sysid.cli import identify_main, main
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, simulate


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    bal = simulate(ExperimentConfig(experiment="balance", seconds=40, link=SAMPLE_FAULTS), seed=11).write(d / "bal.csv")
    yaw = simulate(ExperimentConfig(experiment="yaw", seconds=20, amplitude=20, band=(0, 0.1), link=SAMPLE_FAULTS),
                   seed=12).write(d / "yaw.csv")
    return d, bal, yaw


def test_identify_writes_models_json(logs, tmp_path, capsys):
    d, bal, yaw = logs
    out = tmp_path / "out"
    assert identify_main([str(bal), str(yaw), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ARMAX(7,7,7,3)" in text and "BJ(3,3,3,7,1)" in text and "K/(Tp+1)" in text
    doc = json.loads((out / "models.json").read_text())
    assert doc["Ts"] == 0.005
    tilt, wheel = doc["models"]["tilt"], doc["models"]["wheel"]
    for m, structure, inp, outp in ((tilt, "armax", "u", "phi_dot"), (wheel, "bj", "phi_dot", "theta_dot")):
        assert m["structure"] == structure and m["input"] == inp and m["output"] == outp
        for key in ("nk", "A", "B", "C", "D", "F", "noise_variance", "parameters", "fit_percent"):
            assert key in m
        p = m["parameters"]
        assert len(p["names"]) == len(p["values"]) == len(p["covariance"])
    assert tilt["nk"] == 3 and len(tilt["A"]) == 8 and len(tilt["B"]) == 10
    yawm = doc["models"]["yaw"]
    assert set(yawm) == {"theta1_u1", "theta2_u2", "psi_theta1", "psi_theta2"}
    for m in yawm.values():
        for key in ("K", "T", "K_std", "T_std", "delay", "fit_percent"):
            assert key in m
        assert m["T"] > 0
    # the kinematics of the simulated robot: psi_dot ~ (R/W)(theta2_dot - theta1_dot), R/W = 0.2857
    assert yawm["psi_theta1"]["K"] < -0.15 and yawm["psi_theta2"]["K"] > 0.15
    assert (out / "ingest.json").exists()


def test_identify_skips_what_the_logs_do_not_support(logs, tmp_path, capsys):
    d, bal, yaw = logs
    assert identify_main([str(yaw), "--out", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    assert "skipped tilt: no balance logs" in text and "skipped wheel: no balance logs" in text
    doc = json.loads((tmp_path / "o" / "models.json").read_text())
    assert "tilt" not in doc["models"] and {s["model"] for s in doc["skipped"]} == {"tilt", "wheel", "motor"}


def test_validate_saved_models_on_new_logs(logs, tmp_path, capsys):
    d, bal, yaw = logs
    identify_main([str(bal), "--out", str(tmp_path / "o")])
    new = simulate(ExperimentConfig(experiment="balance", seconds=20), seed=99).write(tmp_path / "new.csv")
    capsys.readouterr()
    assert main(["validate", str(tmp_path / "o" / "models.json"), str(new), "--out", str(tmp_path / "v")]) == 0
    text = capsys.readouterr().out
    assert "tilt" in text and "wheel" in text
    rows = json.loads((tmp_path / "v" / "validation.json").read_text())["rows"]
    tilt = next(r for r in rows if r["model"] == "tilt")
    assert tilt["fit_1step"] > 80 and tilt["fit_simulation"] is None  # unstable tilt model: no simulation


def test_log_without_excitation_exits_2(tmp_path, capsys):
    res = simulate(ExperimentConfig(experiment="balance", seconds=10, excitation="none",
                                    sensors=__import__("sysid.sim", fromlist=["SensorParams"]).SensorParams(
                                        gyro_noise_std=0, gyro_bias_b=0, gyro_bias_init_std=0, tilt_noise_std=0)),
                   seed=1)
    p = res.write(tmp_path / "flat.csv")
    out = tmp_path / "out"
    assert identify_main([str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "tilt model from" in err and "flat.csv" in err and "constant" in err
    assert not out.exists()


def test_bad_orders_exit_2(logs, tmp_path, capsys):
    d, bal, yaw = logs
    assert identify_main([str(bal), "--armax", "7", "-1", "7", "3", "--out", str(tmp_path / "o")]) == 2
    assert "nb must be >= 2" in capsys.readouterr().err  # the tilt model's known zero takes one coefficient
    assert identify_main([str(bal), "--armax", "7", "0", "7", "3", "--no-tilt-zero", "--out", str(tmp_path / "o")]) == 2
    assert "nb must be >= 1" in capsys.readouterr().err


def test_models_json_round_trip_through_load_models(logs, tmp_path):
    import sysid

    d, bal, yaw = logs
    identify_main([str(bal), str(yaw), "--out", str(tmp_path / "o")])
    models = sysid.load_models(tmp_path / "o" / "models.json")
    assert set(models) == {"tilt", "wheel", "motor", "theta1_u1", "theta2_u2", "psi"}
    assert models["psi"].nu == 2 and np.all(np.isfinite(models["tilt"].A))


def test_identify_designs_the_derived_cascade_and_design_runs_alone(logs, tmp_path, capsys):
    d, bal, yaw = logs
    out = tmp_path / "o"
    assert identify_main([str(bal), str(yaw), "--out", str(out), "--no-uncertainty", "--u-limit", "40"]) == 0
    text = capsys.readouterr().out
    assert "controller design (preset derived" in text and "NOT STABLE" not in text
    doc = json.loads((out / "controller.json").read_text())
    assert doc["preset"] == "derived" and doc["options"]["u_limit"] == 40.0
    assert doc["nominal_forward_loop_max_pole_modulus"] < 1
    assert json.loads((out / "models.json").read_text())["signal_levels"]["phi_dot"] > 0
    # `sysid design` alone, from models.json, with the paper's preset: its integral state on phi_dot
    # cannot be designed on a tilt model with the zero at z = 1 held fixed (identify's default) ...
    capsys.readouterr()
    assert main(["design", str(out / "models.json"), "--preset", "paper", "--out", str(tmp_path / "p")]) == 1
    assert "zero at z = 1" in capsys.readouterr().out and not (tmp_path / "p").exists()
    # ... but on a freely fitted one
    assert identify_main([str(bal), "--out", str(tmp_path / "f"), "--no-uncertainty", "--no-design",
                          "--no-tilt-zero"]) == 0
    assert main(["design", str(tmp_path / "f" / "models.json"), "--preset", "paper", "--out", str(tmp_path / "p")]) == 0
    paper = json.loads((tmp_path / "p" / "controller.json").read_text())
    assert paper["preset"] == "paper" and paper["options"]["q_phidot_integral"] == 4000.0
    # and with the default preset: the same controller as identify wrote
    assert main(["design", str(out / "models.json"), "--u-limit", "40", "--out", str(tmp_path / "d")]) == 0
    again = json.loads((tmp_path / "d" / "controller.json").read_text())
    np.testing.assert_allclose(again["state_space"]["A"], doc["state_space"]["A"], rtol=1e-12, atol=0)
    # the MATLAB copies hold the same numbers: ss(c.state_space.A, ..., c.state_space.dt), idpoly(m.models.tilt.A, ...)
    from scipy.io import loadmat

    c = loadmat(out / "controller.mat", squeeze_me=True, struct_as_record=False)
    np.testing.assert_array_equal(c["state_space"].D, np.array(doc["state_space"]["D"]))
    assert list(c["state_space"].inputs) == doc["state_space"]["inputs"] and c["preset"] == "derived"
    m = loadmat(out / "models.mat", squeeze_me=True, struct_as_record=False)
    tilt = json.loads((out / "models.json").read_text())["models"]["tilt"]
    np.testing.assert_array_equal(m["models"].tilt.B, np.array(tilt["B"]))


def test_no_design_flag_and_design_without_balance_models(logs, tmp_path, capsys):
    d, bal, yaw = logs
    assert identify_main([str(bal), "--out", str(tmp_path / "a"), "--no-uncertainty", "--no-design"]) == 0
    assert not (tmp_path / "a" / "controller.json").exists()
    assert identify_main([str(yaw), "--out", str(tmp_path / "y"), "--no-uncertainty"]) == 0
    assert "design: skipped" in capsys.readouterr().out
    assert main(["design", str(tmp_path / "y" / "models.json"), "--out", str(tmp_path / "z")]) == 2
    err = capsys.readouterr().err
    assert "no tilt model" in err and "Traceback" not in err
    assert not (tmp_path / "z").exists()
