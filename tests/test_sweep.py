"""The sweep's configuration generation, arm-error measure and scaling, aggregation and
Wilson intervals; and one tiny real sweep on a local Ray (2 configurations of 1 hole), run with
1 and with 2 workers and resumed, shared by the engine tests through module fixtures."""
import json
import math
import shutil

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


# ---------------------------------------------------------------------------- Wilson interval
@pytest.mark.parametrize("k,n,lo,hi", [
    (8, 10, 0.490, 0.943),          # hand: p=.8, z^2/n=.38415 -> (0.8+0.19207 -+ 1.96*0.16001)/1.38415
    (81, 263, 0.2553, 0.3662),      # Newcombe (1998) Stat. Med. 17:857, Table II, method 3 (score)
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0, 0.1611),
    (1, 29, 0.0061, 0.1718),
])
def test_wilson_interval_matches_published_values(k, n, lo, hi):
    got = sweep.wilson_interval(k, n)
    tol = 5e-4 if round(lo, 3) == lo and round(hi, 3) == hi else 5e-5
    assert got[0] == pytest.approx(lo, abs=tol) and got[1] == pytest.approx(hi, abs=tol)


def test_wilson_interval_agrees_with_scipy_and_brackets_the_rate():
    from scipy.stats import binomtest

    for k, n in ((0, 1), (3, 7), (30, 30), (199, 200)):
        ref = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        got = sweep.wilson_interval(k, n)
        assert got == pytest.approx([ref.low, ref.high], abs=1e-12)
        assert got[0] <= k / n <= got[1]
    assert sweep.wilson_interval(0, 0) is None


def test_rows_carry_their_interval():
    cfg = sweep.sweep_configs([2], [(0, 0)], 1, base_seed=1)[0]
    recs = [_rec(f"H{k}", "ok", 0.01) for k in range(8)] + [_rec("X", "failed"), _rec("Y", "failed")]
    res = sweep.config_result(cfg, 10, recs, None, None) | {"arm_error_measured_mm": 2.0}
    agg = sweep.aggregate([res])
    assert agg["rows"][0]["success_ci95"] == pytest.approx(sweep.wilson_interval(8, 10))
    assert agg["totals"]["success_ci95"] == pytest.approx([0.4902, 0.9433], abs=1e-4)
    assert "49-94%" in sweep.format_table(agg)


# ---------------------------------------------------------------------------- on Ray
# The fast cell with the nominal camera-driver offset (no mark-and-look calibration): half the
# simulated time of a 1-hole run, for the suite's budget; the engine does not care what it runs.
QUICK = """quick:
  panel: paper_plate
  camera: {name: camera, width: 916, height: 687, focal: !FocalLength {x: 2142.857, y: 2142.857}, renderer_name: vtk}
  servo: {tolerance_mm: 0.025, accept_mm: 0.04}
  calibration: {offset: nominal}
  arm_errors: {sigma_tool_mm: 0.0}
  random_seed: 1
"""
WALL_KEYS = {"wall_time_s", "real_time_factor", "config_wall_s", "worker"}


@pytest.fixture(scope="module")
def ray_local():
    """One embedded Ray (2 CPUs) for the module; the sweeps below find it and leave it running."""
    from cell.sweep_ray import Engine

    eng = Engine(workers=2)
    yield eng
    eng.ray.shutdown()


def _sweep(*argv):
    from cell.cli import main

    return main(["sweep", *argv])


@pytest.fixture(scope="module")
def two_sweeps(ray_local, tmp_path_factory):
    """The same 2 configurations (arm 0 and 2 mm, plate +-3 mm / 1 deg, 1 hole) with 1 and with
    2 workers."""
    d = tmp_path_factory.mktemp("sweeps")
    spec = d / "quick.yaml"
    spec.write_text(QUICK)
    outs = {}
    for w in (2, 1):
        outs[w] = d / f"w{w}"
        rc = _sweep("--scenario", f"{spec}:quick", "--arm-error-mm", "0", "2", "--plate-error", "3:1",
                    "--max-holes", "1", "--workers", str(w), "--out", str(outs[w]))
        assert rc == 0
    return outs


def _comparable(out):
    data = json.loads((out / sweep.SWEEP_JSON).read_text())
    configs = [{k: v for k, v in c.items() if k not in WALL_KEYS} for c in data["configs"]]
    rows = [{k: v for k, v in r.items() if k not in WALL_KEYS} for r in data["rows"]]
    logs = {}
    for c in data["configs"]:
        for line in (out / c["folder"] / "log.jsonl").read_text().splitlines():
            rec = json.loads(line)
            rec.pop("logged_at")
            rec["timings"].pop("wall_s")
            logs.setdefault(c["name"], []).append(rec)
    return data, configs, rows, logs


def test_results_do_not_depend_on_the_worker_count(two_sweeps):
    d2, c2, r2, l2 = _comparable(two_sweeps[2])
    d1, c1, r1, l1 = _comparable(two_sweeps[1])
    assert [c["name"] for c in c1] == ["arm0mm_plate3mm1deg_seed1", "arm2mm_plate3mm1deg_seed1"]
    assert c1 == c2 and r1 == r2 and l1 == l2          # every figure and every hole record, bit for bit
    assert all(c["planned"] == 1 and c["done"] == 1 for c in c1)
    assert d1["engine"]["name"] == "ray" and d1["engine"]["workers"] == 1 and d2["engine"]["workers"] == 2
    import ray

    assert d2["engine"]["version"] == ray.__version__ and d2["engine"]["bind"] == "127.0.0.1"
    assert d1["complete"] and d1["totals"]["configs"] == 2
    for key in ("scenario", "arm_error_mm", "plate_error", "seeds", "max_holes", "arm_error_definition", "started",
                "configs", "rows", "totals"):
        assert key in d1
    folder = two_sweeps[1] / c1[1]["folder"]
    assert {"scenario.yaml", "log.jsonl", "report.json", "run.json", "simulate.txt"} <= {p.name for p in folder.iterdir()}
    assert json.loads((folder / "run.json").read_text())["scenario"] == str(folder / "scenario.yaml")


def test_resume_reruns_only_what_was_not_recorded(two_sweeps, capsys):
    src = two_sweeps[1]
    out = src.parent / "resumed"
    shutil.copytree(src, out)
    for p in out.rglob("*"):                             # the copy's records name the copy
        if p.name == "run.json":
            p.write_text(p.read_text().replace(str(src), str(out)))
    journal = out / sweep.RESULTS
    first, second = journal.read_bytes().splitlines(keepends=True)
    kept = json.loads(first)["name"]
    journal.write_bytes(first + second[:40])             # killed while writing the second record
    kept_log = (out / kept / "log.jsonl").stat()
    capsys.readouterr()
    assert _sweep("--resume", str(out), "--workers", "1") == 0
    err = capsys.readouterr().err
    assert "1 already done, 1 to run" in err and "incomplete last record" in err
    lines = journal.read_bytes().splitlines(keepends=True)
    assert len(lines) == 2 and lines[0] == first         # the finished one is not rerun, its record untouched
    assert (out / kept / "log.jsonl").stat().st_mtime_ns == kept_log.st_mtime_ns
    assert _comparable(out)[1:] == _comparable(src)[1:]
    assert list((out / "superseded").iterdir())          # the old folder of the rerun one is moved aside
    # nothing left: no engine is started, nothing changes
    before = journal.read_bytes()
    assert _sweep("--resume", str(out)) == 0
    assert journal.read_bytes() == before and "engine:" not in capsys.readouterr().err


def test_a_sweep_folder_is_never_overwritten(two_sweeps, capsys):
    out = two_sweeps[2]
    capsys.readouterr()
    assert _sweep("--scenario", "fast", "--out", str(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "holds a sweep already" in err[0] and f"--resume {out}" in err[0]
    assert _sweep("--resume", str(out), "--seeds", "3") == 2
    assert "drop --seeds" in capsys.readouterr().err


def test_ray_listens_on_loopback_only(ray_local):
    import psutil

    me = psutil.Process()
    pids = {me.pid} | {p.pid for p in me.children(recursive=True)}
    listening = [c for c in psutil.net_connections(kind="inet") if c.status == psutil.CONN_LISTEN and c.pid in pids]
    assert listening, "no Ray server found"
    assert all(c.laddr.ip in ("127.0.0.1", "::ffff:127.0.0.1", "::1") for c in listening), listening
    assert ray_local.record()["bind"] == "127.0.0.1"


@pytest.mark.parametrize("argv,field", [(["--workers", "0"], "--workers"), (["--workers", "two"], "--workers"),
                                        (["--address", "headnode"], "--address"),
                                        (["--address", "h:99999"], "--address"),
                                        (["--resume", "/nonexistent/sweep"], "sweep_run.json")])
def test_bad_engine_arguments_are_one_line_errors(argv, field, capsys, tmp_path):
    assert _sweep(*argv, *([] if "--resume" in argv else ["--out", str(tmp_path / "s")])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("screwcell: error:") and field in err[0]


# ---------------------------------------------------------------------------- population (issue 15)
def test_population_cells_are_consecutive_seeds_with_their_own_uniform_draw():
    cells = sweep.population_configs(400, 1000, 8.0, (5.0, 2.0))
    assert [c["seed"] for c in cells] == list(range(1000, 1400))
    assert len({c["name"] for c in cells}) == 400
    arm = np.array([c["arm_error_mm"] for c in cells])
    assert arm.min() >= 0 and arm.max() <= 8.0
    # uniform on [0, 8]: mean 4, sd 8/sqrt(12) = 2.31; 400 draws -> mean within 4 +- 3 * 0.115
    assert abs(arm.mean() - 4.0) < 0.35 and abs(arm.std() - 8 / math.sqrt(12)) < 0.3
    # a cell depends on its seed only, not on the population it is part of
    assert sweep.population_configs(5, 1003, 8.0, (5.0, 2.0))[0] == cells[3]
    assert all(c["arm_bin_mm"] in (0.0, 2.0, 4.0, 6.0) and c["arm_bin_mm"] <= c["arm_error_mm"] for c in cells)
    assert all((c["plate_xy_mm"], c["plate_yaw_deg"]) == (5.0, 2.0) for c in cells)


def test_population_summary_counts_cells_errors_and_worst_first():
    cells = sweep.population_configs(4, 1000, 8.0, (5.0, 2.0))
    recs = [[_rec("A", "ok", 0.01, 1), _rec("B", "ok", 0.02, 1)],
            [_rec("A", "ok", 0.06, 1), _rec("B", "ok", 0.02, 1)],            # over 0.05 mm: cell not ok
            [_rec("A", "ok", 0.03, 1), _rec("B", "failed", None, 0, reason="hole not found")],
            [_rec("A", "ok", 0.04, 1), _rec("B", "ok", 0.01, 2)]]
    results = [sweep.config_result(c, 2, r, None, None) | {"arm_error_measured_mm": c["arm_error_mm"]}
               for c, r in zip(cells, recs)]
    agg = sweep.aggregate(results)
    pop = agg["population"]
    assert (pop["holes_ok"], pop["holes_planned"], pop["wrong_hole"]) == (7, 8, 0)
    assert pop["success_ci95"] == sweep.wilson_interval(7, 8)
    assert pop["cells_all_ok_within_target"] == 2 and pop["cell_success_ci95"] == sweep.wilson_interval(2, 4)
    d = pop["final_error_mm"]
    assert d["n"] == 7 and d["max"] == pytest.approx(0.06) and d["over_target"] == 1
    assert sum(d["histogram_mm"]["counts"]) == 7
    assert pop["worst_cells"][0]["seed"] == 1002          # a failed hole ranks before a large error
    assert pop["worst_cells"][1]["seed"] == 1001
    assert sum(r["planned"] for r in agg["rows"]) == 8    # rows pool per arm bin
    text = sweep.format_table(agg)
    assert "2/4 cells with every hole ok" in text and "worst cells:" in text


def test_population_flags_are_checked(tmp_path, capsys):
    from cell.cli import main

    for argv, field in ((["--population", "0"], "--population"), (["--population", "3", "--seeds", "2"], "--seeds"),
                        (["--seed-start", "5"], "--seed-start"),
                        (["--population", "3", "--plate-error-max", "5"], "--plate-error")):
        assert main(["sweep", *argv, "--out", str(tmp_path / "s")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("screwcell: error:") and field in err and len(err.strip().splitlines()) == 1


def test_scenario_text_goes_over_the_base_and_a_resume_refuses_it(tmp_path):
    import argparse

    from cell.scenario import load_scenario
    from cell.sweep_driver import _settings

    p = argparse.ArgumentParser()
    sweep.add_arguments(p)
    st = _settings(p.parse_args(["--scenario", "fast", "--scenario-text", "calibration: {offset: map}",
                                 "--population", "2", "--out", str(tmp_path / "s")]))
    assert st["scenario_text"] == "calibration: {offset: map}"
    assert load_scenario(st["scenario"], text=st["scenario_text"]).calibration.offset == "map"
    assert load_scenario(st["scenario"]).calibration.offset == "pixel"
    with pytest.raises(InputError, match="--scenario-text"):
        _settings(p.parse_args(["--resume", str(tmp_path / "s"), "--scenario-text", "calibration: {offset: pixel}"]))


def test_sigterm_ends_a_sweep_as_ctrl_c_does():
    """A batch scheduler's SIGTERM must reach the sweep's KeyboardInterrupt path (cancel the
    running tasks, keep every finished configuration) and the old handler comes back after."""
    import os
    import signal

    from cell.sweep_driver import _terminate_as_interrupt

    before = signal.getsignal(signal.SIGTERM)
    previous = _terminate_as_interrupt()
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):      # the handler runs between bytecodes
                pass
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert signal.getsignal(signal.SIGTERM) is before
