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
                u, v = (P[j] - P[i])[:2] * 1e3, (P[k] - P[i])[:2] * 1e3
                if 0.5 * abs(u[0] * v[1] - u[1] * v[0]) < MIN_AREA_MM2:
                    continue
                a = fit_plane(P[[i, j, k]])
                dt = float(np.hypot(*(a[:2] - face[:2])))
                if plausible(a, face) is None and dt < key:
                    best, key = (a, (i, j, k)), dt
    return best
