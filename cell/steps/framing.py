"""Three-point framing with the laser (the paper's section 2.2.1).

Three readings far apart level the plate frame and fix its height (repeated until the heights
agree within the laser noise); bisection on the laser's return across the a-b edge (twice)
and the x = 0 edge finds the edges. a is their corner, b a point on the a-b edge, c a point of
the face far from both: ``three_point_frame(a, b, c)`` (Eqs. 1-4), with a and b taken in the
levelled plane (an edge's height is read beside a step, where the beam can graze). Every point
comes from the *nominal* model's flange pose, as on a real controller.
"""
from __future__ import annotations

import math

import numpy as np

from models.end_effector import LASER_NOMINAL_RANGE
from perception.calibration import three_point_frame

from ..controller import LaserReading, Move
from .base import LASER_CLEARANCE_MM, ProgramBase, ProgramError, clear_mask  # noqa: F401 (re-exported)

EDGE_BRACKET_MM = 7.0        # edge probes start +- this around the drawing's edge ...
EDGE_SEARCH_MM = 21.0        # ... the probe line is chosen clear of holes this far outside the edge ...
EDGE_WALK_MAX_MM = 45.0      # ... and the bracket walks in and out in bracket steps up to this: the placement's
                             # yaw is about corner a, so at x = 400 mm 2 deg alone moves the y = 0 edge 14 mm
EDGE_RESOLUTION_MM = 0.01
PLANE_INSET_MM = 12.0
PLANE_STEP_IN_MM = 10.0      # a levelling point found off the face moves this far inwards per try ...
PLANE_STEPS_IN = 3           # ... at most this often (30 mm: 2 deg of yaw at 450 mm + placement + arm)
FACE_STEP_FRACTION = 0.5     # off the face the beam drops by the plate's thickness (onto the fixture):
                             # a return less than half of that below the local face height is "on the face"
FACE_TRACK_M = 0.5e-3        # ... and one this close to it also updates that height: the arm's drift along a
                             # line, <= 0.02 mm/mm over a 14 mm bracket step (0.28 mm), plus noise; a graze at
                             # the edge can drop less (seed 1 of `default`: 0.94 mm, tracked by the old 1 mm band).
                             # Edge heights no longer set the plane (three_point_framing), only this judgement
EDGE_FACE_INSET_MM = 1.0     # face readings this far inside a found edge check the levelled plane (no graze)


def probe_point(b: ProgramBase, target, search, along):
    """The point nearest ``target``, moved along axis ``along`` (0: x, 1: y) within +-30 % of
    the plate, whose neighbourhood (``search`` offsets) is hole-free."""
    extent = (b.panel.width_mm, b.panel.height_mm)[along]
    search = np.asarray(search, float).reshape(-1, 2)
    for d in sorted(np.arange(-0.3 * extent, 0.3 * extent, 2.0), key=abs):
        p = np.asarray(target, float).copy()
        p[along] += d
        if 0 < p[along] < extent and clear_mask(b, p + search).all():
            return p
    raise ProgramError(f"no hole-free laser probe point near {target}")


def clear_point_near(b: ProgramBase, target, inset_mm=4.0):
    """The point of the face nearest ``target`` that is clear of every countersink."""
    W, H = b.panel.width_mm, b.panel.height_mm
    gx, gy = np.meshgrid(np.arange(inset_mm, W - inset_mm + 0.01, 0.5), np.arange(inset_mm, H - inset_mm + 0.01, 0.5))
    P = np.column_stack([gx.ravel(), gy.ravel()])
    P = P[clear_mask(b, P)]
    if not len(P):
        raise ProgramError("no hole-free point on the plate face for the laser")
    return P[int(np.argmin(np.hypot(P[:, 0] - target[0], P[:, 1] - target[1])))]


def laser_at(b: ProgramBase, X_WF, p_F_mm, q_seed):
    """Move the laser over p (mm in the frame estimate X_WF), read it; returns (hit point in
    world or None, joint angles)."""
    q = yield from b.ik("camera_optical", *b.kin.camera_target_for("laser_beam", p_F_mm, LASER_NOMINAL_RANGE), q_seed, X_WF)
    yield Move(q, settle_s=0.05, label="laser")
    r = yield LaserReading()
    if r <= 0:   # no return: read again, a real sensor drops single readings
        r = yield LaserReading()
        if r <= 0:
            return None, q
        b.laser_dropouts += 1
    T = b.kin.tool_pose_W("laser_beam", q)
    return T[:3, 3] + r * T[:3, 2], q


def face_height(X_WF, hit) -> float | None:
    """The height of a laser return along the frame estimate's normal (m), None for no return."""
    return None if hit is None else float((X_WF.inverse() @ hit)[2])


def on_face(z, z_face, thickness_m) -> bool:
    """A return from the working face, judged as a *step in range*: off the face the beam drops by
    the plate's thickness onto the fixture, so a return within half of that of the face height
    ``z_face`` is on it. The old absolute band (1.5 mm about the levelled frame) was narrower than
    what a levelling point on the fixture did to the frame (docs/sweep.md)."""
    return z is not None and z_face is not None and abs(z - z_face) < FACE_STEP_FRACTION * thickness_m


def plane_points_on_face(b: ProgramBase, X, pts, hits, q):
    """The levelling's points must be on the face: with the plate yawed about corner a, a point
    12 mm inside the drawing's edge can lie on the fixture, a plate thickness lower, and the
    plane through it is then tilted by degrees (docs/sweep.md). Nothing near the plate is above
    its face, so a reading more than half the thickness below the highest of the three is off
    it: that point is moved inwards (diagonally at a corner) in PLANE_STEP_IN_MM steps until it reads
    the face; if it never does, the framing is refused."""
    thick = b.panel.thickness_mm * 1e-3
    W, H = b.panel.width_mm, b.panel.height_mm
    start = [np.asarray(p, float) for p in pts]
    pts, hits = list(pts), list(hits)
    z = [face_height(X, h) for h in hits]
    steps = [0] * len(pts)

    def low():       # the first point off the face, or None (a point moved up may raise the top)
        return next((i for i, zi in enumerate(z) if max(z) - zi >= FACE_STEP_FRACTION * thick), None)

    while (i := low()) is not None:
        steps[i] += 1
        if steps[i] > PLANE_STEPS_IN:
            raise ProgramError(f"three-point framing: the reading near {np.round(start[i], 1).tolist()} mm stays "
                               f"{1e3 * (max(z) - z[i]):.1f} mm below the face {PLANE_STEPS_IN * PLANE_STEP_IN_MM:g} mm inwards")
        d = np.sign(np.array([W / 2, H / 2]) - start[i])      # inwards across both nearby edges
        pts[i] = clear_point_near(b, start[i] + steps[i] * PLANE_STEP_IN_MM * d / np.linalg.norm(d))
        hits[i], q = yield from laser_at(b, X, pts[i], q)
        if hits[i] is None:
            raise ProgramError(f"three-point framing: no laser return at {pts[i]} mm")
        z[i] = face_height(X, hits[i])
    return pts, hits, q


def level(b: ProgramBase, q):
    """Three readings -> plane; tilt the frame estimate onto it; repeat until consistent. The
    plane is the least-squares one through every reading of the levelling points (each round
    reads them again: n rounds average the laser noise down by sqrt(n)). Returns (levelled
    frame, whose origin lies in the plane, the last three face points, the plane normal,
    height spreads, q)."""
    from pydrake.math import RigidTransform, RotationMatrix

    W, H = b.panel.width_mm, b.panel.height_mm
    sigma = b.cfg.laser_noise_sigma_mm * 1e-3
    X = b.X_WF_prior
    ins = PLANE_INSET_MM
    plane_pts = [clear_point_near(b, p) for p in ((ins + 8, ins), (W - ins - 8, ins), (W / 2, H - ins))]
    spreads, face = [], []
    for it in range(4):
        P = []
        for p in plane_pts:
            hit, q = yield from laser_at(b, X, p, q)
            if hit is None:
                raise ProgramError(f"three-point framing: no laser return at {p} mm")
            P.append(hit)
        # every round: the levelled frame moves the stops, and a point near an edge of a yawed
        # plate can fall off the face again (population cell 1017: 8 mm spreads, a 2.9 deg plane)
        plane_pts, P, q = yield from plane_points_on_face(b, X, plane_pts, P, q)
        P = np.array(P)
        face.extend(P)              # every reading of a levelling point is a face point (world)
        n, centre = plane_fit(np.array(face))
        # heights of the three points along the prior's normal: "consistent readings"
        z = [float((X.inverse() @ p)[2]) for p in P]
        spreads.append(max(z) - min(z))
        R_old = X.rotation().matrix()
        axis = np.cross(R_old[:, 2], n)
        ang = math.asin(min(1.0, np.linalg.norm(axis)))
        R = R_old if ang < 1e-9 else _axis_angle(axis / np.linalg.norm(axis), ang) @ R_old
        origin = X.translation() + n * float(np.dot(centre - X.translation(), n))
        X = RigidTransform(RotationMatrix(R), origin)
        yield from b.compute("fit", b.lat.fit_s)
        if spreads[-1] <= 4 * sigma and it > 0:
            break
    return X, P, n, spreads, q


def plane_fit(P):
    """Least-squares plane through points P (N x 3, N >= 3): (unit normal with +z, centroid)."""
    centre = P.mean(axis=0)
    n = np.linalg.svd(P - centre)[2][-1]
    return n / (np.linalg.norm(n) * np.sign(n[2])), centre


def find_edge(b: ProgramBase, X_WF, p0, axis, q, inner_mm=EDGE_BRACKET_MM, face_readings=None):
    """Bisection across an edge (``axis`` 1: the y = 0 edge, 0: the x = 0 edge) by the laser's
    *step in range*: off the plate the beam drops by the plate's thickness onto the fixture (or
    returns nothing). A reading is on the face within half that step of the face height: the
    levelled face to begin with, then the face as read on the same probe line (``on_face``), so
    the slow drift of the computed height along the line (the arm's error) is followed. Returns
    the edge point (world) and q; ``face_readings`` (a list) gets the face returns read at least
    EDGE_FACE_INSET_MM inside the edge (world points), which no graze reaches."""
    q_box = [q]
    thick = b.panel.thickness_mm * 1e-3
    z_face = [0.0]             # the levelled face to begin with, then the face as read on this line
    seen = [False]

    def read(s):
        p = p0.copy()
        p[axis] = s
        hit, q_box[0] = yield from laser_at(b, X_WF, p, q_box[0])
        return hit, face_height(X_WF, hit)

    faces = []

    def probe(s):
        hit, z = yield from read(s)
        if not on_face(z, z_face[0], thick):
            return None
        if not seen[0] or abs(z - z_face[0]) < FACE_TRACK_M:
            z_face[0] = z      # the face as read here; then followed (it drifts slowly along the line)
            seen[0] = True
        faces.append((float(s), hit))
        return hit

    # inwards from the drawing's edge until the face answers (first the points clear of holes by
    # the laser's margin; on a dense panel none may be, so then those merely outside every
    # drawn countersink: only the face's answer is used there, and a hole taken for the edge is
    # refused below), then outwards in bracket steps until it does not
    steps = [float(s) for s in np.arange(inner_mm + EDGE_BRACKET_MM, EDGE_WALK_MAX_MM + 0.01, EDGE_BRACKET_MM)]
    pts = np.array([p0] * len(steps), float).reshape(-1, 2)
    pts[:, axis] = steps
    clear, outside_cs = clear_mask(b, pts), clear_mask(b, pts, 0.0)
    deeper = ([s for s, c in zip(steps, clear) if c]
              + [s for s, c, o in zip(steps, clear, outside_cs) if o and not c])
    inside = inner_mm
    hit_in = yield from probe(inside)
    while hit_in is None and deeper:
        inside = deeper.pop(0)
        hit_in = yield from probe(inside)
    outside = -EDGE_BRACKET_MM
    hit_out = (yield from probe(outside)) if hit_in is not None else None
    while hit_out is not None and outside > -EDGE_WALK_MAX_MM:
        inside, hit_in = outside, hit_out
        outside -= EDGE_BRACKET_MM
        hit_out = yield from probe(outside)
    if hit_in is None or hit_out is not None:
        raise ProgramError(f"edge probe: no plate edge within +-{EDGE_SEARCH_MM} mm (outwards {EDGE_WALK_MAX_MM}) of {p0} mm "
                           "(check the plate placement)")
    while inside - outside > EDGE_RESOLUTION_MM:
        mid = 0.5 * (inside + outside)
        hit = yield from probe(mid)
        if hit is not None:
            inside, hit_in = mid, hit
        else:
            outside = mid
    # a hole's countersink also drops the beam (the placement can slide holes onto the probe line):
    # beyond a true edge the face stays silent for more than the widest countersink; if it answers
    # again, the step was a hole and the framing is refused, never guessed
    beyond = max((h.countersink_mm for h in b.panel.holes), default=0.0) + 1.0
    hit, z = yield from read(outside - beyond)
    if on_face(z, z_face[0], thick):
        raise ProgramError(f"edge probe: the face answers {beyond:.1f} mm beyond the step found near {p0} mm "
                           "(a hole, not the plate edge)")
    # the edge lies between the last return and the first no-return: step half the gap out. The
    # last return may graze the edge (a height between the face and the fixture, still within the
    # half-step band): the edge point takes the face's height read on this line, or it would tilt
    # the frame by as much as that graze over the distance between the frame's points
    step = np.zeros(3)
    step[axis] = -0.5 * (inside - outside) * 1e-3
    step[2] = z_face[0] - face_height(X_WF, hit_in)
    if face_readings is not None:
        face_readings.extend(h for s, h in faces if s >= inside + EDGE_FACE_INSET_MM)
    return hit_in + X_WF.rotation().matrix() @ step, q_box[0]


def three_point_framing(b: ProgramBase, q):
    """Sets ``b.k.X_WF`` and ``b.k.framing``; returns the last joint angles.

    The edges give the frame's origin and X axis only; its plane is the levelled one (three
    face points far from any step, repeated until they agree). An edge point's height is read
    next to a step, where the beam can graze: on seed 1 of `default` one graze 0.94 mm below
    the face, taken for the face, tilted the frame 0.22 deg, so the camera stood 1.2 mm low at
    x = 450 mm, the sub-area photos' scale was 1 % off and four of them were refused
    (docs/registration.md). The face read along the edge lines, away from the steps, checks
    the plane (``plane_check_mm``)."""
    W, H = b.panel.width_mm, b.panel.height_mm
    X, P, n, spreads, q = yield from level(b, q)
    # edge probes: the probe line must be clear of holes from EDGE_SEARCH_MM outside the edge
    # to a few mm inside it (less on panels whose holes come close to the edge)
    e_pts, faces = [], []
    for target, axis in (((0.2 * W, 0.0), 1), ((0.8 * W, 0.0), 1), ((0.0, 0.5 * H), 0)):
        p0 = None
        for inner in (EDGE_BRACKET_MM, 5.0, 3.5):
            span = np.arange(-EDGE_SEARCH_MM, inner + 0.01, 0.5)
            search = [np.array([0.0, s]) if axis == 1 else np.array([s, 0.0]) for s in span]
            try:
                p0 = probe_point(b, target, search, along=1 - axis)
                break
            except ProgramError:
                continue
        if p0 is None:
            raise ProgramError(f"no hole-free laser probe line across the edge near {target} mm")
        edge, q = yield from find_edge(b, X, p0, axis, q, inner, face_readings=faces)
        e_pts.append(edge)
    centre = X.translation()                                    # in the levelled plane
    onto = lambda p: p - n * float(np.dot(p - centre, n))      # onto the levelled plane
    e1, e2, e3 = (onto(e) for e in e_pts)
    d = e2 - e1
    d /= np.linalg.norm(d)
    a = e1 + np.dot(e3 - e1, d) * d
    c = onto(P[2])
    X_est = three_point_frame(a, e2, c)
    yield from b.compute("fit", b.lat.fit_s)
    check = [float(np.dot(f - centre, n)) * 1e3 for f in faces]
    b.k.X_WF = X_est
    b.k.framing = {"laser_dropouts_recovered": b.laser_dropouts, "a_W": a.tolist(), "b_W": e2.tolist(), "c_W": c.tolist(),
                   "level_iterations": len(spreads), "height_spread_mm": [float(s * 1e3) for s in spreads],
                   "plane_check_mm": float(max(map(abs, check))) if check else None, "plane_check_n": len(check),
                   "X_WF": X_est.GetAsMatrix4().tolist()}
    return q


def _axis_angle(axis, angle):
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
