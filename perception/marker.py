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
