"""sysid.lti: the Riccati solver chain, its checks and messages, and the minimal realisation.

Checked against closed forms (the scalar DARE), invariants (every solver and every refinement
ends on the same stabilising solution to the accuracy the problem determines it), and known
structures (an unstable mode that the input cannot reach; a pole that a zero cancels).
"""

import numpy as np
import pytest

import sysid
from sysid.lti import minimal_part, modes, solve_dare
from sysid.lti import riccati as ric
from sysid.design import realize
from helpers import dare_gain_tolerance
from truths import ARMAX_A, ARMAX_B, ARMAX_C

TS = 0.005


def scalar_dare(a, b, q, r):
    """The positive root of b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0 (the scalar DARE)."""
    c1 = r - a * a * r - q * b * b
    return (-c1 + np.sqrt(c1 * c1 + 4 * b * b * q * r)) / (2 * b * b)


@pytest.mark.parametrize("a", [0.5, 1.0, 1.04, 3.0])
def test_scalar_dare_closed_form(a):
    sol = solve_dare([[a]], [[0.2]], [[2.0]], [[0.5]])
    p = scalar_dare(a, 0.2, 2.0, 0.5)
    assert sol.P[0, 0] == pytest.approx(p, rel=1e-12)
    assert sol.K[0, 0] == pytest.approx(0.2 * p * a / (0.5 + 0.04 * p), rel=1e-12)
    assert sol.spectral_radius < 1 and sol.solver == "scipy-schur" and sol.residual < 1e-14


def _tilt_problem():
    """LQR_phidot's problem on the paper-class tilt model: an unstable pole at 1.04 and slow stable
    ones next to it (the structure that made scipy's Schur method fail on some BLAS kernels)."""
    t = realize(sysid.PolynomialModel(A=ARMAX_A, B=np.convolve(ARMAX_B, [1.0, -1.0]), C=ARMAX_C, Ts=TS,
                                      noise_variance=0.01))
    Q = 2.0 * (t.C.T @ t.C)
    return t.A, t.B, 0.5 * (Q + Q.T), np.array([[1 / 50**2]])


def test_every_solver_ends_on_the_same_solution(monkeypatch):
    """Whichever solver of the chain solves (the others made to fail), the refined gain is the
    same to the tolerance the problem's conditioning gives (tests/helpers.dare_gain_tolerance)."""
    A, B, Q, R = _tilt_problem()
    solutions, original = {}, dict(ric._SOLVER_FUNCS)
    for name in ("scipy-schur", "doubling"):
        others = [s for s in ric.SOLVERS if s != name]
        funcs = dict(original)
        for o in others:
            funcs[o] = lambda *a, _o=o: (_ for _ in ()).throw(np.linalg.LinAlgError(f"{_o} made to fail"))
        monkeypatch.setattr(ric, "_SOLVER_FUNCS", funcs)
        sol = solve_dare(A, B, Q, R)
        assert sol.solver == name and sol.residual <= ric.RTOL
        assert [a[0] for a in sol.attempts][-1] == name
        solutions[name] = sol
    monkeypatch.undo()
    tol = dare_gain_tolerance(A, B, Q, R, [s.P for s in solutions.values()])
    np.testing.assert_allclose(solutions["doubling"].K, solutions["scipy-schur"].K, rtol=tol,
                               atol=tol * np.abs(solutions["scipy-schur"].K).max())
    assert tol < 1e-6  # this problem determines its gain well: the agreement is not loose by construction


def test_the_record_says_which_solver_and_why_the_first_failed(monkeypatch):
    A, B, Q, R = _tilt_problem()
    funcs = dict(ric._SOLVER_FUNCS)
    funcs["scipy-schur"] = lambda *a: (_ for _ in ()).throw(ValueError(
        "Reordering of (A, B) failed because the transformed matrix pair (A, B) would be too far from "
        "generalized Schur form; the problem is very ill-conditioned."))
    monkeypatch.setattr(ric, "_SOLVER_FUNCS", funcs)
    sol = solve_dare(A, B, Q, R)
    rec = sol.to_dict()
    assert rec["solver"] == "doubling" and rec["attempts"][0]["solver"] == "scipy-schur"
    assert rec["attempts"][0]["outcome"].startswith("failed: Reordering of (A, B) failed")
    assert rec["closed_loop_max_pole_modulus"] < 1 and rec["relative_residual"] <= ric.RTOL


@pytest.mark.parametrize("seed", range(12))
def test_doubling_agrees_with_the_schur_method_on_random_problems(seed):
    """Random stabilisable, detectable problems with slow modes on both sides of the unit circle."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 8))
    poles = np.r_[rng.uniform(1.0, 1.1, 1), rng.uniform(0.85, 0.999, n - 1)]
    V = rng.standard_normal((n, n))
    A = V @ np.diag(poles) @ np.linalg.inv(V)
    B = rng.standard_normal((n, 1))
    C = rng.standard_normal((1, n))
    Q, R = C.T @ C, np.array([[rng.uniform(0.01, 10)]])
    Q = 0.5 * (Q + Q.T)
    P_schur = ric._refine(A, B, Q, R, ric._scipy_schur(A, B, Q, R))[0]
    P_sda = ric._refine(A, B, Q, R, ric._doubling(A, B, Q, R))[0]
    K = [np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A) for P in (P_schur, P_sda)]
    tol = dare_gain_tolerance(A, B, Q, R, [P_schur, P_sda])
    np.testing.assert_allclose(K[1], K[0], rtol=tol, atol=tol * np.abs(K[0]).max())


def test_an_unreachable_unstable_mode_is_named():
    A = np.diag([1.2, 0.5])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(sysid.NumericalError) as err:
        solve_dare(A, B, np.eye(2), np.eye(1), problem="LQR_test on a made-up plant", Ts=TS)
    msg = str(err.value)
    assert msg.startswith("LQR_test on a made-up plant: the Riccati equation has no stabilising solution")
    assert "z = 1.2 (|z| = 1.20000, unstable, 36.5 rad/s): controllability 0" in msg
    assert err.value.problem == "LQR_test on a made-up plant"
    # refused before any solver: one may return a 'solution' whose pole sits a round-off inside the circle
    assert err.value.details["attempts"] == []
    assert not isinstance(err.value, sysid.InputError)  # not the user's input: exit 1, not 2


def test_a_problem_every_solver_fails_lists_the_attempts(monkeypatch):
    A, B, Q, R = _tilt_problem()
    funcs = {name: (lambda *a, _n=name: (_ for _ in ()).throw(np.linalg.LinAlgError(f"{_n} made to fail")))
             for name in ric.SOLVERS}
    monkeypatch.setattr(ric, "_SOLVER_FUNCS", funcs)
    with pytest.raises(sysid.NumericalError) as err:
        solve_dare(A, B, Q, R, problem="LQR_phidot on a test model", Ts=TS)
    assert [a[0] for a in err.value.details["attempts"]] == list(ric.SOLVERS)
    assert str(err.value).startswith("LQR_phidot on a test model: no stabilising solution of the Riccati equation "
                                     "could be found and checked (scipy-schur: failed: scipy-schur made to fail; ")
    assert "Modes at the edge of the unit circle" in str(err.value) and "z = 1.04" in str(err.value)


@pytest.mark.parametrize("Q, R, match", [
    (np.array([[1.0, 0.1], [0.0, 1.0]]), np.eye(1), "Q must be symmetric"),
    (-np.eye(2), np.eye(1), "Q must be positive semi-definite"),
    (np.eye(2), np.zeros((1, 1)), "R must be positive definite"),
    (np.eye(3), np.eye(1), r"Q must have shape \(2, 2\), got \(3, 3\)"),
    (np.array([[np.nan, 0], [0, 1]]), np.eye(1), "Q holds NaN or Inf"),
])
def test_ill_formed_weights_are_input_errors(Q, R, match):
    with pytest.raises(sysid.InputError, match=match):
        solve_dare(np.diag([1.1, 0.5]), np.ones((2, 1)), Q, R)


def test_round_off_asymmetry_of_q_c_c_is_accepted():
    # q C'C is symmetric only up to round-off (the trigger the issue found: 2.2e-16)
    A, B, Q, R = _tilt_problem()
    Qa = Q.copy()
    Qa[0, 1] += 2.2e-16 * np.abs(Q).max()
    a, b = solve_dare(A, B, Qa, R), solve_dare(A, B, Q, R)
    tol = dare_gain_tolerance(A, B, Q, R, [a.P, b.P])
    np.testing.assert_allclose(a.K, b.K, rtol=tol, atol=tol * np.abs(b.K).max())


def test_minimal_part_removes_a_cancelled_stable_mode_and_reports_it():
    # (z - 0.9) / ((z - 0.9)(z - 1.05)) plus a second, noise input: the mode at 0.9 is unobservable
    A = np.array([[1.05, 0.0], [0.0, 0.9]])
    B = np.array([[1.0, 0.5], [1.0, 0.2]])
    C = np.array([[1.0, 0.0]])
    mp = minimal_part(A, B, C, Ts=TS, controls=1, what="a test plant")
    assert mp.removed == 1 and mp.A.shape == (1, 1) and mp.n_unstable == 1
    assert mp.A[0, 0] == pytest.approx(1.05, rel=1e-12)
    assert mp.to_dict()["removed_states"] == 1 and mp.to_dict()["removal_tolerance"] == 1e-9
    # the transfer functions are unchanged
    z = np.exp(1j * 3.0 * TS)
    full = C @ np.linalg.solve(z * np.eye(2) - A, B)
    red = mp.C @ np.linalg.solve(z * np.eye(1) - mp.A, mp.B)
    np.testing.assert_allclose(red, full, rtol=1e-10)


def test_minimal_part_keeps_a_minimal_plant_as_it_is():
    A = np.array([[1.05, 0.1], [0.0, 0.9]])
    B = np.array([[1.0], [1.0]])
    C = np.array([[1.0, 1.0]])
    mp = minimal_part(A, B, C, Ts=TS)
    assert mp.removed == 0 and mp.A is A or np.array_equal(mp.A, A)
    assert 0 < mp.smallest_hsv_kept <= 1


def test_an_unstable_mode_the_input_cannot_reach_is_refused_before_any_riccati_equation():
    A = np.diag([1.05, 0.9])
    B = np.array([[0.0, 1.0], [1.0, 0.0]])  # the noise reaches the unstable mode, the control does not
    C = np.array([[1.0, 1.0]])
    with pytest.raises(sysid.NumericalError, match=r"the tilt model: its unstable mode z = 1\.05 .* nearly not reach"):
        minimal_part(A, B, C, Ts=TS, controls=1, what="the tilt model")


def test_pbh_measures_of_a_known_structure():
    A = np.diag([1.05, 0.9, 0.3])
    B = np.array([[1.0], [0.0], [1.0]])
    C = np.array([[1.0, 1.0, 0.0]])
    found = {round(m.z.real, 2): m for m in modes(A, B, C, Ts=TS)}
    assert found[0.9].controllability < 1e-15 and found[0.3].observability < 1e-15
    assert found[1.05].controllability > 1e-3 and found[1.05].observability > 1e-3
    assert found[1.05].frequency == pytest.approx(np.log(1.05) / TS)


def test_pbh_measures_do_not_depend_on_the_input_and_output_units():
    """The hostile tester: a tilt model's B x 1e12 was called 'nearly uncontrollable' (the units of u)."""
    A = np.diag([1.05, 0.9, 0.3])
    B = np.array([[1.0], [0.5], [1.0]])
    C = np.array([[1.0, 1.0, 0.2]])
    base = [(m.controllability, m.observability) for m in modes(A, B, C)]
    for k in (1e-12, 1e12):
        np.testing.assert_allclose([(m.controllability, m.observability) for m in modes(A, k * B, C / k)], base,
                                   rtol=1e-9)
