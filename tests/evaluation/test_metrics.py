"""Metric definitions against hand-computed values."""
import math

import numpy as np

from aina_pipe.metrics import wilson_interval


def test_wilson_interval_known_values():
    # z = 1.96: 0/10 -> (0, 0.2775); 47/50 -> (0.8378, 0.9794) (Wilson 1927, as in the tables)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and math.isclose(hi, 0.2775, abs_tol=1e-4)
    lo, hi = wilson_interval(47, 50)
    assert math.isclose(lo, 0.8378, abs_tol=1e-4) and math.isclose(hi, 0.9794, abs_tol=1e-4)
    # symmetric around 1/2 and narrowing with n
    a, b = wilson_interval(5, 10)
    assert math.isclose(a, 1 - b, abs_tol=1e-12)
    assert np.diff(wilson_interval(50, 100)) < np.diff(wilson_interval(5, 10))
    assert wilson_interval(0, 0) == (0.0, 1.0)
