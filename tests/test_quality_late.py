"""Late-angle fault classes (quality/late_faults.py): generated as specified (against hand
calculations on twins of the same draw) and rejected from good runs alone under the default flags."""
import numpy as np
import pytest

from quality import Curve, fit_templates
from quality import alt_process
from quality.late_faults import LATE_CLASSES, LateFaultProcess, ok_twin, simulate_forming_late, simulate_late
from quality.process_model import ProcessParams, ScrewCase, random_params, simulate_tightening
from quality.verdict import classify_curve
from models.screw_sizes import screw_size


def _reach_deg(c: Curve, target: float) -> float:
    """First recorded angle at which the torque reached the target."""
    i = np.nonzero(c.torque_Nm >= target)[0]
    assert i.size, "never reached the target"
    return float(c.angle_deg[i[0]])


@pytest.mark.parametrize("size", ["M2", "M3", "M5"])
@pytest.mark.parametrize("seed", range(4))
def test_soft_joint_reaches_target_later_by_the_series_resilience(size, seed):
    """Same draw, same process seed: the soft joint's rise from contact is f x the hard one's, so it
    reaches the target (f - 1) x rise later (rise = joint_rise_deg x (1 - prevailing / target))."""
    f = 3.0
    ok, bad = ok_twin(size, seed, "soft_joint", f)
    tgt = screw_size(size).target_torque_Nm
    a_ok, a_bad = _reach_deg(ok, tgt), _reach_deg(bad, tgt)
    prm = random_params(np.random.default_rng(seed))
    proc = LateFaultProcess("soft_joint", ScrewCase(size), np.random.default_rng([seed, 1]), f, prm)
    rise = prm.joint_rise_deg * (1.0 - proc.prevailing / tgt)
    assert a_bad > a_ok
    assert abs((a_bad - a_ok) - (f - 1.0) * rise) <= 0.15 * (f - 1.0) * rise + 6.0
    assert bad.label == "soft_joint" and ok.label == "ok"


@pytest.mark.parametrize("size", ["M2", "M3", "M5"])
def test_long_screw_runs_down_one_stock_length_more(size):
    """2 mm longer through a through hole: 2 / P more turns before head contact, same joint."""
    prm = ProcessParams(engaged_turns=3.0)
    ok = simulate_tightening(ScrewCase(size), 0.0, np.random.default_rng(7), prm)
    turns = 2.0 / screw_size(size).pitch_mm
    bad = simulate_late("long_screw", size, np.random.default_rng(7), turns, prm)
    tgt = screw_size(size).target_torque_Nm
    d = _reach_deg(bad, tgt) - _reach_deg(ok, tgt)
    assert abs(d - 360.0 * turns) <= 3.0, d


@pytest.mark.parametrize("seed", range(4))
def test_yielding_thread_reaches_target_later_with_a_knee(seed):
    """Above the yield torque the rise continues at the plastic fraction of the elastic rate."""
    y, pl = 0.6, 0.2
    ok, bad = ok_twin("M3", seed, "thread_yield", (y, pl))
    tgt = screw_size("M3").target_torque_Nm
    prm = random_params(np.random.default_rng(seed))
    proc = LateFaultProcess("thread_yield", ScrewCase("M3"), np.random.default_rng([seed, 1]), (y, pl), prm)
    # elastic rise to the yield torque, then (1 - y) x target at pl of the rate: hand calculation
    extra = prm.joint_rise_deg * (1.0 - y) * (1.0 / pl - 1.0)
    d = _reach_deg(bad, tgt) - _reach_deg(ok, tgt)
    assert d > 0 and abs(d - extra) <= 0.15 * extra + 6.0, (d, extra, proc.prevailing)


def test_no_fault_severity_is_the_good_run_byte_for_byte():
    """f = 1 (no added resilience), zero extra turns: the good run of that draw, sample for sample."""
    prm = random_params(np.random.default_rng(3))
    ok = simulate_tightening(ScrewCase("M3"), 0.0, np.random.default_rng(4), prm)
    for cls, sev in (("soft_joint", 1.0), ("long_screw", 0.0), ("thread_yield", (2.0, 0.5))):
        c = simulate_late(cls, "M3", np.random.default_rng(4), sev, prm)
        assert np.array_equal(c.angle_deg, ok.angle_deg) and np.array_equal(c.torque_Nm, ok.torque_Nm), cls


def test_forming_program_is_alt_process_unchanged_and_softer_boss_is_later():
    for seed in range(3):
        a = alt_process.simulate_forming("ok", "M3", np.random.default_rng(seed))
        r = np.random.default_rng(seed)
        b = alt_process.run_program("ok", alt_process.draw_params("ok", "M3", r), r, -1)
        assert np.array_equal(a.angle_deg, b.angle_deg) and np.array_equal(a.torque_Nm, b.torque_Nm)
        p = alt_process.draw_params("ok", "M3", np.random.default_rng(seed))
        ok = alt_process.run_program("ok", p, np.random.default_rng([seed, 1]), -1)
        soft = simulate_forming_late("soft_joint", "M3", np.random.default_rng([seed, 1]), 2.0, p=p)
        assert soft.angle_deg[-1] < ok.angle_deg[-1] < 0   # negative-signed station: later = more negative
    with pytest.raises(ValueError):
        simulate_forming_late("long_screw", "M3", np.random.default_rng(0))
    with pytest.raises(ValueError):
        simulate_late("wrong", "M3", np.random.default_rng(0))
    assert LATE_CLASSES == ("soft_joint", "long_screw", "thread_yield")


@pytest.fixture(scope="module")
def good_vdi():
    rng = np.random.default_rng(1)
    good = [simulate_tightening(ScrewCase("M3", None, f"ok{i}"), 0.0, rng, random_params(rng),
                                period_s=float(rng.uniform(0.001, 0.003))) for i in range(40)]
    return fit_templates([Curve(c.angle_deg, c.torque_Nm, label="ok") for c in good])


def test_good_runs_alone_reject_late_angle_faults_under_the_default_flags(good_vdi):
    """One-class teaching (40 good runs, no flag): a fibre-gasket soft joint (x6 resilience), a
    thread yielding at 0.45 x target, a screw one stock length too long; a softer forming boss."""
    from dataclasses import replace
    assert good_vdi.acceptance["margin"] == [0.0, 1.0, 0.0]      # no shape or angle tail: the default
    r = np.random.default_rng(21)
    runs = [simulate_late("soft_joint", "M3", r, 6.0, random_params(r)) for _ in range(4)]
    runs += [simulate_late("thread_yield", "M3", r, (0.45, 0.1), random_params(r)) for _ in range(4)]
    runs += [simulate_late("long_screw", "M3", r, 4.0, replace(random_params(r), engaged_turns=5.5)) for _ in range(4)]
    for c in runs:
        v = classify_curve(Curve(c.angle_deg, c.torque_Nm, source=c.label), good_vdi)
        assert v.label != "ok", (c.label, v.reason)
        assert v.p_value is not None and 0 < v.p_value <= 1 and v.failed
    rng = np.random.default_rng(2)
    forming = fit_templates([alt_process.simulate_forming("ok", "M4", rng) for _ in range(40)])
    r = np.random.default_rng(3)
    for _ in range(4):
        v = classify_curve(simulate_forming_late("soft_joint", "M4", r, 6.0), forming)
        assert v.label != "ok" and v.p_value is not None, v.reason


@pytest.mark.parametrize("size", ["M2", "M3", "M5"])
@pytest.mark.parametrize("seed", range(3))
def test_clamp_angle_of_a_soft_joint_is_f_times_the_hard_ones(size, seed):
    """Resiliences in series (VDI 2230): between the snug and the threshold torque, both on the
    elastic clamping rise, a soft twin of the same draw turns f x the good run's angle."""
    from quality.conformal import clamp_angle
    f = 2.0
    ok, bad = ok_twin(size, seed, "soft_joint", f)
    tgt = screw_size(size).target_torque_Nm
    snug, thr = 0.5 * tgt, 0.85 * tgt
    c_ok, c_bad = clamp_angle(ok, snug, thr), clamp_angle(bad, snug, thr)
    assert c_ok > 0
    assert abs(c_bad / c_ok - f) <= 0.15 * f, (c_ok, c_bad)


def test_clamp_angle_by_hand():
    """A linear rise of 0.1 Nm/deg from 50 deg: 2 Nm at 70 deg, 4 Nm at 90 deg; a run that stops
    at 3 Nm has turned 10 deg above 2 Nm; one that never reached 2 Nm, none."""
    from quality.conformal import clamp_angle, features
    a = np.linspace(0.0, 100.0, 1001)
    c = Curve(a, np.clip((a - 50.0) * 0.1, 0.0, None))
    assert clamp_angle(c, 2.0, 4.0) == pytest.approx(20.0, abs=1e-9)
    assert list(features(c, 4.0, 2.0)) == pytest.approx([5.0, 90.0, 20.0])
    assert list(features(c, 4.0)) == pytest.approx([5.0, 90.0])
    short = Curve(a[:801], c.torque_Nm[:801])
    assert clamp_angle(short, 2.0, 4.0) == pytest.approx(10.0, abs=1e-9)
    assert clamp_angle(Curve(a[:651], c.torque_Nm[:651]), 2.0, 4.0) == 0.0


def test_mild_soft_joints_and_yield_are_rejected_by_the_clamp_angle(good_vdi):
    """One-class teaching (40 good runs, default flags): a soft joint of only 2 x resilience (a thin
    extra washer's order) and a thread yielding at 0.75 x target -- hidden in the angle to the
    threshold by the rundown's spread -- are not ok, and their clamp angle lies beyond the taught
    window, which the verdict reports."""
    acc = good_vdi.acceptance
    assert acc["clamp_snug_Nm"] is not None and acc["components"][-1] == "clamp_angle_deg"
    r = np.random.default_rng(31)
    bad = [simulate_late("soft_joint", "M3", r, 2.0, random_params(r)) for _ in range(5)]
    bad += [simulate_late("thread_yield", "M3", r, (0.75, 0.2), random_params(r)) for _ in range(5)]
    beyond = 0
    for c in bad:
        v = classify_curve(Curve(c.angle_deg, c.torque_Nm, source=c.label), good_vdi)
        assert v.label != "ok", (c.label, v.reason)
        beyond += v.extra["clamp_angle_deg"] > v.extra["taught_clamp_window_deg"][1]
    assert beyond >= 9


def test_templates_without_the_clamp_window_are_judged_as_written(good_vdi):
    """A templates file written before the clamp angle (no ``clamp_snug_Nm``) keeps its two level
    features and its verdicts carry no clamp fields."""
    import copy
    from quality import conformal
    old = copy.deepcopy(good_vdi)
    for k in ("clamp_snug_Nm",):
        old.acceptance.pop(k)
    old.acceptance["component_scores"] = old.acceptance["component_scores"][:3]
    old.acceptance["component_sides"] = old.acceptance["component_sides"][:3]
    for k in ("feature_median", "scale_low", "scale_high"):
        old.acceptance[k] = old.acceptance[k][:2]
    r = np.random.default_rng(5)
    c = simulate_tightening(ScrewCase("M3", None, "x"), 0.0, r, random_params(r))
    assert len(conformal.acc_features(c, old.acceptance)) == 2
    v = classify_curve(Curve(c.angle_deg, c.torque_Nm), old)
    assert "clamp_angle_deg" not in v.extra and v.p_value is not None
    assert "clamp_angle_deg" in classify_curve(Curve(c.angle_deg, c.torque_Nm), good_vdi).extra
