"""Window edges per side of the taught median (Mondrian conformal) and edges placed between the
taught good and failure runs (quality/edges.py): hand calculations, the old-file behaviour, the
per-side guarantee on fresh good scores, and bad keys refused."""
import json
import math

import numpy as np
import pytest

from quality import edges
from quality.conformal import radius

# one shape column (one side) and one level column whose good runs sit 5 below / 5 above the median
LOW = [0.5, 0.8, 0.9, 1.0, 1.1]
HIGH = [1.0, 2.0, 3.0, 4.0, 5.0]


def _acc(**kw):
    acc = {"component_scores": [[0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0], LOW + HIGH],
           "component_sides": [[1] * 10, [-1] * 5 + [1] * 5], "margin": 0.0, "sides": "mondrian"}
    acc.update(kw)
    return acc


def test_each_side_is_calibrated_on_its_own_good_runs():
    """Hand calculation, tail weight 0 and too few runs for alpha: every edge is the largest
    score on its side (low 1.1, high 5.0); pooled both would be 5.0. With the tail, each side's
    own exponential tail: 5 scores, 4 exceedances over the lowest (conformal.radius)."""
    acc = _acc()
    E = edges.side_radii(acc, 0.01, [0.0, 0.0])
    assert E[0] == [1.0, 1.0] and E[1] == [1.1, 5.0]
    ok, worst = edges.inside([0.5, 1.5], [1, -1], E)
    assert not ok and worst == 1                    # 1.5 below the median: beyond the tight side
    assert edges.inside([0.5, 1.5], [1, 1], E)[0]   # the same deviation above: inside
    # tail weight 1: u = 0.5, g = mean(0.3, 0.4, 0.5, 0.6) = 0.45, r = u + g log(4 / (5 * 0.005))
    r_low = 0.5 + 0.45 * math.log(4 / (5 * 0.01 / 2))
    assert edges.side_radii(acc, 0.01, [0.0, 1.0])[1][0] == pytest.approx(r_low)
    assert radius(LOW, 0.005, 1.0)[0] == pytest.approx(r_low)


def test_too_few_runs_on_a_side_pool_and_old_files_keep_one_radius():
    """A side with fewer than MIN_SIDE_RUNS good runs uses all of them (4 runs: pooled); a record
    without 'sides' (written before) gets no per-side edges at all."""
    acc = _acc(component_scores=[[0.1] * 8, [0.5, 0.8, 0.9, 1.0] + [1.0, 2.0, 3.0, 4.0]],
               component_sides=[[1] * 8, [-1] * 4 + [1] * 4])
    assert edges.MIN_SIDE_RUNS == 5
    assert edges.side_radii(acc, 0.01, [0.0, 0.0])[1] == [4.0, 4.0]
    old = {k: v for k, v in _acc().items() if k != "sides"}
    assert edges.edges_for(old, 0.01, [1.0, 5.0], 2) is None
    assert edges.edges_for(_acc(), 0.01, [1.0, 5.0], 2) == [[1.0, 1.0], [1.1, 5.0]]


def test_a_tail_on_one_side_of_a_window_only():
    """Tail weights per side (below, above the median): the side without a tail keeps the largest
    score seen there (LOW: 1.1), the other reaches its own fitted tail -- hand calculation on HIGH:
    u = 1.0, g = mean(1, 2, 3, 4) = 2.5, r = u + g log(4 / (5 x 0.005)); the mirror too. One pooled
    radius (files without per-side edges) takes the smaller weight, and the pair survives the
    templates file's JSON."""
    from quality.conformal import side_tail_weights, tail_weights
    r_high = 1.0 + 2.5 * math.log(4 / (5 * 0.01 / 2))
    r_low = 0.5 + 0.45 * math.log(4 / (5 * 0.01 / 2))
    acc = _acc(margin=json.loads(json.dumps([0.0, (0.0, 1.0)])))
    E = edges.edges_for(acc, 0.01, [1.0, 5.0], 2)
    assert E[0] == [1.0, 1.0] and E[1][0] == 1.1 and E[1][1] == pytest.approx(r_high)
    E = edges.edges_for(_acc(margin=[0.0, [1.0, 0.0]]), 0.01, [1.0, 5.0], 2)
    assert E[1][0] == pytest.approx(r_low) and E[1][1] == 5.0
    assert tail_weights([1.0, [0.0, 1.0]], 3) == [1.0, 0.0, 0.0]
    assert side_tail_weights([1.0, [0.0, 1.0]], 3) == [(1.0, 1.0), (0.0, 1.0), (0.0, 1.0)]
    assert side_tail_weights(0.5, 2) == [(0.5, 0.5)] * 2


def test_side_p_value_ranks_among_the_runs_on_the_same_side():
    """Hand calculation: 1.05 below the median ranks among LOW (one score >= it): p = 2 / 6;
    the shape at 0 ranks first (p = 1); Bonferroni over two components: 2/3. Above the
    median 1.05 ranks among HIGH (four >= it): 5/6, times 2, capped at 1."""
    acc = _acc()
    assert edges.side_p_value([0.0, 1.05], [1, -1], acc) == pytest.approx(2 / 3)
    assert edges.side_p_value([0.0, 1.05], [1, 1], acc) == pytest.approx(1.0)
    # beyond every good run on its side: 1.2 below (LOW reaches 1.1), not 1.2 above (HIGH reaches 5)
    assert edges.beyond_every_run([0.0, 1.2], [1, -1], acc) and not edges.beyond_every_run([0.0, 1.2], [1, 1], acc)


def test_alpha_is_attainable_only_with_enough_runs_on_every_side():
    """n_side + 1 >= m / alpha: three components at alpha 0.01 need 299 good runs on each side."""
    def acc(n_side):
        return {"component_scores": [[0.1] * 2 * n_side] * 3,
                "component_sides": [[1] * 2 * n_side] + [[-1] * n_side + [1] * n_side] * 2}
    assert edges.side_exact(acc(300), 0.01, 3) and not edges.side_exact(acc(200), 0.01, 3)


def test_mondrian_edges_hold_alpha_per_side_on_fresh_good_scores():
    """Property: calibration scores from two sides with different spreads (exponential with
    scale 1 below, 5 above); fresh scores from the same law: with enough runs the per-side edges
    reject about alpha on *each* side, the pooled radius (the wide side's) almost nothing on the
    tight side but as much overall."""
    rng = np.random.default_rng(11)
    n, m, alpha = 800, 4000, 0.05
    lo, hi = rng.exponential(1.0, n), rng.exponential(5.0, n)
    acc = {"component_scores": [[0.0] * 2 * n, list(lo) + list(hi)], "component_sides": [[1] * 2 * n, [-1] * n + [1] * n],
           "sides": "mondrian", "margin": 0.0}
    E = edges.side_radii(acc, 2 * alpha, [0.0, 0.0])       # alpha / m with m = 2 components
    f_lo, f_hi = rng.exponential(1.0, m), rng.exponential(5.0, m)
    sd = 3 * math.sqrt(alpha * (1 - alpha) / m) + 1.0 / n
    assert abs(np.mean(f_lo > E[1][0]) - alpha) <= sd and abs(np.mean(f_hi > E[1][1]) - alpha) <= sd
    pooled = radius(list(lo) + list(hi), alpha, 0.0)[0]
    assert np.mean(f_lo > pooled) < 0.001


def test_failure_placed_edges_hand_calculation():
    """'cap': a taught failure at 2.0 below the median that the shape passes pulls the low edge
    to halfway from the most extreme good run (1.1): 1.55; one the shape stops (3.0 there)
    widens the edge towards the full tail but no further than halfway to it; a failure that
    stopped after other phases (shape None) bounds nothing; 'any' lets every failure pull."""
    base = [[1.0, 1.0], [1.2, 5.0]]
    full = [[1.0, 1.0], [4.0, 9.0]]
    acc = _acc(failure_scores=[[0.5, 2.0]], failure_sides=[[1, -1]])
    assert edges.placed_edges(acc, base, full, "cap")[1] == [pytest.approx(1.55), 5.0]
    acc = _acc(failure_scores=[[3.0, 2.0]], failure_sides=[[1, -1]])
    assert edges.placed_edges(acc, base, full, "cap")[1][0] == pytest.approx(1.55)   # max(1.2, min(4, 1.55))
    acc = _acc(failure_scores=[[3.0, 9.0]], failure_sides=[[1, -1]])
    assert edges.placed_edges(acc, base, full, "cap")[1][0] == pytest.approx(4.0)    # min(4, 5.05)
    acc = _acc(failure_scores=[[3.0, 1.15]], failure_sides=[[1, -1]])
    assert edges.placed_edges(acc, base, full, "cap")[1][0] == pytest.approx(1.2)    # never below base
    assert edges.placed_edges(acc, base, full, "any")[1][0] == pytest.approx(1.125)
    acc = _acc(failure_scores=[[None, 2.0]], failure_sides=[[1, -1]])
    assert edges.placed_edges(acc, base, full, "any")[1] == [1.2, 5.0]
    with pytest.raises(ValueError):
        edges.placed_edges(acc, base, full, "halfway")


def test_fitted_templates_calibrate_per_side_and_bad_keys_are_refused(tmp_path):
    """A fresh fit records sides = mondrian and judges with per-side edges (the verdict's
    windows are the edges, reported in 'edges'); unknown 'sides' or 'failure_edges' values in a
    templates file are one error naming the field."""
    from models.errors import InputError
    from quality.process_model import good_curves
    from quality.templates import TemplateSet, fit_templates
    from quality.verdict import classify_curve
    ts = fit_templates(good_curves("M3", 12, np.random.default_rng(21)))
    assert ts.acceptance["sides"] == "mondrian"
    v = classify_curve(good_curves("M3", 1, np.random.default_rng(22))[0], ts)
    lo, hi = v.extra["taught_peak_window_Nm"]
    med, e = ts.acceptance["feature_median"][0], v.extra["edges"][1]
    assert lo == pytest.approx(med - e[0] * ts.acceptance["scale_low"][0])
    assert hi == pytest.approx(med + e[1] * ts.acceptance["scale_high"][0])
    # each edge of the angle window is the most extreme good run's leave-one-out score on its side
    # (the default has no tail on the angle: late-angle faults, bench/bench_quality_late.py); with the
    # last pass's late-side tail the late edge reached past every good run there
    col, csd = ts.acceptance["component_scores"][2], ts.acceptance["component_sides"][2]
    early, late = [x for x, s in zip(col, csd) if s < 0], [x for x, s in zip(col, csd) if s > 0]
    ea = v.extra["edges"][2]
    assert ea[0] == pytest.approx(max(early if len(early) >= edges.MIN_SIDE_RUNS else col))
    assert ea[1] == pytest.approx(max(late if len(late) >= edges.MIN_SIDE_RUNS else col))
    ts.acceptance["margin"] = [1.0, 1.0, [0.0, 1.0]]
    ea = classify_curve(good_curves("M3", 1, np.random.default_rng(22))[0], ts).extra["edges"][2]
    assert ea[1] > max(late if len(late) >= edges.MIN_SIDE_RUNS else col)
    ts.acceptance["margin"] = [0.0, 1.0, 0.0]
    d = ts.to_json()
    for key, bad in (("sides", "both"), ("failure_edges", "halfway")):
        dd = json.loads(json.dumps(d))
        dd["acceptance"][key] = bad
        p = tmp_path / f"{key}.json"
        p.write_text(json.dumps(dd))
        with pytest.raises(InputError, match=f"acceptance.{key}"):
            TemplateSet.load(p)


def test_fit_good_skips_runs_their_export_calls_failures(tmp_path, capsys):
    """`quality fit --good` on a folder holding a run labelled as a failure (a CS351 export's
    NOK, a failure-class sub-folder) does not teach it as good: it is skipped and the note names
    it; other sub-folder names are kept; a folder of failures only is one error."""
    from cell.cli import main
    from quality.curve import Curve
    from quality.process_model import good_curves, synthetic_curves
    from quality.readers import write_csv_curve
    from quality.templates import TemplateSet
    for sub in ("station1", "free_spin"):
        (tmp_path / sub).mkdir()
    for i, c in enumerate(good_curves("M3", 6, np.random.default_rng(31))):
        write_csv_curve(tmp_path / "station1" / f"g{i}.csv", Curve(c.angle_deg, c.torque_Nm))
    fs = [c for c in synthetic_curves("M3", 1, np.random.default_rng(32)) if c.label == "free_spin"][0]
    write_csv_curve(tmp_path / "free_spin" / "f0.csv", Curve(fs.angle_deg, fs.torque_Nm))
    out = tmp_path / "t.json"
    assert main(["quality", "fit", str(tmp_path), "--good", "-o", str(out)]) == 0
    assert "skips 1 run" in capsys.readouterr().err
    assert TemplateSet.load(out).acceptance["n"] == 6
    only = tmp_path / "only"
    (only / "free_spin").mkdir(parents=True)
    write_csv_curve(only / "free_spin" / "f0.csv", Curve(fs.angle_deg, fs.torque_Nm))
    assert main(["quality", "fit", str(only), "--good", "-o", str(out), "--force"]) == 2
    assert "every run is labelled as a failure" in capsys.readouterr().err
