"""Robustness on the physical family (issue 13): the exported controller on perturbed copies of the twin's robot."""

import json
from dataclasses import replace
from pathlib import Path

import control
import numpy as np
import pytest

import sysid
from sysid.analysis.family import FamilyRobustness, family_robustness
from sysid.design import design_cascade
from sysid.design.closed_loop import close_forward_loop
from sysid.identify import identify
from sysid.sim import ExperimentConfig, SAMPLE_FAULTS, get_robot, simulate
from sysid.sim.linear import planar_measurement_model

ROBOT = "nxtway_gs"


@pytest.fixture(scope="module")
def cascade(tmp_path_factory):
    d = tmp_path_factory.mktemp("family")
    log = simulate(ExperimentConfig(experiment="balance", seconds=60, robot=ROBOT, link=SAMPLE_FAULTS),
                   seed=21).write(Path(d) / "balance.csv")
    ident = identify(sysid.read_logs([log]))
    return design_cascade(sysid.load_models_from_identification(ident), levels=ident.levels)


class Flipped:
    """The cascade with the sign of its output flipped (positive feedback)."""

    def __init__(self, cas):
        self.T0 = cas.T0
        k = replace(cas, yaw=None).to_control()
        self._k = control.ss(k.A, k.B, -k.C, -k.D, k.dt, inputs=k.input_labels, outputs=k.output_labels)

    def close_on(self, plant):
        return close_forward_loop(self._k, plant)


def test_measurement_model_is_the_simulators():
    a, b = planar_measurement_model(get_robot(ROBOT)), planar_measurement_model(ROBOT)
    for x, y in zip((a.A, a.B, a.C, a.D), (b.A, b.B, b.C, b.D)):
        np.testing.assert_array_equal(x, y)


def test_spread_zero_is_the_nominal_loop(cascade):
    nominal = cascade.close_on(planar_measurement_model(ROBOT)).spectral_radius
    res = family_robustness(cascade, ROBOT, spreads=(0.0,), extra_delay=(0,), copies=5)
    assert res.nominal_spectral_radius == nominal
    assert res.result(0.0).worst_spectral_radius == nominal  # exactly: every copy is the robot
    assert res.result(0.0).median_spectral_radius == nominal
    assert res.result(0.0).fraction_stable == (1.0 if nominal < 1 else 0.0)


def test_unstable_modifications_give_fraction_zero(cascade):
    flipped = family_robustness(Flipped(cascade), ROBOT, copies=10)
    assert all(r.fraction_stable == 0.0 for r in flipped.spreads)
    assert all(r.worst_spectral_radius > 1 for r in flipped.spreads)
    late = family_robustness(cascade, ROBOT, copies=10, extra_delay=(60,))
    assert all(r.fraction_stable == 0.0 for r in late.spreads)


def test_deterministic_and_seed_dependent(cascade):
    a = family_robustness(cascade, ROBOT, copies=20, seed=3)
    b = family_robustness(cascade, ROBOT, copies=20, seed=3)
    c = family_robustness(cascade, ROBOT, copies=20, seed=4)
    assert a == b
    assert a.to_dict() == b.to_dict()
    assert [r.worst_spectral_radius for r in a.spreads] != [r.worst_spectral_radius for r in c.spreads]


def test_fractions_bounded_and_decrease_with_spread(cascade):
    res = family_robustness(cascade, ROBOT, copies=20)
    assert isinstance(res, FamilyRobustness)
    assert [r.spread for r in res.spreads] == [0.2, 0.4]
    f = [r.fraction_stable for r in res.spreads]
    assert all(0.0 <= x <= 1.0 for x in f)
    assert f[1] <= f[0]
    w = [r.worst_spectral_radius for r in res.spreads]
    assert w[1] >= w[0] > 0
    assert all(r.copies == 20 for r in res.spreads)
    doc = json.loads(json.dumps(res.to_dict()))
    assert doc["spreads"][0]["fraction_stable"] == f[0] and doc["copies"] == 20
    s = res.summary()
    assert "s = 0.2" in s and "s = 0.4" in s and ROBOT in s


def test_accepts_parameters_and_rejects_bad_spreads(cascade):
    res = family_robustness(cascade, get_robot(ROBOT), spreads=(0.0,), extra_delay=(0,), copies=1)
    assert res.robot == ROBOT
    with pytest.raises(ValueError):
        family_robustness(cascade, ROBOT, spreads=(1.2,), copies=1)
    with pytest.raises(ValueError):
        family_robustness(cascade, ROBOT, copies=0)
