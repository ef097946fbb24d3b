"""The cycle-time model against hand calculations, and the ``process`` / ``sequence`` switches."""
import dataclasses
import math

import numpy as np
import pytest

from planning.cycle_time import FAST, FAST_SINGLE, PAPER, CellTiming, Clock, flip_j6, precise_and_screw


def _cell(proc):
    return CellTiming(tick_s=0.02, camera_fps=8.0, image_pixels=10_000_000, detect_s=lambda px, n: 0.03,
                      register_s=0.005, ik_s=0.005, slide_stroke_m=0.030, slide_speed_m_s=0.10, slide_accel_m_s2=1.5,
                      slide_window_m=2e-4, tighten_s={"M3": 0.72778}, verdict_ticks=1, servo_settle_s=0.15,
                      process=proc)


def test_half_turn_move_and_ticks():
    # J6 half turn at v = pi, a = 12, j = 90 (UR5e model limits): T = d/v + v/a + a/j
    T = 1.0 + math.pi / 12.0 + 12.0 / 90.0
    q = np.zeros(6)
    c = Clock(_cell(PAPER))
    total = c.move(q, flip_j6(q), settle_s=0.1)
    assert c.phases["start"]["move"] == pytest.approx(T, abs=1e-6)
    assert total == pytest.approx(math.ceil((T + 0.1) / 0.02) * 0.02)      # 1.50 s: ends on a tick


def test_expected_tightening_by_hand():
    from cell.cycle_inputs import expected_tighten_s
    from quality.process_model import ProcessParams

    p = ProcessParams()
    # 5 turns + 7.5 deg at 450 rpm (2700 deg/s), then 21 deg at 60 rpm (360 deg/s)
    by_hand = (5 * 360 + 30 * (0.30 - 0.05)) / 2700.0 + (30 * 0.95 - 30 * 0.25) / 360.0
    assert expected_tighten_s(p) == pytest.approx(by_hand, rel=1e-9)
    assert by_hand == pytest.approx(0.72778, abs=1e-4)


@pytest.mark.parametrize("proc, screw_s", [
    # ik 0.02 + turn with 0.1 s settle 1.50 + slide: stroke 0.03/0.1 + 0.1/1.5 = 0.3647, less the
    # cushion's last 0.2 mm window sqrt(2 * 2e-4 / 1.5) = 0.0163 -> 0.3484 -> 0.36
    # + seat 0.10 + tighten 0.74 + verdict 0.02 + full retract 0.36
    (PAPER, 0.02 + 1.50 + 0.36 + 0.10 + 0.76 + 0.36),
    # slide started at T - 0.3647 + sqrt(2 * 0.002 / 1.5) = 1.0821 -> tick 1.10, ends 1.4484;
    # turn ends 1.40 (in position, no wait) -> slide 0.06; retract until 4 mm clear:
    # 0.1/1.5 + (0.004 - 0.00333)/0.1 = 0.0733 -> 0.08
    (FAST, 0.02 + 1.40 + 0.06 + 0.00 + 0.76 + 0.08),
])
def test_screw_phase_by_hand(proc, screw_s):
    c = Clock(_cell(proc))
    q = np.array([0.1, -1.2, 1.0, -1.4, -1.57, 0.2])
    precise_and_screw(c, q, q, "M3", corrections=0)
    assert sum(c.phases["screw"].values()) == pytest.approx(screw_s, abs=1e-6)
    # precise, no correction: ik 0.02 + (no move) settle + photo 0.02 + detect 0.035 -> 0.04
    settle = 0.16 if proc is PAPER else 0.0
    assert sum(c.phases["precise"].values()) == pytest.approx(0.02 + settle + 0.02 + 0.04, abs=1e-6)


def test_corrections_follow_repeatability():
    probs = _cell(PAPER).corrections()
    assert sum(probs.values()) == pytest.approx(1.0)
    # sigma = hypot(0.02 / 3, 0.1 * 0.0175) = 0.00689 mm; P(e > 0.02) = exp(-0.02^2 / (2 sigma^2))
    sigma = math.hypot(0.02 / 3, 0.00175)
    p_over = math.exp(-0.02 ** 2 / (2 * sigma ** 2))
    # the first photo: the approximate error too (Rayleigh, mean 0.35 mm: sigma 0.35 / sqrt(pi / 2))
    p0 = 1.0 - math.exp(-0.02 ** 2 / (2 * (sigma ** 2 + 0.35 ** 2 / (math.pi / 2))))
    assert probs[0] == pytest.approx(p0, rel=1e-9) and probs[2] == pytest.approx((1 - p0) * p_over, rel=1e-9)
    # a perfect arm (no approximate error, the `ideal` cell): as if the camera stood over the hole
    from dataclasses import replace

    assert replace(_cell(PAPER), approx_error_mm=0.0).corrections() == pytest.approx(_cell(PAPER).corrections(over=True))


def test_process_and_sequence_switches():
    from cell.scenario import load_scenario
    from models.errors import InputError

    s = load_scenario("fast", text="process: paper\nsequence: row")
    assert (s.process, s.sequence) == ("paper", "row")
    for text, key in (("process: quick", "process"), ("sequence: random", "sequence")):
        with pytest.raises(InputError) as e:
            load_scenario("fast", text=text)
        assert e.value.field == key and "\n" not in str(e.value)


def test_row_sequence_is_the_papers_plan():
    from models import PANELS_DIR
    from models.panel import load_panel
    from planning.job import plan_job

    panel = load_panel(PANELS_DIR / "paper_plate.yaml")
    opt = plan_job(panel, fov_mm=(30.0, 22.5), margin_mm=1.0)
    row = plan_job(panel, fov_mm=(30.0, 22.5), margin_mm=1.0, sequence="row")
    assert row.sequence == opt.baseline_sequence
    assert len(row.photos) == len(opt.baseline_layout.photos) >= len(opt.photos)
    assert row.sequence != opt.sequence and sorted(row.sequence) == sorted(opt.sequence)


def test_order_cost_alternates_orientation_and_takes_photos_on_first_need():
    from planning.cycle_time import optimise_order, order_cost

    # 3 holes, holes 0 and 1 in photo 0, hole 2 in photo 1; costs chosen so each entry is unique
    hop = {1: np.array([[0, 1, 2], [3, 0, 4], [5, 6, 0]], float), -1: 10 * np.array([[0, 1, 2], [3, 0, 4], [5, 6, 0]], float)}
    via = {o: hop[o] + 100 for o in (1, -1)}
    photo_of = {0: 0, 1: 0, 2: 1}
    sh, sv = np.array([0.5, 0.6, 0.7]), np.array([50.0, 60.0, 70.0])
    # 0 (from start, new photo: sv[0]) -> 1 (orientation -1, same photo: hop[-1][0,1])
    # -> 2 (orientation +1, new photo: via[1][1,2])
    assert order_cost(hop, via, photo_of, [0, 1, 2], sh, sv) == pytest.approx(50.0 + 10.0 + 104.0)
    best, c = optimise_order(hop, via, photo_of, [2, 1, 0], sh, sv, iterations=200)
    assert c <= order_cost(hop, via, photo_of, [2, 1, 0], sh, sv) and sorted(best) == [0, 1, 2]
    assert c == pytest.approx(min(order_cost(hop, via, photo_of, list(p), sh, sv)
                                  for p in __import__("itertools").permutations(range(3))))


def _stops(n, dj1=0.05):
    """n holes whose camera stops differ by dj1 on J1 only (no IK: hand-computable moves)."""
    from planning.cycle_time import HoleStops

    q0 = np.array([0.1, -1.2, 1.0, -1.4, -1.57, 0.2])
    cam = {o: np.array([q0 + [k * dj1, 0, 0, 0, 0, 0] for k in range(n)]) for o in (1, -1)}
    photo = {o: cam[o][:1].copy() for o in (1, -1)}
    return HoleStops(photo=photo, first={o: cam[o].copy() for o in (1, -1)}, cam=cam, sizes=["M3"] * n), q0


def test_driver_leg_by_hand():
    from planning.cycle_time import screw_part, turn_j6

    c = Clock(_cell(FAST))
    q = np.array([0.1, -1.2, 1.0, -1.4, -1.57, 0.2])
    q1 = q + [0.05, 0, 0, 0, 0, 0]
    screw_part(c, turn_j6(q, 1), turn_j6(q1, 1), "M3", leg=True)
    # J1 0.05 rad at v = pi, a = 8, j = 60: neither limit reached, T = 4 (d / 2j)^(1/3) = 0.2988 -> 0.30
    T = 4.0 * (0.05 / 120.0) ** (1.0 / 3.0)
    assert c.phases["screw"]["move"] == pytest.approx(T, abs=1e-9)
    # the slide goes on up from 4 mm clear: stroke 0.3667 s less 0.0733 s = 0.2933 -> starts at tick 0.30,
    # down (less the 0.2 mm window) 0.3484 later = 0.6484; the move is done at 0.30 -> slide 0.36
    # total: ik 0.02 + 0.30 + 0.36 + tighten 0.74 + verdict 0.02 + retract until clear 0.08
    assert sum(c.phases["screw"].values()) == pytest.approx(0.02 + 0.30 + 0.36 + 0.76 + 0.08, abs=1e-6)
    # the slide landed after the arm was done: the seat check's settling is added (0.18 s -> 0.18)
    from dataclasses import replace

    c2 = Clock(replace(_cell(FAST), seat_still_s=0.18))
    screw_part(c2, turn_j6(q, 1), turn_j6(q1, 1), "M3", leg=True)
    assert c2.phases["screw"]["settle"] - c.phases["screw"].get("settle", 0.0) == pytest.approx(0.18, abs=1e-9)


@pytest.mark.parametrize("proc, turns", [(FAST, 1), (FAST_SINGLE, 3)])
def test_a_batch_makes_one_half_turn(proc, turns):
    from planning.cycle_time import predict_holes

    stops, q0 = _stops(3)
    cell = _cell(proc)
    phases, n = predict_holes(cell, q0, stops, [0, 1, 2], {0: 0, 1: 0, 2: 0})
    half = 1.0 + math.pi / 12.0 + 12.0 / 90.0
    leg = 4.0 * (0.05 / 120.0) ** (1.0 / 3.0)
    # batch (3 <= BATCH_HOLES): one half turn at hole 2, then legs 2 -> 1 -> 0
    assert n == 3
    assert phases["screw"]["move"] == pytest.approx(half + 2 * leg if turns == 1 else 3 * half, abs=1e-6)


def test_batch_order_cost_by_hand():
    from planning.cycle_order import batch_order_cost

    hop = {1: np.full((3, 3), 1.0), -1: np.full((3, 3), 2.0)}
    via = {o: hop[o] + 100 for o in (1, -1)}
    cam = {1: np.array([[0, 3, 4], [5, 0, 6], [7, 8, 0]], float)}
    cam[-1] = 10 * cam[1]
    cam_via = {o: cam[o] + 1000 for o in (1, -1)}
    leg = {o: cam[o] / 10 for o in (1, -1)}
    photo_of = {0: 0, 1: 0, 2: 1}
    sh, sv = np.array([0.5, 0.6, 0.7]), np.array([50.0, 60.0, 70.0])
    # k = 2: batch [0, 1] (o = +1): start via 50 + cam[1][0,1] 3 + leg[1][1,0] 0.5;
    # batch [2] (o = -1) from the driver over 0 through photo 1: via[-1][0, 2] = 102
    assert batch_order_cost(hop, via, photo_of, [0, 1, 2], sh, sv, (cam, cam_via, leg), 2) == pytest.approx(155.5)
    # k = 3: 50 + cam[1][0,1] 3 + leg[1][1,0] 0.5 + cam_via[1][1,2] 1006 + leg[1][2,1] 0.8
    assert batch_order_cost(hop, via, photo_of, [0, 1, 2], sh, sv, (cam, cam_via, leg), 3) == pytest.approx(1060.3)


def test_fates_of_injected_faults_by_hand():
    """A hole not found costs one re-centred photo and no screw (the orientation stays); a
    rejected tightening its spindle time, the 1.2 s reversal and a full retract."""
    from dataclasses import replace

    from planning.cycle_time import predict_holes

    stops, q0 = _stops(3)
    cell = replace(_cell(FAST_SINGLE), hole_fates={1: "not_found", 2: 1.0})
    phases, n = predict_holes(cell, q0, stops, [0, 1, 2], {0: 0, 1: 0, 2: 0})
    half = 1.0 + math.pi / 12.0 + 12.0 / 90.0
    assert n == 3 and phases["screw"]["move"] == pytest.approx(2 * half, abs=1e-6)
    assert phases["screw"]["reverse"] == pytest.approx(1.2)
    # tightening: hole 0 0.74 + 0.02, hole 2 1.00 + 0.02; slide up: hole 0 until clear 0.08,
    # hole 2 the whole stroke 0.3484 -> 0.36
    assert phases["screw"]["tighten"] == pytest.approx(0.76 + 1.02, abs=1e-9)
    assert phases["screw"]["slide"] == pytest.approx(0.06 + 0.08 + 0.06 + 0.36, abs=1e-9)   # see test_screw_phase_by_hand
    assert phases["approximate"]["photo"] == pytest.approx(0.02)


def test_loose_board_photographs_every_visit_and_rephotographs_by_hand():
    """A loose board (``LooseBoard``): the photo again at every visit (holes 0, 1, 2 in photos
    0, 1, 0: three photos, not two), and a re-photo over hole 2 before it is positioned."""
    from planning.cycle_time import LooseBoard, predict_holes

    stops, q0 = _stops(3)
    stops.photo = {o: stops.cam[o][[0, 1]].copy() for o in (1, -1)}
    photo_of = {0: 0, 1: 1, 2: 0}
    fixed, _ = predict_holes(_cell(FAST_SINGLE), q0, stops, [0, 1, 2], photo_of)
    loose, _ = predict_holes(_cell(FAST_SINGLE), q0, stops, [0, 1, 2], photo_of, loose=LooseBoard(frozenset({2})))
    # each photo: one 20 ms frame, ik 0.005 -> 0.02 and detection + registration 0.035 -> 0.04
    assert fixed["photo"]["photo"] == pytest.approx(2 * 0.02) and loose["photo"]["photo"] == pytest.approx(3 * 0.02)
    assert loose["photo"]["compute"] == pytest.approx(3 * 0.06)
    # re-photo: from photo 0's stop (hole 0's) to hole 2's, J1 0.1 rad: T = 4 (0.1 / 120)^(1/3)
    # = 0.3764 s (jerk-limited, a and v below their limits) -> 0.38; + ik 0.02, frame 0.02, look 0.04
    T = 4.0 * (0.1 / 120.0) ** (1.0 / 3.0)
    assert loose["rephoto"]["move"] == pytest.approx(T, abs=1e-6)
    assert sum(loose["rephoto"].values()) == pytest.approx(0.02 + 0.38 + 0.02 + 0.04, abs=1e-6)
    assert "rephoto" not in fixed


def test_expected_rephotos_follow_the_controllers_board_model():
    """The holes the loose program re-photographs: the one after each screw at or above
    SUSPECT_RATIO of its holding couple (``planning.anchoring.slip_ratios``, every earlier
    screw tight), and the one after a reversed screw."""
    from types import SimpleNamespace

    from cell.board import Board, CarrierFriction, anchor_model
    from cell.steps.drift import SUSPECT_RATIO, expected_rephotos
    from models import PANELS_DIR
    from models.panel import load_panel
    from planning.anchoring import slip_ratios

    panel = load_panel(PANELS_DIR / "paper_plate.yaml")
    board = Board(fixtured=False, friction=CarrierFriction(0.05, 0.04))
    b = SimpleNamespace(cfg=SimpleNamespace(board=board), panel=panel)
    order = ["P205", "P305", "P105", "P206", "P309", "P207", "P209", "P106"]
    ids = [h.id for h in panel.holes]
    r = slip_ratios(anchor_model(panel, board), panel.xy() * 1e-3, [h.size for h in panel.holes], [ids.index(h) for h in order])
    want = [order[k + 1] for k in range(len(order) - 1) if r[k] >= SUSPECT_RATIO]
    assert want and expected_rephotos(b, order) == want
    # P305 reversed: P105 is re-photographed whatever its ratio; a hole not found is no tightening
    assert "P105" in expected_rephotos(b, order, {"P305": "rejected"})
    assert expected_rephotos(b, ["P205", "P305"], {"P205": "not_found"}) == []


def test_a_driver_leg_is_drawn_out_by_the_landing_only_when_the_slide_lands_first():
    """The arm is still 0.17 s after a trajectory (a flat ``still_s`` table). A short leg (J1
    0.05 rad, T = 0.2988 s: still at 0.48 s) is done before the slide lands (0.30 + 0.350 =
    0.650 s): it waits for it, then the seat check (0.18 s), with no landing extra. A long one
    (J1 0.5 rad) has its slide timed to land 2 mm before its end, during its settling, which the
    landing draws out (``leg_still_s`` 0.08 s), and no seat check."""
    from dataclasses import replace

    from planning.cycle_time import screw_part, turn_j6
    from planning.moves import move_duration

    cell = replace(_cell(FAST), seat_still_s=0.18, leg_still_s=0.08, still_s=((0.0, 0.17), (2.0, 0.17)))
    q = np.array([0.1, -1.2, 1.0, -1.4, -1.57, 0.2])
    short, long_ = q + [0.05, 0, 0, 0, 0, 0], q + [0.5, 0, 0, 0, 0, 0]
    c = Clock(cell)
    screw_part(c, turn_j6(q, 1), turn_j6(short, 1), "M3", leg=True)
    T = 4.0 * (0.05 / 120.0) ** (1.0 / 3.0)
    assert c.phases["screw"]["settle"] == pytest.approx(0.48 - T + 0.18, abs=1e-9)
    assert c.phases["screw"]["slide"] == pytest.approx(0.18 + 0.08, abs=1e-9)     # 0.650 - 0.48 -> 0.18, retract 0.08
    T = float(move_duration(turn_j6(q, 1), turn_j6(long_, 1)))
    c = Clock(cell)
    screw_part(c, turn_j6(q, 1), turn_j6(long_, 1), "M3", leg=True)
    assert c.phases["screw"]["move"] + c.phases["screw"]["settle"] == pytest.approx(
        math.ceil((T + 0.17 + 0.08) / 0.02 - 1e-9) * 0.02, abs=1e-9)
    assert c.phases["screw"]["slide"] == pytest.approx(0.08, abs=1e-9)             # landed already: retract only


def test_precise_frames_are_timed_on_their_read_out_window():
    """The precise photo reads out a window (``centred_roi``): its detection latency counts the
    window's pixels and the holes in it. The 10 MP default: 3664 x 2748 px at the nominal
    scale; a 12 mm half window is 2 * floor((1831.5 - 12 / mm_per_px) / 32) * 32 px narrower."""
    from cell.cycle_inputs import cell_timing, view_counts
    from cell.diagram import controller_config
    from cell.scenario import load_scenario, panel_path
    from models.panel import load_panel

    sc = load_scenario("default")
    cfg = controller_config(sc)
    panel = load_panel(panel_path(sc))
    t = cell_timing(cfg, panel)
    view_counts(t, cfg, panel, [])
    half = 12.0 / cfg.mm_per_px
    c0 = int(max(0.0, math.floor(((cfg.image_cols - 1) / 2.0 - half) / 32.0)) * 32)
    r0 = int(max(0.0, math.floor(((cfg.image_rows - 1) / 2.0 - half) / 32.0)) * 32)
    assert t.precise_pixels == (cfg.image_rows - 2 * r0) * (cfg.image_cols - 2 * c0) < t.image_pixels
    assert 1.0 <= t.holes_per_photo_view <= t.holes_per_hole_frame


def test_a_camera_already_over_the_hole_needs_no_correction_most_times():
    """The camera stood over the drawn hole for its photo (a photo centred on it): the first
    precise photo sees the residual scatter, P(0 corrections) = 1 - exp(-tol^2 / (2 sigma^2))
    (sigma 0.00689 mm, see test_corrections_follow_repeatability)."""
    from planning.cycle_time import predict_holes

    cell = _cell(PAPER)
    sigma = math.hypot(0.02 / 3, 0.00175)
    p_over = math.exp(-0.02 ** 2 / (2 * sigma ** 2))
    probs = cell.corrections(over=True)
    assert probs[0] == pytest.approx(1.0 - p_over) and sum(probs.values()) == pytest.approx(1.0)
    stops, q0 = _stops(2)
    stops.xy, stops.photo_xy = np.array([[0.0, 0.0], [40.0, 0.0]]), np.array([[0.0, 0.0]])
    phases, _ = predict_holes(cell, q0, stops, [0, 1], {0: 0, 1: 0})
    # hole 0 (at the photo's centre): 1 + P(1) + 2 P(2) precise photos; hole 1 likewise with its
    # own P(k) (the approximate error on the first photo, test_corrections_follow_repeatability)
    far = cell.corrections()
    n_photos = (1 + probs[1] + 2 * probs[2]) + (1 + far[1] + 2 * far[2])
    assert phases["precise"]["photo"] == pytest.approx(0.02 * n_photos, abs=1e-9)


def test_a_move_that_need_not_be_still_ends_in_position():
    """``still=False`` (the fast process's sub-area photo): the move ends ``in_position_s``
    after the trajectory, on a tick: J6's half turn 1.3950 s + 0.04 -> 1.44 s."""
    from dataclasses import replace

    c = Clock(replace(_cell(FAST), in_position_s=0.04))
    q = np.zeros(6)
    assert c.move(q, flip_j6(q), still=False) == pytest.approx(1.44, abs=1e-9)


def test_the_approximate_error_scales_with_the_arms_kinematic_errors():
    from cell.cycle_inputs import APPROX_ERROR_MM, arm_error_scale
    from cell.scenario import load_scenario

    assert arm_error_scale(load_scenario("default")) == pytest.approx(1.0)
    assert arm_error_scale(load_scenario("ideal")) == 0.0
    # every sigma doubled: twice the error (first order in small kinematic errors)
    s = load_scenario("default", text="arm_errors: {sigma_length_mm: 1.0, sigma_twist_deg: 0.2, sigma_encoder_deg: 0.2, "
                                      "sigma_tool_mm: 0.2}")
    assert arm_error_scale(s) * APPROX_ERROR_MM == pytest.approx(2 * APPROX_ERROR_MM)


def test_pure_half_turn_books_no_offset_ik():
    """With the driver pixel (``offset: pixel``) the offset move is the pure J6 half turn: the
    ``screw`` phase books no IK (the simulation's ``ProgramBase.offset_for`` is zero, so
    ``shift_q`` is never called); with the procedure's offset it books one (ik 0.005 -> 0.02)."""
    from dataclasses import replace
    from types import SimpleNamespace

    from cell.cycle_inputs import offset_shifts

    q = np.array([0.1, -1.2, 1.0, -1.4, -1.57, 0.2])
    out = {}
    for shift in (True, False):
        c = Clock(replace(_cell(PAPER), offset_shift=shift))
        precise_and_screw(c, q, q, "M3", corrections=0)
        out[shift] = c.phases["screw"]
    assert out[True]["compute"] == pytest.approx(0.02, abs=1e-9)
    assert "compute" not in out[False]
    assert sum(out[True].values()) - sum(out[False].values()) == pytest.approx(0.02, abs=1e-9)
    assert [offset_shifts(SimpleNamespace(offset=o)) for o in ("pixel", "nominal", "procedure", "map")] == \
        [False, False, True, True]


def test_tightening_is_spindle_ticks_plus_one_verdict_tick():
    """The cell's tightening action: the spindle's expected time on the tick grid (0.72778 s ->
    0.74) plus one tick for the observer's verdict (measured: action - curve = 0.02 s a screw
    on 230 screws, cell.cycle_inputs.VERDICT_TICKS) = 0.76 s."""
    from cell.cycle_inputs import VERDICT_TICKS, expected_tighten_s

    assert VERDICT_TICKS == 1
    cell = _cell(PAPER)
    cell.tighten_s = {"M3": expected_tighten_s()}
    cell.verdict_ticks = VERDICT_TICKS
    c = Clock(cell)
    c.tighten("M3")
    assert c.phases["start"]["tighten"] == pytest.approx(math.ceil(0.72778 / 0.02) * 0.02 + 0.02, abs=1e-9)
    assert c.phases["start"]["tighten"] == pytest.approx(0.76, abs=1e-9)


def test_rice_probability_by_hand():
    """P(|v + e| <= r) for a fixed offset v and 2-D Gaussian e: at v 0 the Rayleigh's closed
    form; far inside (v + 5 sigma < r) 1; far outside (v - 5 sigma > r) 0; and against a Monte
    Carlo of the same sum (independent of the quadrature)."""
    from planning.cycle_clock import p_within

    assert p_within(0.02, 0.0, 0.01) == pytest.approx(1.0 - math.exp(-0.5 * 4.0), rel=1e-12)
    assert p_within(0.02, 1e-9, 0.01) == pytest.approx(1.0 - math.exp(-2.0), abs=1e-5)
    assert p_within(0.10, 0.02, 0.01) == pytest.approx(1.0, abs=1e-6)
    assert p_within(0.02, 0.08, 0.01) == pytest.approx(0.0, abs=1e-6)
    rng = np.random.default_rng(3)
    e = rng.normal(0.0, 0.0073, (400_000, 2)) + [0.03, 0.0]
    mc = float(np.mean(np.hypot(e[:, 0], e[:, 1]) <= 0.025))
    assert p_within(0.025, 0.03, 0.0073) == pytest.approx(mc, abs=0.004)


def test_first_error_from_photo_distance_and_in_position_photo():
    """A hole 25 mm from its photo's centre at 0.0036 mm/mm has the 0.09 mm mean approximate
    error (the constant it replaces); at 0 mm only the scatter. The fast process's sub-area
    photo (in position, not still) leaves the camera 0.052 mm off even over the hole: with the
    0.025 mm tolerance nearly every hole needs a correction, where the paper's still photo
    needs one with P 1 - P0 (P0 from the Rayleigh of the scatter alone)."""
    from dataclasses import replace

    from planning.cycle_holes import HoleStops

    st = HoleStops(photo={}, first={}, cam={}, sizes=["M3", "M3"], xy=np.array([[25.0, 0.0], [0.0, 0.0]]),
                   photo_xy=np.array([[0.0, 0.0]]))
    cell = replace(_cell(PAPER), approx_error_per_mm=0.0036, photo_in_position_mm=0.052, servo_tolerance_mm=0.025)
    assert st.approx_mm(cell, 0, 0) == pytest.approx(0.09, abs=1e-12)
    assert st.approx_mm(cell, 1, 0) == 0.0
    assert st.approx_mm(replace(cell, approx_error_per_mm=0.0), 0, 0) is None
    sigma = cell.residual_sigma_mm()          # hypot(0.02 / 3, 0.1 * 0.0175) = 0.00689
    assert sigma == pytest.approx(math.hypot(0.02 / 3.0, 0.00175), rel=1e-12)
    p0_still = cell.corrections(over=True)[0]
    assert p0_still == pytest.approx(1.0 - math.exp(-0.025 ** 2 / (2 * sigma ** 2)), rel=1e-12)   # 0.9986
    p0_fast = replace(cell, process=FAST).corrections(over=True)[0]
    assert p0_fast < 0.001                      # 0.052 - 0.025 = 3.9 sigma outside
    far = cell.corrections(over=False, approx_mm=0.09)
    s1 = math.hypot(sigma, 0.09 / math.sqrt(math.pi / 2.0))
    assert far[0] == pytest.approx(1.0 - math.exp(-0.025 ** 2 / (2 * s1 ** 2)), rel=1e-12)
    assert sum(far.values()) == pytest.approx(1.0)


def test_the_attitude_probes_stops_by_hand():
    # the probe on the paper's process: readings at 0, 90 and 180 deg of the half turn, each at rest
    # 0.05 s after its J6 quarter turn: T = (pi/2)/pi + pi/12 + 12/90 = 0.8951, + 0.05 -> 0.96 twice;
    # three readings of one tick 0.06; the driver already over the hole: the offset move's fixed
    # wait 0.10; then as without the probe: ik 0.02, slide 0.36, seat 0.10, tighten 0.76, retract 0.36
    q = np.array([0.1, -1.2, 1.0, -1.4, -1.57, 0.2])
    s = math.copysign(1.0, flip_j6(q)[5] - q[5])
    c = Clock(_cell(PAPER))
    precise_and_screw(c, q, q, "M3", corrections=0, probe=(0.0, 90.0 * s, 180.0 * s))
    assert sum(c.phases["screw"].values()) == pytest.approx(0.02 + 0.96 * 2 + 0.06 + 0.10 + 0.36 + 0.10 + 0.76 + 0.36,
                                                            abs=1e-6)
    assert c.phases["screw"]["laser"] == pytest.approx(0.06)
    # the arm is still before the spindle starts, with the probe or without (cell.steps.base.seated): on
    # the paper's process the slide runs its stroke from rest after the move, so the seat check settles
    # the arm from the slide's stop -- seat_still_s more, in whole ticks (0.18 s at 0.02 s ticks)
    seat = Clock(dataclasses.replace(_cell(PAPER), seat_still_s=0.18))
    precise_and_screw(seat, q, q, "M3", corrections=0, probe=(0.0, 90.0 * s, 180.0 * s))
    assert sum(seat.phases["screw"].values()) - sum(c.phases["screw"].values()) == pytest.approx(0.18, abs=1e-6)
    # process fast overlaps the slide with the move: a probe that reads nothing books nothing (no
    # fixed seat wait of its own any more)
    plain, none = Clock(_cell(FAST)), Clock(_cell(FAST))
    precise_and_screw(plain, q, q, "M3", corrections=0)
    precise_and_screw(none, q, q, "M3", corrections=0, probe=())
    assert none.phases["screw"] == pytest.approx(plain.phases["screw"])
    assert "laser" not in none.phases["screw"]
