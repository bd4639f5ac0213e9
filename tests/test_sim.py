"""The digital twin: physics, closed-loop experiments, determinism, and link-fault truth."""

import numpy as np
import pytest

from sysid import ReadOptions, read_log
from sysid.cli import main
from sysid.sim import (ROBOTS, SAMPLE_FAULTS, ExperimentConfig, RobotFell, SensorParams, Stabilizer,
                       derivatives, design_stabilizer, get_robot, linearize, multisine, prbs, simulate)

QUIET = SensorParams.ideal()


def fd_jacobian(p, h=1e-6):
    Jx, Ju = np.zeros((6, 6)), np.zeros((6, 2))
    for i in range(6):
        xp, xm = [0.0] * 6, [0.0] * 6
        xp[i], xm[i] = h, -h
        Jx[:, i] = (np.array(derivatives(p, xp, 0, 0)) - np.array(derivatives(p, xm, 0, 0))) / (2 * h)
    for j in range(2):
        v = [0.0, 0.0]
        v[j] = h
        vp = np.array(derivatives(p, [0.0] * 6, *v))
        v[j] = -h
        Ju[:, j] = (vp - np.array(derivatives(p, [0.0] * 6, *v))) / (2 * h)
    return Jx, Ju


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_linearization_matches_finite_differences_and_has_one_unstable_pole(name):
    p = get_robot(name)
    A, B = linearize(p)
    Jx, Ju = fd_jacobian(p)
    np.testing.assert_allclose(A, Jx, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, Ju, rtol=1e-6, atol=1e-6)
    ev = np.linalg.eigvals(A)
    unstable = ev[ev.real > 1e-9]
    assert len(unstable) == 1 and abs(unstable[0].imag) < 1e-12
    # the unstable mode is the tilt: its eigenvector is dominated by phi, not by psi
    w, V = np.linalg.eig(A)
    v = V[:, np.argmax(w.real)]
    assert abs(v[1]) > 1e-3 and abs(v[2]) < 1e-9


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_equilibrium_is_kept_with_zero_input(name):
    p = get_robot(name)
    assert np.allclose(derivatives(p, [0.0] * 6, 0.0, 0.0), 0.0)
    res = simulate(ExperimentConfig(robot=name, seconds=2, excitation="none", sensors=QUIET), seed=0)
    assert np.abs(res.states).max() < 1e-9


@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_uncontrolled_robot_falls(name):
    p = get_robot(name)
    st = design_stabilizer(p, 0.005)
    zero = Stabilizer(p, 0.005, st.delay, 0 * st.K_planar, st.L_planar, 0 * st.K_yaw, st.L_yaw)
    with pytest.raises(RobotFell, match="fell at t ="):
        simulate(ExperimentConfig(robot=name, seconds=5, excitation="none", initial_tilt=0.01), seed=0,
                 stabilizer=zero)


@pytest.mark.parametrize("name", sorted(ROBOTS))
@pytest.mark.parametrize("experiment,excitation", [("balance", "prbs"), ("yaw", "multisine")])
def test_controlled_robot_stays_upright_for_the_whole_excited_log(name, experiment, excitation):
    res = simulate(ExperimentConfig(robot=name, experiment=experiment, excitation=excitation, seconds=30), seed=4)
    assert len(res.t) == 6000
    assert np.abs(res.states[:, 1]).max() < 0.1  # tilt stays small
    assert np.abs(res.states[:, 0]).max() < 2.0  # the robot does not run away
    u1 = res.signals["u1"]
    assert np.abs(u1).max() <= get_robot(name).duty_limit
    # the excitation reaches the logged input
    if experiment == "balance":
        u = 0.5 * (res.signals["u1"] + res.signals["u2"])
        assert np.corrcoef(u, res.excitation)[0, 1] > 0.3
    else:
        ut = 0.5 * (res.signals["u2"] - res.signals["u1"])
        assert np.corrcoef(ut, res.excitation)[0, 1] > 0.3
        assert res.signals["psi_dot"].std() > 10 * res.config.sensors.gyro_noise_std


def test_stabilizer_closed_loop_is_stable():
    for p in ROBOTS.values():
        planar, yaw = design_stabilizer(p, 0.005).closed_loop_poles()
        assert np.abs(planar).max() < 1 and np.abs(yaw).max() < 1


def test_seeded_runs_are_identical_and_seeds_differ():
    cfg = ExperimentConfig(seconds=3, link=SAMPLE_FAULTS)
    a, b, c = simulate(cfg, seed=7), simulate(cfg, seed=7), simulate(cfg, seed=8)
    assert a.lines == b.lines
    np.testing.assert_array_equal(a.states, b.states)
    assert a.lines != c.lines


@pytest.mark.parametrize("seed", [1, 2])
def test_faults_in_the_log_are_exactly_those_the_link_reports(tmp_path, seed):
    res = simulate(ExperimentConfig(seconds=60, link=SAMPLE_FAULTS), seed=seed)
    path = res.write(tmp_path / "log.csv")
    r = read_log(path, options=ReadOptions(min_segment_s=0)).report
    t = res.truth
    assert t.missing_samples > 0 and t.duplicates > 0 and t.corrupt_lines and t.reordered > 0
    assert (r.rows, r.kept, r.missing_samples, r.duplicates, r.reordered) == (
        t.n_lines, t.kept, t.missing_samples, t.duplicates, t.reordered)
    assert [c.line for c in r.corrupt_lines] == [res.file_line(i) for i in t.corrupt_lines]
    assert list(r.conflict_lines) == [res.file_line(i) for i in t.conflict_lines]
    assert [(s.start, s.length) for s in r.segments] == list(t.segments)
    # the counter wrapped inside the log
    assert SAMPLE_FAULTS.seq_start + len(res.t) > 65536


def test_logged_signals_survive_the_round_trip(tmp_path):
    res = simulate(ExperimentConfig(seconds=5), seed=3)
    lg = read_log(res.write(tmp_path / "a.csv"))
    seg = lg.segments[0]
    for name in ("u1", "phi_dot", "theta2_dot", "psi_dot"):
        np.testing.assert_allclose(seg.signals[name], res.signals[name], rtol=1e-6, atol=1e-6)
    assert lg.metadata["robot"] == "nxtway_gs" and lg.metadata["seed"] == "3"


def test_gyro_bias_follows_the_random_walk_of_eq_23():
    # with the robot at rest and no noise, the logged yaw rate is the bias: increments b*T0*N(0,1)
    sp = SensorParams(gyro_noise_std=0, gyro_bias_b=0.05, gyro_bias_init_std=0.0, tilt_noise_std=0)
    res = simulate(ExperimentConfig(seconds=20, excitation="none", sensors=sp, experiment="yaw"), seed=5)
    # the yaw loop reacts to the bias, so look at the increments of (measured - true) rate
    bias = res.signals["psi_dot"] - res.states[:, 5]
    inc = np.diff(bias)
    assert inc.std() == pytest.approx(0.05 * 0.005, rel=0.05)


def test_encoder_rates_are_quantized():
    res = simulate(ExperimentConfig(seconds=2), seed=1)
    step = 2 * np.pi / get_robot("nxtway_gs").encoder_cpr / 0.005
    q = res.signals["theta1_dot"] / step
    np.testing.assert_allclose(q, np.round(q), atol=1e-4)


def test_excitation_signals():
    x = prbs(1000, amplitude=3, band=(0, 0.25), seed=1)
    assert set(np.unique(x)) == {-3.0, 3.0}
    assert np.all(x[0:4] == x[0])  # held for 1/0.25 = 4 samples
    m = multisine(2000, amplitude=2, band=(0.01, 0.2), seed=1)
    assert np.abs(m).max() == pytest.approx(2)
    spec = np.abs(np.fft.rfft(m))
    f = np.fft.rfftfreq(2000) * 2  # fraction of Nyquist
    assert spec[(f > 0.21)].max() < 1e-6 * spec.max()


def test_cli_simulate_writes_a_readable_log(tmp_path, capsys):
    assert main(["simulate", "--experiment", "yaw", "--seconds", "3", "--seed", "2", "--faults",
                 "--out", str(tmp_path)]) == 0
    path = tmp_path / "nxtway_gs_yaw_seed2.csv"
    assert "wrote" in capsys.readouterr().out
    assert read_log(path).experiment == "yaw"


class Recorder:
    """A controller that records what the DSP gives it and commands a constant duty."""

    def __init__(self, duty):
        self.duty, self.seen = duty, []

    def step(self, meas):
        self.seen.append(list(meas))
        return (self.duty, self.duty)


def test_external_controller_receives_the_documented_measurements():
    rec = Recorder(0.0)
    with pytest.raises(RobotFell):  # a controller that does nothing does not balance the robot
        simulate(ExperimentConfig(seconds=5, excitation="none", initial_tilt=0.02), seed=1, controller=rec,
                 reference=lambda t: (0.5, -0.25))
    seen = np.array(rec.seen)
    assert seen.shape[1] == 8
    np.testing.assert_allclose(seen[:, :2], [[0.5, -0.25]] * len(seen))  # r_theta, r_psi
    np.testing.assert_allclose(seen[:, 3], 0.5 * (seen[:, 6] + seen[:, 7]))  # theta_dot = mean wheel rate


def test_external_controller_commands_reach_the_log():
    rec = Recorder(3.0)
    res = simulate(ExperimentConfig(seconds=0.5, excitation="none"), seed=1, controller=rec)
    np.testing.assert_allclose(res.signals["u1"], 3.0)
    np.testing.assert_allclose(res.signals["phi_dot"][: len(rec.seen)], np.array(rec.seen)[:, 4])
