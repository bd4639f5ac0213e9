"""IOData: the array layout rule and its errors."""

import numpy as np
import pytest

from sysid import DataError, IOData


def test_siso_and_mimo_layout():
    d = IOData(y=np.zeros(10), u=np.ones((10, 2)), Ts=0.005)
    assert (d.ny, d.nu, d.N, d.n_experiments) == (1, 2, 10, 1)
    assert d.y.shape == (10, 1) and d.u.shape == (10, 2)
    assert d.input_names == ("u1", "u2") and d.output_names == ("y",)


def test_multi_experiment_and_merge():
    d = IOData(y=[np.zeros(10), np.zeros(20)], u=[np.ones(10), np.ones(20)], Ts=0.005)
    assert d.n_samples == (10, 20)
    with pytest.raises(DataError, match="ambiguous"):
        d.y
    m = d.merge(IOData(y=np.zeros(5), u=np.zeros(5), Ts=0.005))
    assert m.n_samples == (10, 20, 5)
    assert m.experiment(2).N == 5


def test_mismatched_lengths_are_never_truncated():
    with pytest.raises(DataError, match="y has 10 samples but u has 9"):
        IOData(y=np.zeros(10), u=np.zeros(9), Ts=0.005)


def test_orientation_is_not_guessed():
    # (2, 100) means 2 samples of 100 signals: with y of 100 samples it is a length mismatch
    with pytest.raises(DataError, match="y has 100 samples but u has 2"):
        IOData(y=np.zeros(100), u=np.zeros((2, 100)), Ts=0.005)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(y=np.array([1.0, np.nan]), u=np.zeros(2), Ts=0.005), "NaN or Inf value at sample 1"),
        (dict(y=np.zeros(2), u=np.zeros(2), Ts=0), "Ts must be positive"),
        (dict(y=np.zeros((2, 2, 2)), u=np.zeros(2), Ts=1), "must be 1-D"),
        (dict(y=[np.zeros(2)], u=[np.zeros(2), np.zeros(2)], Ts=1), "1 experiment"),
        (dict(y=np.zeros(2), u=np.zeros(2), Ts=1, input_names=["a", "b"]), "2 name"),
    ],
)
def test_errors_name_the_problem(kw, match):
    with pytest.raises(DataError, match=match):
        IOData(**kw)


def test_arrays_are_read_only_copies():
    y = np.zeros(5)
    d = IOData(y=y, u=np.zeros(5), Ts=1)
    y[0] = 1
    assert d.y[0, 0] == 0
    with pytest.raises(ValueError):
        d.y[0, 0] = 2


def test_subsets_detrending_and_merging_keep_every_field():
    d = IOData(y=[np.arange(10.0), np.arange(20.0)], u=[np.ones((10, 2)), np.ones((20, 2))], Ts=0.01,
               output_names="phi_dot", input_names=("u1", "u2"), output_units="rad/s", input_units=("duty", "duty"),
               experiment_names=("a#0", "a#1"))
    same = ("Ts", "output_names", "input_names", "output_units", "input_units")
    for derived, names in ((d.experiment(1), ("a#1",)), (d.detrend("linear"), ("a#0", "a#1")),
                           (d.merge(d.experiment(0)), ("a#0", "a#1", "a#0"))):
        assert all(getattr(derived, f) == getattr(d, f) for f in same)
        assert derived.experiment_names == names
    np.testing.assert_allclose(d.detrend().outputs[1][:, 0], np.arange(20.0) - 9.5)
    np.testing.assert_array_equal(d.merge(d).outputs[3], d.outputs[1])
    with pytest.raises(DataError, match="cannot merge"):
        d.merge(IOData(y=np.zeros(5), u=np.zeros(5), Ts=0.01))
