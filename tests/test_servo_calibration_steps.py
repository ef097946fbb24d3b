"""The framing and the offset calibration on every cell (issue 15, the population's failures).

- Framing: the laser edge search judges a return by the *step in range* on its own probe line,
  not by an absolute band about the levelled frame. The laser here is a hand-built world along
  one probe line: the plate face 2.2 mm above the frame estimate (beyond the old 1.5 mm band),
  drifting along the line, the fixture 8 mm (the plate's thickness) below it, the table below
  that and the coupon back at face height beyond; the expectation is where that world puts the
  edge. The levelling's points: one on the fixture (the plate yawed about corner a) must be
  moved onto the face before the plane is fitted.
- Offset mark: a mark pressed several mm off-centre is found anywhere in the frame as the one new
  dark dot (synthetic frames, the expectation is where the dot was drawn).
- Offset check: a driver whose commanded shifts are scaled by (I + E) (the nominal kinematics'
  error) must be calibrated to the fixed point (I + E)^-1 r0 by hand, and a scatter far above
  the repeatability must stop the calibration instead of screwing with it.
"""
from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from cell.steps import framing, offset
from cell.steps.base import ProgramError
from perception.marker import (MarkerNotFoundError, centroid_reach_px, find_dot_center, find_new_dot, new_dot_center,
                               old_dot_near)
from step_helpers import COLS, ROWS, drive, fast_program



@pytest.fixture
def b():
    return fast_program()


def line_world(edge_mm, face_mm=2.2, drift_per_mm=0.02, hole=None, thickness_mm=8.0):
    """Height (mm, along the frame's normal; None = no return) at s mm along the x = 0 probe
    line (s > edge_mm: on the plate)."""
    def z(s):
        if s >= edge_mm:
            if hole is not None and hole[0] <= s <= hole[1]:
                return face_mm - thickness_mm          # the bore: the beam reaches the fixture
            return face_mm + drift_per_mm * s
        if s >= edge_mm - 20.0:
            return face_mm - thickness_mm              # the fixture, 20 mm wider than the plate
        if s >= edge_mm - 30.0:
            return face_mm - 28.0                      # the table
        return face_mm + 0.1                           # the coupon, back at the face height
    return z


def fake_laser(monkeypatch, z_of_s, axis=0):
    probes = []

    def laser_at(b, X_WF, p_F_mm, q_seed):
        s = float(p_F_mm[axis])
        probes.append(s)
        z = z_of_s(s)
        return (None if z is None else np.array([p_F_mm[0], p_F_mm[1], z]) * 1e-3), q_seed
        yield

    monkeypatch.setattr(framing, "laser_at", laser_at)
    return probes


@pytest.mark.parametrize("edge_mm", [2.67, -17.5, -30.0])
def test_edge_found_by_the_step_in_range_where_the_levelled_band_saw_only_the_fixture(b, monkeypatch, edge_mm):
    """2.67 mm inside, and 17.5 / 30 mm outside (the plate yawed 2 deg about corner a: beyond the
    old +-21 mm search at x = 400 mm); the face 2.2 mm above the estimate, outside the old band."""
    fake_laser(monkeypatch, line_world(edge_mm))
    p0 = np.array([0.0, 100.0])
    edge_W, _ = drive(framing.find_edge(b, RigidTransform(), p0, 0, None))
    assert edge_W[0] * 1e3 == pytest.approx(edge_mm, abs=framing.EDGE_RESOLUTION_MM)
    assert edge_W[2] * 1e3 == pytest.approx(2.2 + 0.02 * edge_mm, abs=0.05)     # on the face, not the fixture


def test_a_grazing_return_at_the_edge_does_not_lower_the_edge_point(b, monkeypatch):
    """The beam straddling the edge returns a height between face and fixture (seed 33: -1.3 to
    -2.8 mm against a face at 0 and the fixture at -8); inside the half-step band it counts as the
    face, but the edge point keeps the face's height, or the frame through it tilts (the `fast`
    default was framed 0.7 deg off that way and its offset presses then missed the coupon)."""
    world = line_world(2.67)

    def z(s):
        return 2.2 - 3.0 if 2.67 <= s < 2.67 + 0.3 else world(s)      # a 0.3 mm graze band

    fake_laser(monkeypatch, z)
    edge_W, _ = drive(framing.find_edge(b, RigidTransform(), np.array([0.0, 100.0]), 0, None))
    assert edge_W[2] * 1e3 == pytest.approx(2.2 + 0.02 * 2.67, abs=0.05)


def test_a_countersink_on_the_probe_line_is_refused_not_taken_for_the_edge(b, monkeypatch):
    fake_laser(monkeypatch, line_world(-20.0, hole=(-8.0, -4.0)))
    with pytest.raises(ProgramError, match="a hole, not the plate edge"):
        drive(framing.find_edge(b, RigidTransform(), np.array([0.0, 100.0]), 0, None))


def test_no_face_anywhere_is_refused(b, monkeypatch):
    fake_laser(monkeypatch, lambda s: None)
    with pytest.raises(ProgramError, match="no plate edge"):
        drive(framing.find_edge(b, RigidTransform(), np.array([0.0, 100.0]), 0, None))


def test_a_levelling_point_on_the_fixture_is_moved_onto_the_face(b, monkeypatch):
    """Seed 33 of 1-100 (plate yawed 1.96 deg about corner a): the point 12 mm inside the drawing's
    edge at x = 480 mm read the fixture, 7.4 mm below the other two, and the plane through it was
    tilted by degrees. The world: the plate's y = 0 edge at y = 17 mm near x = 480 mm."""
    def z(p):
        return 0.5e-3 if p[1] > 17.0 else 0.5e-3 - 8e-3

    def laser_at(b, X_WF, p_F_mm, q_seed):
        p = np.asarray(p_F_mm, float)
        return np.array([p[0] * 1e-3, p[1] * 1e-3, z(p)]), q_seed
        yield

    monkeypatch.setattr(framing, "laser_at", laser_at)
    pts = [np.array([20.0, 30.0]), np.array([480.0, 12.0]), np.array([250.0, 188.0])]
    hits = [np.array([p[0] * 1e-3, p[1] * 1e-3, z(p)]) for p in pts]
    new_pts, new_hits, _ = drive(framing.plane_points_on_face(b, RigidTransform(), pts, hits, None))
    assert all(h[2] == pytest.approx(0.5e-3) for h in new_hits)               # all three on the face
    assert np.allclose(new_pts[0], pts[0]) and np.allclose(new_pts[2], pts[2])
    assert new_pts[1][1] > 17.0 and np.hypot(*(new_pts[1] - pts[1])) <= framing.PLANE_STEP_IN_MM + 2.0
    # a point that never reaches the face within the steps is refused
    monkeypatch.setattr(framing, "laser_at", lambda b, X, p, q: (yield from laser_at(b, X, [p[0], 0.0], q)))
    with pytest.raises(ProgramError, match="below the face"):
        drive(framing.plane_points_on_face(b, RigidTransform(), pts, [hits[0], hits[1] * [1, 0, 1], hits[2]], None))


def test_a_levelling_point_that_falls_off_the_face_in_a_later_round_is_moved_on_again(b, monkeypatch):
    """Population cell 1017 (7.7 mm arm error): the first round's points were on the face, but
    the levelled frame tilted the tool and the beam's spot moved off the plate's edge onto the
    fixture; the later rounds read 8 mm spreads and the plane accepted after the last one was
    tilted 2.9 deg (its presses on the coupon went 3.9 mm deep, no mark). The world: the face as
    the nominal arm reads it rises 0.01 mm per mm of y, the beam is 150 mm long along the frame
    normal, the fixture's edge at y = 18 mm; expectation: the face's own slope."""
    slope, edge, beam = 0.01, 18.0, 150.0

    def laser_at(b, X_WF, p_F_mm, q_seed):
        n = X_WF.rotation().matrix()[:, 2]
        p = (X_WF @ np.r_[np.asarray(p_F_mm, float) * 1e-3, 0.0]) * 1e3 + beam * np.r_[n[:2] / n[2], 0.0]
        z = 0.5 + slope * p[1] - (0.0 if p[1] > edge else 8.0)
        return np.array([p[0], p[1], z]) * 1e-3, q_seed
        yield

    monkeypatch.setattr(framing, "laser_at", laser_at)
    X, P, n, spreads, _ = drive(framing.level(b, None))
    assert spreads[-1] <= 4 * b.cfg.laser_noise_sigma_mm * 1e-3            # converged, on one face
    want = np.array([0.0, -slope, 1.0]) / np.hypot(slope, 1.0)
    assert np.degrees(np.arccos(min(1.0, float(n @ want)))) < 0.01         # the face's own slope
    assert all(p[1] * 1e3 - beam * slope > edge for p in P)                 # every point on the plate


# ---------------------------------------------------------------------------- offset mark
def _frame(dots, rng, shift=(0.0, 0.0), radius=5.7):
    rr, cc = np.mgrid[0:ROWS, 0:COLS].astype(float)
    img = 200.0 - 60.0 * ((rr - ROWS / 2) ** 2 + (cc - COLS / 2) ** 2) / ROWS ** 2      # ring-light fall-off
    for r, c in dots:
        d = np.hypot(rr - r - shift[0], cc - c - shift[1])
        img = img * (1.0 - 0.8 * np.clip(radius + 0.5 - d, 0.0, 1.0))
    return np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)


def test_a_mark_far_off_centre_is_the_one_new_dot_and_never_an_old_one():
    rng = np.random.default_rng(3)
    r = 5.7                                   # a 0.8 mm disc at the fast camera's 0.07 mm/px
    centre = ((ROWS - 1) / 2, (COLS - 1) / 2)
    old = [(centre[0], centre[1] - 114.0), (centre[0] + 114.0, centre[1])]        # marks 8 mm away
    new = (centre[0] + 80.3, centre[1] - 70.6)                                   # 7.5 mm off-centre
    before, after = _frame(old, rng), _frame(old + [new], rng, shift=(0.1, -0.1))   # + repeatability
    rc0 = find_new_dot(before, after, r)
    rc = find_dot_center(after, r, (rc0[0], rc0[1], 3 * r + 6))
    assert np.hypot(rc[0] - new[0] - 0.1, rc[1] - new[1] + 0.1) < 0.5
    # the old windowed search (+-6 mm about the centre) could not hold its ring: it was refused
    with pytest.raises(MarkerNotFoundError):
        find_new_dot(before, _frame(old, rng, shift=(0.1, 0.1)), r)                 # nothing new
    with pytest.raises(MarkerNotFoundError, match="ambiguous"):
        find_new_dot(before, _frame(old + [new, (100.0, 700.0)], rng), r)          # two new


def test_a_first_mark_beside_an_old_one_is_flagged_and_measured_on_the_new_darkening():
    """Cell 1021 (population, fast camera): the half-turned first press landed 0.53 mm from the
    other orientation's mark; the centroid on the after frame took the old mark, and the driver
    pixel came out 0.14 mm off. Expectation: the true centres drawn into the frames."""
    rng = np.random.default_rng(5)
    r = 5.7
    centre = ((ROWS - 1) / 2, (COLS - 1) / 2)
    old = [(centre[0] + 1.5, centre[1] + 7.4), (centre[0] - 114.0, centre[1])]      # 0.53 mm, 8 mm
    new = centre
    before, after = _frame(old, rng), _frame(old + [new], rng, shift=(0.05, -0.05))
    rc0 = find_new_dot(before, after, r)
    half = 3 * r + 6
    naive = find_dot_center(after, r, (rc0[0], rc0[1], half))
    assert np.hypot(naive[0] - new[0], naive[1] - new[1]) > 2.0          # the old way: off by pixels
    d = old_dot_near(before, rc0, r, centroid_reach_px(r, half))
    assert d is not None and d < 12.0                                     # flagged: the old one is there
    rc = new_dot_center(before, after, r, (rc0[0], rc0[1], half))
    assert np.hypot(rc[0] - new[0], rc[1] - new[1]) < np.hypot(naive[0] - new[0], naive[1] - new[1])
    # marks at the designed clearance (4 mm = 57 px) are not flagged, and a lone dot is measured as before
    far = [(centre[0], centre[1] - 57.0 - 2.6 * r - 3 - np.sqrt(2) * half - 1), (centre[0] + 114.0, centre[1])]
    b2, a2 = _frame(far, rng), _frame(far + [new], rng)
    assert old_dot_near(b2, find_new_dot(b2, a2, r), r, centroid_reach_px(r, half)) is None


# ---------------------------------------------------------------------------- offset check
def fake_presses(b, monkeypatch, r0, E, sigma, rng):
    """The driver lands at r0 - (I + E) c (+ scatter) from the servo pixel for a commanded
    correction c; the camera measures that miss (eq10 = identity on mm)."""
    last = {}

    def land(c):
        return np.asarray(r0) - (np.eye(2) + E) @ np.asarray(c) + rng.normal(0.0, sigma, 2)

    def coarse_mark(b, spot):
        last["miss"] = land(np.zeros(2))
        return last["miss"], False
        yield

    def press_mark(b, spot, correction):
        last["miss"] = land(correction)
        return None
        yield

    def photo(label="", roi=None):
        return None
        yield

    def find_dot(img, disc, what, search=None):
        return last["miss"]
        yield

    monkeypatch.setattr(offset, "coarse_mark", coarse_mark)
    monkeypatch.setattr(offset, "press_mark", press_mark)
    monkeypatch.setattr(b, "photo", photo)
    monkeypatch.setattr(b, "find_dot", find_dot)
    monkeypatch.setattr(b, "eq10", lambda rc, A=None: np.asarray(rc, float))
    monkeypatch.setattr(b, "coupon_F", lambda key: np.zeros(2))


def test_offset_is_the_fixed_point_of_the_corrected_presses_and_verified(b, monkeypatch):
    r0 = np.array([5.2, -1.8])                              # a 5.5 mm half-turn residual
    E = np.array([[0.012, -0.004], [0.006, 0.010]])          # ~1.3 % error of a commanded shift
    fake_presses(b, monkeypatch, r0, E, 0.002, np.random.default_rng(5))
    events = []
    drive(offset.offset_calibration(b), events)
    want = np.linalg.solve(np.eye(2) + E, r0)                # lands on the servo pixel (by hand)
    assert np.hypot(*(b.k.offset_mm - want)) < 0.005
    # the old estimate (the mean of all four, the uncorrected one included) is off by ~E r0 / 4
    assert np.hypot(*(E @ r0)) / 4 > 0.015
    tol = offset.check_tolerance_mm(b, 2)
    assert tol == pytest.approx(offset.OFFSET_CHECK_SIGMAS * 0.02 / 3 * np.sqrt(1.5))
    assert b.k.offset_check_mm <= tol
    chk = [e for e in events if getattr(e, "record", {}).get("type") == "offset_check"]
    assert chk and chk[0].record["extra_presses"] == 0


def test_an_offset_that_cannot_be_verified_stops_the_run_instead_of_screwing(b, monkeypatch):
    fake_presses(b, monkeypatch, np.array([3.0, 1.0]), np.zeros((2, 2)), 0.05, np.random.default_rng(7))
    with pytest.raises(ProgramError, match="not verified within"):
        drive(offset.offset_calibration(b))


def test_press_spots_stay_on_the_coupon_clear_of_the_marker_and_of_every_earlier_mark(b):
    from cell.station import coupon_layout_F

    b.k.X_WF = b.X_WF_prior
    lay = coupon_layout_F(b.panel)
    c, marker = b.coupon_F("centre"), b.coupon_F("marker")
    coarse = b.coupon_F("press") + np.asarray(offset.COARSE_SPOT_MM[1])
    # the coarse spot: an uncorrected mark 9 mm off in any direction still lands on the coupon
    assert np.all(np.abs(coarse - c) + 9.0 < lay["half"]) and np.hypot(*(coarse - marker)) > lay["marker_radius"] + 9.0
    marks = [coarse + [5.0, -2.0]]
    for _ in range(7):
        free = offset.free_spots(b, marks, coarse)
        s = free[0]
        assert np.all(np.abs(s - c) <= lay["half"] - offset.SPOT_EDGE_MM + 1e-9)
        assert np.hypot(*(s - marker)) >= lay["marker_radius"] + offset.MARK_CLEARANCE_MM
        assert min(np.hypot(*(s - np.asarray(m))) for m in marks) >= offset.MARK_CLEARANCE_MM
        marks.append(s + [0.01, -0.01])


def test_population_cell_33_is_framed_within_its_arm_error_on_the_station():
    """Seed 33 of the population's draw (1.75 mm of arm error, plate 4.6 mm / 1.96 deg): before
    this fix the framing stopped ("no plate edge within +-21 mm"), and a line-relative band alone
    framed it 26.7 mm off at the worst hole (the fixture's edge). Expectation: through the nominal
    kinematics a frame is off by about the arm's absolute error, so every hole within it + 1 mm."""
    from cell import sweep
    from cell.controller import Emit, Move
    from cell.diagram import MakeCellDiagram, start_simulator
    from cell.report import calibration_figures
    from cell.scenario import load_scenario
    from cell.station import sample_truth

    base = load_scenario("fast")
    cfg = sweep.population_configs(1, 33, 8.0, (5.0, 2.0))[0]
    arm_base, poses = sweep.base_arm_errors(base), sweep.working_poses(base)

    def measure(scale):
        trial = sweep.config_scenario(base, cfg, 0.0)
        trial.arm_errors = sweep.scaled_arm(arm_base, scale)
        truth = sample_truth(trial)
        return sweep.absolute_error_mm(truth.dh_nominal, truth.dh_true, poses)

    scale, measured = sweep.calibrate_arm_scale(measure, cfg["arm_error_mm"])
    scenario = sweep.config_scenario(base, cfg, 0.0)
    scenario.arm_errors = sweep.scaled_arm(arm_base, scale)

    def steps(b):
        q = b.home_q()
        yield Move(q)
        yield from framing.three_point_framing(b, q)
        yield Emit({"type": "framing", **b.k.framing})
        yield Emit({"type": "done", "compute_s": b.compute_s})

    cell = MakeCellDiagram(scenario, steps=steps)
    sim = start_simulator(cell)
    ctx = sim.get_mutable_context()
    sim.Initialize()
    port = cell.diagram.GetOutputPort("sim.scored_events")
    while not any(e.get("type") in ("done", "error") for e in port.Eval(ctx)) and ctx.get_time() < 120.0:
        sim.AdvanceTo(ctx.get_time() + 1.0)
    events = list(port.Eval(ctx))
    fe = calibration_figures(cell.truth, scenario, events)["frame_error"]
    assert fe["hole_position_error_max_mm"] <= measured + 1.0, (measured, fe)


def test_an_edge_far_inside_is_found_on_a_dense_panel_with_no_hole_free_point_inwards(monkeypatch):
    """dense40's x = 0 probe line at y = 35 mm has no point 14-42 mm in that is clear of every
    countersink by the laser's margin (population cell 5003 of dense40 stopped there: the edge
    10.4 mm inside the drawing's, past the first inside probe). Inwards it now also reads points
    outside every drawn countersink, and the edge is found where it is."""
    b = fast_program("dense40")
    p0 = np.array([0.0, 35.0])
    pts = np.array([[s, 35.0] for s in np.arange(14.0, 42.01, 7.0)])
    assert not framing.clear_mask(b, pts).any()           # the premise: no fully clear point inwards
    probes = fake_laser(monkeypatch, line_world(10.4))
    edge_W, _ = drive(framing.find_edge(b, RigidTransform(), p0, 0, None))
    assert edge_W[0] * 1e3 == pytest.approx(10.4, abs=framing.EDGE_RESOLUTION_MM)
    assert probes[:2] == [7.0, 14.0]     # the first inside probe, then the first point outside every countersink


def test_first_press_finds_another_spot_when_earlier_marks_take_both(b):
    """Dense40 cell 5091 (6.8 mm of arm error, frame off by 2.2 deg) stopped with "no free spot for
    the first press": the other orientation's marks, pressed several mm from where they were aimed,
    took both the designated spot and the middle. Then the free grid spots at least COARSE_EDGE_MM
    inside the coupon's edges come next, nearest the designated spot, clear of the marker and of
    every mark; with both free the order is as before."""
    from cell.station import coupon_layout_F

    b.k.X_WF = b.X_WF_prior
    b.orient = -1
    lay = coupon_layout_F(b.panel)
    p, c, marker = b.coupon_F("press"), b.coupon_F("centre"), b.coupon_F("marker")
    designated = p + np.asarray(offset.COARSE_SPOT_MM[-1])
    middle = p + np.asarray(offset.COARSE_RETRY_SPOT_MM)
    first_two = list(offset.first_spots(b, p, []))[:2]
    assert np.allclose(first_two[0], designated) and np.allclose(first_two[1], middle)
    marks = [designated + [1.0, 0.5], middle + [-0.5, 1.5]]
    spots = list(offset.first_spots(b, p, marks))
    assert spots, "no fallback spot"
    for s in spots:
        assert np.all(np.abs(s - c) <= lay["half"] - offset.COARSE_EDGE_MM + 1e-9)
        assert np.hypot(*(s - marker)) >= lay["marker_radius"] + offset.MARK_CLEARANCE_MM
        assert min(np.hypot(*(s - m)) for m in marks) >= offset.MARK_CLEARANCE_MM
    d = [np.hypot(*(s - designated)) for s in spots]
    assert d == sorted(d)
    b.orient = 1
