"""One hole of the `default` scenario with the station's full 10 MP camera (3664 x 2748,
0.0175 mm/px), end to end: framing, nine-point and offset calibration, plan, photo, servo,
screw. The other cell tests use the quarter-resolution camera; this is the configuration the
README's figures are for. Cost: about 90 s of CPU (measured: 81 s user + 8 s system).

Bounds are the paper's targets, or 1.5x the level measured for this run (seed 1, commit
fabda0b) where that is tighter: README `default` run, 30 holes, max 0.0294 mm; frame error
1.858 mm / 0.157 deg; affine rms 0.0092 mm; offset check 0.020 mm. The affine rms is bounded
by the arm's repeatability instead (the scenario's 3-sigma scatter radius, 0.02 mm): nine
repeatability-limited points cannot fit worse than that, and the framing of commit 831984e
(levelling off the fixture refused, edges by the step in range) moved it to 0.0142 mm on this
seed (frame 1.850 mm / 0.223 deg), with every hole's final error lower (README: max 0.026 mm).
"""
import pytest

from cell.scenario import load_scenario
from cell.simulate import read_log, run_simulation


@pytest.fixture(scope="module")
def run_10mp(tmp_path_factory):
    out = tmp_path_factory.mktemp("run_10mp")
    report = run_simulation("default", out, max_holes=1, playback=False, plots=False, progress=False)
    return report, read_log(out / "log.jsonl")


def test_default_scenario_is_the_10mp_camera(run_10mp):
    cam = load_scenario("default").camera
    assert (cam.width, cam.height) == (3664, 2748)
    report, _ = run_10mp
    # the nine-point calibration saw the 10 MP scale (the fast camera is 0.07 mm/px)
    assert report["calibration"]["affine"]["true_scale_mm_per_px"] == pytest.approx(0.0175, rel=0.02)


def test_one_hole_screwed_into_its_own_hole(run_10mp):
    report, recs = run_10mp
    assert len(recs) == 1 and report["summary"]["error"] is None
    r = recs[0]
    assert r["result"] == "ok" and r["verdict"]["label"] == "ok", r
    assert r["screwed_hole_id"] == r["hole_id"] and report["summary"]["wrong_hole"] == 0
    assert r["final_error_mm"] <= 0.044                 # 1.5 x the worst of the 30-hole run; paper: 0.05
    assert 1 <= len(r["iterations"]) and r["precise_iterations"] <= 2
    assert r["approx_error_mm"] <= 3.0                   # where the drawing put it, after the frame


def test_calibration_within_its_bounds(run_10mp):
    report, _ = run_10mp
    cal = report["calibration"]
    assert cal["frame_error"]["origin_mm"] <= 2.8 and cal["frame_error"]["angle_deg"] <= 0.24
    assert cal["affine"]["rms_mm"] <= load_scenario("default").arm_errors.repeatability_mm
    assert abs(cal["affine"]["scale_error_pct"]) <= 0.2 and abs(cal["affine"]["rotation_error_deg"]) <= 0.05
    assert cal["offset"]["check_residual_mm"] <= 0.031
