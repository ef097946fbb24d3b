"""The fit behind ``perception.registration``: the 2-D correction of a predicted constellation
(rigid, similarity, or a bounded affine), the one-to-one assignment inside the gate and the
score of a refined hypothesis.

Why a module of its own: ``registration`` decides identity (hypotheses, branch and bound,
refusals); this is the geometry it refines each hypothesis with.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linear_sum_assignment

def _rot(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def _apply(p, theta, t, centre, scale=1.0):
    """p' = R(theta) K (p - centre) + centre + t, K = scale x I or a 2 x 2 deformation."""
    if np.ndim(scale) == 0:
        return scale * (p - centre) @ _rot(theta).T + centre + t
    return (p - centre) @ (_rot(theta) @ np.asarray(scale)).T + centre + t


def _affine_2d(a, b, w, theta, smax):
    """K, t minimising sum w |R(theta) K a + t - b|^2, each entry of K - I clipped to +-smax (the
    prediction's affine may be off in scale and shear, not only isotropically)."""
    wn = w / w.sum()
    am, bm = wn @ a, wn @ b
    a0, b0 = a - am, b - bm
    ra = b0 @ _rot(theta)                 # R^T b0, row-wise
    sw = np.sqrt(wn)[:, None]
    K = np.linalg.lstsq(sw * a0, sw * ra, rcond=None)[0].T
    K = np.eye(2) + np.clip(K - np.eye(2), -smax, smax)
    return K, bm - _rot(theta) @ K @ am


def _kabsch_2d(a, b, w):
    """theta, t minimising sum w |R a + t - b|^2 (points already relative to the centre)."""
    w = w / w.sum()
    am, bm = w @ a, w @ b
    a0, b0 = a - am, b - bm
    cross = np.sum(w * (a0[:, 0] * b0[:, 1] - a0[:, 1] * b0[:, 0]))
    dot = np.sum(w * np.sum(a0 * b0, axis=1))
    theta = math.atan2(cross, dot) if len(a) >= 2 else 0.0
    return theta, bm - _rot(theta) @ am


def _scale_of(k) -> float:
    """The isotropic scale of K (a number, or sqrt det of a 2 x 2 deformation)."""
    return float(k) if np.ndim(k) == 0 else float(np.sqrt(abs(np.linalg.det(np.asarray(k)))))


def _similarity_2d(a, b, w, smax):
    """theta, t, s minimising sum w |s R a + t - b|^2 with |s - 1| <= smax (Umeyama in 2-D; the
    rotation is Kabsch's, the scale its least-squares value for that rotation, clipped)."""
    theta, _ = _kabsch_2d(a, b, w)
    w = w / w.sum()
    am, bm = w @ a, w @ b
    a0, b0 = a - am, b - bm
    ra = a0 @ _rot(theta).T
    den = float(np.sum(w * np.sum(a0 * a0, axis=1)))
    sc = float(np.sum(w * np.sum(ra * b0, axis=1)) / den) if den > 0 else 1.0
    sc = float(np.clip(sc, 1.0 - smax, 1.0 + smax))
    return theta, bm - sc * _rot(theta) @ am, sc


def _inside(P, rad, H, W):
    """Whole circle inside the frame (pixel centres 0..H-1, edges at -0.5 and H-0.5)."""
    return ((P[..., 0] - rad >= -0.5) & (P[..., 0] + rad <= H - 0.5)
            & (P[..., 1] - rad >= -0.5) & (P[..., 1] + rad <= W - 0.5))


def _assign(theta, t, ctx, gates, scale=1.0):
    D, Mk, msk, mrk, compat, complete, w, g, centre = ctx[:9]
    P = _apply(Mk, theta, t, centre, scale)
    dist = np.hypot(D[:, None, 0] - P[None, :, 0], D[:, None, 1] - P[None, :, 1])
    gi = gates[:, None]
    ok = compat & (dist <= gi)
    n, m = dist.shape
    big = 1e6
    cost = np.full((n, m + n), big)
    cost[:, :m] = np.where(ok, (dist / gi) ** 2, big)
    cost[np.arange(n), m + np.arange(n)] = 1.0
    r, c = linear_sum_assignment(cost)
    assign = np.full(n, -1)
    sel = c < m
    sel &= cost[r, c] < 1.0
    assign[r[sel]] = c[sel]
    return assign, P, dist


def _refine(theta, t, ctx, bound, tmax, iters=4, scale=1.0, smax=0.0):
    D, Mk, msk, mrk, compat, complete, w, g, centre, H, W, gate, sp, mp, cp, cgate = ctx
    t = np.asarray(t, float)
    sc = float(scale)
    for k in range(iters):
        # the first pass uses the coarse gate: the grid hypothesis is off by up to that much
        assign, P, dist = _assign(theta, t, ctx, cgate if k == 0 else g, sc)
        sel = np.flatnonzero(assign >= 0)
        if len(sel) == 0:
            return None
        if complete[sel].any():     # border-cut centres vote for a mapping but do not steer the fit
            sel = sel[complete[sel]]
        ww = w[sel]
        a = Mk[assign[sel]] - centre
        b = D[sel] - centre
        s_new = sc
        if smax > 0 and len(sel) >= 4:        # four holes over-determine an affine (six unknowns)
            theta_new, _, s0 = _similarity_2d(a, b, ww, smax)
            theta_new = float(np.clip(theta_new, -tmax, tmax))
            s_new, t_new = _affine_2d(a, b, ww, theta_new, smax)
        elif smax > 0 and len(sel) >= 3:
            theta_new, t_new, s_new = _similarity_2d(a, b, ww, smax)
        elif len(sel) >= 2:
            theta_new, t_new = _kabsch_2d(a, b, ww)
            if np.ndim(sc) or sc != 1.0:   # two holes do not determine a scale: keep the hypothesis's
                t_new = (ww @ (b - _apply(a, theta_new, 0.0, 0.0, sc))) / ww.sum()
        else:
            theta_new, t_new = theta, (b - _apply(a, theta, 0.0, 0.0, sc))[0]
        if abs(theta_new) > 1.2 * tmax + 1e-12:
            # rotation is poorly determined (e.g. collinear or close holes): keep the prior's bound
            theta_new = float(np.clip(theta_new, -tmax, tmax))
            t_new = ww @ (b - _apply(a, theta_new, 0.0, 0.0, s_new)) / ww.sum()
        theta, t, sc = theta_new, t_new, s_new
    if np.hypot(*t) > bound:       # the bound is hard: the caller's promise
        return None
    assign, P, dist = _assign(theta, t, ctx, g, sc)
    n = len(D)
    matched = assign >= 0
    resid = np.full(n, np.nan)
    resid[matched] = dist[np.flatnonzero(matched), assign[matched]]
    rho = np.zeros(n)
    rho[matched] = 1.0 - (resid[matched] / g[matched]) ** 2
    score = 0.0
    # complete detections: reward by fit, penalise when on no hole or on a hole of another size
    c_m = complete & matched
    score += np.sum(w[c_m] * ((1.0 + sp) * rho[c_m] - sp))
    c_u = complete & ~matched
    other_size = ((dist <= g[:, None]) & ~compat).any(axis=1)
    conflicts = int(np.sum(c_u & other_size))
    score -= cp * conflicts
    score -= sp * np.sum(w[c_u & ~other_size])
    # border-cut detections: support only
    i_m = ~complete & matched
    score += np.sum(w[i_m] * rho[i_m])
    # drawing holes wholly in the frame with no detection at all
    hit = np.zeros(len(Mk), bool)
    hit[assign[matched]] = True
    near_any = (dist <= g[:, None]).any(axis=0)
    inside = _inside(P, mrk + gate, H, W)
    missing = np.flatnonzero(inside & ~hit & ~near_any)
    score -= mp * len(missing)
    return dict(theta=float(theta), t=t, assign=assign, resid=resid, score=float(score),
                conflicts=conflicts, missing=missing, scale=sc)


def _distinct(a, b, complete):
    """Two mappings are distinct when they map some detection to different holes, or share none."""
    both = (a >= 0) & (b >= 0)
    if np.any(both & (a != b)):
        return True
    return not np.any(both & (a == b) & complete)
