"""The face's plane from laser spots, and where a bit's axis meets it (camera frame, metres).

Why a module of its own: the attitude probe (``cell.steps.attitude``, ``servo.attitude: probe``)
needs the geometry of planes, rays and lines and a field of attitudes over the plate, none of which
depends on the cell; kept pure (numpy only) so it is tested by hand calculation. An attitude is
(g_x, g_y, h): the plane z = h + g_x x + g_y y in the camera frame.
"""
from __future__ import annotations

import math

import numpy as np

MIN_AREA_MM2 = 1500.0        # three spots spanning at least this much (0.035 mm of noise: < 0.1 deg of tilt)
FIELD_MIN = {2: 6, 1: 3}     # probed holes a field of that degree needs (quadratic, linear)
MAX_TILT_CHANGE_DEG = 4.0    # a probed face tilted this much against the coupon's is refused (a spot off the face:
                             # the population's largest true change is 2.7 deg, docs/attitude.md) ...
MAX_DEPTH_CHANGE_MM = 8.0    # ... or this much nearer or farther (the frame's 3-point levelling holds ~2 mm)


def fit_plane(P) -> np.ndarray:
    """The plane z = h + g_x x + g_y y through points P (N x 3, camera frame): (g_x, g_y, h)."""
    P = np.asarray(P, float)
    h, gx, gy = np.linalg.lstsq(np.c_[np.ones(len(P)), P[:, 0], P[:, 1]], P[:, 2], rcond=None)[0]
    return np.array([gx, gy, h])


def on_plane(ray, a) -> np.ndarray:
    """Where ``ray`` meets the plane a = (g_x, g_y, h)."""
    return ray * (a[2] / (1.0 - a[:2] @ ray[:2]))


def line_hit(d, X0, a) -> np.ndarray:
    """Where the line through X0 along d meets the plane a."""
    s = (a[2] + a[:2] @ X0[:2] - X0[2]) / (d[2] - a[:2] @ d[:2])
    return X0 + s * d


def landing_correction(ref: dict, a_h) -> np.ndarray:
    """Camera frame (m): from where the bit lands over a face a_h (the axis line through its point
    on the coupon's face) to where the servo pixel's ray meets that face (the hole)."""
    ray_c, d = np.asarray(ref["ray"]), np.asarray(ref["line"])
    X0 = on_plane(ray_c, np.asarray(ref["face"]))
    return on_plane(ray_c, a_h) - line_hit(d, X0, a_h)


def tilt_deg(a) -> float:
    return math.degrees(math.atan(math.hypot(a[0], a[1])))


def _basis(P, deg):
    x, y = P[:, 0] / 100.0, P[:, 1] / 100.0
    cols = [np.ones_like(x), x, y] + ([x * x, x * y, y * y] if deg >= 2 else [])
    return np.stack(cols, -1)


def field_at(samples, p):
    """The attitude at drawing point p from the holes probed so far (a quadratic field in x, y,
    else linear, if the probed holes determine it); (None, None) if they do not."""
    if not samples:
        return None, None
    P = np.array([s[0] for s in samples], float)
    A = np.array([s[1] for s in samples], float)
    for deg in (2, 1):
        B = _basis(P, deg)
        if len(P) >= FIELD_MIN[deg] and np.linalg.matrix_rank(B) == B.shape[1]:
            coef = np.linalg.lstsq(B, A, rcond=None)[0]
            return _basis(np.asarray(p, float)[None], deg)[0] @ coef, deg
    return None, None


def plausible(a_h, face) -> str | None:
    """Why a probed plane cannot be the face (None if it can)."""
    dt = tilt_deg(np.asarray(a_h) - face)
    if dt > MAX_TILT_CHANGE_DEG or abs(a_h[2] - face[2]) * 1e3 > MAX_DEPTH_CHANGE_MM:
        return f"probed face {dt:.1f} deg / {(a_h[2] - face[2]) * 1e3:+.1f} mm off the coupon's: a spot off the face"
    return None


def best_triple(P, face):
    """Among the spots P (camera frame, m), the three spanning >= MIN_AREA_MM2 whose plane is
    plausible and nearest the coupon's tilt: a spot off the face (the plate's edge, a bore) tilts
    every plane it is in by degrees. (plane, indices) or (None, None)."""
    best, key = (None, None), math.inf
    for i in range(len(P)):
        for j in range(i + 1, len(P)):
            for k in range(j + 1, len(P)):
                if _area_mm2(P[[i, j, k]]) < MIN_AREA_MM2:
                    continue
                a = fit_plane(P[[i, j, k]])
                dt = float(np.hypot(*(a[:2] - face[:2])))
                if plausible(a, face) is None and dt < key:
                    best, key = (a, (i, j, k)), dt
    return best


CONSENSUS_TOL_M = 0.15e-3    # a reading this near the others' plane is on it (4 sigma of the laser's 0.035 mm)
CONSENSUS_MIN = 5            # a consensus plane needs this many readings: two more than a plane's three unknowns ...
CONSENSUS_AREA_MM2 = 800.0   # ... spanning this much: a 105 deg arc of the spots' 55 mm circle, whose 5 readings give
                             # the depth at the circle's centre to 0.15 mm (p95 of the laser's noise; 0.05 mm over
                             # 180 deg), ~0.01 mm at the bit


def consensus_plane(P, face, tol_m: float = CONSENSUS_TOL_M, min_inliers: int = CONSENSUS_MIN,
                    min_area_mm2: float = CONSENSUS_AREA_MM2):
    """The one plane most readings P (camera frame, m) lie on, for readings not planned clear of
    every countersink and edge (some fell into a countersink, a bore or off the plate): every three
    spanning >= ``min_area_mm2`` with a plausible plane proposes it; the plane with the most readings
    within ``tol_m`` is refitted on them. Refused (None, reason) below ``min_inliers``, when its
    readings span less than ``min_area_mm2``, or when a plane through other readings holds nearly as
    many (two faces: which is the plate's is unknown). Returns (plane, inlier indices) or (None, reason)."""
    P = np.asarray(P, float)
    n = len(P)
    best = []                                # (inlier count, -residual, plane, mask)
    for i in range(n):
        for j in range(i + 1, n):
            for k in range(j + 1, n):
                if _area_mm2(P[[i, j, k]]) < min_area_mm2:
                    continue
                a = fit_plane(P[[i, j, k]])
                if plausible(a, face) is not None:
                    continue
                m = _off(P, a) <= tol_m
                if m.sum() >= 3:
                    a = fit_plane(P[m])
                    m = _off(P, a) <= tol_m
                    best.append((int(m.sum()), -float(_off(P[m], a).max()) if m.any() else 0.0, a, m))
    if not best:
        return None, f"no plausible plane through {n} readings"
    best.sort(key=lambda t: (t[0], t[1]), reverse=True)
    cnt, _, a, m = best[0]
    for _ in range(3):                   # the plane of its own readings, whichever three proposed it
        a = fit_plane(P[m])
        m_new = _off(P, a) <= tol_m
        if np.array_equal(m_new, m) or m_new.sum() < 3:
            break
        m = m_new
    a, cnt = fit_plane(P[m]), int(m.sum())
    if cnt < min_inliers:
        return None, f"at most {cnt} of {n} readings on one plane (at least {min_inliers})"
    if _span_mm2(P[m]) < min_area_mm2:
        return None, f"the {cnt} readings on one plane span less than {min_area_mm2:.0f} mm2"
    for c2, _, a2, m2 in best[1:]:     # another face nearly as well held: which is the plate's is unknown
        if c2 < cnt - 1:
            break
        if (m & m2).sum() <= 2:          # (two planes share at most the readings on their line)
            return None, f"two planes hold {cnt} and {c2} of {n} readings: which is the face is unknown"
    return a, np.flatnonzero(m).tolist()


def _off(P, a) -> np.ndarray:
    return np.abs(P[:, 2] - (a[2] + P[:, :2] @ a[:2]))


def _area_mm2(T) -> float:
    u, v = (T[1] - T[0])[:2] * 1e3, (T[2] - T[0])[:2] * 1e3
    return 0.5 * abs(u[0] * v[1] - u[1] * v[0])


def _span_mm2(P) -> float:
    """The largest triangle among points P (their spread for the plane's tilt)."""
    n = len(P)
    return max((_area_mm2(P[[i, j, k]]) for i in range(n) for j in range(i + 1, n) for k in range(j + 1, n)),
               default=0.0)
