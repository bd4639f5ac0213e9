"""sysid fleet MANIFEST --out DIR: every robot identified and designed as identify does it, one robot
a task (--jobs 2, and on a Dask LocalCluster: the same bytes), one table across the fleet
(fleet.json, fleet.html) from each robot's own documents, a failing robot a row with its error
(exit 1), and a manifest that is wrong in any way one line naming the robot and the key, exit 2,
nothing written.

The robots' logs are short simulated ones and the fits have small orders (the fleet's plumbing is
under test, not the estimators): nxt-1 (a balance log with faults), mini-1 (a Mini Segway,
its own u-limit, no analysis), broken (a log without excitation, named with HTML in it) and
yaw-only (no balance log: no design).
"""

import json
from pathlib import Path

import pytest
from scipy.io import loadmat

import sysid.cli as cli
from sysid import config
from sysid.cli import _robot_parser, build_parser, identify_main, main
from sysid.sim import SAMPLE_FAULTS, ExperimentConfig, SensorParams, simulate

SMALL = {"armax": [4, 4, 4, 3], "bj": [2, 2, 2, 3, 1]}
MANIFEST = """\
[defaults]
armax = [4, 4, 4, 3]
bj = [2, 2, 2, 3, 1]

[[robot]]
name = "nxt-1"
logs = ["nxt-1/*.csv"]

[[robot]]
name = "mini-1"
logs = ["mini-1/balance.csv"]
u-limit = 12
no-analysis = true

[[robot]]
name = "broken"
logs = ["broken/*.csv"]

[[robot]]
name = "yaw-only"
logs = ["yaw-only/yaw.csv"]
"""


@pytest.fixture(scope="module")
def fleet_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fleet")
    for name in ("nxt-1", "mini-1", "broken", "yaw-only"):
        (d / name).mkdir()
    yaw = dict(experiment="yaw", seconds=11, amplitude=20, band=(0, 0.1))
    simulate(ExperimentConfig(experiment="balance", seconds=12, link=SAMPLE_FAULTS), seed=31).write(d / "nxt-1/bal.csv")
    simulate(ExperimentConfig(experiment="balance", seconds=12, robot="mini_segway"), seed=33).write(
        d / "mini-1/balance.csv")
    flat = SensorParams(gyro_noise_std=0, gyro_bias_b=0, gyro_bias_init_std=0, tilt_noise_std=0)
    simulate(ExperimentConfig(experiment="balance", seconds=4, excitation="none", sensors=flat), seed=1).write(
        d / "broken/fl<b>at.csv")
    simulate(ExperimentConfig(**yaw, link=SAMPLE_FAULTS), seed=34).write(d / "yaw-only/yaw.csv")
    (d / "fleet.toml").write_text(MANIFEST)
    return d


def _files(folder):
    """Every file's bytes below ``folder`` (.mat by content: savemat stamps the time)."""
    out = {}
    for p in sorted(Path(folder).rglob("*")):
        if p.is_file():
            rel = p.relative_to(folder).as_posix()
            out[rel] = repr({k: v for k, v in loadmat(p).items() if not k.startswith("__")}) if p.suffix == ".mat" \
                else p.read_bytes()
    return out


@pytest.fixture(scope="module")
def local_run(fleet_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "fleet"
    code = main(["fleet", str(fleet_dir / "fleet.toml"), "--out", str(out), "--jobs", "2", "-q"])
    return code, out


def test_the_fleet_table(local_run, fleet_dir):
    code, out = local_run
    assert code == 1  # a robot failed, another got no controller
    doc = json.loads((out / "fleet.json").read_text())
    rows = {r["name"]: r for r in doc["robots"]}
    assert list(rows) == ["nxt-1", "mini-1", "broken", "yaw-only"]  # the manifest's order
    assert [r["status"] for r in doc["robots"]] == ["ok", "ok", "failed", "no design"]
    assert doc["counts"] == {"ok": 2, "no design": 1, "failed": 1}
    assert sorted(p.name for p in out.iterdir()) == [".sysid-results", "fleet.html", "fleet.json", "mini-1", "nxt-1",
                                                      "yaw-only"]
    # each row is its robot's own documents
    for name in ("nxt-1", "mini-1", "yaw-only"):
        r, folder = rows[name], out / name
        models = json.loads((folder / "models.json").read_text())["models"]
        assert r["folder"] == name and r["error"] is None
        assert r["fit_percent"]["tilt"] == models.get("tilt", {}).get("fit_percent")
        assert r["fit_percent"]["psi"] == models.get("yaw", {}).get("psi_theta1", {}).get("fit_percent")
        assert r["logs"] == [str(p) for p in sorted((fleet_dir / name).glob("*.csv"))]
    ctrl = json.loads((out / "nxt-1" / "controller.json").read_text())
    analysis = json.loads((out / "nxt-1" / "analysis.json").read_text())
    assert rows["nxt-1"]["nominal_max_pole_modulus"] == ctrl["nominal_forward_loop_max_pole_modulus"]
    assert rows["nxt-1"]["nominal_stable"] is (ctrl["nominal_forward_loop_max_pole_modulus"] < 1)
    assert rows["nxt-1"]["robust_margin"] == analysis["robust_margin"] and rows["nxt-1"]["robust_margin"] > 0
    steps = {t["name"]: t["settling_time"] for t in analysis["time_responses"]["responses"]
             if t["plant"] == "identified models"}
    assert rows["nxt-1"]["settling_time_s"] == {"theta": steps["theta_profile"], "psi": steps.get("yaw_step")}
    # the robot's own options override the defaults
    assert json.loads((out / "mini-1" / "controller.json").read_text())["options"]["u_limit"] == 12
    assert not (out / "mini-1" / "analysis.json").exists() and rows["mini-1"]["robust_margin"] is None
    assert json.loads((out / "mini-1" / "models.json").read_text())["options"]["armax"] == SMALL["armax"]
    # the failed robot: its error, no folder; the one without a design: why
    assert rows["broken"]["folder"] is None and "constant" in rows["broken"]["error"]
    assert rows["broken"]["error"].startswith("bad input: tilt model from ") and "fl<b>at.csv" in rows["broken"]["error"]
    assert rows["yaw-only"]["notes"] == ["design: skipped (no tilt model: the cascade needs balance logs)"]


def test_the_fleet_page_is_one_escaped_table(local_run):
    _, out = local_run
    html = (out / "fleet.html").read_text()
    assert html.count("<table>") == 1 and html.count('<tr class="') == 4
    assert "fl&lt;b&gt;at.csv" in html and "fl<b>at" not in html  # autoescaped
    assert '<tr class="failed">' in html and '<tr class="no-design">' in html
    for name in ("nxt-1", "mini-1", "yaw-only"):  # a robot's report, when its folder has one
        assert (f'<a href="{name}/report.html">{name}</a>' in html) == (out / name / "report.html").is_file()
    assert 'href="broken' not in html


def test_a_robots_folder_is_what_identify_writes(local_run, fleet_dir, tmp_path):
    _, out = local_run
    alone = tmp_path / "alone"
    assert identify_main([str(fleet_dir / "yaw-only" / "yaw.csv"), "--armax", "4", "4", "4", "3", "--bj", "2", "2",
                          "2", "3", "1", "--out", str(alone), "-q"]) == 1  # written; no design without a tilt model
    mine = _files(alone)
    mine.pop(".sysid-results")
    assert _files(out / "yaw-only") == mine


def test_the_fleet_on_a_dask_cluster_is_the_same(local_run, fleet_dir, dask_cluster, tmp_path, capsys):
    _, out = local_run
    there = tmp_path / "fleet"
    code = main(["fleet", str(fleet_dir / "fleet.toml"), "--out", str(there), "--scheduler",
                 dask_cluster.scheduler_address])
    printed = capsys.readouterr().out
    assert code == 1 and _files(there) == _files(out)
    assert "broken    failed" in printed and f"wrote {there / 'nxt-1'}" in printed


def _fake_job(args, out, *, notes):
    """identify's job stand-in: a controller for logs named ok*, a design note for no*, else a failure."""
    name = Path(args.logs[0]).name
    if name.startswith("ok"):
        responses = [{"name": "theta_profile", "plant": "identified models", "settling_time": 4.5},
                     {"name": "yaw_step", "plant": "twin nxtway_gs", "settling_time": 9.0},  # not the twin's
                     {"name": "yaw_step", "plant": "identified models", "settling_time": 6.25}]
        return {"models.json": {"models": {"tilt": {"fit_percent": 99.0}, "yaw": {"psi_theta1": {"fit_percent": 60}}}},
                "controller.json": {"nominal_forward_loop_max_pole_modulus": 1.5},
                "analysis.json": {"robust_margin": 0.5, "mu_peak": 2.0, "time_responses": {"responses": responses}}}
    if name.startswith("no"):
        if not args.no_design:
            notes.append("design: not possible with these models (why)")
        return {"models.json": {"models": {}}}
    raise ZeroDivisionError("division by zero")


def test_statuses_and_the_exit_code(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "_robot_job", _fake_job)
    for name in ("ok1", "ok2", "no1", "bad1"):
        (tmp_path / f"{name}.csv").write_text("x")
    manifest = tmp_path / "m.toml"
    manifest.write_text('[[robot]]\nname = "a"\nlogs = ["ok1.csv"]\n[[robot]]\nname = "b"\nlogs = ["ok2.csv"]\n'
                        '[[robot]]\nname = "n"\nlogs = ["no1.csv"]\nno-design = true\n')
    assert main(["fleet", str(manifest), "--out", str(tmp_path / "o1"), "-q"]) == 0  # every robot as asked
    assert json.loads((tmp_path / "o1" / "fleet.json").read_text())["counts"] == {"ok": 3, "no design": 0,
                                                                                  "failed": 0}
    manifest.write_text(manifest.read_text() + '[[robot]]\nname = "c"\nlogs = ["no1.csv"]\n')
    assert main(["fleet", str(manifest), "--out", str(tmp_path / "o2"), "-q"]) == 1  # one without a controller
    manifest.write_text(manifest.read_text() + '[[robot]]\nname = "d"\nlogs = ["bad1.csv"]\n')
    assert main(["fleet", str(manifest), "--out", str(tmp_path / "o3")]) == 1
    rows = json.loads((tmp_path / "o3" / "fleet.json").read_text())["robots"]
    assert [r["status"] for r in rows] == ["ok", "ok", "ok", "no design", "failed"]
    assert {k: rows[0][k] for k in ("nominal_stable", "nominal_max_pole_modulus", "robust_margin", "mu_peak",
                                    "settling_time_s")} == {
        "nominal_stable": False, "nominal_max_pole_modulus": 1.5, "robust_margin": 0.5, "mu_peak": 2.0,
        "settling_time_s": {"theta": 4.5, "psi": 6.25}}
    assert rows[0]["fit_percent"] == {"tilt": 99.0, "wheel": None, "motor": None, "theta1_u1": None,
                                      "theta2_u2": None, "psi": 60}
    assert rows[4]["error"] == "computation failed: ZeroDivisionError: division by zero"
    assert rows[3]["notes"] == ["design: not possible with these models (why)"]
    printed = capsys.readouterr().out
    assert "  d: computation failed: ZeroDivisionError" in printed and "  c: design: not possible" in printed
    # a second run replaces the fleet folder as a whole (it is a result folder)
    assert main(["fleet", str(manifest), "--out", str(tmp_path / "o1"), "-q"]) == 1
    assert json.loads((tmp_path / "o1" / "fleet.json").read_text())["counts"]["failed"] == 1


def _interrupted_job(args, out, *, notes):
    raise KeyboardInterrupt


def test_ctrl_c_in_a_robot_stops_the_fleet(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cli, "_robot_job", _interrupted_job)
    (tmp_path / "ok.csv").write_text("x")
    manifest = tmp_path / "m.toml"
    manifest.write_text('[[robot]]\nname = "a"\nlogs = ["ok.csv"]\n')
    assert main(["fleet", str(manifest), "--out", str(tmp_path / "o")]) == 130
    assert capsys.readouterr().err == "interrupted: nothing written\n" and not (tmp_path / "o").exists()


ROBOT = '[[robot]]\nname = "r1"\nlogs = ["nxt-1/*.csv"]\n'


@pytest.mark.parametrize("manifest, says", [
    ("", "no [[robot]] table: nothing to do"),
    ("robots = 1", "unknown key 'robots' at the top level (did you mean 'robot'?)"),
    ('robot = "x"', "'robot' must be [[robot]] tables"),
    ("[defaults]\nu_limt = 3\n" + ROBOT, "[defaults]: unknown key 'u_limt' (did you mean 'u-limit'?)"),
    ('[defaults]\nlogs = ["x.csv"]\n' + ROBOT, "[defaults]: key 'logs' is not allowed here"),
    ('[defaults]\njobs = 2\n' + ROBOT, "[defaults]: key 'jobs' is not allowed here"),
    ('[[robot]]\nlogs = ["nxt-1/*.csv"]\n', "the 1st [[robot]]: missing key 'name'"),
    ('[[robot]]\nname = "r1"\n', "robot 'r1' (the 1st [[robot]]): missing key 'logs'"),
    ('[[robot]]\nname = "a/b"\nlogs = ["nxt-1/*.csv"]\n', "name 'a/b' is not a folder name"),
    ('[[robot]]\nname = ".."\nlogs = ["nxt-1/*.csv"]\n', "name '..' is not a folder name"),
    ('[[robot]]\nname = "../up"\nlogs = ["nxt-1/*.csv"]\n', "name '../up' is not a folder name"),
    ('[[robot]]\nname = ".hidden"\nlogs = ["nxt-1/*.csv"]\n', "name '.hidden' is not a folder name"),
    ('[[robot]]\nname = "FLEET.json"\nlogs = ["nxt-1/*.csv"]\n', "name 'FLEET.json' is not a folder name"),
    ('[[robot]]\nname = 7\nlogs = ["nxt-1/*.csv"]\n', "name 7 is not a folder name"),
    (ROBOT + '[[robot]]\nname = "R1"\nlogs = ["mini-1/*.csv"]\n',
     "robot 'R1' (the 2nd [[robot]]): the name is given twice (also by robot 'r1'"),
    ('[[robot]]\nname = "r1"\nlogs = ["nowhere/*.csv"]\n', "robot 'r1' (the 1st [[robot]]): key 'logs': "
                                                            "'nowhere/*.csv' matches no file"),
    ('[[robot]]\nname = "r1"\nlogs = ["nxt-1/gone.csv"]\n', "key 'logs': "),
    ('[[robot]]\nname = "r1"\nlogs = []\n', "robot 'r1' (the 1st [[robot]]): key 'logs' names no file"),
    (ROBOT + 'armax = [1, 2]\n', "robot 'r1' (the 1st [[robot]]): key 'armax': expected an array of 4 values"),
    (ROBOT + 'out = "x"\n', "robot 'r1' (the 1st [[robot]]): key 'out' is not allowed here"),
    (ROBOT + 'schema = "missing.toml"\n', "key 'schema': "),
    (ROBOT + 'preset = "fancy"\n', "key 'preset': expected one of 'derived', 'paper', got 'fancy'"),
])
def test_a_wrong_manifest_is_one_line_and_nothing_is_done(fleet_dir, manifest, says, capsys, monkeypatch):
    def no_work(*args, **kwargs):
        raise AssertionError("a robot ran before the manifest was checked")

    monkeypatch.setattr(cli, "_robot_job", no_work)
    path = fleet_dir / "wrong.toml"
    path.write_text(manifest)
    out = fleet_dir / "wrong-out"
    assert main(["fleet", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: ") and says in err and err.count("\n") == 1, err
    assert not out.exists()


def test_the_manifest_has_identifys_keys(tmp_path):
    """A manifest's tables are checked by identify's own parser (its keys, types and choices)."""
    assert set(config.config_keys(_robot_parser())) == set(config.config_keys(build_parser().commands["identify"]))
    assert "manifest" not in config.config_keys(build_parser().commands["fleet"])  # what fleet works on
    with pytest.raises(config.InputError, match="key 'out' is not allowed here"):
        config.table_values(_robot_parser(), {"out": "x"}, source=tmp_path / "m.toml", exclude=("out",))
