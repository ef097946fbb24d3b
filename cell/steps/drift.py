"""The loose board: the controller measures its drift with its own sensors and copes.

A board with no fixture turns when a tightening torque beats its friction (``cell.board``),
so every hole photographed before a tightening may have moved by the time it is screwed. The
controller keeps an estimate of the board's rigid motion in its plate frame {F} (rotation and
translation, ``BoardEstimate``), fitted to what it measured: each hole's position at the end of
its precise positioning (the servo's converged camera stop), the screws already tight (a tight
screw does not move: the board turns about it) and the holes of every sub-area photo.

Per hole (``loose_board_holes``, called by the program in place of its per-photo loop):

1. The order: the pinning-aware order (``planning.anchoring``; a tour the board cannot move in,
   re-planned on the loose cell's cycle cost) for ``sequence: optimised``, the
   paper's row order for ``row`` (or ``board.order`` forcing either, or ``plan`` for the tour).
2. A sub-area photo is registered around where the estimate puts the holes now (its bound
   covers only what is still unknown).
3. After a tightening that may have moved the board -- the controller's own board model
   predicts a torque above ``SUSPECT_RATIO`` of the holding couple, or the screw was reversed
   -- the next hole is re-photographed before it is positioned, and the estimate refitted.
4. A re-photo that cannot be registered (the board moved beyond its bound): with a screw in,
   the board can only have turned about it (one unknown), so it is searched for along that
   arc (``pivot_search``) and the plate re-framed from the photos; with none, re-framed with
   the laser (three-point framing). A hole still not found stops the run, never guessed. The
   precise positioning right before each screw keeps its 2 mm bound and identity check, so a
   hole that moved out from under the bit is never screwed.

Each hole record gets ``measured_drift``: where the hole was found against where the estimate
before it put it and against the drawing in the framed {F} (mm), and whether it was re-photographed.
"""
from __future__ import annotations

import math

import numpy as np

from ..board_estimate import BoardEstimate, _kabsch  # noqa: F401  (re-exported: tests and old imports)
from ..controller import Emit, Move, Phase
from .base import ProgramBase, ProgramError

SUSPECT_RATIO = 0.5          # model torque / holding couple above which a tightening may have moved the board
SUBAREA_BOUND_MM = 7.5       # as cell.steps.positioning: what a sub-area photo may be off by
REFRAME_ROTATION_DEG = 2.0   # an estimated turn beyond this re-frames the plate before the next photo


def screw_order(b: ProgramBase, plan, todo) -> tuple[list, dict]:
    """The loose board's screw order and the anchoring report."""
    from planning.anchoring import anchored_order
    from planning.sequence import row_by_row

    from ..board import anchor_model

    board, panel = b.cfg.board, b.panel
    mode = board.order if board.order != "auto" else ("row" if b.cfg.sequence == "row" else "anchored")
    ids = [h.id for h in panel.holes]
    xy = panel.xy()
    if mode == "row":
        keep = set(todo)
        return [ids[i] for i in row_by_row(xy) if ids[i] in keep], {"mode": "row"}
    if mode == "plan":
        return list(todo), {"mode": "plan"}
    photo_of = _photo_of(plan)
    cost = None
    tables = getattr(plan, "order_tables", None)
    if tables and int(tables.get("batch", 1)) == 1:     # the cycle model's cost, as this cell runs the holes
        from planning.anchoring import loose_order_cost

        at = {i: photo_of[h] for i, h in enumerate(ids) if h in photo_of}

        def cost(order):
            return loose_order_cost(tables, at, order)
    ap = anchored_order(ids, xy, [h.size for h in panel.holes], list(todo), anchor_model(panel, board), photo_of,
                        order_cost_s=cost)
    return ap.order, {"mode": "anchored", **ap.report}


def _photo_of(plan) -> dict:
    """Each hole's photo: the planner's rule (``planning.job.hole_photo``), which its order costs use."""
    from planning.job import hole_photo

    return hole_photo(plan.photos)


def visits(order, photo_of):
    """Consecutive holes of one photo share its sub-area photo."""
    out = []
    for h in order:
        if out and out[-1][0] == photo_of[h]:
            out[-1][1].append(h)
        else:
            out.append((photo_of[h], [h]))
    return out


def _photo(b: ProgramBase, est: BoardEstimate, pi, c0, steps, label="photo", at=None):
    """A sub-area photo of drawing point c0 where the estimate puts it now (or at ``at``);
    every hole its registration gives is a measurement of the board."""
    SubareaView = steps["view"]
    c0 = np.asarray(c0, float)
    c = est(c0) if at is None else np.asarray(at, float)
    yield Phase("photo" if label == "photo" else "rephoto")       # the timeline's phases (as the cycle model's)
    b.q = yield from b.camera_q(c, b.q)
    yield Move(b.q, label=label)
    b.notes = []
    dets, reg, holes = yield from b.look(c, bound_mm=SUBAREA_BOUND_MM, correction=c - c0)
    if not reg.refused:
        for h in holes:
            k = reg.detection_for(h.id)
            if k is not None:
                est.observe(h.id, b.position_of(dets[k], c), (h.x_mm, h.y_mm))
    return SubareaView(int(pi), c, dets, reg, b.orient, [f"sub-area photo {pi}: {n}" for n in b.notes])


def _reframe(b: ProgramBase, est: BoardEstimate, why: str, steps):
    X_old = b.k.X_WF
    yield Phase("reframe")
    q = yield from b.camera_q((b.panel.width_mm / 2, b.panel.height_mm / 2), b.q, orient=1)
    b.orient = 1
    yield Move(q, label="home")
    b.q = yield from steps["framing"](b, q)
    est.reframed(X_old, b.k.X_WF)
    b.log(f"board drift: re-framed with the laser ({why})")
    return b.q


def _fresh_view(b, est, pi, hid, stats, why, steps):
    """A re-photo around hole ``hid``. If it cannot be registered: with a screw in, the board
    can only have turned about it, so it is searched for along that arc (``pivot_search``) and
    the plate re-framed from the photos; with none, re-framed with the laser. A hole still not
    found is never guessed: the run stops."""
    from perception.registration import target_identity_check

    hole = b.panel.hole(hid)
    p = np.array([hole.x_mm, hole.y_mm])
    view = yield from _photo(b, est, pi, p, steps, label="rephoto", at=est.predict(hid, p))
    stats["rephotos"] += 1
    chk = target_identity_check(view.reg, hid, view.dets, b.centre)
    if not chk.ok:
        if est.pins:
            found = yield from pivot_search(b, est, hid, stats, -1 if "reversed" not in why else 1)
            if found is None:
                raise ProgramError(f"board drift: {hid} lost after {why} (re-photo: {chk.reason}); the board was "
                                   f"not found on the arc about {_last_pin(est)} within +-{PIVOT_SEARCH_MAX_DEG:g} deg: "
                                   "stopped rather than guess")
            how = f"found turned {found:.2f} deg about {_last_pin(est)}, re-framed from the photos"
        else:
            yield from _reframe(b, est, f"{why}; re-photo: {chk.reason}", steps)
            how = "plate re-framed with the laser"
        stats["reframes"] += 1
        view = yield from _photo(b, est, pi, p, steps, label="rephoto", at=est.predict(hid, p))
        chk = target_identity_check(view.reg, hid, view.dets, b.centre)
        if not chk.ok:
            raise ProgramError(f"board drift: {hid} not found after the re-frame ({how}): {chk.reason}; stopped rather than guess")
        view.notes.append(f"board drift: {how} before {hid}")
    view.notes.append(f"board drift: re-photographed before {hid} ({why})")
    return view


# ------------------------------------------------------------ a board turned about its one screw
PIVOT_SEARCH_MAX_DEG = 60.0     # the arc searched each way from the estimate (the board turns until a second screw holds it)
PIVOT_PROBE_RADIUS_MM = 150.0   # the probe hole: the farthest from the pin within this (angle resolution against arc steps)
PIVOT_BOUND_MM = 7.5            # what one arc photo registers: its translation bound (as a sub-area photo)


def _last_pin(est):
    return next(reversed(est.pins)) if est.pins else None


def _start_xy(est, hid, drawing):
    """A hole's start position (epoch 0 coordinates): measured, else the drawing through the
    plate frame's own error."""
    if hid in est.x0:
        return est.x0[hid]
    th, t = est.bias
    c, s = math.cos(th), math.sin(th)
    d = np.asarray(drawing, float)
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]]) + t


def pivot_poses(est, pin, theta0, probe_r_mm, max_deg=PIVOT_SEARCH_MAX_DEG, bound_mm=PIVOT_BOUND_MM, sense=-1):
    """The board's poses (theta, t) along the arc about tight screw ``pin``: the screw holds its
    place q (measured when it was tightened), so t = q - R(theta) x0_pin and theta is the one
    unknown. Steps of one photo's registrable arc at the probe radius (2 bound / r), outward
    from the estimate theta0 to +-max_deg: the tightening reaction's side first (``sense``: -1
    after a right-hand screw was tightened, the board turns clockwise about Z_F; +1 after a
    reversal), then the other."""
    q, x0 = np.asarray(est.pins[pin], float), np.asarray(est.x0[pin], float)
    step = min(2.0 * bound_mm / max(probe_r_mm, 1.0), math.radians(5.0))
    n = int(math.ceil(math.radians(max_deg) / step))
    ks = [0] + [sense * i for i in range(1, n + 1)] + [-sense * i for i in range(1, n + 1)]
    out = []
    for k in ks:
        th = theta0 + k * step
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        out.append((th, q - R @ x0))
    return out, step


def _pivot_probe(b, est, pin):
    """The probe hole: the farthest from the pin within ``PIVOT_PROBE_RADIUS_MM`` (angle
    resolution), not farther (one arc photo would cover only a sliver of a degree)."""
    q0 = est.x0[pin]
    cand = [(float(np.hypot(*(_start_xy(est, h.id, (h.x_mm, h.y_mm)) - q0))), h) for h in b.panel.holes if h.id not in est.pins]
    if not cand:
        return None, 0.0
    inside = [c for c in cand if c[0] <= PIVOT_PROBE_RADIUS_MM]
    r, h = max(inside, key=lambda c: c[0]) if inside else min(cand, key=lambda c: c[0])
    return h, r


def pivot_search(b, est, hid, stats, sense=-1):
    """Find the board turned about its one tight screw: photograph the probe hole where each
    pose of the arc puts it, register the photo's constellation as that pose predicts it, and
    accept the first pose whose photo identifies the probe hole. The estimate is refitted to
    the pin and the probe, the plate re-framed from them (``photo_reframe``). Returns the turn
    found (deg), or None."""
    from perception.holes import detect_holes
    from perception.registration import register_constellation, target_identity_check
    from planning.ik import IkError

    pin = _last_pin(est)
    probe, r = _pivot_probe(b, est, pin)
    if probe is None:
        return None
    est.now = {}          # what this epoch's failed photos registered is not trusted
    poses, step = pivot_poses(est, pin, est.theta, r, sense=sense)
    half = 0.5 * max(b.cfg.fov_mm) + PIVOT_BOUND_MM
    rot = math.degrees(step) / 2 + 0.5
    b.log(f"board drift: searching the arc about {pin} with {probe.id} ({r:.0f} mm away), steps {math.degrees(step):.2f} deg")
    for th, t in poses:
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        now = {h.id: R @ _start_xy(est, h.id, (h.x_mm, h.y_mm)) + t for h in b.panel.holes}
        c = now[probe.id]
        try:
            b.q = yield from b.camera_q(c, b.q)
        except IkError:
            continue                     # that pose of the board is out of reach: it is not there
        yield Move(b.q, label="pivot search")
        stats["pivot_photos"] = stats.get("pivot_photos", 0) + 1
        img = yield from b.photo(label="pivot search")
        dets = detect_holes(img, b.mm_per_px_nominal)
        holes = [h for h in b.panel.holes if h.id not in est.pins and np.max(np.abs(now[h.id] - c)) < half]
        A = b.A()[:, :2]
        P = np.array([now[h.id] for h in holes]).reshape(-1, 2)
        pred = np.asarray(b.centre)[None, :] - np.linalg.solve(A, (P - c[None, :]).T).T
        reg = register_constellation(dets, holes, pred, b.mm_per_px_nominal, img.shape[:2],
                                     max_offset_mm=PIVOT_BOUND_MM, max_rotation_deg=rot)
        yield from b.compute("detect", b.lat.detect(img.shape[0] * img.shape[1], len(dets)) + b.lat.register_s)
        if not target_identity_check(reg, probe.id, dets, b.centre).ok:
            continue
        est.theta, est.t = th, t
        for h in holes:
            k = reg.detection_for(h.id)
            if k is not None:
                est.observe(h.id, b.position_of(dets[k], c), (h.x_mm, h.y_mm))
        turn = math.degrees(est.theta)
        photo_reframe(b, est, f"{probe.id} found on the arc about {pin}: turned {turn:.2f} deg")
        return turn
    return None


def photo_reframe(b, est, why):
    """The plate frame moved by the estimated motion: X_WF' = X_WF T(theta, t). The camera and
    tool stops follow the board's axes again, and the drawing predicts the photos (no rotation
    left for the registration); the estimate starts afresh in the new frame (the coupons, on
    the fixture, keep their own prior)."""
    from pydrake.math import RigidTransform, RotationMatrix

    th = est.theta
    R = np.array([[math.cos(th), -math.sin(th), 0.0], [math.sin(th), math.cos(th), 0.0], [0.0, 0.0, 1.0]])
    X_old = b.k.X_WF
    X_new = X_old @ RigidTransform(RotationMatrix(R), np.r_[est.t * 1e-3, 0.0])
    b.k.X_WF = X_new
    est.reframed(X_old, X_new)
    b.log(f"board drift: re-framed from the photos ({why})")


def loose_board_holes(b: ProgramBase, plan, todo, steps: dict):
    """The holes of a loose board: order, photos, drift checks; emits one record per hole.
    ``steps`` are the program's own: ``work_hole(view, hid, carry)`` (its per-hole steps),
    ``framing(b, q)`` (three-point framing) and ``view`` (the sub-area view type), so that this
    step imports no other step."""
    work_hole = steps["work_hole"]
    order, report = screw_order(b, plan, todo)
    yield Emit({"type": "anchoring", "order": list(order), **report})
    photo_of = _photo_of(plan)
    est = BoardEstimate()
    model, sizes = _model(b)
    stats = {"rephotos": 0, "reframes": 0}
    suspect, why = False, ""
    for pi, members in visits(order, photo_of):
        if abs(math.degrees(est.theta)) > REFRAME_ROTATION_DEG:
            photo_reframe(b, est, f"estimated turn {math.degrees(est.theta):.2f} deg")
            stats["reframes"] += 1
        view = yield from _photo(b, est, pi, plan.photos[pi].center_mm, steps)
        carry = view.notes
        for hid in members:
            hole = b.panel.hole(hid)
            p = np.array([hole.x_mm, hole.y_mm])
            rephoto = bool(suspect)
            if suspect:
                view = yield from _fresh_view(b, est, pi, hid, stats, why, steps)
                carry = list(carry) + view.notes
            predicted = est.predict(hid, p)
            b.last_camera_q = None
            rec = yield from work_hole(view, hid, carry)
            carry = []
            found = None
            if b.last_camera_q is not None:
                X = b.k.X_WF.inverse().GetAsMatrix4() @ b.kin.tool_pose_W("camera_optical", b.last_camera_q)
                found = X[:2, 3] * 1e3
                est.observe(hid, found, p)
            x0 = est.x0.get(hid)
            rec["measured_drift"] = {
                "hole_mm": None if x0 is None else float(np.hypot(*(est(x0) - x0))),
                "found_vs_prediction_mm": None if found is None else float(np.hypot(*(found - predicted))),
                "rephoto": rephoto, "board_turn_deg": math.degrees(est.theta), "board_shift_mm": est.t.tolist()}
            suspect = False
            if rec.get("verdict") is not None:      # it was tightened (and maybe reversed)
                ratio = model.torque_Nm[hole.size] / _hold(model, b, sizes, hid, list(est.pins))
                if rec["result"] == "ok" and found is not None:
                    est.pins[hid] = found
                est.moved()
                suspect = ratio >= SUSPECT_RATIO or rec["result"] != "ok"
                why = (f"{hid} tightened at {ratio:.2f} of the holding couple" if rec["result"] == "ok"
                       else f"{hid} reversed")
                rec["measured_drift"]["torque_to_hold"] = float(ratio)
            yield Emit(rec)
    yield Emit({"type": "drift_checks", **stats})


def expected_rephotos(b, order, fates=None) -> list:
    """The holes of ``order`` (ids) that ``loose_board_holes`` re-photographs when every
    tightening goes as planned: the one after a screw whose torque the controller's board
    model puts at ``SUSPECT_RATIO`` or more of the holding couple (the screws before it tight),
    or after a screw that is reversed (``fates``: id -> "not_found" (no tightening) or
    "rejected"). The cycle-time model's ``LooseBoard.rephoto`` (``b`` needs ``cfg`` and ``panel``)."""
    model, sizes = _model(b)
    fates = fates or {}
    pins, out, suspect = [], [], False
    for hid in order:
        if suspect:
            out.append(hid)
        suspect = False
        fate = fates.get(hid)
        if fate == "not_found":
            continue
        ratio = model.torque_Nm[sizes[hid]] / _hold(model, b, sizes, hid, pins)
        if fate is None:
            pins.append(hid)
        suspect = ratio >= SUSPECT_RATIO or fate is not None
    return out


def _model(b):
    from ..board import anchor_model

    return anchor_model(b.panel, b.cfg.board), {h.id: h.size for h in b.panel.holes}


def _hold(model, b, sizes, hid, pins):
    from planning.anchoring import holding_couple_Nm

    ids = [h.id for h in b.panel.holes]
    xy = b.panel.xy() * 1e-3
    s = [sizes[i] for i in ids]
    return holding_couple_Nm(model, xy, s, ids.index(hid), [ids.index(p) for p in pins])[0]


__all__ = ["BoardEstimate", "expected_rephotos", "loose_board_holes", "pivot_poses", "pivot_search", "photo_reframe", "screw_order", "visits",
           "ProgramError"]
