"""The structured singular value (``sysid.analysis.mu``) against known answers.

Every check is against a closed form or a theorem: mu of one block is ``|M|`` (one full block:
``sigma_max``), of a diagonal matrix ``max |M_ii|``, of a rank-one ``a b^H`` ``sum |a_i b_i|``;
Doyle's theorem that the D-scaling bound is mu for at most three blocks (so the independent lower
bound must meet it); mu's invariances; and, over frequency, an analytic resonance peak and a
closed loop that the returned perturbation puts on the stability boundary.  Each bound is also
checked by its own certificate: ``sigma_max(D M D^-1)`` for the returned ``D``,
``det(I - M Delta) = 0`` with ``||Delta|| = 1/mu`` for the returned ``Delta``.  Timing is
measured by ``bench/mu.py``, not here.
"""

import json

import control
import numpy as np
import pytest

from sysid.analysis import LowerBound, MuResult, UpperBound, mu_frequency, mu_lower, mu_upper
from sysid.errors import InputError, OptionError


def random_complex(rng, shape, spread=2.0):
    """Complex Gaussian entries with log-normal magnitudes (badly scaled on purpose)."""
    M = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    return M * np.exp(spread * rng.standard_normal(shape))


def block_norm(Delta, blocks):
    """Largest spectral norm of the diagonal blocks, and the largest entry off them."""
    out, start, off = 0.0, 0, np.abs(Delta).copy()
    for k in blocks:
        sl = slice(start, start + k)
        out = max(out, np.linalg.norm(Delta[sl, sl], 2))
        off[sl, sl] = 0.0
        start += k
    return out, off.max()


def assert_certificates(M, up, lo, blocks=None):
    """The upper bound is sigma_max(D M D^-1) for its D (block-scalar, positive); the lower bound's
    Delta is block diagonal with ||Delta|| = 1/mu and det(I - M Delta) = 0; lower <= upper."""
    n = M.shape[0]
    blocks = (1,) * n if blocks is None else blocks
    d = np.diag(up.D)
    assert np.all(d.real > 0) and np.all(d.imag == 0) and np.allclose(up.D, np.diag(d))
    start = 0
    for k in blocks:
        assert np.all(d[start:start + k] == d[start])
        start += k
    assert up.mu == pytest.approx(np.linalg.norm(up.D @ M @ np.linalg.inv(up.D), 2), rel=1e-12)
    norm, off = block_norm(lo.Delta, blocks)
    assert off == 0.0
    assert norm == pytest.approx(1 / lo.mu, rel=1e-12)
    # det(I - M Delta) = 0: the smallest singular value at round-off, relative to ||M Delta||
    assert abs(np.linalg.det(np.eye(n) - M @ lo.Delta)) < 1e-8 * max(1.0, np.linalg.norm(M @ lo.Delta, 2)) ** n
    assert lo.mu <= up.mu * (1 + 1e-12)


# --------------------------------------------------------------------------- closed forms


def test_one_scalar_block_is_the_modulus():
    """One complex scalar block: mu = |M| exactly, Delta = 1/M."""
    M = np.array([[3.0 - 4.0j]])
    up, lo = mu_upper(M), mu_lower(M)
    assert isinstance(up, UpperBound) and isinstance(lo, LowerBound)
    assert up.mu == pytest.approx(5.0, rel=1e-15) and lo.mu == pytest.approx(5.0, rel=1e-15)
    assert lo.Delta[0, 0] == pytest.approx(1 / (3.0 - 4.0j), rel=1e-14)
    assert_certificates(M, up, lo)


def test_one_full_block_is_the_largest_singular_value():
    """One full complex 3 x 3 block: mu = sigma_max(M) (the unstructured case); Delta is rank one."""
    rng = np.random.default_rng(1)
    M = random_complex(rng, (3, 3), spread=0.5)
    smax = np.linalg.norm(M, 2)
    up, lo = mu_upper(M, (3,)), mu_lower(M, (3,))
    assert up.mu == pytest.approx(smax, rel=1e-14) and lo.mu == pytest.approx(smax, rel=1e-12)
    assert np.linalg.matrix_rank(lo.Delta, tol=1e-10 / smax) == 1
    assert_certificates(M, up, lo, (3,))


def test_diagonal_matrix_is_the_largest_diagonal_modulus():
    """Diagonal M, scalar blocks: every D commutes, mu = max |M_ii| (both bounds)."""
    M = np.diag([0.5 + 0.2j, -2.0, 1.0j, 1.5 - 1.5j])
    truth = np.abs(np.diag(M)).max()
    up, lo = mu_upper(M), mu_lower(M)
    assert up.mu == pytest.approx(truth, rel=1e-14) and lo.mu == pytest.approx(truth, rel=1e-14)
    assert_certificates(M, up, lo)


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_rank_one_is_the_sum_of_products(n):
    """M = a b^H with scalar blocks: mu = sum |a_i b_i| (Cauchy-Schwarz with d_i^2 = |b_i|/|a_i|);
    the bounds coincide for any number of blocks."""
    rng = np.random.default_rng(10 + n)
    a, b = random_complex(rng, n, 1.0), random_complex(rng, n, 1.0)
    M = np.outer(a, b.conj())
    truth = np.sum(np.abs(a * b))
    up, lo = mu_upper(M), mu_lower(M)
    assert up.mu == pytest.approx(truth, rel=1e-10) and lo.mu == pytest.approx(truth, rel=1e-10)
    assert_certificates(M, up, lo)


def test_rank_one_with_full_blocks():
    """M = a b^H with blocks (1, 2, 3): mu = sum_j ||a_j|| ||b_j|| over the blocks."""
    rng = np.random.default_rng(5)
    blocks = (1, 2, 3)
    a, b = random_complex(rng, 6, 0.5), random_complex(rng, 6, 0.5)
    M = np.outer(a, b.conj())
    cuts = np.cumsum((0,) + blocks)
    truth = sum(np.linalg.norm(a[i:j]) * np.linalg.norm(b[i:j]) for i, j in zip(cuts[:-1], cuts[1:]))
    up, lo = mu_upper(M, blocks), mu_lower(M, blocks)
    assert up.mu == pytest.approx(truth, rel=1e-10) and lo.mu == pytest.approx(truth, rel=1e-10)
    assert_certificates(M, up, lo, blocks)


def test_docstring_example_two_by_two():
    """[[1, 4], [1, 1]]: D = diag(1, 2) balances it to [[1, 2], [2, 1]], mu = 3 = rho(M)."""
    M = np.array([[1.0, 4.0], [1.0, 1.0]])
    up, lo = mu_upper(M), mu_lower(M)
    assert up.mu == pytest.approx(3.0, rel=1e-14) and lo.mu == pytest.approx(3.0, rel=1e-14)
    assert np.allclose(np.diag(up.D), [1.0, 2.0], rtol=1e-10)


# --------------------------------------------------------------------------- Doyle: the gap closes


@pytest.mark.parametrize("n", [2, 3])
def test_random_cases_bounds_meet_for_up_to_three_scalar_blocks(n):
    """20 seeded random badly scaled n x n cases: for n <= 3 blocks D-scaling is exact (Doyle), so
    the power-iteration lower bound must meet the upper bound (gap < 1e-6 relative), each bound
    with its certificate."""
    rng = np.random.default_rng(100 + n)
    Ms = random_complex(rng, (20, n, n))
    up, lo = mu_upper(Ms), mu_lower(Ms, seed=3)
    assert up.mu.shape == (20,) and up.D.shape == (20, n, n) and lo.Delta.shape == (20, n, n)
    assert np.all(lo.mu <= up.mu * (1 + 1e-12))
    assert np.all((up.mu - lo.mu) / up.mu < 1e-6)
    for k in range(20):
        assert_certificates(Ms[k], UpperBound(up.mu[k], up.D[k]), LowerBound(lo.mu[k], lo.Delta[k]))


def test_power_iteration_alone_meets_the_upper_bound():
    """The Packard-Doyle iteration from random starts only (no start from the scaled singular
    vectors) reaches the same mu on 20 seeded 3 x 3 cases: the two bounds are found independently."""
    rng = np.random.default_rng(7)
    Ms = random_complex(rng, (20, 3, 3), spread=1.0)
    up = mu_upper(Ms)
    lo = mu_lower(Ms, seed=1, starts=6, max_iter=400, scaled_start=False)
    assert np.all((up.mu - lo.mu) / up.mu < 1e-6)


@pytest.mark.parametrize("blocks", [(1, 2), (2, 2), (1, 1, 2)])
def test_random_cases_bounds_meet_for_three_or_fewer_full_blocks(blocks):
    """Full complex blocks, at most three (2S + F <= 3 with no repeated scalars): exact, so the
    bounds meet on 10 seeded cases."""
    rng = np.random.default_rng(sum(blocks) * 10 + len(blocks))
    n = sum(blocks)
    Ms = random_complex(rng, (10, n, n), spread=1.0)
    up, lo = mu_upper(Ms, blocks), mu_lower(Ms, blocks)
    assert np.all((up.mu - lo.mu) / up.mu < 1e-6)
    for k in range(10):
        assert_certificates(Ms[k], UpperBound(up.mu[k], up.D[k]), LowerBound(lo.mu[k], lo.Delta[k]), blocks)


def test_four_blocks_bracket_mu_with_certificates():
    """Four scalar blocks: D-scaling may exceed mu (here one seeded case has a genuine gap of
    3.6e-4, confirmed by brute-force maximisation of rho(QM) over phases), but both bounds stay
    certified and the scaled upper bound is no worse than the optimum from 5 random D."""
    rng = np.random.default_rng(1)
    Ms = random_complex(rng, (12, 4, 4))
    up, lo = mu_upper(Ms), mu_lower(Ms)
    for k in range(12):
        assert_certificates(Ms[k], UpperBound(up.mu[k], up.D[k]), LowerBound(lo.mu[k], lo.Delta[k]))
        for _ in range(5):
            D = np.diag(np.exp(rng.standard_normal(4)))
            assert up.mu[k] <= np.linalg.norm(D @ Ms[k] @ np.linalg.inv(D), 2) * (1 + 1e-12)


def test_stack_equals_one_matrix_at_a_time():
    """A stack gives what each matrix gives alone (the upper bound; the lower bound's value)."""
    rng = np.random.default_rng(4)
    Ms = random_complex(rng, (5, 3, 3))
    up, lo = mu_upper(Ms), mu_lower(Ms)
    for k in range(5):
        assert mu_upper(Ms[k]).mu == pytest.approx(up.mu[k], rel=1e-12)
        assert mu_lower(Ms[k]).mu == pytest.approx(lo.mu[k], rel=1e-9)


# --------------------------------------------------------------------------- invariances


def test_invariances():
    """mu(alpha M) = |alpha| mu(M); mu(D M D^-1) = mu(M) for the structure's positive D; mu(U M) =
    mu(M U) = mu(M) for a diagonal unitary U: both bounds unchanged (3 scalar blocks: exact)."""
    rng = np.random.default_rng(8)
    M = random_complex(rng, (3, 3), spread=1.0)
    ref = mu_upper(M).mu
    assert mu_lower(M).mu == pytest.approx(ref, rel=1e-10)
    alpha = -2.5 + 1.0j
    D = np.diag(np.exp(rng.standard_normal(3)))
    U = np.diag(np.exp(1j * rng.uniform(0, 2 * np.pi, 3)))
    for X, scale in [(alpha * M, abs(alpha)), (D @ M @ np.linalg.inv(D), 1.0), (U @ M, 1.0), (M @ U, 1.0)]:
        assert mu_upper(X).mu == pytest.approx(scale * ref, rel=1e-10)
        assert mu_lower(X).mu == pytest.approx(scale * ref, rel=1e-10)


def test_full_block_invariance_under_block_unitary():
    """Blocks (1, 2): a block-diagonal unitary U = diag(e^{j t}, V) leaves mu unchanged."""
    rng = np.random.default_rng(9)
    M = random_complex(rng, (3, 3), spread=1.0)
    V, _ = np.linalg.qr(random_complex(rng, (2, 2), spread=0.0))
    U = np.zeros((3, 3), complex)
    U[0, 0], U[1:, 1:] = np.exp(0.7j), V
    ref = mu_upper(M, (1, 2)).mu
    assert mu_upper(U @ M, (1, 2)).mu == pytest.approx(ref, rel=1e-10)
    assert mu_lower(U @ M, (1, 2)).mu == pytest.approx(ref, rel=1e-10)


# --------------------------------------------------------------------------- safety


def test_zero_mu_and_reducible_matrix():
    """Strictly triangular M: no structured perturbation makes I - M Delta singular (mu = 0); the
    lower bound is 0 with an all-NaN Delta, the upper bound tends to 0 as D grows (|log d| capped
    at 30: below 1e-6 here, 1e-13 for 2 x 2)."""
    M = np.array([[0.0, 1.0, 2.0], [0.0, 0.0, 3.0], [0.0, 0.0, 0.0]])
    up, lo = mu_upper(M), mu_lower(M)
    assert lo.mu == 0.0 and np.all(np.isnan(lo.Delta))
    assert 0.0 <= up.mu < 1e-6
    assert up.mu == pytest.approx(np.linalg.norm(up.D @ M @ np.linalg.inv(up.D), 2), rel=1e-12)
    assert mu_upper(M[:2, :2]).mu < 1e-12
    zero = np.zeros((2, 2))
    assert mu_upper(zero).mu == 0.0 and mu_lower(zero).mu == 0.0


def test_fallback_is_a_verified_diagonal_bound():
    """With no iterations and no scaled start, the lower bound falls back to max |M_ii| with its
    one-block Delta: smaller than mu but certified."""
    rng = np.random.default_rng(12)
    M = random_complex(rng, (3, 3), spread=1.0)
    lo = mu_lower(M, max_iter=0, scaled_start=False)
    assert lo.mu == pytest.approx(np.abs(np.diag(M)).max(), rel=1e-14)
    assert_certificates(M, mu_upper(M), lo)


def test_deterministic_for_a_seed():
    """Same seed, same result to the bit; another seed still a certified bound of the same value."""
    rng = np.random.default_rng(13)
    M = random_complex(rng, (3, 3))
    a, b = mu_lower(M, seed=5, scaled_start=False), mu_lower(M, seed=5, scaled_start=False)
    assert a.mu == b.mu and np.array_equal(a.Delta, b.Delta)
    c = mu_lower(M, seed=6)
    assert c.mu == pytest.approx(mu_upper(M).mu, rel=1e-6)


def test_input_errors_name_the_argument_and_shape():
    """Bad input: InputError (a ValueError) naming the argument and the shapes; bad options:
    OptionError."""
    with pytest.raises(InputError, match=r"M must be a square matrix of shape \(n, n\).*got shape \(2, 3\)"):
        mu_upper(np.ones((2, 3)))
    with pytest.raises(InputError, match=r"got shape \(2, 2, 2, 2\)"):
        mu_lower(np.ones((2, 2, 2, 2)))
    with pytest.raises(InputError, match="blocks must be positive block sizes summing to M's size 3"):
        mu_upper(np.eye(3), (1, 1))
    with pytest.raises(InputError, match="blocks"):
        mu_upper(np.eye(3), (1, 0, 2))
    with pytest.raises(InputError, match="finite"):
        mu_lower(np.array([[1.0, np.nan], [0.0, 1.0]]))
    with pytest.raises(ValueError):
        mu_upper(np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(OptionError, match="seed"):
        mu_lower(np.eye(2), seed="x")
    with pytest.raises(OptionError, match="starts"):
        mu_lower(np.eye(2), starts=-1)
    with pytest.raises(OptionError, match="scaled_start"):
        mu_lower(np.eye(2), scaled_start="yes")
    with pytest.raises(TypeError):
        mu_lower(np.eye(2), None, 3)  # options are keyword-only


# --------------------------------------------------------------------------- over frequency


def test_resonance_peak_and_band_edges_against_closed_form():
    """One block, M(s) = k / (s^2 + 2 zeta w0 s + w0^2): mu = |M(jw)|; the coarse grid's peak is
    refined to the analytic one (w_r = w0 sqrt(1 - 2 zeta^2), |M| = k / (2 zeta sqrt(1 - zeta^2)
    w0^2)) and the band |M| >= 1 to the roots of (w0^2 - w^2)^2 + (2 zeta w0 w)^2 = k^2."""
    w0, zeta, k = 10.0, 0.02, 8.0
    sys = control.tf([k], [1.0, 2 * zeta * w0, w0 ** 2])
    res = mu_frequency(sys, np.geomspace(0.1, 1000, 40))
    peak = k / (2 * zeta * np.sqrt(1 - zeta ** 2) * w0 ** 2)
    assert res.peak_upper == pytest.approx(peak, rel=1e-9)
    assert res.peak_lower == pytest.approx(peak, rel=1e-9)
    assert res.peak_frequency == pytest.approx(w0 * np.sqrt(1 - 2 * zeta ** 2), rel=1e-4)
    # band edges: w^4 - (2 - 4 zeta^2) w0^2 w^2 + w0^4 - k^2 = 0
    b = (2 - 4 * zeta ** 2) * w0 ** 2
    roots = np.sqrt((b + np.array([-1, 1]) * np.sqrt(b ** 2 - 4 * (w0 ** 4 - k ** 2))) / 2)
    assert len(res.bands) == 1
    assert res.bands[0] == pytest.approx(tuple(roots), rel=1e-5)
    assert res.robust_margin == pytest.approx(1 / peak, rel=1e-9)
    assert res.robustly_stable is False and res.nominal_stable is True
    assert res.summary().startswith("not robustly stable: mu >= 1 between")
    # without refinement the grid misses the peak
    coarse = mu_frequency(sys, np.geomspace(0.1, 1000, 40), refine=False)
    assert coarse.peak_upper < 0.9 * peak and coarse.omega.size == 40


def discrete_plant(Ts=0.01):
    """A stable 2-input 2-output discrete state space (two lightly damped modes)."""
    rng = np.random.default_rng(21)
    blocks = []
    for r, th in [(0.97, 0.3), (0.9, 1.2)]:
        blocks.append(r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]))
    A = np.zeros((4, 4))
    A[:2, :2], A[2:, 2:] = blocks
    T = rng.standard_normal((4, 4))
    A = T @ A @ np.linalg.inv(T)
    B, C = rng.standard_normal((4, 2)), 0.1 * rng.standard_normal((2, 4))
    D = 0.1 * rng.standard_normal((2, 2))
    return A, B, C, D


def test_closed_loop_with_the_destabilising_delta_has_a_pole_on_the_unit_circle():
    """Discrete 2 x 2 M(z) = C (zI - A)^-1 B + D seen by two scalar blocks: the lower bound's Delta
    (||Delta|| = 1/peak_lower) closes the loop w = Delta v with A_cl = A + B Delta (I - D
    Delta)^-1 C, which must have an eigenvalue at e^{j w* Ts} (to 1e-6)."""
    Ts = 0.01
    A, B, C, D = discrete_plant(Ts)
    P = control.ss(A, B, C, D, dt=Ts)
    res = mu_frequency(P, np.geomspace(0.05, np.pi / Ts, 120))
    assert isinstance(res, MuResult)
    assert res.peak_lower == pytest.approx(res.peak_upper, rel=1e-6)
    Delta, ws = res.delta, res.delta_frequency
    assert np.count_nonzero(Delta - np.diag(np.diag(Delta))) == 0
    assert np.abs(np.diag(Delta)) == pytest.approx(np.full(2, 1 / res.peak_lower), rel=1e-10)
    A_cl = A + B @ Delta @ np.linalg.solve(np.eye(2) - D @ Delta, C)
    z = np.exp(1j * ws * Ts)
    assert np.min(np.abs(np.linalg.eigvals(A_cl) - z)) < 1e-6
    # the same interconnection as a callable and as samples gives the same bounds
    Mw = lambda w: C @ np.linalg.solve(np.exp(1j * w * Ts) * np.eye(4) - A, B) + D  # noqa: E731
    grid = np.geomspace(0.05, np.pi / Ts, 30)
    by_call = mu_frequency(Mw, grid, refine=False)
    by_samples = mu_frequency(np.array([Mw(w) for w in grid]), grid, refine=False)
    by_system = mu_frequency(P, grid, refine=False)
    assert np.allclose(by_call.upper, by_system.upper, rtol=1e-10)
    assert np.allclose(by_samples.lower, by_system.lower, rtol=1e-10)
    assert by_call.nominal_stable is None and by_system.nominal_stable is True


def test_verdicts_and_json():
    """Scaling M by 1/(2 peak) gives 'robustly stable ... up to 2 times the weights'; by 2/peak
    'not robustly stable'; the dict is JSON-able and holds Delta as real and imaginary parts."""
    Ts = 0.01
    A, B, C, D = discrete_plant(Ts)
    grid = np.geomspace(0.05, np.pi / Ts, 100)
    peak = mu_frequency(control.ss(A, B, C, D, dt=Ts), grid).peak_upper
    safe = mu_frequency(control.ss(A, B, C / (2 * peak), D / (2 * peak), dt=Ts), grid)
    assert safe.robustly_stable is True and safe.bands == ()
    assert safe.robust_margin == pytest.approx(2.0, rel=1e-6)
    assert safe.summary().startswith("robustly stable for every perturbation up to 2 times the weights")
    bad = mu_frequency(control.ss(A, B, 2 * C / peak, 2 * D / peak, dt=Ts), grid)
    assert bad.robustly_stable is False and len(bad.bands) >= 1
    lo, hi = bad.bands[0]
    assert lo < bad.peak_frequency < hi
    d = json.loads(json.dumps(bad.to_dict()))
    assert d["peak_upper"] == bad.peak_upper and d["bands"][0] == [lo, hi]
    assert np.allclose(np.array(d["delta"]["real"]) + 1j * np.array(d["delta"]["imag"]), bad.delta)
    assert d["summary"].startswith("not robustly stable")
    unstable = mu_frequency(control.ss(np.diag([1.2, 0.5]), np.eye(2), 0.01 * np.eye(2), 0, dt=Ts), grid)
    assert unstable.nominal_stable is False and unstable.robustly_stable is False
    assert "nominal interconnection M is unstable" in unstable.summary()


def test_one_full_block_over_frequency_is_the_peak_gain():
    """One full 2 x 2 block: mu(M(z)) = sigma_max(M(z)), so the refined peak of a 60-point grid is
    the H-infinity norm: the maximum of sigma_max over a dense 40,000-point grid (to 1e-6, and
    not below it by more than the dense grid's own error)."""
    Ts = 0.01
    A, B, C, D = discrete_plant(Ts)
    P = control.ss(A, B, C, D, dt=Ts)
    res = mu_frequency(P, np.geomspace(0.05, np.pi / Ts, 60), (2,))
    dense = np.geomspace(0.05, np.pi / Ts, 40000)
    z = np.exp(1j * dense * Ts)
    G = C @ np.linalg.solve(z[:, None, None] * np.eye(4) - A, np.broadcast_to(B, (z.size, 4, 2))) + D
    hinf = np.linalg.norm(G, 2, axis=(1, 2)).max()
    assert res.peak_upper == pytest.approx(hinf, rel=1e-6) and res.peak_upper >= hinf * (1 - 1e-9)
    assert res.peak_lower == pytest.approx(res.peak_upper, rel=1e-9)
    assert res.blocks == (2,)


def test_frequency_results_are_deterministic_and_read_only():
    """The same seed (an int or the same SeedSequence twice) gives the same result to the bit; the
    result's arrays cannot be written."""
    Ts = 0.01
    P = control.ss(*discrete_plant(Ts), dt=Ts)
    grid = np.geomspace(0.05, np.pi / Ts, 40)
    ss = np.random.SeedSequence(17)
    a, b = mu_frequency(P, grid, seed=ss), mu_frequency(P, grid, seed=ss)
    c = mu_frequency(P, grid, seed=17)
    for r in (b, c):
        assert np.array_equal(a.omega, r.omega) and np.array_equal(a.lower, r.lower)
        assert np.array_equal(a.delta, r.delta)
    with pytest.raises(ValueError):
        a.upper[0] = 0.0


def test_frequency_input_errors():
    """mu_frequency's own input checks: omega, Nyquist, squareness, callable shapes, samples."""
    Ts = 0.01
    A, B, C, D = discrete_plant(Ts)
    P = control.ss(A, B, C, D, dt=Ts)
    with pytest.raises(InputError, match="strictly increasing"):
        mu_frequency(P, [1.0, 0.5])
    with pytest.raises(InputError, match=r"shape \(k,\)"):
        mu_frequency(P, np.ones((2, 2)))
    with pytest.raises(InputError, match="Nyquist"):
        mu_frequency(P, [1.0, 1000.0])
    with pytest.raises(InputError, match="square"):
        mu_frequency(control.ss(A, B, C[:1], D[:1], dt=Ts), [1.0, 2.0])
    with pytest.raises(InputError, match=r"shape \(2, 2\) at every frequency"):
        mu_frequency(lambda w: np.eye(2) if w < 1.5 else np.eye(3), [1.0, 2.0], refine=False)
    with pytest.raises(InputError, match=r"must have shape \(2, n, n\)"):
        mu_frequency(np.ones((3, 2, 2)), [1.0, 2.0], refine=False)
    with pytest.raises(OptionError, match="refine=True needs M evaluable"):
        mu_frequency(np.ones((2, 2, 2)), [1.0, 2.0])
    with pytest.raises(InputError, match="finite"):
        mu_frequency(lambda w: np.array([[np.inf if w == 2.0 else 1.0]]), [1.0, 2.0], refine=False)
    with pytest.raises(InputError, match="pole at omega = 0"):
        mu_frequency(control.ss([[0.0]], [[1.0]], [[1.0]], 0), [0.0, 1.0])
