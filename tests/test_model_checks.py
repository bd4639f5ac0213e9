"""design_blockers: the models a design must not be made from (issue 25 item 12)."""

import numpy as np
from test_models_json import models_doc, write

from sysid.io.models_json import load_models, load_terminations
from sysid.models import PolynomialModel, ProcessModel
from sysid.models.checks import design_blockers


def tilt(std=1e-3):
    return PolynomialModel(A=[1.0, -1.5, 0.56], B=[0.0, 0.02, -0.02], C=[1.0, 0.3], Ts=0.005, noise_variance=1e-4,
                           structure="armax", parameter_names=("a1", "a2", "b1", "b2", "c1"),
                           cov=np.eye(5) * std ** 2)


def test_sound_models_have_no_blocker():
    models = {"tilt": tilt(), "motor": ProcessModel(K=0.16, T=0.05, delay=0.01, Ts=0.005, cov=np.diag([1e-6, 1e-6]))}
    assert design_blockers(models, terminations={"tilt": "converged: a Gauss-Newton step ..."}) == []


def test_an_undetermined_time_constant_blocks_the_design():
    # the yaw log labelled balance: a motor model of T = 0.0001 +- 1.6e16 s
    motor = ProcessModel(K=0.16, T=1e-4, delay=0.0, Ts=0.005, cov=np.diag([1e-6, 1.6e16 ** 2]))
    (line,) = design_blockers({"motor": motor})
    assert line.startswith("motor: T = 0.0001 +- 1.6e+16 s (relative standard error 1.6e+20 > 1)")


def test_a_joint_fit_names_its_input_and_a_gain_lost_in_noise_blocks():
    psi = ProcessModel(K=(0.5, -0.5), T=(0.02, 0.02), delay=(0.0, 0.0), Ts=0.005, cov=np.diag([1.0, 1e-8, 1e-8, 1e-8]),
                       input_names=("theta1_dot", "theta2_dot"))
    assert design_blockers({"psi": psi}) == [
        "psi (theta1_dot): K = 0.5 +- 1 (relative standard error 2 > 1): the logs do not determine it"]


def test_unbounded_coefficients_an_unconverged_search_and_non_finite_values_block():
    assert design_blockers({"tilt": tilt(std=50.0)})[0].startswith("tilt: 5 coefficient(s) unbounded, e.g. ")
    assert design_blockers({"tilt": tilt()}, terminations={"tilt": "maximum number of iterations reached"}) == [
        "tilt: the search did not converge (maximum number of iterations reached)"]
    nan = ProcessModel(K=float("nan"), T=0.05, delay=0.0, Ts=0.005)
    assert design_blockers({"motor": nan}) == ["motor: K = nan is not finite"]


def test_the_terminations_of_a_models_json(tmp_path):
    doc = models_doc()
    doc["models"]["tilt"]["termination"] = "maximum number of iterations reached"
    p = write(tmp_path, doc)
    assert load_terminations(p) == {"tilt": "maximum number of iterations reached"}
    assert design_blockers(load_models(p), terminations=load_terminations(p)) == [
        "tilt: the search did not converge (maximum number of iterations reached)"]


def test_models_of_different_sampling_intervals_block():
    models = {"tilt": tilt(), "motor": ProcessModel(K=0.16, T=0.05, delay=0.0, Ts=0.01)}
    assert design_blockers(models) == [
        "the models' sampling intervals differ (tilt 0.005 s, motor 0.01 s): one design has one sampling period"]


def test_a_kinematic_yaw_gain_with_a_lag_below_a_sample_does_not_block():
    """The yaw rate from the wheel rates is (r/b)(theta2_dot - theta1_dot), a static gain: its fitted lag
    sits at the lower bound (T = 1e-4 s << Ts) with an unbounded standard error (the loss is flat in T
    there). The Mini Segway twin's yaw model is so; it must not block the design. A motor's must."""
    cov = np.diag([1e-6, 1.3e15 ** 2, 1e-6, 1.3e15 ** 2])  # K1, T1, K2, T2
    psi = ProcessModel(K=[-0.24, 0.24], T=[1e-4, 1e-4], delay=[0.0, 0.0], Ts=0.005, cov=cov,
                       input_names=("theta1_dot", "theta2_dot"))
    assert design_blockers({"psi": psi}) == []
    motor = ProcessModel(K=0.16, T=1e-4, delay=0.0, Ts=0.005, cov=np.diag([1e-6, 1.3e15 ** 2]))
    assert len(design_blockers({"motor": motor})) == 1
