"""Offset calibration: what the offset move needs besides the nominal tool drawing.

The camera and driver axes are opposite about joint 6, so the offset move is a half turn of J6
that leaves joints 1-5, and with them the arm's absolute error, untouched. The bit presses a
mark on the coupon after a half turn; the camera, turned back, measures where the mark is: that
residual (tool geometry) is the offset correction, in both camera orientations.

That residual is not the same over the plate (issue 15): the arm's errors tilt joint 6 a little
differently at every pose, and with ~8 mm of arm error the correction learnt at the coupon is
off by ~0.05 mm at the plate's far end, nearly linearly in x. So the marks are pressed at a
second, plain coupon beyond the far edge too, and the correction is interpolated linearly in x
between the two (the offset map, ``offset_at``; scenario ``calibration.offset: map``, opt-in
until it is measured on a population: docs/sweep.md); if the far step fails the map is one point.
"""
from __future__ import annotations

import numpy as np

from planning.ik import IkError

from ..controller import Emit, Move, Slide, Wait
from .base import ProgramBase, ProgramError, flip_j6, offset_at  # noqa: F401 (offset_at re-exported)

MARK_DISC_MM = 0.8
OFFSET_PRESSES = 4           # marks per camera orientation
MARK_SPACING_MM = 8.0        # between marks on the coupon
PRESS_DWELL_S = 0.15         # the bit rests on the coupon
FAR_PRESSES = 2              # marks per orientation at the far coupon (each starts from the near estimate)
FAR_SEARCH_MM = 1.5          # a far mark is looked for this close to the servo pixel


def press_mark(b: ProgramBase, p_F, correction_mm):
    q_c = yield from b.camera_q(p_F)
    yield Move(q_c, label="offset")
    q_d = flip_j6(q_c)
    if np.any(correction_mm):
        q_d = yield from b.shift_q(q_d, "driver_axis", -np.asarray(correction_mm))
    yield Move(q_d, label="offset")
    yield Slide(True)
    yield Wait(PRESS_DWELL_S)
    yield Slide(False)
    yield Move(q_c, label="offset")
    return q_c


def offset_calibration(b: ProgramBase):
    """Mark-and-look, in both camera orientations (the offset move is a J6 half turn from
    either): press a mark, turn back, measure it. Every approach scatters by the arm's
    repeatability, so OFFSET_PRESSES marks are pressed per orientation, each with the
    correction learnt so far (it must land on the servo pixel; what it misses by refines the
    estimate), and the estimates are averaged. ``offset_check_mm`` is the largest miss of a
    corrected press. Sets ``b.k.offset_mm``, ``offset_flipped_mm``, ``offset_check_mm``."""
    if b.cfg.offset == "nominal":
        return
    p = b.coupon_F("press")
    misses = []
    for orient, row in ((1, 0.0), (-1, MARK_SPACING_MM)):
        b.orient = orient
        estimates = []
        for k in range(OFFSET_PRESSES):
            spot = p + np.array([MARK_SPACING_MM * (k - (OFFSET_PRESSES - 1) / 2), row])
            correction = np.mean(estimates, axis=0) if estimates else np.zeros(2)
            yield from press_mark(b, spot, correction)
            img = yield from b.photo("offset")
            # the first mark of an orientation lands within the tool's build tolerance
            # (a few mm when the last link's twist is off); later ones on the servo pixel
            half = (0.75 * MARK_SPACING_MM if not estimates else 1.5) / b.mm_per_px_nominal
            rc = yield from b.find_dot(img, MARK_DISC_MM, "offset calibration", search=(b.centre[0], b.centre[1], half))
            miss = b.eq10(rc)
            if estimates:
                misses.append(float(np.hypot(*miss)))
            estimates.append(correction + miss)
        if orient > 0:
            b.k.offset_mm = np.mean(estimates, axis=0)
        else:
            b.k.offset_flipped_mm = np.mean(estimates, axis=0)
    b.orient = 1
    b.k.offset_check_mm = max(misses) if misses else float("nan")
    if b.cfg.offset != "map":
        return
    try:
        yield from far_offset_calibration(b)
    except (ProgramError, IkError) as e:     # far coupon out of reach or no mark seen: the map stays one point
        b.orient = 1
        b.k.offset_map = None
        yield Emit({"type": "offset_map", "refused": str(e)})


def far_offset_calibration(b: ProgramBase):
    """The same mark-and-look at the far coupon, FAR_PRESSES marks per orientation, each press
    corrected by the estimate so far (the near coupon's to begin with): what the first one misses
    by is the residual's change across the plate. Sets ``b.k.offset_map``: {"x_mm": (near, far),
    1: (near, far), -1: (near, far)} corrections (mm), and ``b.k.offset_far_change_mm``."""
    from ..station import coupon_layout_F

    lay = coupon_layout_F(b.panel)
    if "far_press" not in lay:
        return
    p = b.coupon_F("far_press")
    x_near = float(b.coupon_F("press")[0])
    far, change = {}, {}
    for orient, row in ((1, 0.0), (-1, MARK_SPACING_MM)):
        b.orient = orient
        near = np.array(b.offset_for(orient), float)
        estimates = []
        for k in range(FAR_PRESSES):
            spot = p + np.array([MARK_SPACING_MM * (k - (FAR_PRESSES - 1) / 2), row])
            correction = np.mean(estimates, axis=0) if estimates else near
            yield from press_mark(b, spot, correction)
            img = yield from b.photo("offset far")
            half = FAR_SEARCH_MM / b.mm_per_px_nominal
            rc = yield from b.find_dot(img, MARK_DISC_MM, "offset calibration (far coupon)",
                                       search=(b.centre[0], b.centre[1], half))
            estimates.append(correction + b.eq10(rc))
        far[orient] = np.mean(estimates, axis=0)
        change[orient] = far[orient] - near
    b.orient = 1
    b.k.offset_map = {"x_mm": (x_near, float(p[0])), 1: (b.k.offset_mm.copy(), far[1]),
                      -1: (b.k.offset_flipped_mm.copy(), far[-1])}
    b.k.offset_far_change_mm = {o: c.tolist() for o, c in change.items()}
    yield Emit({"type": "offset_map", "x_mm": [x_near, float(p[0])],
                "offset_mm": [b.k.offset_mm.tolist(), far[1].tolist()],
                "offset_flipped_mm": [b.k.offset_flipped_mm.tolist(), far[-1].tolist()],
                "change_mm": [change[1].tolist(), change[-1].tolist()]})
