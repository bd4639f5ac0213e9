"""sysid.estimate.filters.lfilter against scipy.signal.lfilter (the invariant: bitwise the same)."""

import numpy as np
import pytest
from scipy import signal

from sysid.estimate.filters import lfilter

CASES = {
    "iir": ([0.5, -0.2, 0.1], [1.0, -1.6, 0.64]),
    "iir, a0 != 1": ([0.5, -0.2], [2.0, -1.2, 0.3]),
    "iir, longer b": ([1.0, 0.3, -0.2, 0.05], [1.0, -0.9]),
    "fir": ([0.0, 0.0, 1.5, -0.7], [1.0]),
    "fir, a0 != 1": ([1.0, 2.0], [4.0]),
    "gain": ([3.0], [1.0]),
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("n", [1, 7, 500])
def test_same_bits_as_scipy_with_and_without_initial_state(name, n):
    b, a = CASES[name]
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n)
    assert np.array_equal(lfilter(b, a, x), signal.lfilter(b, a, x))
    assert np.array_equal(lfilter(b, a, x[::-1]), signal.lfilter(b, a, x[::-1]))  # a strided view
    m = max(len(a), len(b)) - 1
    if m:
        zi = rng.standard_normal(m)
        y, zf = lfilter(b, a, x, zi=zi)
        y_ref, zf_ref = signal.lfilter(b, a, x, zi=zi)
        assert np.array_equal(y, y_ref) and np.array_equal(zf, zf_ref)


def test_other_inputs_fall_back_to_scipy():
    x = np.arange(6)  # integers: scipy's own dtype rules apply
    assert np.array_equal(lfilter([1.0, 1.0], [1.0], x), signal.lfilter([1.0, 1.0], [1.0], x))
    X = np.ones((2, 5))
    assert np.array_equal(lfilter([1.0], [1.0, -0.5], X), signal.lfilter([1.0], [1.0, -0.5], X))
