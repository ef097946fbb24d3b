"""The simulated cell's default templates (``default_synthetic_templates``): shapes from 8 runs per
class, accept region calibrated on separate good runs, so good holes pass at about alpha and
every fault class is still rejected."""
import math

import numpy as np

from models.screw_sizes import SCREW_SIZES
from quality.process_model import (FAULT_TO_CLASS, ProcessParams, ScrewCase, cross_thread_limit_mm, good_curves,
                                   simulate_tightening)
from quality.templates import SYNTHETIC_CALIBRATION_RUNS, default_synthetic_templates
from quality.verdict import classify_curve

SIZES = tuple(SCREW_SIZES)


def test_default_templates_pass_fresh_good_runs_and_reject_every_fault():
    T = default_synthetic_templates(SIZES, seed=0)
    n, fr_total = 60, 0
    for k, size in enumerate(SIZES):
        ts = T[size]
        assert ts.acceptance["n"] == SYNTHETIC_CALIBRATION_RUNS and "split" in ts.acceptance["method"]
        # fresh good runs under varied conditions (other seeds than the calibration's)
        fr = sum(classify_curve(c, ts).label != "ok" for c in good_curves(size, n, np.random.default_rng([77, k])))
        # binomial tolerance around a 2 % false-reject rate: mean + 3 sd on 60 runs
        assert fr <= 2 + 3 * math.sqrt(n * 0.02 * 0.98), (size, fr)
        fr_total += fr
        rng = np.random.default_rng([78, k])
        for fault in FAULT_TO_CLASS:
            if fault is None:
                continue
            for i in range(6):
                c = simulate_tightening(ScrewCase(size, fault, f"f{i}"), 0.0, rng, ProcessParams(), 0.002)
                assert classify_curve(c, ts).label != "ok", (size, fault, i)
        # the cell's own screwdriver: nominal parameters, lateral error inside the self-centring limit
        for i in range(10):
            c = simulate_tightening(ScrewCase(size, None, f"h{i}"), float(rng.uniform(0, 0.8)) * cross_thread_limit_mm(size),
                                    rng, ProcessParams(), 0.002)
            assert classify_curve(c, ts).label == "ok", (size, i)
    N = n * len(SIZES)
    assert fr_total <= 0.02 * N + 3 * math.sqrt(N * 0.02 * 0.98), fr_total


def test_fitted_and_cached_templates_judge_alike(tmp_path, monkeypatch):
    """A run that fits the cell's templates and a run that reads them from the cache give the
    same distances and p-values to the last bit (the cache file rounds the phases): the
    reproducibility test of the whole run once failed on exactly this."""
    monkeypatch.setenv("SCREWCELL_CACHE_DIR", str(tmp_path))
    from quality.process_model import synthetic_curves
    from quality.templates import default_synthetic_templates
    from quality.verdict import classify_curve

    fitted = default_synthetic_templates(("M3",), seed=1)["M3"]
    assert list(tmp_path.glob("synthetic-M3-*.json")), "the cache file was written"
    cached = default_synthetic_templates(("M3",), seed=1)["M3"]
    for c in synthetic_curves("M3", 2, np.random.default_rng(5)):
        a, b = classify_curve(c, fitted), classify_curve(c, cached)
        assert a.distances == b.distances and a.p_value == b.p_value and a.label == b.label
