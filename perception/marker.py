"""Find the nine-point calibration marker: a dark filled disc (6 mm) on a bright square.

The disc is found as the largest round dark blob that sits on something brighter than the
plate, then its edge is measured on rays at full resolution and fitted with a circle
(``circle_fit``), which gives the centre to a few hundredths of a pixel.
"""
from __future__ import annotations

import numpy as np

from .circle_fit import radial_profiles, refine_circle
from .pyramid import coarse_factor, dark_blobs, scale_guess, to_grey

MARKER_DISC_MM = 6.0


class MarkerNotFoundError(LookupError):
    """No calibration marker in the image (nothing dark, round and on a bright square)."""


def find_marker_center(image, mm_per_px=None, disc_mm: float = MARKER_DISC_MM):
    """(row, col) sub-pixel centre of the marker disc; pixel (0, 0)'s centre is (0.0, 0.0).

    Without ``mm_per_px`` any scale from 0.0175 to 0.07 mm/px at the station's field of view
    works (the disc is then 86-343 px across in a 3664 px frame). Raises MarkerNotFoundError.
    """
    grey = to_grey(image)
    s = scale_guess(grey.shape, mm_per_px)
    f = coarse_factor(s)
    r_nom = 0.5 * disc_mm / s
    # Unknown scale: accept a wide range of disc sizes.
    lo, hi = (0.6 * r_nom, 1.6 * r_nom) if mm_per_px else (0.5 * disc_mm / 0.08, 0.5 * disc_mm / 0.015)
    lo = max(lo, 2.0 * f)
    blobs = [b for b in dark_blobs(grey, f, lo, hi, ratio_threshold=0.5)
             if not b.touches_border and b.fill > 0.6]
    best = None
    for b in sorted(blobs, key=lambda b: -b.radius):
        # The disc must be surrounded by the bright square: the ring just outside the disc is
        # brighter than the plate around the square.
        prof = radial_profiles(grey, (b.row, b.col), [1.3 * b.radius, 1.6 * b.radius, 3.2 * b.radius], 32)
        near, far = np.nanmedian(prof[:, 0]), np.nanmedian(prof[:, 2])
        inside = np.nanmedian(radial_profiles(grey, (b.row, b.col), [0.4 * b.radius], 16))
        if not (near > inside * 1.5 and near >= 0.9 * far):
            continue
        fit = refine_circle(grey, (b.row, b.col), b.radius, +1.0, max(6.0, 0.25 * b.radius),
                            n_rays=180, step=0.5, passes=3, edge_half_width=3.0)
        if fit is None or fit.inlier_frac < 0.6:
            continue
        best = fit
        break
    if best is None:
        raise MarkerNotFoundError("no calibration marker (dark disc on a bright square) in the image")
    return float(best.row), float(best.col)


def _box_px(radius_px: float) -> int:
    """Odd box-filter width matched to a dot of ``radius_px``."""
    return max(3, int(2 * radius_px) | 1)


def _ring_outer_px(radius_px: float) -> float:
    """Outer radius of the background ring ``find_dot_center`` fits about a dot's centre."""
    return 2.6 * radius_px + 3


def centroid_reach_px(radius_px: float, half: float) -> float:
    """How far from the middle of a ``find_dot_center`` search window of half size ``half`` its
    centroid can read pixels: the window's corner plus the background ring about a dot there."""
    return np.sqrt(2.0) * half + 2.6 * radius_px + 3.0       # = corner + _ring_outer_px, in the order the step used


def _background(grey, k: int):
    """Local background of a grey float32 frame (a box four dots wide), against which darkening
    is measured relative: a ring light's fall-off scales dot and background alike."""
    import cv2

    return np.maximum(cv2.blur(grey, (4 * k + 1, 4 * k + 1)), 1e-3)


def find_dot_center(image, radius_px: float, search=None):
    """(row, col) sub-pixel centre of a small dark dot (a mark pressed by the bit) of about
    ``radius_px`` on a bright background; ``search`` = (row, col, half_size) limits the search
    window. The dot is located as the darkest blob (matched box filter); its centre is then the
    centroid of its coverage over a disc of 1.4 radii -- coverage from the image divided by a
    background plane fitted to the ring around it, so a ring light's fall-off does not pull the
    centroid -- refined twice about the new centre. Unbiased for a symmetric dot, not limited by the pixel
    grid. Raises MarkerNotFoundError when no dot stands out."""
    import cv2

    grey = to_grey(image).astype(np.float32)
    r0 = c0 = 0
    if search is not None:
        sr, sc, half = search
        r0, c0 = max(int(sr - half), 0), max(int(sc - half), 0)
        grey = grey[r0:int(sr + half) + 1, c0:int(sc + half) + 1]
    k = _box_px(radius_px)
    smooth = cv2.blur(grey, (k, k))
    cr, cc_ = np.unravel_index(int(np.argmin(smooth)), smooth.shape)
    cr, cc_ = float(cr), float(cc_)
    rr, cc = np.mgrid[0:grey.shape[0], 0:grey.shape[1]].astype(np.float64)
    for _ in range(3):
        d = np.hypot(rr - cr, cc - cc_)
        ring = (d > 1.6 * radius_px + 1) & (d < _ring_outer_px(radius_px))
        inner = d <= 1.4 * radius_px
        if ring.sum() < 12 or inner.sum() < 4:
            raise MarkerNotFoundError("dot too close to the frame border")
        M = np.column_stack([np.ones(ring.sum()), rr[ring], cc[ring]])
        coef, *_ = np.linalg.lstsq(M, grey[ring].astype(np.float64), rcond=None)
        bg = np.maximum(coef[0] + coef[1] * rr + coef[2] * cc, 1e-3)
        # coverage from the image relative to its local background: illumination multiplies
        # dot and background alike, so a darkness weight (bg - I) would lean to the bright side
        rel = grey / bg
        core = d <= 0.5 * radius_px
        dark = float(np.median(rel[core])) if core.any() else float(rel.min())
        if dark > 0.6:
            raise MarkerNotFoundError("no dark dot in the image")
        w = np.clip((1.0 - rel) / (1.0 - dark), 0.0, 1.0) * inner
        cr, cc_ = float((w * rr).sum() / w.sum()), float((w * cc).sum() / w.sum())
    return cr + r0, cc_ + c0


def old_dot_near(before, rc, radius_px: float, within_px: float, min_contrast: float = 0.3) -> float | None:
    """Distance (px) from ``rc`` to the nearest dark dot already in ``before`` within ``within_px``,
    or None. Why: a new mark pressed next to an old one is found by the difference of the two
    frames, but its sub-pixel centre is measured on the after frame, where the old dot is just as
    dark: the centroid's window then holds both, or locks onto the old one (cell 1021: 0.53 mm).
    Such a measurement is a locator, not a reading. Same darkening measure as ``find_new_dot``."""
    import cv2

    b = to_grey(before).astype(np.float32)
    k = _box_px(radius_px)
    bg = _background(b, k)
    dark = cv2.blur((bg - b) / bg, (k, k))            # darker than the frame's own background
    rr, cc = np.ogrid[0:dark.shape[0], 0:dark.shape[1]]
    d = np.hypot(rr - float(rc[0]), cc - float(rc[1]))
    near = (d <= within_px) & (dark >= min_contrast)
    return float(d[near].min()) if near.any() else None


def new_dot_center(before, after, radius_px: float, search):
    """Sub-pixel centre of the dot that is new in ``after``, measured on after / before, where
    every dot already there cancels (bright), so an old dot beside it cannot take the centroid.
    Where the two overlap the new dot's coverage is lost too, so it is still a locator there."""
    a = to_grey(after).astype(np.float32)
    b = np.maximum(to_grey(before).astype(np.float32), 1.0)
    ratio = np.clip(a / b, 0.0, 1.0) * 255.0
    return find_dot_center(ratio, radius_px, search)


def find_new_dot(before, after, radius_px: float, min_contrast: float = 0.3, margin_px: float = 0.0):
    """(row, col) of the one dark dot of about ``radius_px`` that is in ``after`` but not in
    ``before`` (two frames from the same camera pose, before and after a press): the marks
    already on the coupon cancel, so the new one is found anywhere in the frame, not only near
    where it was expected. It is refused (MarkerNotFoundError) when nothing new darkens the frame
    by ``min_contrast`` of its background, or when a second new dot nearly as dark is further
    than two dot diameters away (ambiguous: never pick one). Returns the coarse centre; the
    sub-pixel centre is ``find_dot_center`` on ``after`` about it."""
    import cv2

    a = to_grey(after).astype(np.float32)
    b = to_grey(before).astype(np.float32)
    if a.shape != b.shape:
        raise ValueError("before and after frames differ in size")
    k = _box_px(radius_px)
    bg = _background(b, k)
    drop = cv2.blur((b - a) / bg, (k, k))          # > 0 where the frame got darker, relative
    m = int(max(margin_px, _ring_outer_px(radius_px)))
    if m:
        drop[:m], drop[-m:], drop[:, :m], drop[:, -m:] = 0, 0, 0, 0
    r, c = np.unravel_index(int(np.argmax(drop)), drop.shape)
    peak = float(drop[r, c])
    if peak < min_contrast:
        raise MarkerNotFoundError(f"no new dark dot in the frame (largest darkening {peak:.2f})")
    rr, cc = np.ogrid[0:drop.shape[0], 0:drop.shape[1]]
    rest = np.where(np.hypot(rr - r, cc - c) > 4 * radius_px, drop, 0.0)
    if float(rest.max()) > 0.5 * peak:
        raise MarkerNotFoundError("two new dark dots in the frame (ambiguous)")
    return float(r), float(c)
