"""Visual servo positioning: the sub-area photo, approximate then precise positioning.

Per photo: the photo, hole detection and registration of its constellation to the drawing
(one rigid correction, refused when ambiguous: never "the hole nearest the centre", the
paper's Fig. 1 failure). Per hole: approximate positioning from the rim centre (Eq. 10); a hole
the registration does not give is looked for once in a re-centred photo. Then precise
positioning: photo, registration with a 2 mm bound, ``target_identity_check``, Eq. 10 move,
until the measured error is below the tolerance.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.registration import target_identity_check

from ..controller import Move
from .base import ProgramBase

SUBAREA_BOUND_MM = 7.5       # what the drawing may be off by in a sub-area photo
PRECISE_BOUND_MM = 2.0       # ... in a precise photo, after the drawing offset found here


@dataclass
class SubareaView:
    index: int
    centre_mm: np.ndarray
    dets: list
    reg: object
    orient: int
    notes: list


def subarea_photo(b: ProgramBase, pi, centre_mm):
    """Camera over the photo centre, photograph and register it."""
    c = np.asarray(centre_mm, float)
    b.q = yield from b.camera_q(c, b.q)
    yield Move(b.q, label="photo")
    b.notes = []
    dets, reg, _ = yield from b.look(c, bound_mm=SUBAREA_BOUND_MM)
    notes = [f"sub-area photo {pi}: {n}" for n in b.notes]
    if reg.refused:
        notes.append(f"sub-area photo {pi}: registration refused ({reg.reason}); holes re-centred one by one")
    return SubareaView(int(pi), c, dets, reg, b.orient, notes)


def approximate(b: ProgramBase, view: SubareaView, hole, rec):
    """The hole's {F} position measured in the sub-area photo (or a re-centred one); None
    with ``rec['reason']`` set when it is not found."""
    chk = target_identity_check(view.reg, hole.id, view.dets, b.centre)
    if chk.ok:
        target = b.position_of(view.dets[chk.detection_index], view.centre_mm, view.orient)
        # where the hole would appear if the camera were sent to its drawing coordinates
        rec["approx_error_mm"] = float(np.hypot(*(target - [hole.x_mm, hole.y_mm])))
        return target
    # re-centred photo over where the registration (or the drawing) says the hole is
    guess = np.array([hole.x_mm, hole.y_mm])
    if not view.reg.refused:
        o = b.orient
        b.orient = view.orient      # the sub-area photo's geometry
        px = view.reg.correct(b.predicted_px(view.centre_mm, [hole]))[0]
        guess = view.centre_mm + b.eq10(px)
        b.orient = o
    q = yield from b.camera_q(guess, b.q)
    yield Move(q, label="recentre")
    d2, reg2, _ = yield from b.look(guess, bound_mm=SUBAREA_BOUND_MM)
    chk2 = target_identity_check(reg2, hole.id, d2, b.centre)
    if not chk2.ok:
        rec["reason"] = f"hole not found: {chk2.reason} (first photo: {chk.reason})"
        return None
    return b.position_of(d2[chk2.detection_index], guess)


def precise(b: ProgramBase, hole, target, rec):
    """Photo -> pixel error -> Eq. 10 -> short move, until the measured error is within the
    tolerance (or, after the paper's corrections, within what the joint accepts). Neighbours
    are predicted where the drawing puts them, moved by what the target was measured off by.
    Returns the joint angles of the final camera pose, or None with ``rec['reason']`` set.
    Each iteration records the trigger number of its frame (``frame``), the key the scorer's
    truth is joined on."""
    cfg = b.cfg
    drawing_offset = target - np.array([hole.x_mm, hole.y_mm])
    q = b.q
    for it in range(cfg.servo_max_iterations + 1):
        q = yield from b.camera_q(target, q)
        yield Move(q, settle_s=cfg.servo_settle_s, label="precise")
        dets, reg, _ = yield from b.look(target, bound_mm=PRECISE_BOUND_MM, correction=drawing_offset)
        chk = target_identity_check(reg, hole.id, dets, b.centre)
        if not chk.ok:
            rec["reason"] = f"precise positioning: {chk.reason}"
            return None
        # the countersink rim lies in the working face: unlike the bore (1.4-3 mm deeper, and
        # seen down to its floor) it has no parallax when the camera is tilted by the arm's
        # orientation error
        move = b.position_of(dets[chk.detection_index], target) - target
        err = float(np.hypot(*move))
        rec["iterations"].append({"measured_mm": err, "frame": b.last_frame})
        if it == 1:
            b.note_residual(err)     # what one correction leaves (process fast: skip_verification)
        if err <= cfg.servo_tolerance_mm:
            break
        if it >= cfg.servo_target_iterations and err <= cfg.servo_accept_mm:
            break    # the paper's two corrections are done and the joint accepts this error
        if it == cfg.servo_max_iterations:
            if err <= cfg.servo_accept_mm:
                break    # not below the tolerance, but inside what the joint accepts
            rec["reason"] = f"precise positioning did not converge ({err:.4f} mm after {it} corrections)"
            return None
        target = target + move
        rec["precise_iterations"] += 1
        if it == 0 and (bound := b.skip_verification()) is not None:   # process fast
            rec["verify_skipped"], rec["predicted_error_mm"] = True, bound
            return (yield from b.camera_q(target, q))
    rec["final_measured_mm"] = rec["iterations"][-1]["measured_mm"]
    return q
