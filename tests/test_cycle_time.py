"""The cycle-time model against hand calculations, and the ``process`` / ``sequence`` switches."""
import math

import numpy as np
import pytest

from planning.cycle_time import FAST, PAPER, CellTiming, Clock, flip_j6, precise_and_screw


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
    assert probs[2] == pytest.approx(math.exp(-0.02 ** 2 / (2 * sigma ** 2)), rel=1e-9)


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
