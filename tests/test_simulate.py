"""The whole job: one short run of the fast scenario, its records, and the paper's targets."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cell.simulate import read_log, run_simulation

SCREWCELL = [sys.executable, "-m", "cell.cli"]
HOLE_KEYS = {"id", "size", "result", "final_error_mm", "precise_iterations", "screwed_hole_id"}
LOG_KEYS = {"hole_id", "size", "photo", "iterations", "final_error_mm", "precise_iterations", "screwed_hole_id",
            "curve_file", "verdict", "timings", "result"}


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fast_run")
    report = run_simulation("fast", out, max_holes=3, playback=True, plots=True, progress=False)
    return out, report


def test_run_writes_every_record(fast_run):
    out, report = fast_run
    recs = read_log(out / "log.jsonl")
    assert len(recs) == 3 and len({r["hole_id"] for r in recs}) == 3
    for r in recs:
        assert LOG_KEYS <= set(r), LOG_KEYS - set(r)
        assert r["verdict"]["label"] is not None and r["verdict"]["distances"]
        assert (out / r["curve_file"]).is_file()
        assert all({"measured_mm", "true_mm"} <= set(it) for it in r["iterations"])
    on_disk = json.loads((out / "report.json").read_text())
    assert len(on_disk["holes"]) == 3
    for h in on_disk["holes"]:
        assert HOLE_KEYS <= set(h)
    for png in ("curves", "frechet", "positioning", "plan_map"):
        assert (out / "plots" / f"{png}.png").stat().st_size > 5000
    html = (out / "playback.html").read_text()
    assert "<html" in html.lower() and len(html) > 100_000
    assert 'src="http' not in html and "src='http" not in html   # opens offline


def test_every_hole_is_screwed_into_its_own_hole_within_0_05_mm(fast_run):
    _, report = fast_run
    for h in report["holes"]:
        assert h["result"] == "ok", h
        assert h["screwed_hole_id"] == h["id"]
        assert h["final_error_mm"] <= 0.05
        assert h["precise_iterations"] <= 2
    assert report["summary"]["wrong_hole"] == 0


def test_calibration_meets_its_targets(fast_run):
    out, report = fast_run
    cal = report["calibration"]
    assert abs(cal["affine"]["scale_error_pct"]) <= 0.2
    assert abs(cal["affine"]["rotation_error_deg"]) <= 0.05
    assert cal["offset"]["check_residual_mm"] <= 0.05
    # the three-point frame comes from the nominal model's flange poses, so it carries the arm's
    # absolute error (about 2 mm with the default DH errors, docs/cell.md): the design bound is
    # 3 mm and 0.3 deg (what approximate positioning relies on, checked per hole below)
    assert cal["frame_error"]["origin_mm"] <= 3.0 and cal["frame_error"]["angle_deg"] <= 0.3, cal["frame_error"]
    # after the three-point frame the camera, sent to a hole's drawing coordinates, sees it within 3 mm
    for r in read_log(out / "log.jsonl"):
        assert r["approx_error_mm"] is not None and r["approx_error_mm"] <= 3.0


def test_resume_after_sigkill_finishes_every_hole_exactly_once(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, DRAKE_ALLOW_NETWORK="meshcat")
    args = SCREWCELL + ["simulate", "--scenario", "fast", "--max-holes", "4", "--out", str(out), "--no-playback", "--no-plots", "--quiet"]
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    log = out / "log.jsonl"
    for _ in range(4500):   # poll for up to ~15 minutes (a guard for a loaded machine, not a timing check)
        if log.exists() and log.read_text().count("\n") >= 2:
            break
        if proc.poll() is not None:
            pytest.fail("the run ended before it could be killed: " + proc.stderr.read().decode()[-500:])
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = log.read_text().splitlines()
    assert 2 <= len(before) < 4
    with open(log, "a") as f:   # a record half-written at the kill
        f.write('{"type": "hole", "hole_id": "P3')
    # resume from another directory: the run folder holds the resolved scenario and the panel
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1])] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    res = subprocess.run(SCREWCELL + ["simulate", "--resume", str(out), "--no-playback", "--no-plots", "--quiet"],
                         env=env, capture_output=True, text=True, timeout=400, cwd=elsewhere)
    assert res.returncode == 0, res.stderr[-800:]
    assert "incomplete last record" in res.stderr
    after = log.read_text().splitlines()
    assert after[:len(before)] == before           # nothing already recorded is lost or rewritten
    ids = [json.loads(line)["hole_id"] for line in after]
    assert len(ids) == 4 and len(set(ids)) == 4     # every hole exactly once
    assert all(json.loads(line)["verdict"]["label"] for line in after)


def _comparable(record):
    """A log record without what depends on the machine (wall times, the time of logging)."""
    from cell.report import WALL_KEYS

    r = {k: v for k, v in record.items() if k not in WALL_KEYS}
    r["timings"] = {k: v for k, v in record["timings"].items() if k not in WALL_KEYS}
    return r


def test_same_scenario_and_seed_give_the_same_records_under_load(fast_run, tmp_path):
    """A second run of the fast scenario (one hole, no recording, a CPU hog beside it) gives
    the first hole's log record, the framing, the calibration and the plan exactly as the
    module's run did: nothing the simulation calls decides by the wall clock."""
    out, report = fast_run
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        again = run_simulation("fast", tmp_path, max_holes=1, playback=False, plots=False, progress=False)
    finally:
        hog.kill()
        hog.wait()
    first, second = read_log(out / "log.jsonl")[0], read_log(tmp_path / "log.jsonl")[0]
    assert _comparable(first) == _comparable(second)
    for key in ("framing", "calibration"):
        assert report[key] == again[key]
    plan_a, plan_b = dict(report["plan"]), dict(again["plan"])
    assert plan_a.pop("holes_todo") == 3 and plan_b.pop("holes_todo") == 1
    assert plan_a == plan_b


def test_run_folder_keeps_the_resolved_scenario_and_the_panel(fast_run):
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    from cell.scenario import Scenario, load_scenario
    from models.panel import load_panel

    out, _ = fast_run
    kept = yaml_load_typed(schema=Scenario, filename=str(out / "resolved_scenario.yaml"), defaults=Scenario())
    assert kept.panel == "panel.yaml"
    fresh = load_scenario("fast")
    fresh.max_holes, kept.panel = 3, fresh.panel
    assert yaml_dump_typed(kept, schema=Scenario) == yaml_dump_typed(fresh, schema=Scenario)
    shipped = load_panel(Path(__file__).resolve().parents[1] / "models" / "panels" / "paper_plate.yaml")
    assert load_panel(out / "panel.yaml") == shipped


BAD_PANELS = {
    "off_plate": ("panel: {name: p, width_mm: 100, height_mm: 50, thickness_mm: 5, holes: [{id: A, x_mm: 99, y_mm: 25, size: M3}]}", "holes[0]"),
    "overlap": ("panel: {name: p, width_mm: 100, height_mm: 50, thickness_mm: 5, holes: [{id: A, x_mm: 20, y_mm: 25, size: M3}, {id: B, x_mm: 24, y_mm: 25, size: M3}]}", "holes[1]"),
    "size": ("panel: {name: p, width_mm: 100, height_mm: 50, thickness_mm: 5, holes: [{id: A, x_mm: 20, y_mm: 25, size: M7}]}", "holes[0].size"),
    "csv": ("panel: {name: p, width_mm: 100, height_mm: 50, thickness_mm: 5, holes_csv: holes.csv}", "line 3"),
}


@pytest.mark.parametrize("case", sorted(BAD_PANELS))
def test_bad_panels_give_one_line_errors(tmp_path, case):
    text, field = BAD_PANELS[case]
    panel = tmp_path / "panel.yaml"
    panel.write_text(text + "\n")
    (tmp_path / "holes.csv").write_text("id,x_mm,y_mm,size\nA,20,25,M3\nB,not-a-number,25,M3\n")
    scen = tmp_path / "scenario.yaml"
    scen.write_text(f"panel: {panel}\n")
    res = subprocess.run(SCREWCELL + ["simulate", "--scenario", str(scen), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120, env=dict(os.environ, DRAKE_ALLOW_NETWORK="meshcat"))
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith("screwcell: error:") and field in last and ("panel.yaml" in last or "holes.csv" in last), last


def test_unknown_scenario_key_is_a_one_line_error(tmp_path):
    scen = tmp_path / "scenario.yaml"
    scen.write_text("panel: paper_plate\nlaser: {range_mm: 3}\n")
    res = subprocess.run(SCREWCELL + ["simulate", "--scenario", str(scen), "--out", str(tmp_path / "o")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert "scenario.yaml" in last and "range_mm" in last


def test_after_framing_every_paper_plate_hole_is_within_3_mm_of_the_image_centre(fast_run):
    """The camera sent to each drawing hole through the three-point frame (nominal model, as the
    controller does it) sees the true hole within 3 mm of the image centre: checked for every
    hole by the true arm's kinematics and the true plate pose."""
    from pydrake.math import RigidTransform

    from cell.scenario import load_scenario
    from cell.station import sample_truth
    from models.arm import fk_flange
    from models.end_effector import tool_frame_offsets
    from planning.ik import StopIk

    _, report = fast_run
    truth = sample_truth(load_scenario("fast"))
    X_est = RigidTransform(np.array(report["framing"]["X_WF"]))
    p = truth.panel
    solver = StopIk(X_WF=X_est, plate_size_m=(p.width_mm * 1e-3, p.height_mm * 1e-3, p.thickness_mm * 1e-3))
    X_FW = truth.X_WF_true.inverse().GetAsMatrix4()
    cam = tool_frame_offsets(truth.tool_errors_m)["camera_optical"]
    worst, q = 0.0, None
    for h in p.holes:
        q = solver.camera((h.x_mm, h.y_mm), q).q
        T = X_FW @ fk_flange(truth.dh_true, q) @ cam
        o, d = T[:3, 3], T[:3, 2]
        hit = (o - o[2] / d[2] * d)[:2] * 1e3
        true_F = (X_FW @ np.r_[truth.hole_xyz_W[h.id], 1.0])[:2] * 1e3
        worst = max(worst, float(np.hypot(*(hit - true_F))))
    assert worst <= 3.0, worst
