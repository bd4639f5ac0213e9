"""uncertainty.json is checked when it is loaded (issue 25: every JSON document against its schema)."""

import json
import shutil
from pathlib import Path

import pytest
from helpers import changed_document

from sysid import cli
from sysid.errors import InputError
from sysid.io.weights_json import check_weights_document, load_weights

DATA = Path(__file__).resolve().parent / "data"


def weight(**kw):
    w = {"kind": "multiplicative", "domain": "continuous", "order": 1, "numerator": [0.5, 10.0],
         "denominator": [1.0, 100.0], "Ts": None, "frequencies": [1.0, 10.0, 100.0], "envelope": [0.1, 0.2, 0.4]}
    w.update(kw)
    return w


def doc():
    return {"models": {"tilt": weight(), "yaw": {"psi_theta1": weight(), "psi_theta2": weight()}}, "options": {}}


def test_a_sound_document_loads(tmp_path):
    p = tmp_path / "uncertainty.json"
    p.write_text(json.dumps(doc()))
    assert load_weights(p)["models"]["tilt"]["numerator"] == [0.5, 10.0]


@pytest.mark.parametrize("path, value, says", [
    (("models", "tilt", "numerator", 0), "0.5", "'models.tilt.numerator[0]' must be a finite number, got the string"),
    (("models", "tilt", "denominator"), [1.0, -100.0], "'models.tilt.denominator' has an unstable root (100"),
    (("models", "tilt", "kind"), "relative", "'models.tilt.kind' must be one of 'multiplicative', 'additive'"),
    (("models", "tilt", "domain"), "discrete", "'models.tilt.Ts' is missing"),
    (("models", "tilt", "envelope"), [0.1, float("nan"), 0.4], "'models.tilt.envelope[1]' must be a finite number"),
    (("models", "tilt", "numerator"), [1.0, 2.0, 3.0], "more than the denominator's 2 (an improper weight)"),
    (("models", "tlit"), weight(), "'models.tlit' is not a model's weight"),
    (("models", "yaw", "tilt"), weight(), "'models.yaw.tilt' is not a model's weight"),
    (("models",), [], "'models' must be an object"),
])
def test_a_bad_value_is_refused_naming_its_json_path(path, value, says):
    with pytest.raises(InputError) as exc:
        check_weights_document(changed_document(doc(), path, value), path="u.json")
    assert str(exc.value).startswith("u.json: ") and says in str(exc.value), str(exc.value)


def test_analyze_refuses_a_bad_uncertainty_json_before_any_design(tmp_path, capsys, monkeypatch):
    folder = tmp_path / "run"
    folder.mkdir()
    shutil.copy(DATA / "sample_models.json", folder / "models.json")
    shutil.copy(DATA / "sample_controller.json", folder / "controller.json")
    (folder / "uncertainty.json").write_text(json.dumps(changed_document(doc(), ("models", "tilt", "kind"), "x")))

    def no_design(models, *, preset="derived", **kwargs):
        raise AssertionError("designed before uncertainty.json was checked")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "design_cascade", no_design)
    assert cli._run(parser, ["analyze", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {folder / 'uncertainty.json'}: 'models.tilt.kind' must be one of") and \
        err.count("\n") == 1, err
