"""The controller `identify` designs (default preset) balances and tracks on both simulated robots.

For each robot of the simulator: simulate closed-loop logs (with link faults), run ``identify``,
and close the exported controller on the robot -- its linearisation (exact loop poles, static
gain, step response) and the nonlinear simulator with noisy, biased, quantised sensors.  The
truth here is the simulator's robot, which the design never sees.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.cli import identify_main, main
from sysid.design import Cascade, design_cascade
from sysid.sim import ROBOTS, SAMPLE_FAULTS, ExperimentConfig, RobotFell, SensorParams, simulate
from sysid.sim.linear import planar_measurement_model

TS = 0.005
STEP = 0.5  # rad, wheel angle
QUIET = SensorParams.ideal()


@dataclass(frozen=True)
class Designed:
    robot: str
    cascade: Cascade  # designed again from models.json
    models: dict
    balance_log: Path
    out: Path  # identify's result folder


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def designed(request, tmp_path_factory):
    robot = request.param
    d = tmp_path_factory.mktemp(robot)
    logs = [
        simulate(ExperimentConfig(experiment="balance", seconds=60, robot=robot, link=SAMPLE_FAULTS),
                 seed=21).write(d / "balance.csv"),
        simulate(ExperimentConfig(experiment="yaw", seconds=30, robot=robot, amplitude=20, band=(0, 0.1),
                                  link=SAMPLE_FAULTS), seed=22).write(d / "yaw.csv"),
    ]
    out = d / "out"
    assert identify_main([*map(str, logs), "--out", str(out), "--no-uncertainty"]) == 0
    doc = json.loads((out / "controller.json").read_text())
    # reproducible from models.json alone: the same controller
    cas = design_cascade(sysid.load_models(out / "models.json"), levels=sysid.load_signal_levels(out / "models.json"))
    np.testing.assert_allclose(np.array(doc["state_space"]["A"]), cas.state_space()[0], rtol=1e-9, atol=1e-12)
    assert doc["preset"] == "derived"
    assert doc["state_space"]["states"] == list(cas.controller().state_names)
    return Designed(robot, cas, sysid.load_models(out / "models.json"), logs[0], out)


def test_stable_and_tracks_on_the_linearised_robot(designed):
    robot, cas = designed.robot, designed.cascade
    loop = cas.close_on(planar_measurement_model(robot))
    assert loop.stable, loop.spectral_radius
    assert loop.dc_gain() == pytest.approx(1.0, rel=1e-6)  # no static error: exact, from the loop's DC gain
    th, u = loop.step(int(20 / TS), amplitude=STEP)
    assert np.abs(u).max() <= cas.options.u_limit
    assert np.abs(th[int(10 / TS):] - STEP).max() < 0.02 * STEP  # settled within 2 % after 10 s


def run(cas, robot, sensors, seconds, r_psi=0.0, seed=3):
    return simulate(ExperimentConfig(experiment="balance", seconds=seconds, robot=robot, excitation="none",
                                     sensors=sensors), seed=seed, controller=cas.controller(),
                    reference=lambda t: (STEP if t >= 1.0 else 0.0, r_psi if t >= 1.0 else 0.0))


def test_balances_and_tracks_on_the_nonlinear_robot(designed):
    robot, cas = designed.robot, designed.cascade
    # sensors without noise, bias or quantisation: the step is tracked without static error
    res = run(cas, robot, QUIET, 25.0, r_psi=0.3)
    theta = res.states[:, 0] - res.states[:, 1]  # the encoder angle the controller regulates
    assert abs(theta[-1] - STEP) < 0.02 * STEP
    assert abs(res.states[-1, 2] - 0.3) < 0.1 * 0.3  # yaw: KF_psi absorbs the models' error as bias
    duties = np.r_[res.signals["u1"], res.signals["u2"]]
    assert np.abs(duties).max() <= cas.options.u_limit
    # the simulator's sensors (gyro noise, bias random walk, quantised encoders): it stays up and the
    # wheel angle wanders about the reference by the bias drift only
    res = run(cas, robot, SensorParams(), 25.0)
    theta = res.states[:, 0] - res.states[:, 1]
    assert abs(theta[int(15 / TS):].mean() - STEP) < 0.1 * STEP
    assert np.abs(np.r_[res.signals["u1"], res.signals["u2"]]).max() <= cas.options.u_limit


def test_the_paper_preset_does_not_balance_these_robots(designed):
    # README, "Controller design": the paper's integral state on phi_dot cannot be designed on the
    # tilt model with its zero at z = 1 ...
    robot = designed.robot
    with pytest.raises(sysid.InputError, match="zero at z = 1"):
        design_cascade(designed.models, preset="paper")
    # ... and on the paper's freely fitted ARMAX either its Riccati equation has no solution (a fully
    # converged free fit puts the zero within 1e-4 of z = 1, where the integral state is uncontrollable,
    # as on the exact model) or it is designed, but the loop is unstable and the robot falls
    free = sysid.identify(sysid.read_logs([designed.balance_log]),
                          options=sysid.IdentifyOptions(tilt_zero_at_one=False))
    free_models = sysid.load_models_from_identification(free)
    try:
        paper = design_cascade(free_models, preset="paper")
    except (sysid.InputError, sysid.NumericalError) as exc:  # NumericalError: the Riccati equation (issue 22)
        assert "Riccati" in str(exc)
        B = free_models["tilt"].B
        assert abs(np.sum(B)) < 1e-3 * np.sum(np.abs(B))  # the free fit has found the zero at z = 1
        return
    assert paper.close_on(planar_measurement_model(robot)).spectral_radius > 1
    with pytest.raises(RobotFell):
        run(paper, robot, SensorParams(), 15.0)


def test_recovers_from_an_initial_tilt_and_tracks_a_large_step(designed):
    robot, cas = designed.robot, designed.cascade
    res = simulate(ExperimentConfig(experiment="balance", seconds=10.0, robot=robot, excitation="none",
                                    initial_tilt=0.1), seed=4, controller=cas.controller())
    assert abs(res.states[-1, 1]) < 0.01  # upright again (tilt in rad)
    res = simulate(ExperimentConfig(experiment="balance", seconds=30.0, robot=robot, excitation="none", sensors=QUIET),
                   seed=4, controller=cas.controller(), reference=lambda t: (10.0 if t >= 1.0 else 0.0, 0.0))
    theta = res.states[:, 0] - res.states[:, 1]
    assert abs(theta[-1] - 10.0) < 0.02 * 10.0
    assert np.abs(np.r_[res.signals["u1"], res.signals["u2"]]).max() <= cas.options.u_limit


def test_design_prints_the_cascades_summary(designed, tmp_path, capsys):
    # `sysid design` on identify's models.json prints the design's own summary and writes its document
    assert main(["design", str(designed.out / "models.json"), "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    assert designed.cascade.summary() + "\n" in printed
    doc = json.loads((tmp_path / "controller.json").read_text())
    assert doc["nominal_forward_loop_max_pole_modulus"] == designed.cascade.nominal_loop.spectral_radius
