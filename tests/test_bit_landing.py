"""Where the bit lands (issue 15, docs/attitude.md "The landing rule"): on the face where its
axis meets it, not at the extended tip's x, y. By hand: a tool tilted theta about world X whose
extended tip stands h above the face lands h tan(theta) away, along the axis' horizontal direction."""
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from cell.truth import BitTruth, Coupon, landing_point


def axis_pose(theta_deg, tip_xyz):
    # the bit's axis points down the world's -Z (the tool over the plate), tilted theta about X
    R = RollPitchYaw(math.pi + math.radians(theta_deg), 0.0, 0.0).ToRotationMatrix()
    return RigidTransform(R, np.asarray(tip_xyz, float))


@pytest.mark.parametrize("theta, h_mm", [(3.0, 4.0), (-2.0, -1.5), (0.0, 3.0)])
def test_landing_point_by_hand(theta, h_mm):
    X = axis_pose(theta, [0.1, 0.2, 0.05 + h_mm * 1e-3])
    q = landing_point(X, 0.05)
    a = X.rotation().matrix()[:, 2]
    assert q[2] == pytest.approx(0.05, abs=1e-15)
    # down the axis by h / cos(theta): sideways h tan(theta) in the axis' horizontal direction
    side = np.hypot(*(q[:2] - [0.1, 0.2]))
    assert side == pytest.approx(abs(h_mm * 1e-3 * math.tan(math.radians(theta))), abs=1e-12)
    if theta:
        assert np.dot(q[:2] - [0.1, 0.2], a[:2]) * np.sign(h_mm) > 0      # along the axis, towards the face


def test_the_bit_truth_measures_the_error_where_the_axis_meets_the_face():
    """A hole at the origin, the tip 4 mm above the face and 0.02 mm off in x, the tool tilted 3 deg
    about X: the lateral error is hypot(0.02, 4 tan 3 deg) mm = 0.2106 mm (the tip's own x, y
    would say 0.02 mm)."""
    coupon = Coupon(np.array([1.0, 1.0, 0.0]), 0.018, np.array([1.0, 1.0, 0.0]), 0.003, 0.0)
    bt = BitTruth({"H": np.array([0.0, 0.0, 0.0])}, {"H": "M3"}, {}, coupon, 0.03)
    ctx = bt.CreateDefaultContext()
    bt.GetInputPort("driver_pose").FixValue(ctx, axis_pose(3.0, [0.02e-3, 0.0, 4e-3]))
    want = math.hypot(0.02, 4.0 * math.tan(math.radians(3.0)))
    assert bt.GetOutputPort("lateral_error_mm").Eval(ctx)[0] == pytest.approx(want, rel=1e-9)
    hole = bt.GetOutputPort("bit_hole").Eval(ctx)
    assert hole["hole_id"] == "H" and hole["error_mm"] == pytest.approx(want, rel=1e-9)
    # upright, the two rules agree
    bt.GetInputPort("driver_pose").FixValue(ctx, axis_pose(0.0, [0.02e-3, 0.0, 4e-3]))
    assert bt.GetOutputPort("lateral_error_mm").Eval(ctx)[0] == pytest.approx(0.02, rel=1e-9)


@pytest.mark.parametrize("h_mm, marks", [(-3.5, True), (-12.0, True), (2.0, True), (3.5, False), (-31.0, False)])
def test_a_coupon_press_marks_where_the_face_stops_the_bit(h_mm, marks):
    """A press whose extended tip would stand h below the coupon's face met the face on its way
    down (within the 30 mm stroke): a mark, where the axis meets the face (tilted 2 deg: h tan 2 deg
    sideways). Above the face by more than the 3 mm reach: no contact, no mark (population cell 1125
    pressed 3.5 mm low and was refused for want of a mark)."""
    from pydrake.systems.analysis import Simulator

    coupon = Coupon(np.array([1.0, 1.0, 0.0]), 0.018, np.array([1.01, 1.01, 0.0]), 0.003, 0.0)
    bt = BitTruth({}, {}, {}, coupon, 0.03)
    sim = Simulator(bt)
    ctx = sim.get_mutable_context()
    X = axis_pose(2.0, [1.0, 1.0, h_mm * 1e-3])
    bt.GetInputPort("driver_pose").FixValue(ctx, X)
    bt.GetInputPort("slide_position").FixValue(ctx, [0.03])
    bt.GetInputPort("process_status").FixValue(ctx, object())
    sim.AdvanceTo(0.025)
    got = bt.GetOutputPort("marks").Eval(ctx)
    assert len(got) == (1 if marks else 0)
    if marks:
        np.testing.assert_allclose(got[0], landing_point(X, 0.0), atol=1e-12)
        assert np.hypot(got[0][0] - 1.0, got[0][1] - 1.0) == pytest.approx(abs(h_mm) * 1e-3 * math.tan(math.radians(2.0)), rel=1e-9)


def test_a_mark_stays_where_the_tip_rested_when_the_slide_rises():
    """The mark follows the tip while it rests at the bottom of the press (slide within 0.05 mm of
    its stroke: the slide's PD chatter), and no longer once the slide rises: 0.3 mm up, still inside
    the 0.5 mm that counts as pressing, the retraction's kick moves the tool 0.02 mm sideways and the
    mark stays where the tip rested. (Before, it followed the rising tip: every hole of the ideal cell
    landed 0.004-0.013 mm off in one direction, docs/sweep.md "The mark".) Upright tool, by hand."""
    from pydrake.systems.analysis import Simulator

    coupon = Coupon(np.array([1.0, 1.0, 0.0]), 0.018, np.array([1.01, 1.01, 0.0]), 0.003, 0.0)
    bt = BitTruth({}, {}, {}, coupon, 0.03)
    sim = Simulator(bt)
    ctx = sim.get_mutable_context()
    bt.GetInputPort("process_status").FixValue(ctx, object())
    slide = bt.GetInputPort("slide_position")
    pose = bt.GetInputPort("driver_pose")
    # landing on its way down (29.6 mm: pressing, not yet at rest), then at rest 0.005 mm further
    pose.FixValue(ctx, axis_pose(0.0, [1.0, 1.0, 0.0]))
    slide.FixValue(ctx, [0.0296])
    sim.AdvanceTo(0.015)
    pose.FixValue(ctx, axis_pose(0.0, [1.0 + 5e-6, 1.0, 0.0]))
    slide.FixValue(ctx, [0.02999])                      # at rest (PD chatter 0.01 mm)
    sim.AdvanceTo(0.035)
    # rising: 0.3 mm up, kicked 0.02 mm sideways
    pose.FixValue(ctx, axis_pose(0.0, [1.0 + 25e-6, 1.0, 0.0]))
    slide.FixValue(ctx, [0.0297])
    sim.AdvanceTo(0.055)
    got = bt.GetOutputPort("marks").Eval(ctx)
    assert len(got) == 1
    np.testing.assert_allclose(got[0][:2], [1.0 + 5e-6, 1.0], atol=1e-12)
