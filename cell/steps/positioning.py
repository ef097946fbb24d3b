"""Visual servo positioning: the sub-area photo, approximate then precise positioning.

Per photo: the photo, hole detection and registration of its constellation to the drawing
(one rigid correction, refused when ambiguous: never "the hole nearest the centre", the
paper's Fig. 1 failure). Per hole: approximate positioning from the rim centre (Eq. 10); a hole
the registration does not give is looked for once in a re-centred photo. Then precise
positioning: photo, registration, ``target_identity_check``, Eq. 10 move, until the measured
error is below the tolerance.

Bounds follow this cell's measured errors (``ServoErrors``): a registration's prior bound is
the larger of a floor and ``BOUND_FACTOR`` times the largest error of its kind measured so far
(the coupon's shift and the sub-area photos' drawing offsets; the precise step's first
correction). A position measured in one camera orientation is converted to the other by the
nine-point step's half-turn residual (``flip_shift_mm``). A refused registration is retried on
the same photo within a wider bound (``widen``): a correction accepted there is unique within
the wider bound, so a refusal never becomes a guess; one still refused fails the hole.
Why a bound must not be tight either: a true correction outside the bound leaves only wrong
ones to choose from (docs/sweep.md, "Issue 15").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.registration import register_constellation, target_identity_check

from ..controller import Move
from .base import ProgramBase, _shifted, flip_shift, to_orient  # noqa: F401  (flip_shift re-exported)

SUBAREA_BOUND_MM = 7.5       # least bound of a sub-area photo (what the drawing may be off by)
PRECISE_BOUND_MM = 2.0       # least bound of a precise photo, after the drawing offset found here
BOUND_FACTOR = 2.0           # a bound covers this many times the largest error of its kind seen so far
WIDEN_FACTOR = 2.0           # a refused registration is retried within a bound this much wider ...
MAX_WIDENINGS = 2            # ... at most this many times
SCALE_FREE_MAX = 0.05        # then once more with the prediction's scale and shear free within this share
                             # (per entry): the nine-point affine off by 1-4 % at 6-8 mm of arm error, a
                             # camera up to 7.5 mm (the sub-area floor, in depth) off its 150 mm working
                             # distance (docs/registration.md, "Scale error"; dense40 cells 5005-5156)


@dataclass
class ServoErrors:
    """The errors this cell has shown the servo so far (mm), which its bounds follow."""
    drawing_mm: list = field(default_factory=list)        # coupon shift, sub-area drawing offsets
    first_move_mm: list = field(default_factory=list)     # precise step's first correction per hole
    widened: int = 0

    def subarea_bound(self) -> float:
        return max([SUBAREA_BOUND_MM] + [BOUND_FACTOR * e for e in self.drawing_mm])

    def precise_bound(self) -> float:
        return max([PRECISE_BOUND_MM] + [BOUND_FACTOR * e for e in self.first_move_mm])


def servo_errors(b: ProgramBase) -> ServoErrors:
    st = getattr(b, "_servo_errors", None)
    if st is None:
        st = b._servo_errors = ServoErrors(drawing_mm=[float(np.hypot(*b.k.coupon_shift_mm))])
    return st


def _retry(reg, bound_mm) -> bool:
    """Worth a wider bound: not an ambiguity (a wider bound only adds alternatives). Within the
    sub-area floor (the range the registration is validated on) any other refusal is retried;
    beyond it only a refusal that says the prior bound held nothing."""
    if not reg.refused or reg.reason.startswith("ambiguous"):
        return False
    return bound_mm < SUBAREA_BOUND_MM or "prior bound" in reg.reason


def widen(b: ProgramBase, dets, reg, camera_F_mm, bound_mm, limit_mm, correction=None, what="", window=None):
    """A refused registration retried on the same detections within wider bounds (up to
    ``limit_mm``); see ``_retry`` for which refusals. ``window`` (r0, c0, rows, cols): the photo
    was a read-out window, so the registration works in its pixels as ``look`` did (``dets``
    come in full-frame pixels). Returns (registration, bound it was decided within)."""
    n = 0
    origin = np.zeros(2) if window is None else np.asarray(window[:2], float)
    shape = (b.rows, b.cols) if window is None else tuple(window[2:])
    dets_w = dets if window is None else [_shifted(d, -origin) for d in dets]
    shift = np.zeros(2) if correction is None else np.asarray(correction, float)

    def drawing(reach_mm):       # the holes that may be in view and where the drawing puts them
        holes = b.in_view(camera_F_mm, reach_mm)
        return holes, b.predicted_px(np.asarray(camera_F_mm) - shift, holes) - origin[None, :]

    while _retry(reg, bound_mm) and n < MAX_WIDENINGS and bound_mm < limit_mm:
        first = reg.reason
        bound_mm = min(limit_mm, bound_mm * WIDEN_FACTOR)
        holes, pred = drawing(bound_mm)
        reg = register_constellation(dets_w, holes, pred, b.mm_per_px_nominal, shape, max_offset_mm=bound_mm)
        yield from b.compute("register", b.lat.register_s)
        n += 1
        b.notes.append(f"{what}registration refused ({first}); retried within {bound_mm:.2f} mm: "
                       + ("accepted" if not reg.refused else f"refused ({reg.reason})"))
    if _scale_free_worth(reg, dets_w):
        holes, pred = drawing(bound_mm * (1.0 + SCALE_FREE_MAX))
        first = reg.reason
        reg = register_constellation(dets_w, holes, pred, b.mm_per_px_nominal, shape, max_offset_mm=bound_mm,
                                     max_scale=SCALE_FREE_MAX)
        yield from b.compute("register", b.lat.register_free_s)
        n += 1
        b.notes.append(f"{what}registration refused ({first}); retried with the image scale and shear free "
                       f"within {100 * SCALE_FREE_MAX:.0f} %: " + (f"accepted, scale {100 * (reg.scale - 1):+.2f} %"
                                                            if not reg.refused else f"refused ({reg.reason})"))
    if n:
        servo_errors(b).widened += 1
    return reg, bound_mm


def _scale_free_worth(reg, dets) -> bool:
    """A refusal a wrong image scale or shear can explain: holes matched, but too many drawing
    holes in view undetected and detections on no hole (the edge of a constellation seen larger,
    smaller or sheared); never an ambiguity or a size conflict, which more freedom cannot settle,
    nor a photo with fewer than three complete holes, which it cannot check (the sparse plate's)."""
    return (reg.refused and (reg.reason.startswith("weak evidence") or reg.reason.startswith("no consistent"))
            and sum(1 for d in dets if d.complete) >= 3)


@dataclass
class SubareaView:
    index: int
    centre_mm: np.ndarray
    dets: list
    reg: object
    orient: int
    notes: list
    correction_mm: np.ndarray = field(default_factory=lambda: np.zeros(2))   # the prediction's known shift


def subarea_photo(b: ProgramBase, pi, centre_mm):
    """Camera over the photo centre, photograph and register it."""
    c = np.asarray(centre_mm, float)
    b.q = yield from b.camera_q(c, b.q)
    yield Move(b.q, label="photo")
    b.notes = []
    st = servo_errors(b)
    bound = st.subarea_bound()
    corr = to_orient(b, np.zeros(2), 1, b.orient)       # the half-turned camera sees the drawing shifted
    dets, reg, _ = yield from b.look(c, bound_mm=bound, correction=corr)
    reg, bound = yield from widen(b, dets, reg, c, bound, WIDEN_FACTOR * bound, corr, "sub-area photo: ")
    notes = [f"sub-area photo {pi}: {n}" for n in b.notes]
    if reg.refused:
        notes.append(f"sub-area photo {pi}: registration refused ({reg.reason}); holes re-centred one by one")
    return SubareaView(int(pi), c, dets, reg, b.orient, notes, corr)


def approximate(b: ProgramBase, view: SubareaView, hole, rec):
    """The hole's {F} position measured in the sub-area photo (or a re-centred one); None
    with ``rec['reason']`` set when it is not found."""
    st = servo_errors(b)
    chk = target_identity_check(view.reg, hole.id, view.dets, b.centre)
    if chk.ok:
        target = b.position_of(view.dets[chk.detection_index], view.centre_mm, view.orient)
        # where the hole would appear if the camera were sent to its drawing coordinates
        drawn = np.array([hole.x_mm, hole.y_mm])
        rec["approx_error_mm"] = float(np.hypot(*(target - drawn)))
        st.drawing_mm.append(float(np.hypot(*(to_orient(b, target, view.orient, 1) - drawn))))
        # measured in the sub-area photo's orientation; the camera may have turned since
        return to_orient(b, target, view.orient, b.orient)
    # re-centred photo over where the registration (or the drawing) says the hole is
    guess = np.array([hole.x_mm, hole.y_mm])
    if not view.reg.refused:
        o = b.orient
        b.orient = view.orient      # the sub-area photo's geometry
        px = view.reg.correct(b.predicted_px(view.centre_mm - view.correction_mm, [hole]))[0]
        guess = to_orient(b, view.centre_mm + b.eq10(px), view.orient, o)
        b.orient = o
    q = yield from b.camera_q(guess, b.q)
    yield Move(q, label="recentre")
    bound = st.subarea_bound()
    corr = to_orient(b, np.zeros(2), 1, b.orient) if view.reg.refused else None
    d2, reg2, _ = yield from b.look(guess, bound_mm=bound, correction=corr)
    reg2, _ = yield from widen(b, d2, reg2, guess, bound, WIDEN_FACTOR * bound, corr, "re-centred photo: ")
    chk2 = target_identity_check(reg2, hole.id, d2, b.centre)
    if not chk2.ok:
        rec["reason"] = f"hole not found: {chk2.reason} (first photo: {chk.reason})"
        return None
    return b.position_of(d2[chk2.detection_index], guess)


def driver_aim_mm(b: ProgramBase, orient=None) -> np.ndarray:
    """Where the camera aims relative to a hole so that the hole lies on the driver pixel
    (mm in {F}, minus the driver pixel's Eq. 10 offset); zero without a driver pixel."""
    px = getattr(b.k, "driver_px", None)
    o = b.orient if orient is None else orient
    if not px or o not in px:
        return np.zeros(2)
    A = b.A()
    if o != b.orient:
        A[:, :2] *= -1
    return -b.eq10(px[o], A)


def roi_about(b: ProgramBase, px, half_mm):
    """A read-out window at least ``half_mm`` each way about pixel ``px`` (the driver pixel: the
    hole is servoed onto it), its corners on a 32 px grid as ``centred_roi``'s, inside the
    frame; None: the full frame."""
    if not half_mm or half_mm <= 0:
        return None
    half = half_mm / b.mm_per_px_nominal
    lo = [int(max(0.0, np.floor((px[k] - half) / 32.0)) * 32) for k in (0, 1)]
    n = (b.rows, b.cols)
    hi = [int(min(n[k], np.ceil((px[k] + half) / 32.0) * 32)) for k in (0, 1)]
    if lo == [0, 0] and hi == list(n):
        return None
    return (lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1])


def precise(b: ProgramBase, hole, target, rec):
    """Photo -> pixel error -> Eq. 10 -> short move, until the measured error is within the
    tolerance (or, after the paper's corrections, within what the joint accepts). Neighbours
    are predicted where the drawing puts them, moved by what the target was measured off by.
    Returns the joint angles of the final camera pose, or None with ``rec['reason']`` set.
    Each iteration records the trigger number of its frame (``frame``), the key the scorer's
    truth is joined on."""
    cfg = b.cfg
    st = servo_errors(b)
    drawing_offset = target - np.array([hole.x_mm, hole.y_mm])
    q = b.q
    bound0 = st.precise_bound()
    rec["precise_bound_mm"] = bound0
    # with a calibrated driver pixel the camera aims so that the hole lies on that pixel (the
    # offset move is then the pure J6 half turn); else on the servo pixel, the image centre
    aim = driver_aim_mm(b)
    px = getattr(b.k, "driver_px", None) or {}
    if b.orient in px:
        rec["servo_px"] = list(px[b.orient])
    for it in range(cfg.servo_max_iterations + 1):
        q = yield from b.camera_q(target + aim, q)
        yield Move(q, settle_s=cfg.servo_settle_s, label="precise")
        roi = b.centred_roi(cfg.precise_roi_mm) if b.orient not in px else roi_about(b, px[b.orient], cfg.precise_roi_mm)
        dets, reg, _ = yield from b.look(target + aim, bound_mm=bound0, correction=drawing_offset, roi=roi)
        reg, bound = yield from widen(b, dets, reg, target + aim, bound0, max(bound0, st.subarea_bound()),
                                      drawing_offset, f"precise photo {it}: ", window=roi)
        if not reg.refused and bound > bound0:
            rec["precise_bound_mm"] = bound
        chk = target_identity_check(reg, hole.id, dets, b.centre)
        if not chk.ok:
            rec["reason"] = f"precise positioning: {chk.reason}"
            return None
        # the countersink rim lies in the working face: unlike the bore (1.4-3 mm deeper, and
        # seen down to its floor) it has no parallax when the camera is tilted by the arm's
        # orientation error
        move = b.position_of(dets[chk.detection_index], target + aim) - target
        err = float(np.hypot(*move))
        if it == 0:
            st.first_move_mm.append(err)      # the approximate step's observed error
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
            return (yield from b.camera_q(target + aim, q))
    rec["final_measured_mm"] = rec["iterations"][-1]["measured_mm"]
    return q
