"""The offset map (issue 15): the offset correction learnt at the coupon beside the plate and at
the plain coupon beyond its far edge, interpolated linearly in x over the plate."""
import numpy as np
import pytest

from cell.steps.offset import offset_at
from cell.truth import Coupon

MAP = {"x_mm": (-45.0, 545.0),
       1: (np.array([-3.020, -0.330]), np.array([-3.050, -0.380])),
       -1: (np.array([2.950, 0.410]), np.array([2.935, 0.385]))}


def test_offset_map_is_the_hand_interpolation_between_the_coupons():
    # x = 250 is half way: (250 + 45) / 590 = 0.5
    assert offset_at(MAP, 1, 250.0) == pytest.approx([-3.035, -0.355], abs=1e-12)
    # x = 425: t = 470 / 590; camera half-turned
    t = 470.0 / 590.0
    assert offset_at(MAP, -1, 425.0) == pytest.approx([2.950 - 0.015 * t, 0.410 - 0.025 * t], abs=1e-12)
    # at the coupons it is each coupon's own measurement
    assert offset_at(MAP, 1, -45.0) == pytest.approx(MAP[1][0]) and offset_at(MAP, -1, 545.0) == pytest.approx(MAP[-1][1])


def test_offset_for_uses_the_map_only_at_a_plate_point():
    from cell.steps.base import Knowledge, ProgramBase

    b = ProgramBase.__new__(ProgramBase)
    b.k = Knowledge(offset_mm=MAP[1][0].copy(), offset_flipped_mm=MAP[-1][0].copy())
    assert b.offset_for(1, (250.0, 90.0)) == pytest.approx(MAP[1][0])     # no map yet: the coupon's value
    b.k.offset_map = MAP
    assert b.offset_for(1, (250.0, 90.0)) == pytest.approx([-3.035, -0.355])
    assert b.offset_for(-1) == pytest.approx(MAP[-1][0])                   # no point: the coupon's value


def test_a_press_marks_either_coupon_face_and_nothing_between():
    c = Coupon(centre_W=np.array([0.3, 0.0, 0.05]), half_size_m=0.018, marker_W=np.zeros(3), marker_radius_m=0.003,
               surface_z=0.05, far_centre_W=np.array([0.3, 0.59, 0.05]))
    assert c.on_face([0.31, 0.01, 0.05]) and c.on_face([0.29, 0.60, 0.051])
    assert not c.on_face([0.3, 0.3, 0.05])           # over the plate between them
    assert not c.on_face([0.3, 0.59, 0.06])          # above the far face
    assert not Coupon(c.centre_W, 0.018, np.zeros(3), 0.003, 0.05).on_face([0.3, 0.59, 0.05])   # no far coupon
