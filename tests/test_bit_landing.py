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
