"""The leave-one-out estimate of the false-reject rate (quality/expected_rejects.py), against
what it estimates: the rate at which fresh good runs fall outside the region of n - 1 taught
runs. Exchangeability makes the two equal in expectation (the left-out run is a fresh run to its
companions), so over many taught sets their means agree within sampling error."""
import math

import numpy as np
import pytest

from quality import conformal
from models.intervals import wilson_interval as wilson
from quality.expected_rejects import expected_false_reject, outside, sentence


def taught(rng, n):
    d = np.abs(rng.normal(0.0, 0.1, n))                         # shape distances (leave-one-out)
    F = np.column_stack([rng.normal(2.0, 0.02, n), rng.normal(900.0, 60.0, n), rng.normal(200.0, 15.0, n)])
    return d, F


def test_the_estimate_is_the_fresh_run_rate_of_n_minus_1_runs():
    rng = np.random.default_rng(7)
    n, sets, fresh = 16, 150, 60
    est, meas = [], []
    for _ in range(sets):
        d, F = taught(rng, n)
        acc = conformal.calibrate(d, F, threshold_Nm=1.7, snug_Nm=1.0)
        est.append(expected_false_reject(acc)[0])
        # the rate it estimates: fresh runs against n - 1 of the taught runs
        rest = conformal.calibrate(d[1:], F[1:], threshold_Nm=1.7, snug_Nm=1.0)
        dn, Fn = taught(rng, fresh)
        meas.append(np.mean([outside(rest, dn[j], Fn[j], rest["alpha"]) for j in range(fresh)]))
    est, meas = np.array(est), np.array(meas)
    se = math.hypot(est.std(ddof=1), meas.std(ddof=1)) / math.sqrt(sets)
    assert 0.05 < meas.mean() < 0.6                     # a rate that can be told apart from 0
    assert abs(est.mean() - meas.mean()) < 3.0 * se, (est.mean(), meas.mean(), se)


def test_more_good_runs_fewer_expected_rejects_and_the_sentence():
    rng = np.random.default_rng(3)
    small = conformal.calibrate(*taught(rng, 8), threshold_Nm=1.7, snug_Nm=1.0)
    large = conformal.calibrate(*taught(rng, 400), threshold_Nm=1.7, snug_Nm=1.0)
    fr_s, k_s, n_s = expected_false_reject(small)
    fr_l, k_l, n_l = expected_false_reject(large)
    assert (n_s, n_l) == (8, 100) and fr_s > fr_l       # 100 of the 400 left out in turn
    assert fr_l <= 0.03          # alpha 0.01 over four tests is attainable with 400 runs: about alpha
    assert f"{k_s} of 8 taught good runs" in sentence(small)


def test_wilson_by_hand():
    # 0 of 10: upper limit z^2 / (n + z^2) = 3.8416 / 13.8416
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(3.8416 / 13.8416, rel=1e-4)
    lo, hi = wilson(5, 10)
    assert lo == pytest.approx(1 - hi, abs=1e-12) and 0.23 < lo < 0.24


def test_too_few_runs_say_so():
    acc = conformal.calibrate(np.array([0.1, 0.2]), np.array([[2.0, 900.0], [2.1, 950.0]]), threshold_Nm=1.7)
    assert math.isnan(expected_false_reject(acc)[0])
    assert "too few" in sentence(acc)
