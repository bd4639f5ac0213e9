"""The designed cascade on the simulator's robots: what `identify` produces, closed on the true plant.

For each robot and seed: simulate a 60 s balance log and a 30 s yaw log (with link faults), run
the identification and the design -- the ``derived`` preset on identify's default models (tilt
zero at z = 1 held), the ``paper`` preset on the freely fitted tilt ARMAX (it cannot be designed
on the other) -- and close the controller on

- the linearised robot (:func:`sysid.sim.linear.planar_measurement_model`): largest loop pole
  modulus, 2 % settling time and largest duty of a 0.5 rad wheel-angle step;
- the nonlinear simulator: with ideal sensors (wheel angle at 25 s, yaw angle at 25 s for a
  0.3 rad yaw step) and with the simulator's sensors (mean and standard deviation of the wheel
  angle over 15-25 s), or the time the robot fell.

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
from sysid.design import design_cascade
from sysid.identify import IdentifyOptions, identify
from sysid.sim import ROBOTS, SAMPLE_FAULTS, ExperimentConfig, RobotFell, SensorParams, simulate
from sysid.sim.linear import planar_measurement_model

TS = 0.005
STEP = 0.5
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[21])
    args = ap.parse_args(argv)
    head = ("robot", "seed", "preset", "design s", "max|pole| lin", "settle s", "max|u|", "theta(25) ideal",
            "psi(25) ideal", "theta 15-25 s noisy")
    rows = []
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
                quiet, fell_q = nonlinear(cas, robot, QUIET, 0.3)
                noisy, fell_n = nonlinear(cas, robot, SensorParams(), 0.0)
                if quiet is not None:
                    th_q = f"{quiet.states[-1, 0] - quiet.states[-1, 1]:.3f}"
                    psi_q = f"{quiet.states[-1, 2]:.3f}"
                else:
                    th_q, psi_q = fell_q, ""
                if noisy is not None:
                    th = noisy.states[int(15 / TS):, 0] - noisy.states[int(15 / TS):, 1]
                    th_n = f"{th.mean():.3f} +- {th.std():.3f}"
                else:
                    th_n = fell_n
                rows.append((robot, str(seed), preset, f"{t_design:.2f}", f"{rho:.5f}",
                             "-" if settle is None else f"{settle:.2f}", "-" if umax is None else f"{umax:.1f}",
                             th_q, psi_q, th_n))
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    print(fmt.format(*head))
    print(fmt.format(*("-" * w for w in widths)))
    for r in rows:
        print(fmt.format(*r))


if __name__ == "__main__":
    main()
