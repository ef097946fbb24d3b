"""Where the laser's spot falls as J6 turns, and the laser read at rest along such a turn: the
attitude probe's plan (``servo.attitude: probe``), shared by the coupon's reference
(``cell.steps.attitude_reference``) and the per-hole probe (``cell.steps.attitude``).

Why a module of its own: both steps plan J6 offsets whose spots the drawing puts on a face,
with a margin for the spots' prediction error, and read them the same way; the steps import
only ``cell.steps.base``, never each other.
"""
from __future__ import annotations

import math

import numpy as np

from perception.face_plane import fit_plane

from .controller import LaserReading, Move
from .steps.base import ProgramBase, clear_mask, flip_j6

GRID_DEG = 15.0              # the probe's J6 angles on this grid
PLAN_MARGIN_MM = 3.5         # a predicted spot this far inside a face (and clear of every countersink) ...
J6_RESIDUAL_MM = 12.0        # ... plus |sin(theta / 2)| x this (the J6 half-turn residual at 8 mm of arm error)
STOP_PENALTY_MM2 = 1e4       # fewest J6 stops between 0 and 180 deg first, then the widest triangle
PROBE_SETTLE_S = 0.05        # the wait at each J6 stop before its reading (the cycle model books the same)


# ------------------------------------------------------------------ geometry (camera frame, metres)
def pixel_ray(b: ProgramBase, rc) -> np.ndarray:
    """The nominal pinhole ray (x/z, y/z, 1) of pixel (row, col): +X = columns, +Y = rows."""
    r0, c0 = b.cfg.centre_px
    f = b.cfg.focal_x_px
    return np.array([(rc[1] - c0) / f, (rc[0] - r0) / f, 1.0])


# ------------------------------------------------------------------ where the spots fall
def j6(q, deg) -> np.ndarray:
    q = np.array(q, float)
    q[5] += math.radians(deg)
    return q


def spot_F(b: ProgramBase, q) -> np.ndarray:
    """The laser spot at q as the drawing predicts it ({F} mm, the frame estimate, on z = 0)."""
    T = b.k.X_WF.inverse().GetAsMatrix4() @ b.kin.tool_pose_W("laser_beam", q)
    o, d = T[:3, 3], T[:3, 2]
    return (o - (o[2] / d[2]) * d)[:2] * 1e3


def spot_margin_mm(a) -> float:
    """How far inside a face a spot predicted at J6 offset a (deg) must lie (its prediction error)."""
    return PLAN_MARGIN_MM + J6_RESIDUAL_MM * abs(math.sin(math.radians(a) / 2))


def spot_C(b: ProgramBase, T_C, q, r) -> np.ndarray:
    """A laser reading r (m) at q as a point in the camera frame T_C, by the nominal kinematics."""
    T_L = b.kin.tool_pose_W("laser_beam", q)
    return np.linalg.solve(T_C, np.r_[T_L[:3, 3] + r * T_L[:3, 2], 1.0])[:3]


def on_plate(b: ProgramBase, p, margin) -> bool:
    W, H = b.panel.width_mm, b.panel.height_mm
    return margin <= p[0] <= W - margin and margin <= p[1] <= H - margin and bool(clear_mask(b, p, margin)[0])


def plan(b: ProgramBase, q, ok, angles, min_area) -> tuple | None:
    """Three J6 offsets (deg) among ``angles`` whose predicted spots are all ``ok`` with the margin:
    the fewest stops off 0 and +-180 deg, then the widest triangle; None if none is ``min_area``."""
    P = {a: spot_F(b, j6(q, a)) for a in angles}
    good = [a for a in angles if ok(b, P[a], spot_margin_mm(a))]
    best, key = None, -math.inf
    for i, a in enumerate(good):
        for j, c in enumerate(good[i + 1:], i + 1):
            for e in good[j + 1:]:
                u, v = P[c] - P[a], P[e] - P[a]
                area = 0.5 * abs(u[0] * v[1] - u[1] * v[0])
                stops = sum(1 for x in (a, c, e) if abs(x) not in (0.0, 180.0))
                if area >= min_area and area - STOP_PENALTY_MM2 * stops > key:
                    best, key = (float(a), float(c), float(e)), area - STOP_PENALTY_MM2 * stops
    return best


def read_plane(b: ProgramBase, q_ref, angles, label):
    """The laser read at rest at J6 offsets ``angles`` from q_ref (where the arm stands), in the
    order given; each spot put in the camera frame at q_ref by the nominal kinematics. Returns
    (plane, spots, last q) or (None, reason, last q) on a missing return."""
    T_C = b.kin.tool_pose_W("camera_optical", q_ref)
    P, q = [], np.asarray(q_ref, float)              # where the arm stands
    for a in angles:
        if np.abs(j6(q_ref, a) - q).max() > 1e-9:
            q = j6(q_ref, a)
            yield Move(q, settle_s=PROBE_SETTLE_S, label=label)
        r = yield LaserReading()
        if r <= 0:
            r = yield LaserReading()
            if r <= 0:
                return None, f"no laser return at J6 {a:+.0f} deg", q
        P.append(spot_C(b, T_C, q, r))
    return fit_plane(P), P, q


def within_j6(q, a) -> bool:
    from models.arm import UR5E_LIMITS

    return UR5E_LIMITS.lower[5] <= q[5] + math.radians(a) <= UR5E_LIMITS.upper[5]


def circle_deg(q) -> list:
    """The grid's J6 offsets (deg) in (-180, 180] that J6's range allows from q."""
    return [float(a) for a in np.arange(-180.0 + GRID_DEG, 180.0 + 1e-9, GRID_DEG) if within_j6(q, a)]


def half_turn_deg(q) -> list:
    """The grid's J6 offsets 0..180 deg the way ``flip_j6`` turns from q: the offset move's own half turn."""
    s = 1.0 if flip_j6(q)[5] > q[5] else -1.0
    return [float(s * a) + 0.0 for a in np.arange(0.0, 180.0 + 1e-9, GRID_DEG)]
