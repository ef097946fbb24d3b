"""The working-distance term of the driver pixel (issue 15, docs/sweep.md "The working distance"):
the pixel is learnt at the coupon's camera height; where the camera stands higher or lower over
the plate the bit's landing point is seen nearer to or farther from the principal point.

Unit part: the correction's formula (``servo_truth.scaled_ray``) against a pinhole by hand.
Regression part (population seed 36, 7.9 mm, its recorded frame estimate): why the single-beam
laser cannot measure that height here -- it ranges 65 mm off the camera's axis, and the tool
stands up to ~1.8 deg off the plate's normal at 8 mm of arm error, so its reading differs from
the camera's height change by the lever times the tilt's change, tenths of a mm, as large as the
height change it would correct.
"""
from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from models.arm import fk_flange
from servo_truth import (LASER_TO_CAMERA_M, TrueCell, camera_depth, laser_range, on_face,
                         pixel_at_true_height, scaled_ray)
from test_servo_driver_pixel import X_WF_SEED36


def test_the_driver_pixel_scales_with_the_ratio_of_working_distances_by_hand():
    """Pinhole, f = 2142.857 px: the bit lands d = (6.0, -4.5) mm off the camera's axis. Seen from
    D = 150 mm it is f d / D = (85.714, -64.286) px off the principal point; from 151.2 mm (the
    camera 1.2 mm higher, the bit landing the same d off) at f d / 151.2 = (85.034, -63.776) px,
    i.e. the offset times 150 / 151.2."""
    f, d = 2142.857, np.array([6.0, -4.5])
    centre = np.array([0.0, 0.0, 1.0])
    ray_c = np.r_[d / 150.0, 1.0]                         # normalised camera coordinates
    got = scaled_ray(centre, ray_c, 150.0 / 151.2)
    assert f * got[:2] == pytest.approx([85.034, -63.776], abs=1e-3)
    assert got[2] == pytest.approx(1.0)
    # about a principal point off the optical axis (a pixel ray, not the origin), the same ratio
    # applies to the offset from it
    c0 = np.array([0.002, -0.001, 1.0])
    got = scaled_ray(c0, c0 + np.r_[d / 150.0, 0.0], 150.0 / 151.2)
    assert f * (got - c0)[:2] == pytest.approx([85.034, -63.776], abs=1e-3)


@pytest.fixture(scope="module")
def cell36():
    return TrueCell(36, RigidTransform(np.array(X_WF_SEED36)))


def test_the_true_height_ratio_is_the_pinhole_depth_ratio_and_helps_where_the_height_changes(cell36):
    """On the truth: the camera's height ratio (what a perfect height measurement would give)
    equals the depth ratio of the landing point within 0.1 % (tool tilt x 9 mm), and scaling the
    pixel by it lands P205 (the 2-hole sweep's first hole) within the target."""
    c = cell36
    o = 1
    qc = c.servo(c.coupon_press(), o)
    ray = c.driver_ray(o)
    q = c.servo(c.hole("P205"), o, ray)
    Hc, Hh = c._camera_F(qc)[2, 3], c._camera_F(q)[2, 3]
    Dc, Dh = camera_depth(c, qc, c.land(qc, np.zeros(2))), camera_depth(c, q, c.hole("P205"))
    assert abs((Hc / Hh) / (Dc / Dh) - 1.0) < 1e-3
    assert np.hypot(*pixel_at_true_height(c, "P205", o, ray)) < 0.05


def test_the_laser_is_65_mm_off_the_camera_axis_so_the_tool_tilt_biases_it_by_tenths_of_a_mm(cell36):
    """The laser's height change minus the camera's equals the change of n.(L0 - C) (the beam's
    origin against the optical centre along the plate normal: 10 mm plus the in-plane lever times
    the tilt), by hand from the true flange pose; on this cell that is > 0.2 mm somewhere on the
    plate's first row (0.48 mm at P106 against a 1.6 mm height change; 1.3-2.7 mm on seeds 1 and
    60), so no laser ratio is applied."""
    c = cell36
    ray = c.driver_ray(1)

    def normal_lever(q):      # n . (L0 - C) in true {F} (m): the plate normal is Z_F
        T = c.X_FW @ fk_flange(c.truth.dh_true, q)
        L0 = (T @ c.X_TL)[:3, 3]
        C = c._camera_F(q)[:3, 3]
        return float(L0[2] - C[2]), float(-T[2, 2])

    qc = c.servo(c.coupon_press(), 1)
    Lc, _ = laser_range(c, qc)
    lev_c, cos_c = normal_lever(qc)
    assert lev_c == pytest.approx(LASER_TO_CAMERA_M, abs=2e-3)      # 10 mm +- the lever's tilt part
    worst, dh = 0.0, []
    for hid in ("P100", "P103", "P106", "P109"):
        q = c.servo(c.hole(hid), 1, ray)
        L, spot = laser_range(c, q)
        lev, cs = normal_lever(q)
        # reading x cos(tilt) is the beam origin's height; the camera is lev below it
        H_from_laser = L * cs - lev
        assert H_from_laser == pytest.approx(c._camera_F(q)[2, 3], abs=1e-9)
        err = ((L - Lc) - (c._camera_F(q)[2, 3] - c._camera_F(qc)[2, 3])) * 1e3
        worst = max(worst, abs(err))
        dh.append((c._camera_F(q)[2, 3] - c._camera_F(qc)[2, 3]) * 1e3)
    assert worst > 0.2, (worst, dh)            # > 5x the laser's datasheet noise (0.035 mm): the lever
    assert max(abs(v) for v in dh) > 0.5, dh   # ... against a camera height change of about a mm



def test_the_calibrated_cameras_coupon_stop_has_its_laser_spot_off_every_face(cell36):
    """At the coupon's press stop in the calibrated orientation the beam, 55 mm in -X and 35 mm in
    +Y of the camera, lands beside the 36 mm coupon and outside the plate: no reference there."""
    c = cell36
    _, spot = laser_range(c, c.servo(c.coupon_press(), 1))
    assert not on_face(c, spot), spot
