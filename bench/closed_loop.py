"""The designed cascade on the simulator's robots: what `identify` produces, closed on the true plant.

For each robot and seed: simulate a 60 s balance log and a 30 s yaw log (with link faults), run
the identification and the design -- the ``derived`` preset on identify's default models (tilt
zero at z = 1 held), the ``paper`` preset on the freely fitted tilt ARMAX (it cannot be designed
on the other) -- and close the controller on

- the linearised robot (:func:`sysid.sim.linear.planar_measurement_model`): largest loop pole
  modulus, 2 % settling time and largest duty of a 0.5 rad wheel-angle step;
- the nonlinear simulator: with ideal sensors (wheel angle at 25 s) and with the simulator's
  sensors (mean and standard deviation of the wheel angle over 15-25 s), or the time the robot fell.

A second table compares KF_psi's two structures on the derived design (``yaw_structure``
``"paper"``, (22)-(26), and ``"odometry"`` with the robot's wheel radius and track width): the yaw
angle itself 25 s after a 0.3 rad yaw step (with the 0.5 rad wheel-angle step, both at 1 s) with
ideal and with the simulator's sensors, and the heading of the robot standing still for 30 s with a
constant 0.01 rad/s yaw-gyro bias added to the measurement.

Run:  python bench/closed_loop.py [--seeds 21 31]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from pathlib import Path

import numpy as np

import sysid
from sysid.analysis.time import simulate_twin
from sysid.design import design_cascade
from sysid.design.yaw import with_yaw_structure
from sysid.identify import IdentifyOptions, identify
from sysid.sim import ROBOTS, SAMPLE_FAULTS, ExperimentConfig, RobotFell, SensorParams, get_robot, simulate
from sysid.sim.linear import planar_measurement_model

TS = 0.005
STEP = 0.5
YAW_STEP = 0.3
STILL_BIAS = 0.01  # rad/s
QUIET = SensorParams.ideal()


def linear_step(cas, robot, seconds=20.0):
    loop = cas.close_on(planar_measurement_model(robot))
    rho = loop.spectral_radius
    if rho >= 1:
        return rho, None, None
    th, u = loop.step(int(seconds / TS), amplitude=STEP)
    out = np.nonzero(np.abs(th - STEP) > 0.02 * STEP)[0]
    return rho, (out[-1] + 1) * TS if out.size else 0.0, float(np.abs(u).max())


def nonlinear(cas, robot, sensors, r_psi):
    try:
        res = simulate(ExperimentConfig(experiment="balance", seconds=25.0, robot=robot, excitation="none",
                                        sensors=sensors), seed=3, controller=cas.controller(),
                       reference=lambda t: (STEP if t >= 1 else 0.0, r_psi if t >= 1 else 0.0))
    except RobotFell as exc:
        return None, "fell at " + str(exc).split("fell at t = ")[1].split(" (")[0]
    return res, None


def yaw_angles(cas, robot):
    """(psi(25) ideal, psi(25) noisy, heading after 30 s standing still with a gyro bias), rad."""
    n = int(25.0 / TS)
    ref = np.where(np.arange(n)[:, None] * TS >= 1.0, [STEP, YAW_STEP], 0.0)
    out = []
    for sensors in (QUIET, SensorParams()):
        run = simulate_twin(cas.controller(), robot, ref, sensors=sensors, seed=3)
        out.append(None if run["fell_at"] is not None else float(run["psi"][-1]))
    still = simulate_twin(cas.controller(), robot, np.zeros((int(30.0 / TS), 2)), gyro_bias=STILL_BIAS)
    out.append(None if still["fell_at"] is not None else float(still["psi"][-1]))
    return out


def print_table(head, rows):
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    print(fmt.format(*head))
    print(fmt.format(*("-" * w for w in widths)))
    for r in rows:
        print(fmt.format(*r))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[21])
    args = ap.parse_args(argv)
    head = ("robot", "seed", "preset", "design s", "max|pole| lin", "settle s", "max|u|", "theta(25) ideal",
            "theta 15-25 s noisy")
    yaw_head = ("robot", "seed", "KF_psi", "psi(25) ideal", "error", "psi(25) noisy", "error",
                f"heading 30 s still, {STILL_BIAS:g} rad/s bias")
    rows, yaw_rows = [], []
    for robot in sorted(ROBOTS):
        for seed in args.seeds:
            with tempfile.TemporaryDirectory() as d:
                paths = [
                    simulate(ExperimentConfig(experiment="balance", seconds=60, robot=robot, link=SAMPLE_FAULTS),
                             seed=seed).write(Path(d) / "balance.csv"),
                    simulate(ExperimentConfig(experiment="yaw", seconds=30, robot=robot, amplitude=20,
                                              band=(0, 0.1), link=SAMPLE_FAULTS), seed=seed + 1).write(
                        Path(d) / "yaw.csv"),
                ]
                ds = sysid.read_logs(paths)
            for preset, zero in (("derived", True), ("paper", False)):
                # the paper's preset needs its freely fitted tilt ARMAX (README, "Controller design")
                ident = identify(ds, options=IdentifyOptions(tilt_zero_at_one=zero))
                models = sysid.load_models_from_identification(ident)
                t0 = time.perf_counter()
                with contextlib.redirect_stdout(io.StringIO()):
                    cas = design_cascade(models, preset=preset, levels=ident.levels)
                t_design = time.perf_counter() - t0
                rho, settle, umax = linear_step(cas, robot)
                quiet, fell_q = nonlinear(cas, robot, QUIET, YAW_STEP)
                noisy, fell_n = nonlinear(cas, robot, SensorParams(), 0.0)
                th_q = f"{quiet.states[-1, 0] - quiet.states[-1, 1]:.3f}" if quiet is not None else fell_q
                if noisy is not None:
                    th = noisy.states[int(15 / TS):, 0] - noisy.states[int(15 / TS):, 1]
                    th_n = f"{th.mean():.3f} +- {th.std():.3f}"
                else:
                    th_n = fell_n
                rows.append((robot, str(seed), preset, f"{t_design:.2f}", f"{rho:.5f}",
                             "-" if settle is None else f"{settle:.2f}", "-" if umax is None else f"{umax:.1f}",
                             th_q, th_n))
                if preset != "derived":
                    continue
                p = get_robot(robot)
                for structure in ("paper", "odometry"):
                    c = with_yaw_structure(cas, structure, wheel_radius=p.R, track_width=p.W)
                    ideal, noisy_psi, still = yaw_angles(c, robot)
                    cells = []
                    for v in (ideal, noisy_psi):
                        err = None if v is None else 100 * (v - YAW_STEP) / YAW_STEP
                        cells += ["fell", ""] if v is None else [f"{v:.4f}", f"{err:+.2f} %"]
                    yaw_rows.append((robot, str(seed), structure, *cells, "fell" if still is None else f"{still:+.4f}"))
    print_table(head, rows)
    print()
    print_table(yaw_head, yaw_rows)


if __name__ == "__main__":
    main()
