"""The servo on every cell (issue 15): bounds that follow the cell's errors, recovery from a
refused registration that never turns into a guess, and the hard corner of the sweep.

Unit part: a synthetic photo of the paper plate whose drawing is off by a known amount (the
expectation is the generator's truth). Integration part: the sweep's own configuration runner
on seed 21 at 6 mm arm error and +-5 mm / +-2 deg plate, 2 holes: before this issue its second
hole (taken after the offset move, camera half-turned) was refused every time (docs/sweep.md).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cell.steps.positioning import PRECISE_BOUND_MM, ServoErrors, to_orient, widen
from models.end_effector import WORKING_DISTANCE
from models.screw_sizes import SCREW_SIZES
from perception.calibration import nine_point_affine
from perception.holes import DetectedHole
from perception.registration import register_constellation, target_identity_check
from step_helpers import COLS, FOCAL, ROWS, drive, fast_program


@pytest.fixture
def program():
    b = fast_program()
    s = WORKING_DISTANCE * 1e3 / FOCAL
    A = np.array([[0.0, -s], [s, 0.0]])                       # columns along X_F, rows along -Y_F
    centre = np.array(b.centre)
    cams = np.array([[x, y] for x in (-10.0, 0.0, 10.0) for y in (-8.0, 0.0, 8.0)])
    marker = np.array([0.0, 0.0])
    pixels = centre - np.linalg.solve(A, (marker - cams).T).T   # the marker seen from each camera stop
    b.k.affine = nine_point_affine(pixels, cams)
    return b


def photo(b, camera_mm, drawing_off_mm, drop=()):
    """Detections of every drawing hole in view when the plate really is ``drawing_off_mm`` away
    from the drawing (exact centres, true sizes)."""
    holes = b.in_view(camera_mm, 15.0)
    px = b.predicted_px(np.asarray(camera_mm) - np.asarray(drawing_off_mm), holes)
    dets, ids = [], []
    for h, (r, c) in zip(holes, px):
        rad = 0.5 * h.countersink_mm / b.mm_per_px_nominal
        if h.id in drop or not (rad + 1 <= r <= ROWS - 2 - rad and rad + 1 <= c <= COLS - 2 - rad):
            continue
        dets.append(DetectedHole(r, c, SCREW_SIZES[h.size].bore_mm / b.mm_per_px_nominal, 2 * rad, True, h.size,
                                 0.9, r, c, r, c))
        ids.append(h.id)
    return dets, ids


def register(b, dets, camera_mm, bound_mm):
    holes = b.in_view(camera_mm, bound_mm)
    return register_constellation(dets, holes, b.predicted_px(camera_mm, holes), b.mm_per_px_nominal, (ROWS, COLS),
                                  max_offset_mm=bound_mm)


def test_orientation_conversion_is_the_measured_shift_and_round_trips(program):
    program.k.flip_shift_mm = np.array([2.3, -0.4])
    p = np.array([10.0, 20.0])
    assert np.allclose(to_orient(program, p, 1, -1), p + [2.3, -0.4])
    assert np.allclose(to_orient(program, to_orient(program, p, 1, -1), -1, 1), p)
    assert np.allclose(to_orient(program, p, -1, -1), p)


def test_bounds_follow_the_largest_measured_error_never_below_the_floor():
    st = ServoErrors(drawing_mm=[1.0])
    assert st.subarea_bound() == 7.5 and st.precise_bound() == PRECISE_BOUND_MM
    st.drawing_mm.append(5.0)
    st.first_move_mm += [0.3, 1.4]
    assert st.subarea_bound() == pytest.approx(10.0) and st.precise_bound() == pytest.approx(2.8)


def test_a_refusal_for_the_bound_is_retried_wider_and_then_maps_every_hole_right(program):
    b = program
    hole = b.panel.holes[len(b.panel.holes) // 2]
    cam = np.array([hole.x_mm, hole.y_mm])
    off = np.array([2.3, -0.5])                  # seed 21's half-turn residual, past the 2 mm bound
    dets, ids = photo(b, cam, off)
    assert len(dets) >= 1
    reg = register(b, dets, cam, PRECISE_BOUND_MM)
    assert reg.refused                            # the failure, reproduced
    reg2, bound = drive(widen(b, dets, reg, cam, PRECISE_BOUND_MM, 7.5))
    assert not reg2.refused and bound == pytest.approx(2 * PRECISE_BOUND_MM)
    assert reg2.mapping == ids                    # every detection carries its true id
    t_mm = np.hypot(*reg2.translation_px) * b.mm_per_px_nominal
    assert t_mm == pytest.approx(math.hypot(*off), abs=0.05)
    assert any("retried within 4.00 mm: accepted" in n for n in b.notes)


def test_a_missing_target_stays_missing_after_widening_never_a_neighbour(program):
    b = program
    hole = b.panel.holes[len(b.panel.holes) // 2]
    cam = np.array([hole.x_mm, hole.y_mm])
    dets, ids = photo(b, cam, [2.3, -0.5], drop={hole.id})
    reg = register(b, dets, cam, PRECISE_BOUND_MM)
    reg2, _ = drive(widen(b, dets, reg, cam, PRECISE_BOUND_MM, 7.5))
    chk = target_identity_check(reg2, hole.id, dets, b.centre)
    assert not chk.ok and chk.detection_index is None
    assert hole.id not in reg2.mapping


def test_hard_corner_seed21_at_6mm_every_hole_located_none_wrong(tmp_path):
    """The sweep's configuration runner (no Ray), 2 holes: the second is the one the offset
    move half-turned the camera for."""
    from cell import sweep
    from cell.scenario import load_scenario

    base = load_scenario("fast")
    base.random_seed = 21
    cfg = sweep.sweep_configs([6.0], [(5.0, 2.0)], 1, base_seed=21)[0]
    res = sweep.run_config(base, cfg, tmp_path / cfg["name"], sweep.working_poses(base), sweep.base_arm_errors(base), 2)
    assert res["error"] is None
    assert res["wrong_hole"] == 0
    assert (res["ok"], res["planned"]) == (2, 2), res["failure_reasons"]
    assert res["camera_error_mm"]["max"] <= 0.03      # the servo's accept tolerance, true


def _population_cell(tmp_path, seed, holes, base=None):
    """Run population cell ``seed`` (the issue's draw: arm 0-8 mm, plate +-5 mm / +-2 deg) on
    ``base`` (default `fast`) through the sweep's runner, ``holes`` holes, and check what every such
    test needs: it ran to the end, every hole ok, none into a wrong hole. Returns (result, folder)."""
    from cell import sweep
    from cell.scenario import load_scenario

    base = base if base is not None else load_scenario("fast")
    cfg = sweep.population_configs(1, seed, 8.0, (5.0, 2.0))[0]
    out = tmp_path / cfg["name"]
    res = sweep.run_config(base, cfg, out, sweep.working_poses(base), sweep.base_arm_errors(base), holes)
    assert res["error"] is None, res["error"]
    assert res["wrong_hole"] == 0
    assert (res["ok"], res["planned"]) == (holes, holes), res["failure_reasons"]
    return res, out


DENSE40_FAST = ("camera: {name: camera, width: 916, height: 687, focal: !FocalLength {x: 2142.857, y: 2142.857}, "
                "renderer_name: vtk}\nservo: {tolerance_mm: 0.025, accept_mm: 0.04}")


def test_dense40_cell_5051_at_6mm_registers_its_sheared_photos_none_wrong(tmp_path):
    """The dense40 capability study's cell 5051 (6.2 mm of arm error; `fast` camera), 2 holes:
    before the scale-and-shear recovery every sub-area photo was refused for weak evidence (its
    nine-point affine 1.8 % off in scale) and no hole was screwed (docs/sweep.md)."""
    from cell.scenario import load_scenario

    _, out = _population_cell(tmp_path, 5051, 2, load_scenario("dense40", text=DENSE40_FAST))
    log = (out / "log.jsonl").read_text()
    assert "scale and shear free" in log and "accepted, scale" in log


def test_population_cell_1125_presses_its_coupon_below_the_expected_face(tmp_path):
    """Population cell 1125 (6.3 mm of arm error, frame estimate 14.5 mm / 1.5 deg off; `fast`):
    the frame estimate puts the coupon 3.5 mm low, so the extended tip would stand 3.5 mm below its
    face; the simulated truth counted that as no contact, left no mark and the run stopped at the
    offset calibration (docs/sweep.md). A face the bit meets on its way down is pressed: 1 hole."""
    res, _ = _population_cell(tmp_path, 1125, 1)
    assert res["final_error_mm"]["max"] <= 0.05


def test_population_cell_1021_first_half_turned_mark_beside_an_old_one_is_only_a_seed(tmp_path):
    """Population cell 1021 (7.0 mm of arm error; `fast`): the half-turned first press landed
    0.3-0.5 mm from a mark of the other orientation; its centroid took the old mark, the driver
    pixel came out 2 px (0.14 mm) off, and the half-turned hole P305 was screwed 0.100 mm off
    (docs/sweep.md). The mark is now flagged and only places the next press: 2 holes."""
    import json

    res, out = _population_cell(tmp_path, 1021, 2)
    ver = json.loads((out / "report.json").read_text())["calibration"]["offset"]["verification"]
    assert ver["coarse_seed_only"] == [False, True]
    assert ver["check_mm"] < 0.05                     # 0.171 mm with the old mark in the mean
    assert res["final_error_mm"]["max"] <= 0.05       # P305: 0.100 mm before


def test_population_cell_1088_a_centring_over_the_tolerance_is_corrected(tmp_path):
    """Population cell 1088 (7.55 mm of arm error), its first hole P204: the first precise photo
    measures 0.0243 mm. At `fast`'s old 0.025 mm tolerance it was screwed uncorrected and the bit
    landed 0.0546 mm off; at the default's 0.02 mm, which `fast` now takes, it is corrected
    (0.0215 mm; docs/sweep.md). 1 hole."""
    import json

    from cell.scenario import load_scenario

    base = load_scenario("fast")
    _, out = _population_cell(tmp_path, 1088, 1, base)
    hole = [h for h in map(json.loads, (out / "log.jsonl").read_text().splitlines()) if h.get("type") == "hole"][0]
    assert hole["iterations"][0]["measured_mm"] > base.servo.tolerance_mm     # 0.0243 against 0.02
    assert hole["precise_iterations"] >= 1
    assert hole["final_error_mm"] <= 0.05
