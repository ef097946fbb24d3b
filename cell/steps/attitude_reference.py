"""The coupon's attitude reference for the half-turn probe (``servo.attitude: probe``; issue 15,
docs/attitude.md "The half-turn probe"): per camera orientation, the coupon's face plane in the
camera frame and the driver's axis as a line in it.

Why apart from ``cell.steps.attitude``: it runs once a cell, at the coupon, after the driver pixel
is verified, and is the only part that presses marks; the per-hole probe only reads the laser and
needs nothing of it but ``b.k.attitude_ref``. The face comes from the laser on the coupon stand's
reference ledge (5 mm under the coupon's face, machined with it), read at the press stop itself
at every J6 angle whose spot the drawing puts on the ledge; the axis from the pixel's point and
the mean mark of LOWER_PRESSES presses from a stop LOWER_MM nearer the face.
"""
from __future__ import annotations

import math

import numpy as np

from perception.face_plane import fit_plane, on_plane, tilt_deg
from planning.ik import IkError

from ..controller import Emit, Move, Slide, Wait
from ..laser_spots import circle_deg, j6, pixel_ray, plan, read_plane, spot_F, spot_margin_mm, within_j6
from .base import (MARK_DISC_MM, OFFSET_FINE_SEARCH_MM, PRESS_DWELL_S, ProgramBase, ProgramError, flip_j6, free_spots,
                   seated, to_orient)

REFERENCE_MIN_SPOTS = 5      # the ledge read at every J6 angle whose spot it holds, at least this many ...
REFERENCE_MIN_AREA_MM2 = 400.0   # ... three of them spanning this much (their arc's bulge: the tilt across it)
REFERENCE_RESIDUAL_M = 0.2e-3    # a reading this far off the others' plane is off the ledge (noise: 0.035 mm)
LOWER_MM = 5.0               # the axis line's second point: presses from a stop this much nearer the face ...
LOWER_PRESSES = 2            # ... this many, their marks' mean (one press at 3 mm: the line's slope 0.82 / 0.93 px/mm
                             # in two runs of cell 1114, 0.02 mm at a hole 2.5 mm deeper)
MAX_AXIS_OFF_DEG = 6.0       # the measured axis this far off the drawing's: no reference for that orientation (a wrong mark)


def on_ledge(b: ProgramBase, p, margin) -> bool:
    """On the coupon stand's ledge and clear of the coupon standing on it (5 mm higher)."""
    from ..station import coupon_layout_F

    lay = coupon_layout_F(b.panel)
    c = b.coupon_F("centre")
    x0, x1, y0, y1 = lay["ledge"] + np.repeat(c - lay["centre"], 2)   # the drawing's ledge where the coupon was seen
    inside = x0 + margin <= p[0] <= x1 - margin and y0 + margin <= p[1] <= y1 - margin
    return inside and np.max(np.abs(np.asarray(p) - c)) > lay["half"] + margin


def lowered_camera_q(b: ProgramBase, p_F_mm, dz_m):
    """``b.camera_q`` with the camera dz nearer the face (the pressing bit meets it dz early)."""
    from models.end_effector import WORKING_DISTANCE as WD

    if b.orient > 0:
        return (yield from b.ik("camera_optical", p_F_mm, WD - dz_m))
    q = yield from b.ik("camera_optical", *b.kin.camera_target_for("driver_axis", p_F_mm, -dz_m))
    return flip_j6(q)


def coupon_reference(b: ProgramBase):
    """Per camera orientation, after the driver pixel is verified: the coupon's face plane in the
    camera frame (the laser on the ledge, shifted up by the ledge's drop) and the driver's axis as
    a line (the pixel's point on that face, and the mark of LOWER_PRESSES presses from a stop LOWER_MM nearer).
    Sets ``b.k.attitude_ref``. An orientation whose reference cannot be measured gets none (its
    holes are screwed on the pixel as learnt, as without the probe) and the record says why."""
    rec = {}
    for orient in (1, -1):
        b.orient = orient
        try:
            rec[str(orient)] = yield from _orientation_reference(b, orient)
        except (ProgramError, IkError) as e:
            b.k.attitude_ref.pop(orient, None)
            rec[str(orient)] = {"refused": str(e)}
            b.log(f"{e}: camera orientation {orient:+d} without the attitude correction")
    b.orient = 1
    yield Emit({"type": "attitude_reference", **rec})


def _orientation_reference(b: ProgramBase, orient: int):
    from ..station import coupon_layout_F

    drop = coupon_layout_F(b.panel)["ledge_drop"] * 1e-3
    aim = np.asarray(b.k.driver_ref_aim[orient], float)
    q_ref = yield from b.camera_q(to_orient(b, aim, 1, orient))
    yield Move(q_ref, label="attitude reference")
    # every J6 angle of the grid whose spot the drawing puts on the ledge, read in one sweep of J6
    # and fitted by least squares: at the press stop half of the spots' circle lies over the plate,
    # and a stop moved away from it carries the arm's error gradient into the reference (-0.27 to
    # -0.48 mm of depth per 20 mm on the population's worst cells: tests/servo_halfturn.py's model)
    angles = [a for a in circle_deg(q_ref) if on_ledge(b, spot_F(b, j6(q_ref, a)), spot_margin_mm(a))]
    if len(angles) < REFERENCE_MIN_SPOTS or plan(b, q_ref, on_ledge, angles, REFERENCE_MIN_AREA_MM2) is None:
        raise ProgramError(f"attitude reference: {len(angles)} J6 angles put the laser on the coupon's ledge "
                           f"(at least {REFERENCE_MIN_SPOTS}, spanning {REFERENCE_MIN_AREA_MM2:.0f} mm2)")
    # one sweep: the angles as one contiguous arc (the same poses a full turn apart), least J6 travel
    sweeps = [sorted(angles), sorted(a % 360.0 for a in angles), sorted(a % 360.0 - 360.0 for a in angles)]
    sweeps = [w for w in sweeps if all(within_j6(q_ref, a) for a in w)]
    ang = tuple(min(sweeps, key=lambda w: (w[-1] - w[0]) + min(abs(w[0]), abs(w[-1]))))
    a_l, spots, _ = yield from read_plane(b, q_ref, ang, "attitude reference")
    if a_l is None:
        raise ProgramError(f"attitude reference: {spots} on the coupon's ledge")
    P = np.asarray(spots)
    off_plane = lambda P, a: np.abs(P[:, 2] - (a[2] + P[:, :2] @ a[:2]))
    for _ in range(2):                 # a spot off the ledge (the coupon's edge, the fixture) is dropped
        k = int(np.argmax(off_plane(P, a_l)))
        if off_plane(P, a_l)[k] <= REFERENCE_RESIDUAL_M or len(P) <= REFERENCE_MIN_SPOTS:
            break
        P = np.delete(P, k, axis=0)
        a_l = fit_plane(P)
    resid = float(off_plane(P, a_l).max())
    if resid > REFERENCE_RESIDUAL_M:
        raise ProgramError(f"attitude reference: the ledge's readings are not one plane ({resid * 1e3:.2f} mm off)")
    a_c = a_l.copy()
    a_c[2] -= drop * math.sqrt(1.0 + a_l[0] ** 2 + a_l[1] ** 2)      # the coupon's face, drop above the ledge
    # the axis: the pixel's point on the face, and LOWER_PRESSES presses from a stop LOWER_MM nearer
    u0 = np.asarray(b.k.driver_px[orient], float)
    r = b.eq10(u0)
    half = OFFSET_FINE_SEARCH_MM / b.mm_per_px_nominal
    lows = []
    for _ in range(LOWER_PRESSES):
        free = free_spots(b, b.k.coupon_marks, aim + r)
        if not len(free):
            raise ProgramError("attitude reference: no free spot left on the coupon")
        aim_low = free[0] - r
        q_low = yield from lowered_camera_q(b, to_orient(b, aim_low, 1, orient), LOWER_MM * 1e-3)
        yield Move(q_low, label="attitude reference")
        yield Move(flip_j6(q_low), label="attitude reference")
        yield Slide(True)
        yield seated(flip_j6(q_low))
        yield Wait(PRESS_DWELL_S)
        yield Slide(False)
        yield Move(q_low, label="attitude reference")
        img = yield from b.photo("attitude reference (lowered press)")
        near = lows[-1] if lows else u0
        rc = yield from b.find_dot(img, MARK_DISC_MM, "attitude reference", search=(near[0], near[1], half))
        lows.append(np.asarray(rc, float))
        b.k.coupon_marks.append(aim_low + b.eq10(lows[-1]))
    u_low = np.mean(lows, axis=0)
    ray0, ray1 = pixel_ray(b, u0), pixel_ray(b, u_low)
    a_low = a_c - np.array([0.0, 0.0, LOWER_MM * 1e-3])
    d = on_plane(ray0, a_c) - on_plane(ray1, a_low)
    T_C = b.kin.tool_pose_W("camera_optical", q_ref)
    d_nom = np.linalg.solve(T_C[:3, :3], b.kin.tool_pose_W("driver_axis", flip_j6(q_ref))[:3, 2])
    off = math.degrees(math.acos(min(1.0, abs(d @ d_nom) / np.linalg.norm(d) / np.linalg.norm(d_nom))))
    if off > MAX_AXIS_OFF_DEG:
        raise ProgramError(f"attitude reference: the driver's axis measured {off:.1f} deg off the drawing's "
                           f"(camera orientation {orient:+d}): a wrong mark?")
    b.k.attitude_ref[orient] = {"ray": ray0.tolist(), "face": a_c.tolist(), "line": (d / d[2]).tolist()}
    b.k.attitude_field[orient] = []
    return {"ledge_angles_deg": list(ang), "face_tilt_deg": tilt_deg(a_c), "face_depth_mm": a_c[2] * 1e3,
                        "ledge_spots": len(P), "ledge_residual_mm": resid * 1e3, "lowered_press_px": [u.tolist() for u in lows], "axis_off_drawing_deg": off,
                        "pixel_shift_per_mm_px": float(np.hypot(*(u_low - u0)) / LOWER_MM)}
