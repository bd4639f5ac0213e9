"""controller.json is checked against itself when it is read (issue 25 item 5): its state_space must be
the controller its gains and realisations make, for export-c and analyze alike.

The fixture is a design of identify on data/*.csv (derived preset, paper KF_psi) kept in tests/data, so
that these tests do not need a design on this machine.
"""

import json
import shutil
from pathlib import Path

import pytest

from sysid import cli
from sysid.cli import main
from sysid.errors import InputError
from sysid.export.c import check_controller_document

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture
def doc():
    return json.loads((DATA / "sample_controller.json").read_text())


def scaled(doc, key, factor, *, first_only=False):
    d = json.loads(json.dumps(doc))
    rows = d[key]
    for r in rows[:1] if first_only else rows:
        for j in range(1 if first_only else len(r)):
            r[j] *= factor
    return d


def test_the_sample_document_agrees_with_itself(doc):
    check_controller_document(doc)


@pytest.mark.parametrize("change", [
    lambda d: scaled(d, "K_phidot", 1e30, first_only=True),
    lambda d: scaled(d, "K_phidot", 1e30),
    lambda d: scaled(d, "K_KF_thetadot", 1.001),
    lambda d: {**d, "state_space": {**d["state_space"], "A": [[v + (1e-3 if (i, j) == (2, 3) else 0.0)
                                                                for j, v in enumerate(r)]
                                                               for i, r in enumerate(d["state_space"]["A"])]}},
], ids=["K_phidot[0][0]x1e30", "K_phidotx1e30", "K_KF_thetadotx1.001", "state_space.A[2][3]+1e-3"])
def test_gains_that_disagree_with_the_state_space_are_refused(doc, tmp_path, capsys, change):
    bad = change(doc)
    with pytest.raises(InputError, match=r"'state_space\.[ABCD]\[\d+\]\[\d+\]' is .* the document describes two "
                                         r"controllers"):
        check_controller_document(bad)
    path = tmp_path / "controller.json"
    path.write_text(json.dumps(bad))
    assert main(["export-c", str(path), "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {path}: controller document: 'state_space.") and err.count("\n") == 1, err
    assert not (tmp_path / "c" / "sysid_controller.c").exists()


def test_export_c_takes_the_sample(doc, tmp_path):
    path = tmp_path / "controller.json"
    path.write_text(json.dumps(doc))
    assert main(["export-c", str(path), "--out", str(tmp_path / "c"), "-q"]) == 0
    assert (tmp_path / "c" / "sysid_controller.c").is_file()


def test_analyze_refuses_a_self_contradicting_controller_before_any_design(doc, tmp_path, capsys, monkeypatch):
    folder = tmp_path / "run"
    folder.mkdir()
    shutil.copy(DATA / "sample_models.json", folder / "models.json")
    (folder / "controller.json").write_text(json.dumps(scaled(doc, "K_phidot", 1e30, first_only=True)))

    def no_design(models, *, preset="derived", **kwargs):
        raise AssertionError("designed before the controller.json was checked")

    parser = cli.build_parser()  # (its defaults read design_cascade's signature)
    monkeypatch.setattr(cli, "design_cascade", no_design)
    assert cli._run(parser, ["analyze", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {folder / 'controller.json'}: controller document: 'state_space.A[")
    assert not (folder / "analysis.json").exists()


def test_analyze_compares_every_number_of_the_document_with_the_rebuilt_controller(doc):
    assert cli._first_difference(doc, json.loads(json.dumps(doc))) is None
    again = scaled(doc, "K_phidot", 1 + 1e-6, first_only=True)
    assert cli._first_difference(doc, again).startswith("'K_phidot[0][0]' is ")
    flag = json.loads(json.dumps(doc))
    flag["options"]["phidot_integral"] = True
    assert cli._first_difference(doc, flag) == "'options.phidot_integral' is False, the rebuilt controller's True"
