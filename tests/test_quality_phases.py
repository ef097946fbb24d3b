"""Curve-only phases and features: the seating knee, the angle to a threshold torque, the
nearest-template rule across phase counts and the tail of the accept limits (hand calculations)."""
import math

import numpy as np
import pytest

from quality import Curve
from quality.conformal import radius, threshold_angle
from quality.normalise import detect_phases, phase_frechet, seating_knee


def _hockey(level, n_run=800, n_rise=60, seat=1500.0, rng=None):
    """A rundown at ``level`` Nm with ripple, then a linear rise of 0.02 Nm/deg from ``seat``."""
    rng = rng or np.random.default_rng(0)
    a = np.concatenate([np.linspace(0, seat, n_run, endpoint=False), np.linspace(seat, seat + 60, n_rise)])
    t = level + 0.02 * np.maximum(0.0, a - seat) + 0.01 * rng.standard_normal(a.size)
    return a, t


@pytest.mark.parametrize("level", [0.1, 0.3, 0.6])
def test_seating_knee_is_where_the_rise_starts_whatever_the_rundown_level(level):
    a, t = _hockey(level)
    k = int(np.argmax(t))
    assert abs(a[seating_knee(a, t, k)] - 1500.0) <= 3.0          # two samples of 1.0 deg
    step = detect_phases(t, angle=a)
    assert abs(a[np.argmax(step == 1)] - 1500.0) <= 3.0
    # without the angle (old callers): the torque-level rule, which lands on the rise too here
    assert detect_phases(t).max() == 1


def test_free_spin_is_one_phase_with_the_angle_too():
    rng = np.random.default_rng(1)
    a = np.linspace(0, 2000, 900)
    t = 0.2 + 0.02 * rng.standard_normal(a.size)
    assert detect_phases(t, angle=a).max() == 0


def test_threshold_angle_hand_interpolation():
    c = Curve(np.array([0.0, 10.0, 20.0, 30.0, 31.0]), np.array([0.0, 0.5, 1.0, 1.5, 0.2]))
    assert threshold_angle(c, 0.75) == pytest.approx(15.0)
    assert threshold_angle(c, 2.0) == pytest.approx(30.0)         # never reached: angle to the peak
    # the last upward crossing before the peak counts (a rundown bump above it does not)
    c = Curve(np.array([0.0, 5.0, 10.0, 20.0, 30.0]), np.array([0.0, 0.9, 0.2, 0.6, 1.0]))
    assert threshold_angle(c, 0.8) == pytest.approx(25.0)


def test_tail_beyond_the_largest_score_hand_calculation():
    s = np.arange(1.0, 9.0)                     # 8 scores 1..8, alpha 0.01: not attainable
    r, exact = radius(s, 0.01, 0.0)
    assert (r, exact) == (8.0, False)
    # at least 4 exceedances over u = 4: mean excess g = (1+2+3+4)/4 = 2.5
    r, _ = radius(s, 0.01, 1.0)
    assert r == pytest.approx(4.0 + 2.5 * math.log(4 / (8 * 0.01)))
    r, exact = radius(np.arange(1.0, 301.0), 0.01, 1.0)       # attainable: conformal quantile
    assert exact and r == 298.0                                # k = ceil(0.99 * 301) = 298


def test_a_failure_nearer_than_every_good_one_is_not_ok(monkeypatch):
    """Template rule: a failure template of another phase count nearer than every ok template;
    run rule (the default): a taught failure run nearer than every taught good run."""
    from quality import verdict
    from quality.process_model import good_curves, synthetic_curves
    from quality.templates import fit_templates
    from quality.verdict import classify_curve
    monkeypatch.setattr(verdict, "NEAREST", "templates")
    rng = np.random.default_rng(3)
    ts = fit_templates([c for c in synthetic_curves("M3", 4, rng) if c.label in ("ok", "free_spin")])
    c = good_curves("M3", 1, np.random.default_rng(4))[0]
    v0 = classify_curve(c, ts)
    assert v0.label == "ok", v0.reason
    nph, dt = ts.phases_and_distances(c)
    d_ok = min(d for t, d in zip(ts.templates, dt) if t.label == "ok")
    fake = [0.5 * d_ok if (t.label != "ok" and t.n_phases != nph) else d for t, d in zip(ts.templates, dt)]
    assert any(t.label != "ok" and t.n_phases != nph for t in ts.templates)
    ts.phases_and_distances = lambda curve: (nph, fake)
    v = classify_curve(c, ts)
    assert v.label != "ok" and v.failed == "shape" and "nearer to taught failure template" in v.reason, (v0.reason,
                                                                                                       v.reason)
    monkeypatch.setattr(verdict, "NEAREST", "runs")
    assert classify_curve(c, ts).label == "ok"                     # the nearest taught run is good
    e_ok = ts.exemplar_distances(c)[0]
    assert e_ok == pytest.approx(min(phase_frechet(ts.normaliser.transform(c), P)
                                     for lab, P in ts.exemplars if lab == "ok"))
    ts.exemplar_distances = lambda curve: (e_ok, 0.5 * e_ok, "free_spin")
    v = classify_curve(c, ts)
    assert v.label != "ok" and v.failed == "shape" and "taught 'free_spin' run" in v.reason, v.reason


def test_tail_weight_per_component():
    from quality.conformal import decide
    col = [float(x) for x in range(1, 9)]
    acc = {"component_scores": [col, col], "margin": [0.0, 1.0]}
    ok, p, radii, worst, exact = decide([7.5, 9.0], acc, 0.01)
    assert radii[0] == 8.0 and radii[1] == pytest.approx(4.0 + 2.5 * math.log(4 / (8 * 0.005)))
    assert ok and not exact and p == pytest.approx(min(1.0, 2 * 1 / 9))
    acc["margin"] = 0.0
    assert not decide([7.5, 9.0], acc, 0.01)[0]
