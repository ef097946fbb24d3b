"""Offset calibration: what the offset move needs besides the nominal tool drawing.

The camera and driver axes are opposite about joint 6, so the offset move is a half turn of J6
that leaves joints 1-5, and with them the arm's absolute error, untouched. The bit presses a
mark on the coupon after a half turn; the camera, turned back, measures where the mark is: that
residual (tool geometry) is the offset correction, in both camera orientations.

Every cell (issue 15): the first, uncorrected mark of an orientation can land several mm off, so
it is pressed well inside the coupon and found in the whole frame as the one new dark dot; the
offset is then verified against the measured repeatability, re-calibrated by more presses if it
misses, and a run whose offset cannot be verified stops before any screw (docs/sweep.md).

That residual is not the same over the plate (issue 15): the arm's errors tilt joint 6 a little
differently at every pose, and with ~8 mm of arm error the correction learnt at the coupon is
off by ~0.05 mm at the plate's far end, nearly linearly in x. So the marks are pressed at a
second, plain coupon beyond the far edge too, and the correction is interpolated linearly in x
between the two (the offset map, ``offset_at``; scenario ``calibration.offset: map``, opt-in
until it is measured on a population: docs/sweep.md); if the far step fails the map is one point.

The driver pixel (scenario ``calibration.offset: pixel``; docs/sweep.md, "The offset transfer"):
most of that change is not the half turn but the correction itself, a 3-12 mm shift commanded
through the nominal kinematics, whose error (1-2 % of it) differs at every pose. So the camera
learns instead on which pixel a pure half turn's mark is seen (``driver_pixel_calibration``),
the precise step servoes the hole onto that pixel, and the offset move is the pure half turn.
"""
from __future__ import annotations

import itertools

import numpy as np

from perception.marker import MarkerNotFoundError, centroid_reach_px, find_new_dot, new_dot_center, old_dot_near
from planning.ik import IkError

from ..controller import Emit, Move, Slide, Wait
from .base import ProgramBase, ProgramError, flip_j6, offset_at, seated  # noqa: F401 (offset_at re-exported)
from .base import (MARK_CLEARANCE_MM, MARK_DISC_MM, OFFSET_FINE_SEARCH_MM, PRESS_DWELL_S,  # noqa: F401 (re-exported)
                   SPOT_EDGE_MM, SPOT_GRID_MM, free_spots, to_orient)

OFFSET_PRESSES = 4           # marks per camera orientation (the first one uncorrected)
OFFSET_MAX_PRESSES = 8       # ... at most, when the check asks for a re-calibration
OFFSET_CHECK_SIGMAS = 3.5    # a verified press lands within this many sigma of the repeatability
MARK_SPACING_MM = 8.0        # between marks on the far coupon
COARSE_SPOT_MM = {1: (8.0, 3.0), -1: (-8.0, 3.0)}   # first press of each orientation, from the press point:
                             # >= 10 mm inside every coupon edge and from the marker, so an uncorrected
                             # mark (several mm off at large arm errors) still lands on the white coupon
COARSE_RETRY_SPOT_MM = (0.0, 4.0)   # ... and where it is pressed again if its mark is not seen (the middle:
                             # 18 mm from the sides, 13 mm from the bottom, 11 mm from the marker's edge)
COARSE_EDGE_MM = 8.0         # if both are taken by earlier marks: the free grid spot nearest them at least
                             # this far inside the coupon's edges (and clear of the marker and every mark)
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
    yield seated(q_d)
    yield Wait(PRESS_DWELL_S)
    yield Slide(False)
    yield Move(q_c, label="offset")
    return q_c


def check_tolerance_mm(b: ProgramBase, n_fine: int) -> float:
    """How far a press made with a verified offset may land from the servo pixel: the press's own
    scatter and the estimate's (the mean of ``n_fine`` presses), OFFSET_CHECK_SIGMAS deep. The
    scatter per axis is the larger of the arm's datasheet repeatability (3 sigma) and what this
    cell measured: the nine-point fit's residual (camera stops and detection, per axis)."""
    sigma = b.cfg.repeatability_mm / 3.0
    aff = b.k.affine
    if aff is not None and np.isfinite(getattr(aff, "rms_mm", np.nan)):
        sigma = max(sigma, float(aff.rms_mm) / np.sqrt(2.0))
    return OFFSET_CHECK_SIGMAS * sigma * float(np.sqrt(1.0 + 1.0 / max(n_fine, 1)))


def coarse_mark(b: ProgramBase, spot):
    """The first press of an orientation, uncorrected: its mark lands within the tool's build
    tolerance and the J6 half-turn residual, several mm at large arm errors, so it is looked for in
    the whole frame as the one dark dot that was not there before the press (``find_new_dot``:
    earlier marks cancel, two new dots are refused). Returns (pixel, seed_only): ``seed_only``
    when an old mark lies within reach of the centroid's window (``old_dot_near``), where the
    pixel is measured on after / before and serves only to place the next press (cell 1021: the
    other orientation's mark 0.5 mm away took the centroid, and the driver pixel was 0.14 mm off)."""
    q_c = yield from b.camera_q(spot)
    yield Move(q_c, label="offset")
    before = yield from b.photo("offset (before the press)")
    yield from press_mark(b, spot, np.zeros(2))
    after = yield from b.photo("offset")
    r = 0.5 * MARK_DISC_MM / b.mm_per_px_nominal
    try:
        rc0 = find_new_dot(before, after, r)
    except MarkerNotFoundError as e:
        raise ProgramError(f"offset calibration: no dark {MARK_DISC_MM} mm disc found in the frame ({e})") from None
    half = 3.0 * r + 6.0
    near = old_dot_near(before, rc0, r, centroid_reach_px(r, half))
    if near is None:
        rc = yield from b.find_dot(after, MARK_DISC_MM, "offset calibration", search=(rc0[0], rc0[1], half))
        return rc, False
    try:
        rc = new_dot_center(before, after, r, (rc0[0], rc0[1], half))
    except MarkerNotFoundError:
        rc = rc0
    yield from b.compute("marker", b.lat.marker(b.rows * b.cols))
    b.log(f"offset calibration: the first mark lies {near * b.mm_per_px_nominal:.2f} mm from an old one: "
          "it only places the next press")
    return rc, True


def press_and_look(b: ProgramBase, aim, correction, expect_px):
    """A press from ``aim`` corrected by ``correction``, then the look: the mark is searched within
    OFFSET_FINE_SEARCH_MM of the pixel it is expected on. Returns its pixel (row, col)."""
    yield from press_mark(b, aim, correction)
    img = yield from b.photo("offset")
    half = OFFSET_FINE_SEARCH_MM / b.mm_per_px_nominal
    rc = yield from b.find_dot(img, MARK_DISC_MM, "offset calibration", search=(expect_px[0], expect_px[1], half))
    return np.asarray(rc, float)


def offset_calibration(b: ProgramBase):
    """Mark-and-look, in both camera orientations (the offset move is a J6 half turn from
    either): press a mark, turn back, measure it. The first press of an orientation is uncorrected
    (``coarse_mark``); every later one is corrected by the estimate so far and must land on the
    servo pixel: what it misses by refines the estimate. The coarse mark only seeds the second
    press: a shift of several mm commanded through the nominal kinematics lands off by a fraction
    of a per cent of it, so its estimate is biased; the offset is the mean of the corrected presses.

    It is verified: a press corrected by that mean must land within ``check_tolerance_mm`` (the
    measured repeatability). If it does not, more presses re-calibrate it, up to
    OFFSET_MAX_PRESSES; an offset still not verified stops the run (nothing is screwed with it).
    ``offset_check_mm`` is the largest miss of the last verifying press of each orientation. Sets
    ``b.k.offset_mm``, ``offset_flipped_mm``, ``offset_check_mm``."""
    if b.cfg.offset == "nominal":
        return
    if b.cfg.offset == "pixel":
        return (yield from driver_pixel_calibration(b))
    p = b.coupon_F("press")
    checks, extra, coarse_mm, shift_err_mm = [], 0, [], []
    marks = []                      # where the marks pressed so far were measured (mm, {F})
    for orient in (1, -1):
        b.orient = orient
        # spots and marks are kept as the calibrated camera measures them (the coupon's own
        # frame); the half-turned camera sees them the half-turn residual apart (``to_orient``)
        try:
            spot, rc, _ = yield from first_mark(b, p, marks)      # the coarse mark only seeds here anyway
        except ProgramError:
            b.orient = 1
            raise
        coarse = b.eq10(rc)
        marks.append(spot + coarse)
        coarse_mm.append(float(np.hypot(*coarse)))
        fine, miss_last, tol = [], None, None
        for k in range(1, OFFSET_MAX_PRESSES):
            free = free_spots(b, marks, spot)
            if not len(free):
                b.orient = 1
                raise ProgramError("offset calibration: no free spot left on the coupon")
            correction = np.mean(fine, axis=0) if fine else coarse
            rc = yield from press_and_look(b, to_orient(b, free[0], 1, orient), correction, b.centre)
            miss = b.eq10(rc)
            marks.append(free[0] + miss)
            if not fine:                  # corrected by the coarse mark: the commanded shift's own error
                shift_err_mm.append(float(np.hypot(*miss)))
            if fine:                      # a press made with a fine estimate: the check
                tol = check_tolerance_mm(b, len(fine))
                miss_last = float(np.hypot(*miss))
            fine.append(correction + miss)
            if miss_last is not None and k + 1 >= OFFSET_PRESSES and miss_last <= tol:
                break
        extra += max(0, k + 1 - OFFSET_PRESSES)
        if miss_last is None or miss_last > tol:
            b.orient = 1
            raise ProgramError(f"offset calibration: not verified within {tol:.3f} mm after {k + 1} presses "
                               f"(camera orientation {orient:+d}: the last corrected press missed by {miss_last:.3f} mm)")
        checks.append(miss_last)
        if orient > 0:
            b.k.offset_mm = np.mean(fine, axis=0)
        else:
            b.k.offset_flipped_mm = np.mean(fine, axis=0)
    b.orient = 1
    b.k.offset_check_mm = max(checks)
    b.k.offset_check_tol_mm = tol
    if extra:
        b.log(f"offset calibration: re-calibrated with {extra} more press(es) to verify it within {tol:.3f} mm")
    yield Emit({"type": "offset_check", "check_mm": b.k.offset_check_mm, "tolerance_mm": tol, "extra_presses": extra,
                "coarse_mm": coarse_mm, "shift_error_mm": shift_err_mm})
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


def first_spots(b: ProgramBase, p, marks):
    """Where an uncorrected first press may go, in order: the COARSE_SPOT_MM spot of this
    orientation, the coupon's middle, then (when earlier marks -- the other orientation's, pressed
    several mm from where they were aimed -- take both) the free grid spots at least
    COARSE_EDGE_MM inside the coupon's edges, nearest the designated spot first."""
    from ..station import coupon_layout_F

    designated = p + np.asarray(COARSE_SPOT_MM[b.orient])
    clear = lambda s: not marks or min(np.hypot(*(s - m)) for m in marks) >= MARK_CLEARANCE_MM
    for spot in (designated, p + np.asarray(COARSE_RETRY_SPOT_MM)):
        if clear(spot):
            yield spot
    c = b.coupon_F("centre")
    inner = coupon_layout_F(b.panel)["half"] - COARSE_EDGE_MM
    for spot in free_spots(b, marks, designated):
        if np.max(np.abs(spot - c)) <= inner + 1e-9:
            yield spot


def first_mark(b: ProgramBase, p, marks):
    """The first, uncorrected press of the current orientation (``coarse_mark``), from the first
    of ``first_spots`` and, if its mark is not seen, once more from the next. Returns (spot,
    pixel, seed_only) or raises the refusal."""
    orient = b.orient
    refused = ProgramError("offset calibration: no free spot for the first press")
    for spot in itertools.islice(first_spots(b, p, marks), 2):
        try:
            rc, seed_only = yield from coarse_mark(b, to_orient(b, spot, 1, orient))
            return spot, rc, seed_only
        except ProgramError as e:    # landed off the white coupon (or on the marker): once more,
            refused = e              # from the coupon's middle -- a new press, never a guess
            b.log(f"{e}: pressing again from another free spot")
    raise refused


def driver_pixel_calibration(b: ProgramBase):
    """The driver pixel (scenario ``calibration.offset: pixel``): the pixel on which the camera
    sees the mark the bit presses after a pure J6 half turn from the camera's stop, per camera
    orientation. The camera goes back to the very joint angles it pressed from, so no commanded
    Cartesian move stands between the press and the look: unlike the offset *correction* (a
    several-mm shift executed through the nominal kinematics, whose error changes over the plate:
    docs/sweep.md, "The offset transfer"), the pixel holds wherever the camera is. The precise
    step then servoes the hole onto this pixel (``driver_aim_mm``) and the offset move is the
    pure half turn.

    Every press is alike (none is corrected), so the pixel is the mean of all of them -- but the
    first when it is ``seed_only`` (an old mark beside it: its pixel only places the next press);
    the first is looked for in the whole frame (``coarse_mark``), the later ones within
    OFFSET_FINE_SEARCH_MM of the estimate so far, each pressed where its mark lands on a free
    coupon spot. Verified as the correction is: after OFFSET_PRESSES presses the last one must
    land within ``check_tolerance_mm`` of the mean of the earlier ones, else more presses up to
    OFFSET_MAX_PRESSES, else the run stops before any screw. Sets ``b.k.driver_px`` {orient:
    (row, col)}, ``offset_mm`` / ``offset_flipped_mm`` (the pixel as the equivalent correction, for
    the report) and ``offset_check_mm``."""
    p = b.coupon_F("press")
    marks, checks, extra, coarse_mm, tol, seeds_only = [], [], 0, [], None, []
    b.k.driver_px = {}
    for orient in (1, -1):
        b.orient = orient
        try:
            spot, rc, seed_only = yield from first_mark(b, p, marks)
        except ProgramError:
            b.orient = 1
            raise
        seed = np.asarray(rc, float)
        pixels = [] if seed_only else [seed]
        seeds_only.append(bool(seed_only))
        r = b.eq10(rc)                       # the mark's {F} position from the camera's aim point
        marks.append(spot + r)
        coarse_mm.append(float(np.hypot(*r)))
        miss_last = None
        for k in range(1, OFFSET_MAX_PRESSES):
            u = np.mean(pixels, axis=0) if pixels else seed
            r = b.eq10(u)
            free = free_spots(b, marks, spot + r)
            if not len(free):
                b.orient = 1
                raise ProgramError("offset calibration: no free spot left on the coupon")
            aim = free[0] - r                # the camera's aim, so that the mark lands on the free spot
            b.k.driver_ref_aim[orient] = aim           # (orientation +1's coordinates, as ``marks``)
            rc = yield from press_and_look(b, to_orient(b, aim, 1, orient), np.zeros(2), u)
            marks.append(aim + b.eq10(rc))
            tol = check_tolerance_mm(b, len(pixels))
            miss_last = float(np.hypot(*(b.A()[:, :2] @ (rc - u))))   # mm on the plate
            pixels.append(rc)
            if k + 1 >= OFFSET_PRESSES and miss_last <= tol:
                break
        extra += max(0, k + 1 - OFFSET_PRESSES)
        if miss_last is None or miss_last > tol:
            b.orient = 1
            raise ProgramError(f"offset calibration: driver pixel not verified within {tol:.3f} mm after {k + 1} "
                               f"presses (camera orientation {orient:+d}: the last press missed by {miss_last:.3f} mm)")
        checks.append(miss_last)
        u = np.mean(pixels, axis=0)
        b.k.driver_px[orient] = (float(u[0]), float(u[1]))
        if orient > 0:
            b.k.offset_mm = b.eq10(u)
        else:
            b.k.offset_flipped_mm = b.eq10(u)
    b.orient = 1
    b.k.coupon_marks = marks
    b.k.offset_check_mm = max(checks)
    b.k.offset_check_tol_mm = tol
    if extra:
        b.log(f"offset calibration: {extra} more press(es) to verify the driver pixel within {tol:.3f} mm")
    yield Emit({"type": "offset_check", "check_mm": b.k.offset_check_mm, "tolerance_mm": tol, "extra_presses": extra,
                "coarse_mm": coarse_mm, "coarse_seed_only": seeds_only,
                "driver_px": {str(o): list(v) for o, v in b.k.driver_px.items()}})

