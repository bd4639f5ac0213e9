"""--config FILE: a TOML file of a command's options, checked by the command's own parser (the same
types and choices as the command line), paths and log globs relative to the file's folder, the
command line overriding it; bad files are one line naming the file and the key, exit 2, nothing
written."""

import json
from pathlib import Path

import pytest

from helpers import make_log, row
from sysid import config
from sysid.cli import build_parser, identify_main, main


@pytest.fixture()
def lab(tmp_path):
    """A lab folder: two canonical logs under logs/ and a config file beside them."""
    (tmp_path / "lab" / "logs").mkdir(parents=True)
    for name in ("a", "b"):
        make_log(tmp_path / "lab" / "logs" / f"{name}.csv", [row(k, k, bump=0.1 if name == "b" else 0.0)
                                                             for k in range(600)])
    return tmp_path / "lab"


def _write(folder, text, name="sysid.toml"):
    p = Path(folder) / name
    p.write_text(text)
    return p


def _error(argv, capsys, *, entry=main):
    code = entry([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_logs_globs_and_paths_are_relative_to_the_file(lab, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = _write(lab, 'logs = ["logs/*.csv"]\nout = "results"\nmin_segment = 0.5\nfill-gaps = "linear"\n')
    assert main(["inspect", "--config", str(cfg.relative_to(tmp_path))]) == 0
    files = json.loads((lab / "results" / "ingest.json").read_text())["files"]
    assert [f["path"] for f in files] == ["lab/logs/a.csv", "lab/logs/b.csv"]
    # the command line overrides the file: another --out, and logs that replace the file's
    assert main(["inspect", "--config", str(cfg), "--out", "here", str(lab / "logs" / "b.csv")]) == 0
    assert [f["path"] for f in json.loads((tmp_path / "here" / "ingest.json").read_text())["files"]] == [
        str(lab / "logs" / "b.csv")]
    capsys.readouterr()


def test_every_kind_of_option_from_a_file_equals_the_command_line(lab, tmp_path):
    """Flags (store_true and store_false), lists of numbers, numbers, choices, delays: the namespace
    of a file is the namespace of the same options on the command line."""
    text = ('logs = ["logs/a.csv"]\narmax = [5, 5, 5, 2]\nno-tilt-zero = true\nno-design = true\n'
            'u-limit = 12\nweight-order = 1\nyaw-delay = "estimate"\nmotor-delay = 0.01\nTs = 0.01\n'
            'jobs = 2\nprogress = "lines"\nquiet = true\nout = "res"\n')
    cfg = _write(lab, text)
    sub = build_parser().commands["identify"]
    sub.set_defaults(**config.config_values(sub, cfg))
    from_file = sub.parse_args([])
    cli = build_parser().commands["identify"].parse_args(
        [str(lab / "logs" / "a.csv"), "--armax", "5", "5", "5", "2", "--no-tilt-zero", "--no-design", "--u-limit",
         "12", "--weight-order", "1", "--yaw-delay", "estimate", "--motor-delay", "0.01", "--Ts", "0.01",
         "--jobs", "2", "--progress", "lines", "--quiet", "--out", str(lab / "res")])
    assert vars(from_file) == vars(cli)
    assert from_file.tilt_zero_at_one is False and from_file.armax == [5, 5, 5, 2]


def test_the_valid_keys_are_the_parsers_options():
    """Derived from the parser, never a hand-kept list: every long option of every sub-command is a
    key (but --config, --help, --version), and so are the logs of those that read logs."""
    parser = build_parser()
    for name, sub in parser.commands.items():
        keys = config.config_keys(sub)
        options = {s[2:] for a in sub._actions for s in a.option_strings if s.startswith("--")}
        assert set(keys) == (options - {"help", "config"}) | ({"logs"} & set(keys)), name
        assert ("logs" in keys) == (name in ("identify", "inspect", "validate")), name
    assert "no-tilt-zero" in config.config_keys(parser.commands["identify"])
    assert "models" not in config.config_keys(parser.commands["design"])  # what the command works on


@pytest.mark.parametrize("key, values", [
    ("Ts", ["0.005", "abc", "inf", "-1", "1e-7", "20"]),
    ("max-iter", ["7", "7.5", "x"]),
    ("fill-gaps", ["linear", "lin", "none"]),
    ("weight-order", ["1", "4", "2.0"]),
    ("yaw-delay", ["estimate", "0.01", "-1", "soon"]),
    ("jobs", ["1", "0", "300", "2", "auto", "Auto"]),
    ("robot", ["nxtway_gs", "segway"]),
    ("scheduler-timeout", ["5", "0", "nan"]),
])
def test_a_file_and_the_command_line_accept_the_same_values(key, values, tmp_path):
    """The same value is valid in both or in neither (argparse's own type and choices)."""
    sub = build_parser().commands["identify"]
    action = config.config_keys(sub)[key]
    for text in values:
        try:
            on_cli = getattr(build_parser().commands["identify"].parse_args(["x.csv", f"--{key}", text]),
                             action.dest)
        except SystemExit:
            on_cli = "refused"
        value = text if action.type in (None, config.path) or text in ("estimate",) or not _numeric(text) \
            else json.loads(text) if text not in ("inf", "nan") else float(text)
        try:
            in_file = config.table_values(sub, {key: value}, source=tmp_path / "c.toml")[action.dest]
        except config.InputError:
            in_file = "refused"
        assert in_file == on_cli, (key, text, in_file, on_cli)


def _numeric(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


@pytest.mark.parametrize("text, says", [
    ("min_segmnt = 2", "unknown key 'min_segmnt' (did you mean 'min-segment'?)"),
    ("ts = 0.005", "unknown key 'ts' (did you mean 'Ts'?)"),
    ("bogus = 1", "unknown key 'bogus'; valid keys: allow-mixed, allowance-form, armax, bj, confidence,"),
    ("[identify]\nTs = 0.005", "unknown key 'identify'"),
    ("config = 'other.toml'", "key 'config' is not an option a file can set"),
    ("Ts = 'abc'", "key 'Ts': expected a number, got 'abc'"),
    ("Ts = true", "key 'Ts': expected a number, got 'true'"),
    ("Ts = [0.005]", "key 'Ts': expected one value (as --Ts TS), got an array"),
    ("max-iter = 7.5", "key 'max-iter': expected a whole number, got '7.5'"),
    ("armax = [7, 7, 7]", "key 'armax': expected an array of 4 values (NA NB NC NK), got 3"),
    ("armax = 7", "key 'armax': expected an array of 4 values (NA NB NC NK), got 7"),
    ("armax = [7, 7, 'x', 3]", "key 'armax' (item 3): expected a whole number, got 'x'"),
    ("fill-gaps = 'lin'", "key 'fill-gaps': expected one of 'none', 'linear', got 'lin'"),
    ("weight-order = 4", "key 'weight-order': expected one of 1, 2, 3, got 4"),
    ("no-uncertainty = 1", "key 'no-uncertainty': expected true or false, got 1"),
    ("no-uncertainty = 'yes'", "key 'no-uncertainty': expected true or false, got 'yes'"),
    ("schema = 3", "key 'schema': expected a path (a string), got 3"),
    ("out = {dir = 'x'}", "key 'out': expected a path (a string), got a table"),
    ("jobs = 0", "key 'jobs': expected a number of processes from 1 to 256"),
    ("logs = ['nothing/*.csv']", "key 'logs': 'nothing/*.csv' matches no file"),
    ("logs = [1]", "key 'logs' (item 1): expected a path (a string), got 1"),
    ("Ts = 0.005\nTs = 0.01", "not valid TOML"),
    ("Ts = ", "not valid TOML: Invalid value (at line 1, column 6)"),
    ("min-segment = 1\nmin_segment = 2", "keys 'min-segment' and 'min_segment' are the same option"),
    ("when = 1979-05-27", "unknown key 'when'"),
    ("u-limit = 1979-05-27", "key 'u-limit': expected one value (as --u-limit U), got a date"),
])
def test_bad_files_name_the_file_and_the_key(lab, text, says, capsys):
    cfg = _write(lab, text + "\n")
    out = lab / "o"
    err = _error(["--config", cfg, lab / "logs" / "a.csv", "--out", out], capsys, entry=identify_main)
    assert err.startswith(f"error: {cfg}: ") and says in err, err
    assert not out.exists()


def test_the_file_itself(lab, tmp_path, capsys):
    for path, says in ((tmp_path / "none.toml", "no such file"), (lab, "is a folder")):
        err = _error(["inspect", "--config", path, lab / "logs" / "a.csv"], capsys)
        assert err.startswith(f"error: {path}: {says}")
    latin = tmp_path / "latin.toml"
    latin.write_bytes("out = 'r\xe9sultats'\n".encode("latin-1"))
    assert "not UTF-8" in _error(["inspect", "--config", latin, lab / "logs" / "a.csv"], capsys)
    # logs in neither place: a usage error
    cfg = _write(lab, "Ts = 0.005\n")
    with pytest.raises(SystemExit) as exit_:
        identify_main(["--config", str(cfg)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and "LOGS" in err and "--config" in err


def test_keys_of_another_command_are_unknown_here(lab, capsys):
    cfg = _write(lab, "armax = [7, 7, 7, 3]\n")  # identify's, not inspect's
    err = _error(["inspect", "--config", cfg, lab / "logs" / "a.csv"], capsys)
    assert "unknown key 'armax'" in err
    cfg = _write(lab, "seconds = 2\nexperiment = 'yaw'\nout = 'sim'\nfaults = true\n")
    assert main(["simulate", "--config", str(cfg)]) == 0  # simulate's keys, paths relative to the file
    assert [p.name for p in (lab / "sim").iterdir()] == ["nxtway_gs_yaw_seed1.csv"]
    capsys.readouterr()



def test_a_byte_order_mark_is_not_toml_but_is_accepted(lab, tmp_path, capsys):
    """A Windows editor's UTF-8 byte-order mark made the first line 'Invalid statement'."""
    cfg = lab / "bom.toml"
    cfg.write_bytes("\ufeff".encode("utf-8") + b'logs = ["logs/a.csv"]\nout = "bom-out"\n')
    assert main(["inspect", "--config", str(cfg)]) == 0
    assert (lab / "bom-out" / "ingest.json").is_file()
    capsys.readouterr()


def test_design_options_that_cannot_work_are_usage_errors_before_any_work(lab, tmp_path, capsys):
    log = lab / "logs" / "a.csv"
    for extra, says in ((["--synthesis", "hinf", "--no-uncertainty"], "needs the uncertainty weights"),
                        (["--synthesis", "mu", "--no-design"], "cannot go with --no-design"),
                        (["--yaw-structure", "odometry"], "--wheel-radius and --track-width"),
                        (["--wheel-radius", "0.04"], "go with --yaw-structure odometry"),
                        (["--tracking", "true", "--delay-allowance", "1"], "go with --synthesis hinf|mu")):
        err = _error(["identify", log, "--out", tmp_path / "x", *extra], capsys)
        assert says in err and not (tmp_path / "x").exists(), err


def test_a_log_name_with_glob_characters_that_exists_is_taken_as_it_is(tmp_path, capsys):
    folder = tmp_path / "lab[2]"  # the folder's own brackets are a name, never a pattern
    folder.mkdir()
    for name, bump in (("[a].csv", 0.0), ("a.csv", 0.1), ("run[1].csv", 0.2)):
        make_log(folder / name, [row(k, k, bump=bump) for k in range(600)])
    cfg = _write(folder, 'logs = ["[a].csv", "run[1].csv", "a*.csv"]\nout = "results"\n')
    assert main(["inspect", "--config", str(cfg), "-q"]) == 0
    files = [f["path"] for f in json.loads((folder / "results" / "ingest.json").read_text())["files"]]
    assert files == [str(folder / "[a].csv"), str(folder / "run[1].csv"), str(folder / "a.csv")], files
    # a pattern that matches nothing says so, naming the folder
    cfg = _write(folder, 'logs = ["x[0-9].csv"]\n')
    assert "'x[0-9].csv' matches no file" in _error(["inspect", "--config", cfg], capsys)


def test_a_fleet_manifest_takes_a_log_name_with_glob_characters_as_it_is(tmp_path):
    from sysid import fleet
    from sysid.cli import _robot_parser

    make_log(tmp_path / "[a].csv", [row(k, k) for k in range(600)])
    make_log(tmp_path / "a.csv", [row(k, k, bump=0.1) for k in range(600)])
    manifest = _write(tmp_path, '[[robot]]\nname = "r1"\nlogs = ["[a].csv"]\n', name="fleet.toml")
    (robot,) = fleet.read_manifest(manifest, _robot_parser)
    assert [Path(p).name for p in robot.options.logs] == ["[a].csv"]
