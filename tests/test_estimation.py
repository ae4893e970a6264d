"""The hot-path filter against the filterpy reference (issue 3: equal to 1e-9 after convergence)."""

import numpy as np
import pytest

from hil.estimation.kalman import FusedRateFilter, RateKalmanFilter


@pytest.mark.parametrize("rate_only", [False, True])
@pytest.mark.parametrize("dt,q", [(1e-3, 1e9), (2e-4, 1e9), (1e-3, 125000.0), (5e-4, 750.0)])
def test_hot_path_form_equals_filterpy(dt, q, rate_only):
    rng = np.random.default_rng(3)
    ref = RateKalmanFilter(dt, q, 0.0054, 58.25, rate_only=rate_only)
    fast = FusedRateFilter(dt, q, 0.0054, 58.25, rate_only=rate_only)
    t = np.arange(6000) * dt
    rate = 0.3 * np.sin(2 * np.pi * 3 * t) + 1e-3 * rng.standard_normal(t.size)
    accel = 0.3 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t) + 0.13 * rng.standard_normal(t.size)
    valid = rng.uniform(size=t.size) > 0.05  # some ticks with a saturated array
    worst = 0.0
    for k in range(t.size):
        ref.step(rate[k], accel[k], bool(valid[k]))
        fast.step(rate[k], accel[k], bool(valid[k]))
        if k > 1000:  # after convergence
            for a, b, scale in ((fast.rate, ref.rate, 0.3), (fast.accel, ref.accel, 6.0)):
                worst = max(worst, abs(a - b) / scale)
    assert worst < 1e-9
