"""Nine-point pixel -> workpiece calibration (the paper's section 2.2.2, Eqs. 6-7).

The camera first looks for the 6 mm printed disc on the calibration coupon beside the plate:
the coupon sits on the table, so the arm's whole absolute error lies between where it is drawn
and where it is seen. The nominal affine of the camera mounting (columns along X_F, rows along
-Y_F) is enough to centre a 3 x 3 grid on it; the marker's sub-pixel centre against the
commanded camera positions gives the affine.

Last, one photo of the marker with the camera half a turn of J6 away (``flip_shift_mm``): the
same point seen in the two camera orientations is measured apart by the J6 half-turn residual
(the last link's twist, the tool's mounting), 1-4 mm on a 4-6 mm arm (docs/sweep.md). The
servo converts a position measured in one orientation to the other by it; without it a
precise photo taken after an offset move is off by that much more than its bound assumes.
"""
from __future__ import annotations

import numpy as np

from perception.calibration import nine_point_affine

from ..controller import Move
from .base import ProgramBase

MARKER_DISC_MM = 6.0
GRID_FRACTION = ((-0.38, 0.0, 0.38), (-0.36, 0.0, 0.36))   # of the field of view, x and y


def nine_point_calibration(b: ProgramBase, saved=None):
    """Sets ``b.k.affine`` (and the data behind it); ``saved`` (an AffineCalibration) skips it."""
    if saved is not None:
        b.k.affine = saved
        # the half-turn residual is not part of the saved calibration: measure it again
        m = b.coupon_F("marker")
        q = yield from b.camera_q(m, orient=1)
        yield Move(q, label="nine-point")
        img = yield from b.photo("nine-point")
        rc = yield from b.find_dot(img, MARKER_DISC_MM, f"nine-point calibration, camera at {m.round(2)} mm")
        yield from flip_shift(b, rc, m, q)
        return
    m = b.coupon_F("marker")
    fov = np.asarray(b.cfg.fov_mm)
    s = b.mm_per_px_nominal
    A0 = np.array([[0.0, -s, 0.0], [s, 0.0, 0.0]])
    q = yield from b.camera_q(m, orient=1)
    yield Move(q, label="nine-point")
    img = yield from b.photo("nine-point")
    rc = yield from b.find_dot(img, MARKER_DISC_MM, f"nine-point calibration, camera at {m.round(2)} mm")
    m_seen = m + b.eq10(rc, A0)
    b.k.coupon_shift_mm = m_seen - m
    pixels, points = [], []
    for oy in GRID_FRACTION[1]:
        for ox in GRID_FRACTION[0]:
            c = m_seen + np.array([ox, oy]) * fov
            q = yield from b.camera_q(c, q, orient=1)
            yield Move(q, label="nine-point")
            img = yield from b.photo("nine-point")
            rc = yield from b.find_dot(img, MARKER_DISC_MM, f"nine-point calibration, camera at {c.round(2)} mm")
            pixels.append(rc)
            points.append(c)
            if ox == 0.0 and oy == 0.0:
                b.k.cal_q_centre = np.array(q)
    b.k.affine = nine_point_affine(np.array(pixels), np.array(points))
    yield from b.compute("fit", b.lat.fit_s)
    yield from flip_shift(b, pixels[4], points[4], q)
    b.k.cal_pixels, b.k.cal_points = [list(map(float, p)) for p in pixels], [list(map(float, p)) for p in points]


def flip_shift(b: ProgramBase, rc_centre, c, q):
    """The marker seen from the grid's centre stop, then with the camera half-turned over the
    same point: ``b.k.flip_shift_mm`` = where the half-turned camera measures it minus where the
    calibrated one did (mm in {F}). Sets ``b.k.flip_shift_mm``."""
    c = np.asarray(c, float)
    seen = c + b.eq10(rc_centre)
    q = yield from b.camera_q(c, q, orient=-1)
    yield Move(q, label="nine-point")
    o = b.orient
    b.orient = -1
    try:
        img = yield from b.photo("nine-point")
        rc = yield from b.find_dot(img, MARKER_DISC_MM, f"nine-point calibration, camera half-turned at {c.round(2)} mm")
        b.k.flip_shift_mm = c + b.eq10(rc) - seen
    finally:
        b.orient = o
