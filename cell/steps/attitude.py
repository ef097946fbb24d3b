"""The face's attitude at each hole by the laser, read at rest on the offset move's own half turn
(scenario ``servo.attitude: probe``; issue 15, docs/attitude.md "The half-turn probe").

Why: the driver pixel is learnt at the coupon, and the bit lands where the driver's axis meets the
face. Over a hole whose face stands at another depth or tilt in the camera frame than the coupon's
did -- the arm's orientation error changes over the plate: up to 2.3 mm and 0.7 deg on the
population's worst cells -- that point is seen on another pixel (0.05-0.16 mm of bit error there).
So the axis is measured as a line in the camera frame at the coupon, with the coupon's face plane
(``cell.steps.attitude_reference``), and at each hole the face plane by the laser read at the camera
stop (0 deg), at the half turn's end (180 deg) and at one or two stops between, where the drawing puts
every spot on the face. The driver then moves by where the line meets the hole's plane against where
the servo pixel's ray does. A hole whose spots cannot all be put on the face takes its plane from a
field (quadratic, else linear) through the holes probed so far in that orientation, else from every
spot of the half turn and their consensus plane, else it gets no correction (logged).
Only attitude *changes* enter, so the constant tool and camera mounting errors cancel to first order.
"""
from __future__ import annotations

import math

import numpy as np

from perception.face_plane import (CONSENSUS_MIN, MIN_AREA_MM2, best_triple, consensus_plane, field_at,  # noqa: F401
                                   fit_plane, landing_correction, plausible, tilt_deg)  # (fit_plane re-exported)

from ..controller import LaserReading, Move
from ..laser_spots import (PROBE_SETTLE_S, circle_deg, half_turn_deg, j6, on_plate, plan, read_plane, spot_C,  # noqa: F401
                           spot_F)  # (read_plane re-exported)
from .base import ProgramBase, flip_j6

MAX_CORRECTION_MM = 0.6      # a correction above this is refused (a reading gone wrong): the hole as learnt


# ------------------------------------------------------------------ at each hole
def hole_plan(b: ProgramBase, q, full_circle: bool):
    """The probe's J6 angles at a hole's camera stop q, in the order read, or None: on the offset
    move's own half turn (0 and 180 deg at rest, the fewest stops between; only the way round
    ``flip_j6`` turns, so the driver ends on the winding the rest of the program assumes), or with
    ``full_circle`` anywhere in -180..180 deg (more J6 travel)."""
    ang = plan(b, q, on_plate, circle_deg(q) if full_circle else half_turn_deg(q), MIN_AREA_MM2)
    if ang is None:
        return None
    return tuple(sorted(ang) if full_circle else sorted(ang, key=abs))


def probe_face(b: ProgramBase, q, face, full_circle: bool):
    """The hole's face plane at camera stop q: ``hole_plan``'s three readings; if their plane is
    not plausible (``plausible``), up to three more where another plan puts them, and the best
    plausible three of all (``best_triple``). Returns (plane or None, record, arm's q)."""
    ang = hole_plan(b, q, full_circle)
    if ang is None:
        return None, {}, np.asarray(q, float)
    plane, P, q_at = yield from read_plane(b, q, ang, "attitude probe")
    info = {"angles_deg": list(ang)}
    if plane is None:
        info["refused"] = P
        return None, info, q_at
    why = plausible(plane, face)
    if why is None:
        info["spots_mm"] = np.round(np.asarray(P) * 1e3, 3).tolist()
        return plane, info, q_at
    circle = circle_deg(q)
    extra = set()
    for suspect in ang:                # a plan without each read spot in turn: the new angles they need
        other = plan(b, q, on_plate, [a for a in circle if abs(a - suspect) > 1e-9 and abs(abs(a - suspect) - 360.0) > 1e-9],
                     MIN_AREA_MM2)
        extra |= {a for a in (other or ()) if all(abs(a - x) > 1e-9 for x in ang)}
    if not extra:
        info["refused"] = why
        return None, info, q_at
    here = math.degrees(q_at[5] - q[5])
    extra = tuple(sorted(extra, key=lambda a: abs(a - here)))
    T_C = b.kin.tool_pose_W("camera_optical", q)
    P = list(P)
    for a in extra:                    # read from where the arm stands, nearest first
        q_at = j6(q, a)
        yield Move(q_at, settle_s=PROBE_SETTLE_S, label="attitude probe")
        r = yield LaserReading()
        if r <= 0:
            continue
        P.append(spot_C(b, T_C, q_at, r))
    info["angles_deg"] = list(ang) + list(extra)
    plane, idx = best_triple(np.asarray(P), face)
    if plane is None:
        info["refused"] = why + "; no plausible three of " + str(len(P))
        return None, info, q_at
    info["spots_mm"] = np.round(np.asarray(P) * 1e3, 3).tolist()
    info["kept_spots"] = list(idx)
    return plane, info, q_at


def sweep_angles(b: ProgramBase, q, q_at) -> list:
    """``sweep_face``'s J6 offsets at camera stop q, in the order read from where the arm stands
    (q_at): the half turn's grid stops whose spots the drawing puts on the plate; fewer than
    CONSENSUS_MIN: every such stop of J6's whole circle, one way round."""
    W, H = b.panel.width_mm, b.panel.height_mm

    def on(a):
        p = spot_F(b, j6(q, a))
        return 0.0 <= p[0] <= W and 0.0 <= p[1] <= H

    ang = [a for a in half_turn_deg(q) if on(a)]
    if len(ang) < CONSENSUS_MIN:
        ang = sorted(a for a in circle_deg(q) if on(a))
        here = math.degrees(np.asarray(q_at, float)[5] - q[5])
        if ang and abs(ang[-1] - here) < abs(ang[0] - here):
            ang = ang[::-1]
    return ang


def expected_angles(b: ProgramBase, q, p_mm, probed) -> tuple:
    """The J6 offsets ``driver_stop`` reads at camera stop q of the hole at p_mm when every
    reading is plausible, the holes at ``probed`` (mm) probed before it in this orientation:
    for the cycle-time model (``cell.cycle_inputs``), so it books the stops the cell makes.
    Empty: no reading (the field's value)."""
    ang = hole_plan(b, q, False)
    if ang is not None:
        return ang
    if field_at([(x, (0.0, 0.0, 0.0)) for x in probed], p_mm)[0] is not None:
        return ()
    ang = hole_plan(b, q, True)
    if ang is not None:
        return ang
    ang = sweep_angles(b, q, q)
    return tuple(ang) if len(ang) >= CONSENSUS_MIN else ()


def sweep_face(b: ProgramBase, q, face, q_at):
    """The face plane at camera stop q where no three spots can be planned clear of every
    countersink and edge (a dense panel's 3 mm gaps, a hole near the plate's edge): the laser read
    at every grid angle of the offset move's own half turn whose spot the drawing puts on the
    plate (too few: of the whole circle, ``sweep_angles``), and the one plane most of them lie on
    (``consensus_plane``: readings that fell into a countersink or off the plate are left out; too
    few, or two planes, refused). Returns (plane or None, record, arm's q)."""
    q_at = np.asarray(q_at, float)                   # where the arm stands
    ang = sweep_angles(b, q, q_at)
    info = {"angles_deg": ang, "sweep": True}
    if len(ang) < CONSENSUS_MIN:
        info["refused"] = f"{len(ang)} of J6's spots on the plate (at least {CONSENSUS_MIN})"
        return None, info, q_at
    T_C = b.kin.tool_pose_W("camera_optical", q)
    P = []
    for a in ang:
        if np.abs(j6(q, a) - q_at).max() > 1e-9:
            q_at = j6(q, a)
            yield Move(q_at, settle_s=PROBE_SETTLE_S, label="attitude probe")
        r = yield LaserReading()
        P.append(spot_C(b, T_C, q_at, r) if r > 0 else np.full(3, np.nan))
    ok = [i for i, x in enumerate(P) if np.isfinite(x).all()]
    plane, idx = consensus_plane(np.asarray([P[i] for i in ok]).reshape(-1, 3), face)
    if plane is None:
        info["refused"] = f"half-turn sweep: {idx}"
        return None, info, q_at
    info["spots_mm"] = np.round(np.asarray([P[i] for i in ok]) * 1e3, 3).tolist()
    info["kept_spots"] = idx
    return plane, info, q_at


def driver_stop(b: ProgramBase, q, hole):
    """The offset move's end for ``hole`` from its verified camera stop q: the pure half turn,
    with the driver moved by the attitude correction. The laser is read on the way: on the half
    turn (``hole_plan``); where its spots cannot all lie on the face, the field through the holes
    probed so far; without one, a probe anywhere on J6's circle (``probe_face`` either way);
    failing those, every spot of the half turn and their consensus (``sweep_face``). Returns (joint angles, record, where the arm stands now)."""
    o = b.orient
    ref = b.k.attitude_ref.get(o)
    q_flip = flip_j6(q)
    info = {"source": "none"}
    q_at = np.asarray(q, float)
    if ref is None:
        return q_flip, info, q_at
    face = np.asarray(ref["face"])
    p = (float(hole.x_mm), float(hole.y_mm))
    a_h = None
    for full in (False, True):
        if full and a_h is None:
            a_h, deg = field_at(b.k.attitude_field[o], p)
            if a_h is not None:
                info["source"] = f"field (degree {deg}, {len(b.k.attitude_field[o])} holes)"
                break
            if "angles_deg" in info:           # the half turn's readings were refused, extras included
                break
        a_h, got, q_at = yield from probe_face(b, q, face, full)
        info.update(got)
        if a_h is not None:
            info["source"] = "probe"
            info.pop("refused", None)
            b.k.attitude_field[o].append((p, a_h.tolist()))
            break
        if "refused" in info:
            b.log(f"{hole.id}: attitude probe refused: {info['refused']}")
    if a_h is None and not info["source"].startswith("field"):
        tried = {k: info.pop(k) for k in ("angles_deg", "refused", "spots_mm", "kept_spots") if k in info}
        a_h, got, q_at = yield from sweep_face(b, q, face, q_at)
        info.update(got)
        if tried:
            info["planned"] = tried
        if a_h is not None:
            info["source"] = "sweep"
            b.k.attitude_field[o].append((p, a_h.tolist()))
        else:
            b.log(f"{hole.id}: attitude {info['refused']}")
    if a_h is None:
        b.log(f"{hole.id}: no attitude (no plausible probe, {len(b.k.attitude_field[o])} probed holes): the pixel as learnt")
        return q_flip, info, q_at
    c_C = landing_correction(ref, np.asarray(a_h))
    R = (b.k.X_WF.inverse().GetAsMatrix4() @ b.kin.tool_pose_W("camera_optical", q))[:3, :3]
    c_F = (R @ c_C)[:2] * 1e3
    info.update(correction_mm=c_F.tolist(), depth_change_mm=float((a_h[2] - face[2]) * 1e3),
                tilt_change_deg=tilt_deg(np.asarray(a_h) - face))
    if np.hypot(*c_F) > MAX_CORRECTION_MM:
        info["refused"] = f"correction {np.hypot(*c_F):.3f} mm above {MAX_CORRECTION_MM} mm"
        b.log(f"{hole.id}: attitude {info['refused']}: the pixel as learnt")
        return q_flip, info, q_at
    return nudge(b, q_flip, "driver_axis", c_F), info, q_at


def nudge(b: ProgramBase, q, frame, d_F_mm) -> np.ndarray:
    """Joint angles that move ``frame`` by d (mm, in the estimated plate plane) with its
    orientation kept: the least joint change through the nominal Jacobian at q (exact to 0.1 um
    for the <= 0.6 mm corrections here), not a fresh IK stop, so a zero correction is exactly the
    pure half turn the driver pixel was learnt with."""
    q = np.asarray(q, float)
    d = np.r_[b.k.X_WF.rotation().matrix() @ np.r_[np.asarray(d_F_mm, float) * 1e-3, 0.0], 0.0, 0.0, 0.0]
    if not np.any(d):
        return q
    T0 = b.kin.tool_pose_W(frame, q)
    J, eps = np.zeros((6, 6)), 1e-6
    for i in range(6):
        qi = q.copy()
        qi[i] += eps
        T = b.kin.tool_pose_W(frame, qi)
        dR = T[:3, :3] @ T0[:3, :3].T
        J[:3, i] = (T[:3, 3] - T0[:3, 3]) / eps
        J[3:, i] = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * eps)
    return q + np.linalg.lstsq(J, d, rcond=None)[0]
