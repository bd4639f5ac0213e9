"""identify / validate / design end to end on simulated logs: models.json contract, skipped models, exit codes.

The full runs (ingest, identification, uncertainty, design) are shared by the module's tests:
``full_run`` on a balance and a yaw log, ``yaw_run`` on the yaw log alone.
"""

import contextlib
import io
import json
from html.parser import HTMLParser

import numpy as np
import pytest
from scipy.io import loadmat

import sysid
from sysid.cli import identify_main, main
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, SensorParams, simulate


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("logs")
    bal = simulate(ExperimentConfig(experiment="balance", seconds=40, link=SAMPLE_FAULTS), seed=11)
    yaw = simulate(ExperimentConfig(experiment="yaw", seconds=20, amplitude=20, band=(0, 0.1), link=SAMPLE_FAULTS),
                   seed=12)
    return {"balance": (bal.write(d / "bal.csv"), bal.truth), "yaw": (yaw.write(d / "yaw.csv"), yaw.truth)}


def _run(argv, out):
    """identify ``argv --out out``: (exit code, stdout)."""
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        code = identify_main([*map(str, argv), "--out", str(out)])
    return code, text.getvalue()


@pytest.fixture(scope="module")
def full_run(logs, tmp_path_factory):
    """identify on both logs with every stage (--u-limit 40: what design alone must reproduce)."""
    out = tmp_path_factory.mktemp("full") / "out"
    code, text = _run([logs["balance"][0], logs["yaw"][0], "--u-limit", "40"], out)
    assert code == 0, text
    return out, text


@pytest.fixture(scope="module")
def yaw_run(logs, tmp_path_factory):
    out = tmp_path_factory.mktemp("yaw") / "out"
    code, text = _run([logs["yaw"][0]], out)
    assert code == 1, text  # written; the design asked for is not possible without a tilt model
    return out, text


def test_identify_writes_models_json(full_run, logs):
    out, text = full_run
    assert "ARMAX(7,7,7,3)" in text and "BJ(3,3,3,7,1)" in text and "K/(Tp+1)" in text
    doc = json.loads((out / "models.json").read_text())
    assert doc["Ts"] == 0.005 and doc["skipped"] == []
    tilt, wheel = doc["models"]["tilt"], doc["models"]["wheel"]
    for m, structure, inp, outp in ((tilt, "armax", "u", "phi_dot"), (wheel, "bj", "phi_dot", "theta_dot")):
        assert m["structure"] == structure and m["input"] == inp and m["output"] == outp
        for key in ("nk", "A", "B", "C", "D", "F", "noise_variance", "parameters", "fit_percent"):
            assert key in m
        p = m["parameters"]
        assert len(p["names"]) == len(p["values"]) == len(p["covariance"])
        assert m["files"] == [str(logs["balance"][0])]
    assert tilt["nk"] == 3 and len(tilt["A"]) == 8 and len(tilt["B"]) == 10
    yawm = doc["models"]["yaw"]
    assert set(yawm) == {"theta1_u1", "theta2_u2", "psi_theta1", "psi_theta2"}
    for m in yawm.values():
        for key in ("K", "T", "K_std", "T_std", "delay", "fit_percent"):
            assert key in m
        assert m["T"] > 0 and m["files"] == [str(logs["yaw"][0])]
    # the kinematics of the simulated robot: psi_dot ~ (R/W)(theta2_dot - theta1_dot), R/W = 0.2857
    assert yawm["psi_theta1"]["K"] < -0.15 and yawm["psi_theta2"]["K"] > 0.15
    assert yawm["psi_theta1"]["covariance_joint"] == yawm["psi_theta2"]["covariance_joint"]
    assert np.shape(yawm["psi_theta1"]["covariance_joint"]) == (4, 4)  # K and T of both inputs
    # ingest.json counts what the simulated link did to each log
    files = json.loads((out / "ingest.json").read_text())["files"]
    for f, kind in zip(files, ("balance", "yaw")):
        path, truth = logs[kind]
        assert f["path"] == str(path) and f["experiment"] == kind
        assert (f["kept"], f["missing_samples"], f["duplicates"], f["reordered"]) == (
            truth.kept, truth.missing_samples, truth.duplicates, truth.reordered)
    # uncertainty.json is keyed like models.json
    weights = json.loads((out / "uncertainty.json").read_text())["models"]
    assert set(weights) == {"tilt", "wheel", "motor", "yaw"} and set(weights["yaw"]) == set(yawm)


def test_identify_skips_what_the_logs_do_not_support(yaw_run):
    out, text = yaw_run
    assert "skipped tilt: no balance logs" in text and "skipped wheel: no balance logs" in text
    doc = json.loads((out / "models.json").read_text())
    assert set(doc["models"]) == {"yaw"} and doc["signal_levels"] is None
    assert doc["skipped"] == [{"model": m, "reason": "no balance logs"} for m in ("tilt", "wheel", "motor")]


def test_validate_saved_models_on_new_logs(full_run, tmp_path, capsys):
    out, _ = full_run
    new = simulate(ExperimentConfig(experiment="balance", seconds=20), seed=99).write(tmp_path / "new.csv")
    assert main(["validate", str(out / "models.json"), str(new), "--out", str(tmp_path / "v")]) == 0
    text = capsys.readouterr().out
    assert "theta1_u1  skipped: no yaw logs" in text
    doc = json.loads((tmp_path / "v" / "validation.json").read_text())
    assert doc["models"] == str(out / "models.json")
    rows = {r["model"]: r for r in doc["rows"]}
    assert list(rows) == ["tilt", "wheel", "motor", "theta1_u1", "theta2_u2", "psi"]
    assert rows["psi"] == {"model": "psi", "skipped": "no yaw logs"}
    tilt = rows["tilt"]
    assert tilt["fit_1step"] > 80 and tilt["fit_simulation"] is None  # unstable tilt model: no simulation
    assert rows["wheel"]["N"] == tilt["N"] == sysid.read_logs([new]).select(inputs="u", outputs="phi_dot").N


def test_log_without_excitation_exits_2(tmp_path, capsys):
    quiet = SensorParams(gyro_noise_std=0, gyro_bias_b=0, gyro_bias_init_std=0, tilt_noise_std=0)
    p = simulate(ExperimentConfig(experiment="balance", seconds=10, excitation="none", sensors=quiet),
                 seed=1).write(tmp_path / "flat.csv")
    out = tmp_path / "out"
    assert identify_main([str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "tilt model from" in err and "flat.csv" in err and "constant" in err
    assert not out.exists()


def test_bad_orders_exit_2(logs, tmp_path, capsys):
    bal = str(logs["balance"][0])
    with pytest.raises(SystemExit) as exit_:  # a negative order is a usage error, before any work
        identify_main([bal, "--armax", "7", "-1", "7", "3", "--out", str(tmp_path / "o")])
    assert exit_.value.code == 2 and "expected a whole number from 0 to 30, got '-1'" in capsys.readouterr().err
    assert identify_main([bal, "--armax", "7", "1", "7", "3", "--out", str(tmp_path / "o")]) == 2
    assert "nb must be >= 2" in capsys.readouterr().err  # the tilt model's known zero takes one coefficient
    assert identify_main([bal, "--armax", "7", "0", "7", "3", "--no-tilt-zero", "--out", str(tmp_path / "o")]) == 2
    assert "nb must be >= 1" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_models_json_round_trip_through_load_models(full_run):
    out, _ = full_run
    models = sysid.load_models(out / "models.json")
    assert set(models) == {"tilt", "wheel", "motor", "theta1_u1", "theta2_u2", "psi"}
    doc = json.loads((out / "models.json").read_text())["models"]
    np.testing.assert_array_equal(models["tilt"].A, doc["tilt"]["A"])
    np.testing.assert_array_equal(models["wheel"].F, doc["wheel"]["F"])
    psi = models["psi"]
    assert psi.nu == 2 and psi.input_names == ("theta1_dot", "theta2_dot") and psi.output_name == "psi_dot"
    assert psi.K == (doc["yaw"]["psi_theta1"]["K"], doc["yaw"]["psi_theta2"]["K"])
    np.testing.assert_array_equal(psi.cov, doc["yaw"]["psi_theta1"]["covariance_joint"])
    assert models["motor"].K == (doc["motor"]["K"],) and models["motor"].delay == (doc["motor"]["delay"],)
    assert sysid.load_signal_levels(out / "models.json") == json.loads((out / "models.json").read_text())[
        "signal_levels"]


def test_identify_designs_the_derived_cascade_and_design_runs_alone(full_run, logs, tmp_path, capsys):
    out, text = full_run
    assert "controller design (preset derived" in text and "NOT STABLE" not in text
    doc = json.loads((out / "controller.json").read_text())
    assert doc["preset"] == "derived" and doc["options"]["u_limit"] == 40.0
    assert doc["nominal_forward_loop_max_pole_modulus"] < 1
    assert json.loads((out / "models.json").read_text())["signal_levels"]["phi_dot"] > 0
    # `sysid design` alone, from models.json, with the paper's preset: its integral state on phi_dot
    # cannot be designed on a tilt model with the zero at z = 1 held fixed (identify's default) ...
    assert main(["design", str(out / "models.json"), "--preset", "paper", "--out", str(tmp_path / "p")]) == 1
    assert "zero at z = 1" in capsys.readouterr().out and not (tmp_path / "p").exists()
    # ... but on a freely fitted one
    free = tmp_path / "f"
    assert identify_main([str(logs["balance"][0]), "--out", str(free), "--no-uncertainty", "--no-design",
                          "--no-tilt-zero"]) == 0
    assert sorted(p.name for p in free.iterdir()) == [".sysid-results", "figures", "ingest.json", "models.json", "models.mat",
                                                       "report.html"]
    # it is designed (its summary printed), but its loop on the identified models is not stable (README,
    # "Why the paper's structure fails"): a failed design, exit 1, no controller.json to export
    capsys.readouterr()
    assert main(["design", str(free / "models.json"), "--preset", "paper", "--out", str(tmp_path / "p")]) == 1
    io = capsys.readouterr()
    assert "controller design (preset paper" in io.out and "(NOT STABLE)" in io.out
    assert "sysid design: design failed: the designed controller does not stabilise the identified models" in io.err
    assert not (tmp_path / "p").exists()
    # and with the default preset: the same controller as identify wrote
    capsys.readouterr()
    assert main(["design", str(out / "models.json"), "--u-limit", "40", "--out", str(tmp_path / "d")]) == 0
    design_text = [line for line in capsys.readouterr().out.splitlines() if line and not line.startswith("wrote ")]
    assert design_text[0].startswith("controller design") and "\n".join(design_text) in text  # identify's text
    again = json.loads((tmp_path / "d" / "controller.json").read_text())
    np.testing.assert_allclose(again["state_space"]["A"], doc["state_space"]["A"], rtol=1e-12, atol=0)
    # the MATLAB copies hold the same numbers: ss(c.state_space.A, ..., c.state_space.dt), idpoly(m.models.tilt.A, ...)
    c = loadmat(out / "controller.mat", squeeze_me=True, struct_as_record=False)
    np.testing.assert_array_equal(c["state_space"].D, np.array(doc["state_space"]["D"]))
    assert list(c["state_space"].inputs) == doc["state_space"]["inputs"] and c["preset"] == "derived"
    m = loadmat(out / "models.mat", squeeze_me=True, struct_as_record=False)
    tilt = json.loads((out / "models.json").read_text())["models"]["tilt"]
    np.testing.assert_array_equal(m["models"].tilt.B, np.array(tilt["B"]))


def test_synthesis_options_reach_the_design(full_run, tmp_path, capsys):
    """sysid design --synthesis hinf with the design-uncertainty and tracking options: controller.json
    records what was asked (against the options given), and the options without --synthesis are a
    usage error."""
    pytest.importorskip("slycot")
    out, _ = full_run
    assert main(["design", str(out / "models.json"), "--synthesis", "hinf", "--delay-allowance", "1",
                 "--gain-allowance", "0.2", "--tracking", "true", "--out", str(tmp_path / "s"), "-q"]) == 0
    s = json.loads((tmp_path / "s" / "controller.json").read_text())["synthesis"]
    asked = s["derivation"]["design_uncertainty"]["asked"]
    assert (asked["delay_samples"], asked["gain_spread"]) == (1.0, 0.2) and s["rule"]["tracking"] == "true"
    assert main(["design", str(out / "models.json"), "--tracking", "true", "--out", str(tmp_path / "x")]) == 2
    assert "--tracking tunes the --synthesis design: it goes with --synthesis" in capsys.readouterr().err and not (tmp_path / "x").exists()


def test_design_without_balance_models(yaw_run, tmp_path, capsys):
    out, text = yaw_run
    assert "design: skipped (no tilt model" in text and not (out / "controller.json").exists()
    assert main(["design", str(out / "models.json"), "--out", str(tmp_path / "z")]) == 2
    err = capsys.readouterr().err
    assert "no tilt model" in err and "Traceback" not in err
    assert not (tmp_path / "z").exists()


def test_identify_writes_the_analysis_and_analyze_reproduces_it(full_run, tmp_path, capsys):
    """analysis.json holds the robust-stability numbers the robust module computes on the written
    controller, models and weights (invariants: lower <= upper, the margin is 1/peak, every band
    lies where the curve is >= 1), the margins of every loop and the time responses' metrics; and
    `sysid analyze` on the folder gives the same numbers from the files alone."""
    out, text = full_run
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["mu_lower_peak"] <= doc["mu_peak"] * (1 + 1e-9)
    assert doc["robust_margin"] == pytest.approx(1 / doc["mu_peak"])
    w, mu = np.array(doc["robust"]["frequencies"]), np.array(doc["robust"]["mu_upper"])
    for lo, hi in doc["mu_band"]:
        inside = (w > lo) & (w < hi)
        assert np.all(mu[inside] >= 1 - 1e-9)
    assert set(doc["stability_margins"]) >= {"tilt", "theta", "psi"}
    assert doc["time_responses"]["responses"] and doc["family"] is None
    assert "robust stability" in text and (out / "figures" / "time_theta_profile.png").exists()
    for name in ("singular_values", "sensitivity", "margins", "mu"):
        assert (out / "figures" / f"analysis_{name}.png").stat().st_size > 1000
    again = tmp_path / "again"
    assert main(["analyze", str(out), "--out", str(again)]) == 0
    redo = json.loads((again / "analysis.json").read_text())
    assert redo["mu_peak"] == pytest.approx(doc["mu_peak"], rel=1e-9)
    np.testing.assert_allclose(np.array(redo["mu_band"]).ravel(), np.array(doc["mu_band"]).ravel(), rtol=1e-9)
    assert main(["analyze", str(tmp_path)]) == 2 and "expected a result folder" in capsys.readouterr().err


def test_analyze_with_a_twin_robot_adds_its_physical_family(full_run, tmp_path):
    """--robot: the time responses on the twin and the family of perturbed copies (fractions in
    [0, 1], not rising with the spread) are in analysis.json."""
    out, _ = full_run
    assert main(["analyze", str(out), "--robot", "nxtway_gs", "--out", str(tmp_path / "a")]) == 0
    fam = json.loads((tmp_path / "a" / "analysis.json").read_text())["family"]
    fractions = [s["fraction_stable"] for s in fam["spreads"]]
    assert all(0 <= f <= 1 for f in fractions) and fractions == sorted(fractions, reverse=True)


def test_analyze_into_the_result_folder_renews_its_report(full_run, tmp_path):
    """analyze DIR rewrites DIR/analysis.json; the report described the old one (the hostile tester
    found it stale). Now it is rebuilt from the folder: the twin robot's family is in it."""
    import shutil

    res = tmp_path / "res"
    shutil.copytree(full_run[0], res)
    assert 'id="family"' not in (res / "report.html").read_text(encoding="utf-8")
    assert main(["analyze", str(res), "--robot", "nxtway_gs", "-q"]) == 0
    page = (res / "report.html").read_text(encoding="utf-8")
    assert json.loads((res / "analysis.json").read_text())["family"]["robot"] == "nxtway_gs"
    assert 'id="family"' in page and "perturbed copies of the twin robot nxtway_gs" in page


class _Page(HTMLParser):
    """The report's section ids, images and every src/href."""

    def __init__(self):
        super().__init__()
        self.ids, self.refs, self.images, self.scripts = set(), [], 0, 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(a["id"])
        self.refs += [v for k, v in attrs if k in ("src", "href") and v is not None]
        self.images += tag == "img"
        self.scripts += tag == "script"


def test_every_output_exists_parses_and_matches_the_simulated_truth(full_run, logs):
    """The end-to-end contract of identify on fresh twin logs: every file written parses, the page
    holds every section and references nothing outside itself, and the results match the twin
    (the truth): the tilt model's response lies within its own 99 % bounds of the linearised
    twin where the logs excite it, the yaw-rate gains are the kinematics' R/W within the
    first-order fit's known bias (8-10 % low on the twin, 15 % allowed), and the exported
    controller closed on the twin is stable and tracks theta without static error."""
    from sysid.analysis.loop import ss_response
    from sysid.sim import get_robot
    from sysid.sim.linear import planar_measurement_model

    out, _ = full_run
    names = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    for doc in ("ingest.json", "models.json", "uncertainty.json", "controller.json", "analysis.json"):
        assert doc in names and isinstance(json.loads((out / doc).read_text()), dict)
    for mat in ("models.mat", "controller.mat"):
        assert loadmat(out / mat)
    pngs = sorted(n for n in names if n.endswith(".png"))
    assert len(pngs) >= 30 and {f"figures/model_tilt_{k}.png" for k in ("residuals", "bode", "pzmap")} <= set(pngs)
    for n in pngs:
        head = (out / n).read_bytes()[:24]
        assert head[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(head[16:20], "big") > 100, n
    page = _Page()
    page.feed((out / "report.html").read_text(encoding="utf-8"))
    assert {"verdict", "stages", "ingest", "models", "uncertainty", "controller", "analysis", "robust",
            "time"} <= page.ids
    assert page.scripts == 0 and page.images == len(pngs)  # every figure on the page
    assert all(r.startswith(("data:image/png;base64,", "#")) for r in page.refs), \
        [r[:40] for r in page.refs if not r.startswith(("data:", "#"))]
    # the tilt model against the twin, in the model's own confidence bounds
    models = sysid.load_models(out / "models.json")
    twin = planar_measurement_model(ExperimentConfig().robot, T0=0.005)
    w = np.geomspace(0.5, 10, 60)
    fr = models["tilt"].freqresp(w, confidence=0.99)
    truth = np.abs(ss_response(twin.A, twin.B, twin.C, twin.D, w, twin.dt)[:, list(twin.output_labels).index(
        "phi_dot"), 0])
    lo, hi = fr.magnitude_bounds
    assert np.mean((truth >= lo) & (truth <= hi)) >= 0.95, np.round(truth / fr.magnitude, 3)
    # the yaw kinematics
    robot = get_robot(ExperimentConfig().robot)
    yaw = json.loads((out / "models.json").read_text())["models"]["yaw"]
    for key, sign in (("psi_theta1", -1), ("psi_theta2", 1)):
        assert yaw[key]["K"] == pytest.approx(sign * robot.R / robot.W, rel=0.15), key
    # the exported controller on the twin
    cas = sysid.design_cascade(models, levels=sysid.load_signal_levels(out / "models.json"), u_limit=40)
    exported = json.loads((out / "controller.json").read_text())["state_space"]
    np.testing.assert_array_equal(cas.to_dict()["state_space"]["A"], exported["A"])  # the one written
    loop = cas.close_on(twin)
    assert loop.spectral_radius < 1
    theta, _ = loop.step(6000, amplitude=0.5)
    assert theta[-1] == pytest.approx(0.5, rel=0.01)
