"""Sub-pixel circle measurement: radial grey-level profiles, per-ray edge positions and a
robust geometric circle fit. Shared by hole detection and marker finding.

Why this way: the centre of a circle fitted to many edge points is insensitive to what
disturbs single edges (noise, texture, lighting ramps change both sides of an edge alike), and
the edge position is taken as the centroid of the grey-level derivative across it, which for an
area-sampled edge under any symmetric blur is the geometric edge (a blurred circle shrinks its
radius by ~sigma^2 / 2r, equally on every ray, so the centre is unaffected).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Pixel (0, 0)'s centre is (row 0.0, col 0.0) throughout.


def bilinear(img: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Exact bilinear samples of a 2-D image (float32); NaN outside [0, H-1] x [0, W-1]."""
    H, W = img.shape
    r = np.asarray(rows, np.float64)
    c = np.asarray(cols, np.float64)
    inside = (r >= 0) & (c >= 0) & (r <= H - 1) & (c <= W - 1)
    rc = np.clip(r, 0, H - 1.000001)
    cc = np.clip(c, 0, W - 1.000001)
    r0 = rc.astype(np.intp)
    c0 = cc.astype(np.intp)
    fr = (rc - r0).astype(np.float32)
    fc = (cc - c0).astype(np.float32)
    flat = img.reshape(-1)
    i00 = r0 * W + c0
    v00 = flat[i00].astype(np.float32)
    v01 = flat[i00 + 1].astype(np.float32)
    v10 = flat[i00 + W].astype(np.float32)
    v11 = flat[i00 + W + 1].astype(np.float32)
    top = v00 + (v01 - v00) * fc
    bot = v10 + (v11 - v10) * fc
    out = top + (bot - top) * fr
    out[~inside] = np.nan
    return out


def ray_directions(n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    t = (np.arange(n_rays) + 0.5) * (2 * np.pi / n_rays)
    return np.sin(t), np.cos(t)          # (d_row, d_col)


def radial_profiles(img, centre, radii, n_rays):
    """(n_rays, len(radii)) grey levels along rays from ``centre`` (row, col)."""
    dr, dc = ray_directions(n_rays)
    radii = np.asarray(radii, np.float64)
    rows = centre[0] + dr[:, None] * radii[None, :]
    cols = centre[1] + dc[:, None] * radii[None, :]
    return bilinear(img, rows, cols)


def edge_radii(profiles: np.ndarray, radii: np.ndarray, polarity: float, floor_frac: float = 0.2,
               half_width: float = 3.0):
    """Per-ray sub-pixel edge radius (NaN where none) and edge strength.

    The edge is the centroid of the polarity-signed derivative in +-``half_width`` around its
    peak, after subtracting ``floor_frac`` of the peak (which keeps it symmetric, so no bias)."""
    h = radii[1] - radii[0]
    g = polarity * np.diff(profiles, axis=1) / h                 # at mid-points
    rm = 0.5 * (radii[1:] + radii[:-1])
    g0 = np.where(np.isnan(g), -np.inf, g)
    k = np.argmax(g0, axis=1)
    peak = g0[np.arange(len(g)), k]
    peak = np.where(np.isfinite(peak), peak, 0.0)
    w = int(round(half_width / h))
    idx = k[:, None] + np.arange(-w, w + 1)[None, :]
    valid_idx = (idx >= 0) & (idx < g.shape[1])
    idx = np.clip(idx, 0, g.shape[1] - 1)
    gw = np.take_along_axis(g, idx, axis=1)
    gw = np.where(valid_idx, gw, 0.0) - floor_frac * peak[:, None]
    gw = np.clip(np.nan_to_num(gw, nan=0.0), 0.0, None)
    s = gw.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        r_edge = (gw * rm[idx]).sum(axis=1) / s
    ok = (peak > 0) & (s > 0) & ~np.isnan(g).any(axis=1)
    # An edge found at the end of the search window is not the edge looked for.
    ok &= (k >= 1) & (k <= g.shape[1] - 2)
    r_edge[~ok] = np.nan
    peak = np.where(ok, peak, 0.0)
    return r_edge, peak


@dataclass
class Circle:
    row: float
    col: float
    radius: float
    rms_px: float
    n_inliers: int
    n_rays: int
    n_valid: int           # rays with an edge found (inside the image, enough contrast)
    strength: float        # median edge derivative (grey levels per px)

    @property
    def inlier_frac(self) -> float:
        return self.n_inliers / max(self.n_rays, 1)


def fit_circle(rows, cols, iterations: int = 4, min_tol: float = 0.25):
    """Robust geometric circle fit: algebraic (Kasa) start, Gauss-Newton on the orthogonal
    distances, re-weighted by rejecting points beyond 3.5 MAD-sigma (at least ``min_tol`` px).
    Returns (row, col, radius, rms, inlier mask) or None."""
    y = np.asarray(rows, np.float64)
    x = np.asarray(cols, np.float64)
    if len(x) < 5:
        return None
    my, mx = y.mean(), x.mean()
    yy, xx = y - my, x - mx
    A = np.column_stack([xx, yy, np.ones_like(xx)])
    sol, *_ = np.linalg.lstsq(A, -(xx * xx + yy * yy), rcond=None)
    cx, cy = -sol[0] / 2, -sol[1] / 2
    r = np.sqrt(max(cx * cx + cy * cy - sol[2], 1e-12))
    inl = np.ones(len(x), bool)
    for it in range(iterations + 2):
        for _ in range(3):                       # Gauss-Newton steps on the inliers
            dx, dy = xx[inl] - cx, yy[inl] - cy
            d = np.hypot(dx, dy)
            d[d == 0] = 1e-12
            J = np.column_stack([-dx / d, -dy / d, -np.ones_like(d)])
            res = d - r
            step = np.linalg.solve(J.T @ J, -(J.T @ res))      # 3x3 normal equations
            cx, cy, r = cx + step[0], cy + step[1], r + step[2]
        res_all = np.hypot(xx - cx, yy - cy) - r
        if it >= iterations:
            break
        sigma = 1.4826 * np.median(np.abs(res_all[inl]))
        new = np.abs(res_all) <= max(3.5 * sigma, min_tol)
        if new.sum() < 5 or np.array_equal(new, inl):
            break
        inl = new
    rms = float(np.sqrt(np.mean(res_all[inl] ** 2)))
    return cy + my, cx + mx, float(r), rms, inl


def refine_circle(img, centre, r_guess, polarity, half_window, n_rays=96, step=0.5,
                  passes=2, edge_half_width=3.0):
    """Measure one circular edge near radius ``r_guess`` around ``centre`` (row, col).

    ``polarity`` +1: darker inside; -1: brighter inside. Each pass samples rays from the
    current centre over r_guess +- half_window, takes per-ray edges and fits a circle;
    the second pass starts from the first pass's centre and radius."""
    c = np.array(centre, np.float64)
    r0 = float(r_guess)
    hw = float(half_window)
    fit = None
    for p in range(passes):
        lo = max(r0 - hw, step)
        radii = np.arange(lo, r0 + hw + step, step)
        prof = radial_profiles(img, c, radii, n_rays)
        re, strength = edge_radii(prof, radii, polarity, half_width=min(edge_half_width, hw / 2))
        ok = np.isfinite(re)
        if ok.sum() >= 5:
            med = np.median(strength[ok])
            ok &= strength >= 0.35 * med
        if ok.sum() < 6:
            return None
        dr, dc = ray_directions(n_rays)
        f = fit_circle(c[0] + dr[ok] * re[ok], c[1] + dc[ok] * re[ok])
        if f is None:
            return None
        row, col, rad, rms, inl = f
        fit = Circle(row, col, rad, rms, int(inl.sum()), n_rays, int(ok.sum()),
                     float(np.median(strength[ok])))
        if not (np.isfinite(row) and np.isfinite(col)) or abs(rad - r0) > hw or np.hypot(row - c[0], col - c[1]) > hw:
            return None
        c = np.array([row, col])
        r0 = rad
        hw = max(min(hw, 2.0 * edge_half_width + 2.0), 3.0 * step + edge_half_width)
    return fit
