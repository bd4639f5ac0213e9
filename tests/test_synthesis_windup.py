"""The anti-windup demonstration's metrics of a run that diverged (the hostile tester's crash: a NaN
peak duty made analysis.json invalid JSON)."""

import json

import numpy as np

from sysid.synthesis.windup import _peak


def test_peak_duty_is_over_the_finite_samples_and_never_nan():
    u = np.array([1.0, -7.5, 3.0, np.nan, np.inf, np.nan])
    assert _peak(u, 50.0) == 7.5  # the samples before the state overflowed
    assert _peak(np.full(4, np.nan), 50.0) == 50.0  # nothing finite: it sat at the limit
    json.dumps({"peak_u": _peak(u, 50.0)}, allow_nan=False)
