"""The sweep's configuration generation, arm-error measure and scaling, and aggregation
(no cell simulation here: the sweep itself is run by hand, see docs/sweep.md)."""
import math

import numpy as np
import pytest

from cell import sweep
from models.arm import UR5E_DH, DhRow, fk_flange
from models.errors import InputError


def test_configs_cover_the_grid_once_with_distinct_folders():
    cfgs = sweep.sweep_configs([0, 2, 8], [(0, 0), (5, 2)], 2, base_seed=7)
    assert len(cfgs) == 3 * 2 * 2
    keys = {(c["arm_error_mm"], c["plate_xy_mm"], c["plate_yaw_deg"], c["seed"]) for c in cfgs}
    assert keys == {(a, p[0], p[1], s) for a in (0.0, 2.0, 8.0) for p in ((0.0, 0.0), (5.0, 2.0)) for s in (7, 8)}
    assert len({c["name"] for c in cfgs}) == len(cfgs)


@pytest.mark.parametrize("text,expect", [("5:2", (5.0, 2.0)), ("0:0", (0.0, 0.0)), ("3.5:0.25", (3.5, 0.25))])
def test_plate_level_parses(text, expect):
    assert sweep.parse_plate_level(text) == expect


@pytest.mark.parametrize("text", ["5", "5:2:1", "a:1", "-1:2", "1:nan"])
def test_bad_plate_level_is_input_error(text):
    with pytest.raises(InputError):
        sweep.parse_plate_level(text)


@pytest.mark.parametrize("values", [["x"], ["-2"], ["inf"], ["2", "2"]])
def test_bad_arm_levels_are_input_errors(values):
    with pytest.raises(InputError):
        sweep.parse_arm_levels(values)


def test_cli_bad_argument_is_one_line_error(capsys):
    from cell.cli import main

    rc = main(["sweep", "--plate-error", "5", "--out", "/nonexistent/never"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("screwcell: error: --plate-error")


def test_absolute_error_of_a_pure_base_shift_is_that_shift():
    # An encoder zero offset on joint 1 turns the whole arm about the base Z axis: every tool
    # point moves on a circle, chord = 2 r sin(dθ/2), r = its distance from the Z axis.
    d_theta = 0.01
    true = (DhRow(UR5E_DH[0].a, UR5E_DH[0].d, UR5E_DH[0].alpha, d_theta),) + UR5E_DH[1:]
    q = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    p = np.array([0.0, 0.035, 0.06])
    r = np.linalg.norm((fk_flange(UR5E_DH, q) @ np.r_[p, 1])[:2])
    got = sweep.absolute_error_mm(UR5E_DH, true, [q], points=[p])
    assert got == pytest.approx(1e3 * 2 * r * math.sin(d_theta / 2), rel=1e-9)
    assert sweep.absolute_error_mm(UR5E_DH, UR5E_DH, [q]) == 0.0


def test_calibrate_arm_scale_hits_the_level_on_a_nonlinear_measure():
    measure = lambda s: 1.8 * s + 0.05 * s ** 2        # mildly nonlinear, like FK error
    for level in (2.0, 4.0, 8.0):
        s, e = sweep.calibrate_arm_scale(measure, level)
        assert abs(e - level) <= sweep.SCALE_REL_TOL * level
        assert e == pytest.approx(measure(s))
    assert sweep.calibrate_arm_scale(measure, 0.0) == (0.0, 0.0)
    with pytest.raises(InputError):
        sweep.calibrate_arm_scale(lambda s: 0.0, 2.0)


def test_scaled_scenario_keeps_ratios_and_round_trips(tmp_path):
    from cell.scenario import Scenario

    base = Scenario()
    cfg = sweep.sweep_configs([4], [(5, 2)], 1, base_seed=3)[0]
    s = sweep.config_scenario(base, cfg, 2.5)
    assert s.arm_errors.sigma_length_mm == pytest.approx(2.5 * base.arm_errors.sigma_length_mm)
    assert s.arm_errors.sigma_twist_deg == pytest.approx(2.5 * base.arm_errors.sigma_twist_deg)
    assert s.arm_errors.sigma_encoder_deg == pytest.approx(2.5 * base.arm_errors.sigma_encoder_deg)
    assert (s.plate.max_xy_error_mm, s.plate.max_yaw_error_deg, s.random_seed) == (5.0, 2.0, 3)
    assert base.arm_errors.sigma_length_mm == 0.5 and base.plate.max_xy_error_mm == 3.0  # base untouched
    back = sweep.write_config_scenario(s, tmp_path / "scenario.yaml")
    assert back.arm_errors.sigma_length_mm == s.arm_errors.sigma_length_mm and back.random_seed == 3


def _rec(hid, result, final=None, iters=1, screwed=None, reason=""):
    return {"type": "hole", "hole_id": hid, "result": result, "final_error_mm": final, "precise_iterations": iters,
            "screwed_hole_id": screwed if screwed is not None else (hid if final is not None else None),
            "reason": reason, "camera_error_mm": None}


def test_config_result_counts_unreached_holes_and_wrong_holes():
    cfg = {"arm_error_mm": 8.0, "plate_xy_mm": 5.0, "plate_yaw_deg": 2.0, "seed": 1, "name": "x"}
    recs = [_rec("A", "ok", 0.01, 1), _rec("B", "ok", 0.03, 2), _rec("C", "failed", None, 0, reason="not found"),
            _rec("D", "ok", 0.02, 1, screwed="E")]
    r = sweep.config_result(cfg, planned=6, records=recs, report=None, error="program gave up")
    assert (r["planned"], r["done"], r["ok"], r["failed"]) == (6, 4, 3, 3)
    assert r["success_rate"] == pytest.approx(0.5)
    assert r["wrong_hole"] == 1 and r["wrong_hole_ids"] == ["D"]
    assert r["precise_iterations"] == {1: 2, 2: 1}
    assert r["failure_reasons"] == {"not found": 1, "not reached (program gave up)": 2}
    assert r["final_error_mm"]["max"] == 0.03 and r["final_error_mm"]["mean"] == pytest.approx(0.02)


def test_aggregate_pools_seeds_per_level():
    cfgs = sweep.sweep_configs([0, 4], [(5, 2)], 2, base_seed=1)
    results = []
    for c in cfgs:
        ok = 2 if c["arm_error_mm"] == 0 else (2 if c["seed"] == 1 else 1)
        recs = [_rec(f"H{k}", "ok", 0.01 * (k + 1), k + 1) for k in range(ok)]
        results.append(sweep.config_result(c, 2, recs, None, None) | {"arm_error_measured_mm": c["arm_error_mm"]})
    agg = sweep.aggregate(results)
    rows = {r["arm_error_mm"]: r for r in agg["rows"]}
    assert rows[0.0]["success_rate"] == 1.0 and rows[0.0]["seeds"] == 2
    assert rows[4.0]["ok"] == 3 and rows[4.0]["planned"] == 4 and rows[4.0]["success_rate"] == 0.75
    assert rows[4.0]["precise_iterations"] == {1: 2, 2: 1}
    assert rows[4.0]["final_error_mm"]["max"] == pytest.approx(0.02)
    assert rows[4.0]["failure_reasons"] == {"not reached (run ended)": 1}
    t = agg["totals"]
    assert (t["configs"], t["planned"], t["ok"], t["wrong_hole"]) == (4, 8, 7, 0)
    text = sweep.format_table(agg)
    assert "0/1/2/3+" in text and "7/8 holes ok" in text
