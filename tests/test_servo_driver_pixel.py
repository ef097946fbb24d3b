"""The driver pixel (issue 15, class 3 "offset transfer"): the camera learns on which pixel the
bit lands after a pure J6 half turn, the precise step puts the hole on that pixel, and the offset
move is the pure half turn: no several-mm correction is executed through the nominal kinematics,
whose error changes over the plate (docs/sweep.md, "The offset transfer").

Unit part: the calibration against fake presses (expectation: the mean of what was pressed).
Regression part: population seed 36 of 1-100 (7.9 mm arm error), the first two holes a 2-hole
sweep screws (P205 with the camera as calibrated, P204 half-turned), on the cell's true
kinematics and the controller's own frame estimate from its framing (recorded below).
"""
from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from cell.steps import offset
from cell.steps.positioning import driver_aim_mm
from cell.steps.base import ProgramError
from step_helpers import drive, fast_program


@pytest.fixture
def b():
    return fast_program()


def fake_pure_presses(b, monkeypatch, u_px, sigma_px, rng):
    """A pure half turn lands the bit on pixel ``u_px`` (+ scatter) of the camera back at its
    stop, wherever that stop is; a commanded correction is a failure of the test."""
    last, calls = {}, []

    def press(b, spot, correction):
        assert not np.any(correction), "the driver pixel's presses are never corrected"
        calls.append(np.asarray(spot, float))
        last["px"] = np.asarray(u_px, float) + rng.normal(0.0, sigma_px, 2)
        return None
        yield

    def coarse_mark(b, spot):
        yield from press(b, spot, np.zeros(2))
        return last["px"], False

    def photo(label="", roi=None):
        return None
        yield

    def find_dot(img, disc, what, search=None):
        assert np.hypot(last["px"][0] - search[0], last["px"][1] - search[1]) <= search[2], "outside its search window"
        return last["px"]
        yield

    A = np.array([[0.0, -0.07, 0.0], [0.07, 0.0, 0.0]])      # 0.07 mm/px: columns along X_F, rows along -Y_F
    monkeypatch.setattr(offset, "coarse_mark", coarse_mark)
    monkeypatch.setattr(offset, "press_mark", press)
    monkeypatch.setattr(b, "photo", photo)
    monkeypatch.setattr(b, "find_dot", find_dot)
    monkeypatch.setattr(b, "A", lambda: A * np.array([b.orient, b.orient, 1.0]))
    monkeypatch.setattr(b, "coupon_F", lambda key: np.array([-45.0, 91.0]))
    return calls


def test_driver_pixel_is_the_mean_of_pure_presses_and_the_hole_is_aimed_onto_it(b, monkeypatch):
    u = np.array([343.0 + 60.0, 457.5 - 90.0])              # 60 px down, 90 px left of the centre
    rng = np.random.default_rng(3)
    calls = fake_pure_presses(b, monkeypatch, u, 0.1, rng)
    events = []
    b.cfg.offset = "pixel"
    drive(offset.offset_calibration(b), events)
    assert len(calls) == 2 * offset.OFFSET_PRESSES          # verified at the fourth press of each orientation
    for o in (1, -1):
        assert np.hypot(*(np.asarray(b.k.driver_px[o]) - u)) < 0.15      # the mean of 4 presses, 0.1 px scatter
    # the aim: the camera stands eq10(u) off the hole, so the hole is seen on u (by hand:
    # eq10 = A (centre - u) = 0.07 * (-(centre-u)_col, (centre-u)_row) in orientation +1)
    dc = np.array(b.centre) - np.asarray(b.k.driver_px[1])
    want = -0.07 * np.array([-dc[1], dc[0]])
    assert driver_aim_mm(b) == pytest.approx(want, abs=1e-9)
    assert driver_aim_mm(b, -1) == pytest.approx(0.07 * np.array([-(np.array(b.centre) - b.k.driver_px[-1])[1],
                                                                         (np.array(b.centre) - b.k.driver_px[-1])[0]]),
                                                        abs=1e-9)
    # the screwing step's correction is then none: the offset move is the pure half turn
    assert not np.any(b.offset_for(1, (250.0, 100.0))) and not np.any(b.offset_for(-1))
    # the report still gets the equivalent correction
    assert b.k.offset_mm == pytest.approx(-driver_aim_mm(b), abs=1e-9)
    chk = [e.record for e in events if getattr(e, "record", {}).get("type") == "offset_check"]
    assert chk and chk[0]["extra_presses"] == 0 and set(chk[0]["driver_px"]) == {"1", "-1"}


def test_a_driver_pixel_that_cannot_be_verified_stops_the_run(b, monkeypatch):
    fake_pure_presses(b, monkeypatch, np.array([300.0, 500.0]), 2.0, np.random.default_rng(11))   # 0.14 mm scatter
    b.cfg.offset = "pixel"
    with pytest.raises(ProgramError, match="driver pixel not verified"):
        drive(offset.offset_calibration(b))
    assert b.orient == 1


# The controller's frame estimate of seed 36 (its framing: `screwcell sweep --scenario fast
# --population 1 --seed-start 36 ...`, report.json framing.X_WF), so the truth below sees the
# plate as the controller commands it.
X_WF_SEED36 = [[0.027066116626543877, 0.9995619089998204, 0.01197561720301075, -0.5437040050339713],
               [-0.9996334770883878, 0.027057214488141763, 0.0009047808145186031, 0.2489338430151979],
               [0.0005803575948968851, -0.01199571676797237, 0.9999278803815227, 0.024705565291988505],
               [0.0, 0.0, 0.0, 1.0]]


def test_seed_36_two_holes_land_within_target_with_the_driver_pixel_not_with_the_coupon_correction():
    """The hard corner (7.9 mm arm error): the coupon's correction, a 9 mm shift through the
    nominal kinematics, lands P205 over 0.05 mm off although the camera is centred exactly;
    the driver pixel lands both holes well inside it (expectation: the true kinematics)."""
    from servo_truth import TrueCell

    c = TrueCell(36, RigidTransform(np.array(X_WF_SEED36)))
    assert 7.5 < c.arm_mm < 8.2
    err = {}
    for hid, o in (("P205", 1), ("P204", -1)):          # the 2-hole sweep: the second hole half-turned
        err[hid, "procedure"] = float(np.hypot(*c.bit_error(hid, o, "procedure", c.coupon_correction(o))))
        err[hid, "pixel"] = float(np.hypot(*c.bit_error(hid, o, "pixel", c.driver_ray(o))))
    assert err["P205", "procedure"] > 0.05, err              # the old procedure misses the target ...
    assert max(err["P205", "pixel"], err["P204", "pixel"]) < 0.035, err     # ... the driver pixel does not
    assert err["P205", "pixel"] < 0.7 * err["P205", "procedure"] and err["P204", "pixel"] < 0.7 * err["P204", "procedure"]


def test_the_scorer_measures_the_camera_on_the_pixel_the_servo_used():
    """The true camera error of a hole servoed onto the driver pixel is where that pixel's ray
    meets the plate (by hand: straight down from 150 mm, a pixel 60 rows / -90 columns off the
    principal point at f = 2000 px meets it 4.5 mm / -6.75 mm from the foot)."""
    from pydrake.systems.sensors import CameraInfo

    from cell.scorer import Scorer

    intr = CameraInfo(916, 687, 2000.0, 2000.0, 458.0, 343.5)    # principal point = pixel (343.0, 457.5)
    sc = Scorer(RigidTransform(), {}, 0.01, intrinsics=intr, servo_px=(343.0, 457.5))
    X = np.eye(4)
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])                       # looking down -Z_F
    X[:3, 3] = [0.010, 0.020, 0.150]
    assert sc._hit_F(X, sc._ray_C) == pytest.approx([10.0, 20.0], abs=1e-9)
    ray = sc._ray((343.0 + 60.0, 457.5 - 90.0))
    assert sc._hit_F(X, ray) == pytest.approx([10.0 - 6.75, 20.0 - 4.5], abs=1e-9)
