"""The unfixtured board (issue 13): drift physics against hand calculations, the pinning
logic, bad scenario values, and a short loose-board run."""
import math

import numpy as np
import pytest

from cell.board import (Board, CarrierFriction, G, board_inertia, board_mass_kg, clamp_force_N, friction_step,
                        holding_couple_Nm, pin_grip)
from models.errors import InputError
from models.panel import load_panel
from models.screw_sizes import SCREW_SIZES
from models import PANELS_DIR

PAPER = load_panel(PANELS_DIR / "paper_plate.yaml")


def _F(p, q):
    """Integral of |r| over the rectangle [0, p] x [0, q] (closed form)."""
    d = math.hypot(p, q)
    return (2 * p * q * d + p ** 3 * math.log((q + d) / p) + q ** 3 * math.log((p + d) / q)) / 6.0


def _mean_distance(W, H, x, y):
    """Mean distance from the point (x, y) over a W x H rectangle (four corner rectangles)."""
    return sum(_F(a, b) for a in (x, W - x) for b in (y, H - y)) / (W * H)


def test_support_friction_couple_matches_the_hand_calculation():
    # no press force: the board turns about its centre; couple = mu W mean distance from the centre
    b = Board(fixtured=False, press_force_N=0.0, support_cell_mm=5.0)
    W, H = 0.5, 0.2
    m = board_mass_kg(PAPER, b)
    assert m == pytest.approx(2700 * 0.5 * 0.2 * 0.008)
    tau, c = holding_couple_Nm(PAPER, b, "P205")
    hand = b.friction.static * m * G * _mean_distance(W, H, W / 2, H / 2)
    assert tau == pytest.approx(hand, rel=2e-3)
    assert np.allclose(c, [W / 2, H / 2], atol=2e-3)
    # with the bit pressing at the hole (press force above the weight) it turns about the hole
    b2 = Board(fixtured=False, press_force_N=30.0, support_cell_mm=5.0)
    h = PAPER.hole("P100")
    tau2, c2 = holding_couple_Nm(PAPER, b2, "P100")
    assert np.allclose(c2 * 1e3, [h.x_mm, h.y_mm], atol=0.5)
    hand2 = b2.friction.static * m * G * _mean_distance(W, H, h.x_mm * 1e-3, h.y_mm * 1e-3)
    assert tau2 == pytest.approx(hand2, rel=2e-3)


def _turn(b, couple, seconds=0.2, h=0.002):
    """Integrate the board under a constant couple at its centre with the friction step the
    plant applies (no press force): final yaw, rad."""
    from cell.board import support_cells

    m, Izz, c = board_inertia(PAPER, b)
    A = np.diag([m, m, Izz]) / h
    P, n = support_cells(PAPER, b)
    V, th = np.zeros(3), 0.0
    for _ in range(int(seconds / h)):
        moving = abs(V[2]) > 1e-4
        mu = b.friction.kinetic if moving else b.friction.static
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        V_free = V + np.linalg.solve(A, [0.0, 0.0, couple])
        V = friction_step(V, V_free, A, (P - c) @ R.T, mu * n)
        th += h * V[2]
    return th


def test_one_screw_torque_against_support_friction():
    """An M2 (0.35 N m) does not turn the paper plate on its carrier, an M5 (4.5 N m) does:
    the breakaway couple by hand is mu m g x mean distance = 0.2 x 21.2 N x 0.141 m = 0.60 N m."""
    b = Board(fixtured=False, press_force_N=0.0, support_cell_mm=10.0)
    m = board_mass_kg(PAPER, b)
    breakaway = b.friction.static * m * G * _mean_distance(0.5, 0.2, 0.25, 0.1)
    assert breakaway == pytest.approx(0.599, abs=0.002)
    assert abs(_turn(b, -SCREW_SIZES["M2"].target_torque_Nm)) < 1e-6          # held (creep < 1 urad)
    assert abs(_turn(b, -0.95 * breakaway)) < 1e-6
    th = _turn(b, -SCREW_SIZES["M5"].target_torque_Nm, seconds=0.05)
    # slipping: I theta'' = M - mu_k m g r_mean (hand), theta = a t^2 / 2
    Izz = board_inertia(PAPER, b)[1]
    kin = b.friction.kinetic * m * G * _mean_distance(0.5, 0.2, 0.25, 0.1)
    hand = -0.5 * (4.5 - kin) / Izz * 0.05 ** 2
    assert th == pytest.approx(hand, rel=0.05)


def test_clamp_force_and_pin_grip_follow_vdi2230():
    from quality.process_model import vdi2230_torque_Nm

    F = clamp_force_N("M3")
    s = SCREW_SIZES["M3"]
    hand = 1.0 / ((0.16 * s.pitch_mm + 0.58 * s.d2_mm * 0.12 + 0.12 * s.dkm_mm / 2) * 1e-3)
    assert F == pytest.approx(hand)
    assert vdi2230_torque_Nm(F, "M3") == pytest.approx(1.0)
    lat, tor = pin_grip("M3", Board(fixtured=False))
    assert lat == pytest.approx((0.12 + 0.20) * F)
    assert tor == pytest.approx(lat * s.dkm_mm / 2 * 1e-3)


def test_one_screw_is_a_pivot_two_far_apart_lock_the_board():
    b = Board(fixtured=False)
    free, _ = holding_couple_Nm(PAPER, b, "P205")
    pivot, c1 = holding_couple_Nm(PAPER, b, "P205", pinned=["P100"])
    h = PAPER.hole("P100")
    assert np.allclose(c1 * 1e3, [h.x_mm, h.y_mm], atol=0.5)        # it turns about the tight screw
    locked, _ = holding_couple_Nm(PAPER, b, "P205", pinned=["P100", "P109"])
    assert locked > 20 * SCREW_SIZES["M5"].target_torque_Nm > pivot > free
    near, _ = holding_couple_Nm(PAPER, b, "P205", pinned=["P100", "P101"])
    assert near < locked                                          # two close screws lock less


def test_anchored_order_pins_first_and_reports_both():
    from cell.board import anchor_model
    from planning.anchoring import anchored_order, slip_ratios
    from planning.sequence import row_by_row

    ids = [h.id for h in PAPER.holes]
    sizes = [h.size for h in PAPER.holes]
    xy = PAPER.xy()
    model = anchor_model(PAPER, Board(fixtured=False))
    row = [ids[i] for i in row_by_row(xy)]
    # the row order from the M5 of the first row on: its first screw turns the loose plate
    row = row[5:] + row[:5]
    plan = anchored_order(ids, xy, sizes, row, model)
    assert sorted(plan.order) == sorted(row)
    a, b = plan.order[:2]
    ia, ib = ids.index(a), ids.index(b)
    r = slip_ratios(model, xy * 1e-3, sizes, [ids.index(h) for h in plan.order])
    assert r[0] < 1 and r[1] < 1                                  # the anchors themselves hold
    assert np.hypot(*(xy[ia] - xy[ib])) > 0.6 * PAPER.width_mm    # far apart
    rep = plan.report
    assert rep["anchored"]["predicted_slips"] == 0 < rep["base"]["predicted_slips"]
    assert rep["extra_travel_mm"] == pytest.approx(rep["anchored"]["travel_mm"] - rep["base"]["travel_mm"])
    assert rep["extra_time_s"] > 0


@pytest.mark.parametrize("text, field", [
    ("board: {fixtured: false, mass_kg: -1.0}", "board.mass_kg"),
    ("board: {fixtured: false, friction: {static: 1.8}}", "board.friction.static"),
    ("board: {fixtured: false, friction: {static: 0.2, kinetic: 0.3}}", "board.friction.kinetic"),
    ("board: {fixtured: false, friction: {static: -0.1}}", "board.friction.static"),
    ("board: {fixtured: false, press_force_N: -5}", "board.press_force_N"),
    ("board: {torque_reaction: sideways}", "board.torque_reaction"),
])
def test_bad_board_values_are_one_line_errors(text, field):
    from cell.scenario import load_scenario

    with pytest.raises(InputError) as e:
        load_scenario("unfixtured_fast", text=text)
    msg = str(e.value)
    assert field in msg and "\n" not in msg and "--scenario-text" in msg


def test_unfixtured_scenarios_load_and_default_stays_fixtured():
    from cell.scenario import load_scenario

    assert load_scenario("default").board.fixtured
    s = load_scenario("unfixtured")
    assert not s.board.fixtured and s.board.friction == CarrierFriction(0.20, 0.15)
    assert load_scenario("unfixtured_fast").camera.width == 916


def test_the_bit_centres_a_hole_it_lands_beside_and_the_plant_mass_matches():
    """LooseBoard in the station: the plant's mass matrix for the board is diag(m, m, I_zz),
    and the countersink flank pushes a hole the bit landed 0.085 mm beside under the bit
    (stable, never past it), as F = 0.79 N_p beats the carrier friction mu (m g + N_p)."""
    from cell.scenario import load_scenario
    from cell.screwdriver_process import ProcessStatus
    from cell.station import MakeCellStation

    s = load_scenario("unfixtured_fast")
    d = MakeCellStation(s)
    plant, lb = d.GetSubsystemByName("plant"), d.GetSubsystemByName("sim.board")
    h = s.plant_config.time_step
    m, Izz, _ = board_inertia(PAPER, s.board)
    assert np.allclose(lb.A * h, np.diag([m, m, Izz]), atol=1e-9)
    c = lb.CreateDefaultContext()
    x = np.zeros(plant.num_multibody_states())
    r0 = lb._holes["P205"]
    bit = r0 + np.array([0.08e-3, 0.03e-3])
    lb.GetInputPort("slide_position").FixValue(c, [lb._stroke])
    lb.GetInputPort("torque_Nm").FixValue(c, [0.0])
    lb.GetInputPort("process_status").FixValue(c, ProcessStatus("idle", False, None, "P205", 0.0, 0.0))
    errs = []
    for _ in range(150):
        q, v = x[lb._qi:lb._qi + 3], x[lb._vi:lb._vi + 3]
        R2 = np.array([[math.cos(q[2]), -math.sin(q[2])], [math.sin(q[2]), math.cos(q[2])]])
        e_F = bit - (q[:2] + R2 @ r0)
        e_W = (lb._R_WF0 @ np.r_[e_F, 0.0])[:2] * 1e3
        errs.append(np.hypot(*e_F) * 1e3)
        lb.GetInputPort("plant_state").FixValue(c, x)
        lb.GetInputPort("bit_hole").FixValue(c, {"hole_id": "P205", "error_mm": float(np.hypot(*e_W)), "error_xy_mm": list(e_W)})
        g = np.zeros(3)
        for f in lb.GetOutputPort("spatial_forces").Eval(c):   # the generalised force the plant gets
            fF = lb._R_WF0.T @ f.F_Bq_W.translational()
            tF = lb._R_WF0.T @ f.F_Bq_W.rotational()
            pr = R2 @ (f.p_BoBq_B[:2] - lb._c_F)
            g += [fF[0], fF[1], tF[2] + pr[0] * fF[1] - pr[1] * fF[0]]
        v = v + np.linalg.solve(lb.A, g)
        x[lb._vi:lb._vi + 3], x[lb._qi:lb._qi + 3] = v, q + h * v
    assert errs[-1] < 0.03 and max(errs) <= errs[0] + 1e-9
    assert np.all(np.abs(x[lb._vi:lb._vi + 3]) < 1e-9)             # it comes to rest


def test_short_unfixtured_run_screws_its_holes_and_records_the_drift(tmp_path):
    from cell.simulate import run_simulation

    rep = run_simulation("unfixtured_fast", tmp_path / "run", progress=False, playback=False, plots=False, max_holes=2)
    s = rep["summary"]
    assert s["holes_done"] == 2 and s["wrong_hole"] == 0 and s["error"] is None
    assert s["ok"] == 2
    assert s["final_error_mm"]["max"] <= 0.05
    drift = s["plate_drift_mm"]
    assert drift["fixtured"] is False and drift["n"] == 2 and drift["max"] is not None
    import json

    recs = [json.loads(x) for x in (tmp_path / "run" / "log.jsonl").read_text().splitlines()]
    for r in recs:
        assert r["plate_drift"]["hole_mm"] is not None and r["plate_drift"]["pose_after"] is not None
        assert r["measured_drift"]["found_vs_prediction_mm"] is not None and r["measured_drift"]["hole_mm"] is not None


def test_board_estimate_follows_a_turn_about_the_tight_screw():
    """The controller's estimate: holes measured before and after the board turned 1.5 deg
    about its one tight screw; the plate frame's own error (a constant bias) cancels."""
    from cell.steps.drift import BoardEstimate

    rng = np.random.default_rng(0)
    drawing = {f"H{i}": np.array(p, float) for i, p in enumerate([(25, 40), (75, 40), (125, 100), (300, 160), (475, 40)])}
    bias = np.array([0.8, -0.5])                        # framing error: the same for every hole
    est = BoardEstimate()
    for k, p in drawing.items():
        est.observe(k, p + bias + rng.normal(0, 0.005, 2))
    est.pins["H0"] = est.now["H0"]
    est.moved()
    th = math.radians(1.5)
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    pivot = drawing["H0"] + bias
    moved = {k: R @ (p + bias - pivot) + pivot for k, p in drawing.items()}
    est.observe("H2", moved["H2"])                      # one re-photographed hole
    for k in ("H3", "H4"):
        assert np.hypot(*(est.predict(k, drawing[k]) - moved[k])) < 0.05
    assert math.degrees(est.theta) == pytest.approx(1.5, abs=0.02)
    naive = max(np.hypot(*(drawing[k] + bias - moved[k])) for k in ("H3", "H4"))
    assert naive > 5.0                                  # what the stale photo would have used
    # a hole seen for the first time after the turn is a measurement of it too (the frame's
    # own error, measured before the first tightening, gives where it started)
    est2 = BoardEstimate()
    for k in ("H0", "H1", "H4"):
        est2.observe(k, drawing[k] + bias, drawing[k])
    est2.pins["H0"] = est2.now["H0"]
    est2.moved()
    est2.observe("H3", moved["H3"], drawing["H3"])
    assert math.degrees(est2.theta) == pytest.approx(1.5, abs=0.01)
    assert np.hypot(*(est2.predict("H4", drawing["H4"]) - moved["H4"])) < 0.01


def test_a_safe_base_order_is_kept():
    """The paper's row order starts at the M2 in the corner and pins the plate before its first
    M5: on the default carrier nothing needs reordering (and costs no time)."""
    from cell.board import anchor_model
    from planning.anchoring import anchored_order
    from planning.sequence import row_by_row

    ids = [h.id for h in PAPER.holes]
    row = [ids[i] for i in row_by_row(PAPER.xy())]
    plan = anchored_order(ids, PAPER.xy(), [h.size for h in PAPER.holes], row, anchor_model(PAPER, Board(fixtured=False)))
    assert plan.order == row and plan.report["extra_time_s"] == 0.0


def test_reframing_keeps_every_prediction_and_resets_the_turn():
    from pydrake.math import RigidTransform, RollPitchYaw

    from cell.steps.drift import BoardEstimate

    est = BoardEstimate()
    for k, p in {"A": (25, 40), "B": (475, 160)}.items():
        est.observe(k, np.array(p, float))
    est.theta, est.t = math.radians(3.0), np.array([1.0, -2.0])
    before = {k: est.predict(k, None) for k in est.x0}
    X_old = RigidTransform()
    X_new = RigidTransform(RollPitchYaw(0, 0, math.radians(3.0)), [0.001, -0.002, 0.0])   # the new framing
    est.reframed(X_old, X_new)
    M = X_new.inverse() @ X_old
    for k, p in before.items():
        assert np.allclose(est.predict(k, None), (M @ np.r_[p * 1e-3, 0.0])[:2] * 1e3)
    assert est.theta == 0.0


def test_the_base_order_is_kept_when_the_board_physics_says_it_cannot_move():
    """A 0.2 m square board, its weight on one support point at the centre (20 N), the bit
    pressing 30 N at the hole: the holding couple is the Fermat-Weber minimum of two points,
    mu min(20, 30) N x d (the board turns about the heavier point, the pressed hole). Hole A
    is d = 0.1 m from the centre: 0.4 N m at mu 0.2, so an M2 (0.35 N m) is at 0.875 of it:
    within the 0.8 risk margin but below breakaway -- the board cannot move, the tour is kept.
    At mu 0.15 (0.3 N m, ratio 1.17) it would turn: C (d = 0.141 m) is pinned first."""
    from planning.anchoring import RISK_RATIO, BoardModel, anchored_order, holding_couple_Nm

    ids, sizes = ["A", "C", "B"], ["M2"] * 3
    xy_mm = np.array([[0.0, 100.0], [0.0, 0.0], [200.0, 100.0]])

    def model(mu):
        return BoardModel(width_m=0.2, height_m=0.2, weight_N=20.0, mu_static=mu, press_force_N=30.0,
                          torque_Nm={"M2": 0.35}, grip={"M2": (300.0, 0.3)}, cell_m=0.2)

    tau, c = holding_couple_Nm(model(0.2), xy_mm * 1e-3, sizes, 0)
    assert tau == pytest.approx(0.2 * 20.0 * 0.1, rel=1e-6) and np.allclose(c, [0.0, 0.1])
    keep = anchored_order(ids, xy_mm, sizes, ids, model(0.2))
    assert 0.35 / 0.4 > RISK_RATIO
    assert keep.order == ids and keep.report["kept_base"] and not keep.report["base_can_move"]
    assert keep.report["extra_time_s"] == 0.0
    moved = anchored_order(ids, xy_mm, sizes, ids, model(0.15))
    assert moved.report["base_can_move"] and moved.order[0] == "C" and moved.report["base"]["predicted_slips"] == 1
    # with the old margin as the trigger the safe tour would have been reordered
    assert anchored_order(ids, xy_mm, sizes, ids, model(0.2), keep_below=RISK_RATIO).order[0] == "C"


def test_the_tour_on_the_default_carrier_is_kept_and_reordered_at_low_friction():
    """The plan's tour of the paper plate (seed 1) starts at P205, at 0.99 of its holding
    couple on the default carrier (mu 0.20): it cannot move, so the tour is kept; at mu 0.05
    it would turn and the order is anchored."""
    from cell.board import anchor_model
    from planning.anchoring import anchored_order

    tour = ["P205", "P305", "P105", "P206", "P309", "P207", "P209", "P106", "P109", "P107"]
    ids, sizes = [h.id for h in PAPER.holes], [h.size for h in PAPER.holes]
    at20 = anchored_order(ids, PAPER.xy(), sizes, tour, anchor_model(PAPER, Board(fixtured=False)))
    assert at20.order == tour and 0.8 < at20.report["base"]["worst_torque_to_hold"] < 1.0
    low = Board(fixtured=False, friction=CarrierFriction(0.05, 0.04))
    at05 = anchored_order(ids, PAPER.xy(), sizes, tour, anchor_model(PAPER, low))
    assert at05.order != tour and at05.report["anchored"]["predicted_slips"] < at05.report["base"]["predicted_slips"]


def test_the_pivot_arc_keeps_the_tight_screw_in_place():
    """With one screw in, the board's pose has one unknown, the turn about it: every pose the
    search tries keeps the screw where it was tightened, steps by one photo's registrable arc
    (2 x 7.5 mm at 150 mm: 0.1 rad, capped at 5 deg), the reaction's side first."""
    from cell.steps.drift import BoardEstimate, pivot_poses

    est = BoardEstimate()
    est.x0 = {"S": np.array([250.0, 40.0])}
    est.pins = {"S": np.array([251.0, 39.5])}          # moved 1.1 mm before it was tightened
    poses, step = pivot_poses(est, "S", 0.0, 150.0, max_deg=20.0)
    assert step == pytest.approx(math.radians(5.0))
    assert pivot_poses(est, "S", 0.0, 300.0)[1] == pytest.approx(15.0 / 300.0)
    ths = [math.degrees(th) for th, _ in poses]
    assert ths == pytest.approx([0, -5, -10, -15, -20, 5, 10, 15, 20])
    for th, t in poses:
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        assert np.allclose(R @ est.x0["S"] + t, est.pins["S"])
        # a hole 100 mm along +x from the screw swings on the circle about it
        p = R @ (est.x0["S"] + [100.0, 0.0]) + t
        assert np.hypot(*(p - est.pins["S"])) == pytest.approx(100.0)
        assert math.degrees(math.atan2(*(p - est.pins["S"])[::-1])) == pytest.approx(math.degrees(th))


def test_the_turn_rate_is_read_from_the_pose_tracks():
    """The board's fastest turn (deg/s) over the hole records' tracks [t, dx, dy, deg]:
    1 deg in 0.1 s then 4 deg in 0.2 s is 20 deg/s; a still board (one sample) adds nothing."""
    from cell.board import max_turn_rate_deg_s

    recs = [{"plate_drift": {"track": [[0.0, 0, 0, 0.0], [0.1, 0, 0, -1.0], [0.3, 0, 0, -5.0]]}},
            {"plate_drift": {"track": [[5.0, 0, 0, -5.0]]}}, {"plate_drift": None}]
    assert max_turn_rate_deg_s(recs) == pytest.approx(20.0)


def test_the_rest_is_replanned_on_the_cycle_model_when_the_anchors_flip_the_half_turn_parity():
    """Six holes on a line through a 0.4 x 0.2 m board's centre, its 20 N weight on one point
    there, the bit pressing 30 N: alone, a hole d from the centre is held by mu 20 N d = 4 d
    N m (mu 0.2), so an M2 (0.35 N m) at d = 0.06 m slips (1.46) and at d = 0.18 m holds (0.49).
    The tour B A C E G D starts at B (slips): A (the earliest that holds) goes first, D (the
    farthest from A) second. The cycle model here: every move 1 s, +2 s when the camera's half
    turn is not the one the hole has in the tour (orientation alternating hole by hole, +1 at the
    first). Naive insertion A D B C E G puts A, C, E and G on the wrong half turn: 6 + 4 x 2 = 14 s
    against the tour's 6 s. Once A and D are tight every hole holds, so the rest may go in any
    order: on half turns + - + - three of B C E G want + and one -, so one stays wrong, and with
    A: 6 + 2 x 2 = 10 s."""
    from planning.anchoring import RISK_RATIO, BoardModel, anchored_order, locked_prefix, loose_order_cost, slip_ratios

    x = {"A": 20.0, "B": 260.0, "C": 140.0, "D": 380.0, "E": 300.0, "G": 100.0}
    ids, sizes = list(x), ["M2"] * len(x)
    xy_mm = np.array([[x[h], 100.0] for h in ids])
    model = BoardModel(width_m=0.4, height_m=0.2, weight_N=20.0, mu_static=0.2, press_force_N=30.0,
                       torque_Nm={"M2": 0.35}, grip={"M2": (300.0, 0.3)}, cell_m=0.4)
    tour = ["B", "A", "C", "E", "G", "D"]
    want = {ids.index(h): (1 if n % 2 == 0 else -1) for n, h in enumerate(tour)}
    pen = {o: np.array([0.0 if want[j] == o else 2.0 for j in range(len(ids))]) for o in (1, -1)}
    hop = {o: np.ones((len(ids), len(ids))) + pen[o][None, :] for o in (1, -1)}
    tables = {"hop": hop, "via": hop, "start_hop": 1.0 + pen[1], "start_via": 1.0 + pen[1]}
    one_photo = {j: 0 for j in range(len(ids))}

    def cost(order):
        return loose_order_cost(tables, one_photo, order)

    idx = [ids.index(h) for h in tour]
    assert cost(idx) == pytest.approx(6.0)
    plan = anchored_order(ids, xy_mm, sizes, tour, model, order_cost_s=cost)
    cm = plan.report["cycle_model"]
    assert cm["naive_order"] == ["A", "D", "B", "C", "E", "G"] and plan.order[:2] == ["A", "D"]
    assert cm["base_s"] == pytest.approx(6.0) and cm["naive_s"] == pytest.approx(14.0)
    assert cm["anchored_s"] == pytest.approx(10.0) and plan.report["predicted_extra_cycle_s"] == pytest.approx(4.0)
    assert cm["locked_prefix"] == 2 == locked_prefix(model, xy_mm * 1e-3, sizes, [ids.index(h) for h in cm["naive_order"]])
    assert cost([ids.index(h) for h in plan.order]) == pytest.approx(10.0) and cm["replanned"]
    r = slip_ratios(model, xy_mm * 1e-3, sizes, [ids.index(h) for h in plan.order])
    assert r[0] < RISK_RATIO and max(r[1:]) < RISK_RATIO                  # as safe as the naive order
    # without the cycle model the naive order stays, and a kept tour costs nothing extra
    assert anchored_order(ids, xy_mm, sizes, tour, model).order == cm["naive_order"]
    ok = anchored_order(ids, xy_mm, sizes, ["A", "D", "B"], model, order_cost_s=cost)
    assert ok.report["kept_base"] and ok.report["cycle_model"]["extra_s"] == 0.0


def test_a_loose_board_keeps_one_hole_per_half_turn():
    """``unfixtured`` derives ``process: fast`` from ``default``, which batches holes per J6
    half turn on the fixtured plate; on the loose board the cell runs (and the plan's cycle
    model costs) one hole per half turn, the process ``planning.anchoring.loose_order_cost``
    assumes (orientation alternating hole by hole)."""
    from cell.cycle_inputs import _cell_process
    from cell.diagram import controller_config
    from cell.scenario import load_scenario

    loose, fixed = load_scenario("unfixtured"), load_scenario("default", text="servo: {attitude: none}")
    assert loose.process == fixed.process == "fast"
    assert _cell_process(controller_config(fixed)).batch_holes > 1     # (the attitude probe reads on each hole's turn)
    assert _cell_process(controller_config(loose)).batch_holes == 1
    assert _cell_process(controller_config(load_scenario("default"))).batch_holes == 1


def test_a_safe_tour_is_replanned_on_the_loose_cells_cost_and_stays_safe():
    """The board cannot move in the tour (mu 0.20): given the loose cell's order cost, the tour
    is re-planned on it, and kept only where no screw reaches its holding couple."""
    from cell.board import anchor_model
    from planning.anchoring import anchored_order, board_can_move, slip_ratios

    tour = ["P205", "P305", "P105", "P206", "P309", "P207", "P209", "P106", "P109", "P107"]
    ids, sizes = [h.id for h in PAPER.holes], [h.size for h in PAPER.holes]
    model = anchor_model(PAPER, Board(fixtured=False))
    rank = {ids.index(h): k for k, h in enumerate(tour)}

    def cost(order):             # cheapest with the tour's last holes first (an arbitrary, checkable cost)
        return float(sum(k * rank[j] for k, j in enumerate(order)))

    plan = anchored_order(ids, PAPER.xy(), sizes, tour, model, order_cost_s=cost, replan_iterations=3000)
    order = [ids.index(h) for h in plan.order]
    assert sorted(plan.order) == sorted(tour) and cost(order) < cost([ids.index(h) for h in tour])
    assert plan.report["tour_replanned"] and not plan.report["kept_base"]
    assert not board_can_move(slip_ratios(model, PAPER.xy() * 1e-3, sizes, order))
