"""Threaded-hole detection (paper 2.3): dark tap-drill bore inside a countersink chamfer ring.

Method, in three steps:

1. Candidates on an area-downsampled level (about 0.14 mm/px): blobs much darker than the
   local plate brightness (a closing-based bright envelope divides out ramps, vignetting and
   exposure). The bore is the darkest thing on a ring-lit plate whatever the chamfer does.
2. Radii from the median radial profile at full resolution: the bore edge is the strongest
   dark-to-bright step; the countersink rim is the strongest step of either sign (the chamfer
   may image brighter or darker than the face) at 2.2-3.2x the bore radius, which covers every
   M2-M5 countersink/bore ratio.
3. Both edges measured on rays at full resolution (sub-pixel derivative centroids) and fitted
   with robust geometric circles (``circle_fit``).

The reported centre is the bore's: it is the strongest, always-present edge (0.01-0.05 px on
test frames), whereas the rim's contrast depends on the lighting and can vanish or change sign
around the ring. The rim centre is reported too: it lies on the plate surface, while the bore
edge sits 1.4-3 mm deeper and so shifts by parallax off the optical axis (up to ~0.6 mm at the
frame edge at 150 mm working distance); at the image centre, where visual servoing ends, the two
coincide, which is the paper's reason for servoing. Holes whose countersink is cut by the
frame are ``complete=False`` with a low confidence: their centre is not to be trusted.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from models.screw_sizes import SCREW_SIZES, size_from_bore

from .circle_fit import Circle, radial_profiles, refine_circle
from .pyramid import coarse_factor, dark_blobs, downsample, scale_guess, to_grey

_RATIOS = sorted(s.countersink_mm / s.bore_mm for s in SCREW_SIZES.values())
RIM_RATIO_RANGE = (_RATIOS[0] * 0.88, _RATIOS[-1] * 1.12)      # countersink / bore, with margin
MEASURE_MM_PER_PX = 0.035     # edges are measured at about this scale
EDGE_HALF_WIDTH = 4.0         # px at that scale, either side of an edge
BORE_MM_RANGE = (min(s.bore_mm for s in SCREW_SIZES.values()) * 0.6,
                 max(s.bore_mm for s in SCREW_SIZES.values()) * 1.5)


@dataclass
class DetectedHole:
    row_px: float
    col_px: float
    bore_px: float                 # diameter
    countersink_px: float | None   # diameter; None when the rim could not be measured
    complete: bool
    size: str | None
    confidence: float
    bore_row_px: float = float("nan")          # = row_px, kept for explicitness
    bore_col_px: float = float("nan")
    countersink_row_px: float = float("nan")   # rim centre; differs from the bore's by parallax
    countersink_col_px: float = float("nan")   # off the optical axis (NaN/None if not measured)

    def to_json(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float):
                d[k] = None if not np.isfinite(v) else round(v, 4)
        return d


def _edge_pair(profile, radii):
    """(r_bore, r_rim or None, rim polarity) from a median radial profile."""
    h = radii[1] - radii[0]
    p = np.convolve(np.nan_to_num(profile, nan=np.nanmedian(profile)), np.ones(3) / 3, mode="same")
    g = np.gradient(p, h)
    g[:2] = g[-2:] = 0
    gmax = g.max()
    if gmax <= 0:
        return None, None, 0.0
    # local maxima of the positive derivative are bore-edge candidates
    pk = [i for i in range(1, len(g) - 1) if g[i] >= g[i - 1] and g[i] > g[i + 1] and g[i] > 0.1 * gmax]
    a = np.abs(g)
    best = None
    for i in pk:
        r1 = radii[i]
        lo, hi = r1 * RIM_RATIO_RANGE[0], r1 * RIM_RATIO_RANGE[1]
        js = np.flatnonzero((radii >= lo) & (radii <= hi))
        if len(js):
            j = js[np.argmax(a[js])]
            score = g[i] + a[j]
            if best is None or score > best[0]:
                best = (score, i, j)
    i_strong = int(np.argmax(g))
    if best is None:
        return radii[i_strong], None, 0.0
    _, i, j = best
    # A rim must be a real step: compare with the strongest bore-type edge.
    if a[j] < 0.08 * gmax:
        return radii[i_strong], None, 0.0
    return radii[i], radii[j], float(np.sign(g[j]))


def _inside(row, col, r, shape) -> bool:
    H, W = shape
    return row - r >= -0.5 and col - r >= -0.5 and row + r <= H - 0.5 and col + r <= W - 0.5


def detect_holes(image, mm_per_px: float | None = None) -> list[DetectedHole]:
    """Threaded holes in a grey or colour image, sorted by row then column.

    ``mm_per_px`` (at the plate surface) names the size, M2-M5, from the bore diameter and
    tightens the size window; without it the scale is guessed from the image width (station
    camera field of view), only to choose the search level. An image without holes gives [].
    """
    grey = to_grey(image)
    if grey.size == 0:
        return []
    s = scale_guess(grey.shape, mm_per_px)
    f = coarse_factor(s)
    if mm_per_px:
        rmin, rmax = 0.5 * BORE_MM_RANGE[0] / s, 0.5 * BORE_MM_RANGE[1] / s
    else:   # unknown scale: a factor 2 either way
        rmin, rmax = 0.25 * BORE_MM_RANGE[0] / s, 1.0 * BORE_MM_RANGE[1] / s
    # A very dark chamfer can merge with the bore into one blob of countersink size.
    blobs = dark_blobs(grey, f, max(rmin, 1.5 * f), rmax * RIM_RATIO_RANGE[1], ratio_threshold=0.3)
    # Edges are measured on a level of about MEASURE_MM_PER_PX, lightly smoothed: a 2x2 area
    # average and a sigma-1 Gaussian cut sensor noise ~7x and cannot move a circle's centre.
    m = max(1, int(MEASURE_MM_PER_PX / s + 1e-9))
    meas = cv2.GaussianBlur(downsample(grey, m), (0, 0), 1.0)
    H, W = grey.shape
    found: list[DetectedHole] = []
    for b in sorted(blobs, key=lambda b: b.darkness):
        if not b.touches_border and b.fill < 0.3:
            continue
        if any(np.hypot(b.row - h.bore_row_px, b.col - h.bore_col_px) < 0.5 * h.bore_px for h in found):
            continue
        hole = _measure(meas, m, (H, W), b, s, mm_per_px, rmin, rmax)
        if hole is None:
            continue
        if any(np.hypot(hole.bore_row_px - h.bore_row_px, hole.bore_col_px - h.bore_col_px) < 0.5 * h.bore_px
               for h in found):
            continue
        found.append(hole)
    found.sort(key=lambda h: (round(h.row_px), h.col_px))
    return found


def _measure(img, m, full_shape, b, s, mm_per_px, rmin, rmax) -> DetectedHole | None:
    """Measure one candidate on the measurement level ``img`` (factor ``m`` below full size);
    everything returned is in full-resolution pixels."""
    to_m = lambda v: (v - (m - 1) / 2.0) / m
    to_full = lambda v: v * m + (m - 1) / 2.0
    rmin_m, rmax_m, brad = rmin / m, rmax / m, b.radius / m
    c0 = (to_m(b.row), to_m(b.col))
    # 1. radii from the median profile (the blob radius is the bore's, or the rim's if merged)
    r_max = min(brad * RIM_RATIO_RANGE[1] * 1.15, rmax_m * RIM_RATIO_RANGE[1] * 1.15)
    step = max(0.5, r_max / 250.0)
    radii = np.arange(step, r_max, step)
    prof = radial_profiles(img, c0, radii, 48)
    if not np.isfinite(prof).any():
        return None
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        med = np.nanmedian(prof, axis=0)
    if np.isnan(med).all():
        return None
    rb, rr, pol = _edge_pair(med, radii)
    if rb is None or not (rmin_m <= rb <= rmax_m):
        return None
    # 2. bore edge
    # The blob centroid can be several px off when a dark chamfer half-merged with the bore: the
    # first pass searches widely, the next ones only around the previous fit.
    hw = max(5.0, 0.5 * rb)
    bore: Circle | None = refine_circle(img, c0, rb, +1.0, hw, n_rays=_rays(rb), passes=3,
                                        edge_half_width=EDGE_HALF_WIDTH)
    if bore is None or bore.n_valid < 0.25 * bore.n_rays or not (rmin_m <= bore.radius <= rmax_m):
        return None
    if bore.inlier_frac < 0.5 * bore.n_valid / bore.n_rays:
        return None
    # The inside must really be dark compared with just outside the bore edge.
    core = np.nanmedian(radial_profiles(img, (bore.row, bore.col), [0.3 * bore.radius, 0.6 * bore.radius], 16))
    ring = np.nanmedian(radial_profiles(img, (bore.row, bore.col), [1.25 * bore.radius], 32))
    if not (np.isfinite(core) and np.isfinite(ring) and core < 0.6 * ring):
        return None
    # 3. rim
    rim = None
    if rr is not None:
        rr_guess = rr * bore.radius / rb
        rim = refine_circle(img, (bore.row, bore.col), rr_guess, pol, max(4.0, 0.12 * rr_guess),
                            n_rays=_rays(rr_guess), edge_half_width=EDGE_HALF_WIDTH)
        if rim is not None:
            ratio = rim.radius / bore.radius
            concentric = np.hypot(rim.row - bore.row, rim.col - bore.col) < 0.5 * bore.radius
            if not (RIM_RATIO_RANGE[0] <= ratio <= RIM_RATIO_RANGE[1] and concentric
                    and rim.inlier_frac >= 0.5 * rim.n_valid / rim.n_rays):
                rim = None
    rim_ok = rim is not None and rim.n_valid >= 0.6 * rim.n_rays and rim.inlier_frac >= 0.5
    bore_d = 2 * bore.radius * m
    size = size_from_bore(bore_d * mm_per_px) if mm_per_px else None
    if rim is not None:
        r_outer = rim.radius * m
    elif size is not None:
        r_outer = 0.5 * SCREW_SIZES[size].countersink_mm / mm_per_px
    else:
        r_outer = bore.radius * m * RIM_RATIO_RANGE[1]
    centre = (to_full(bore.row), to_full(bore.col))
    complete = _inside(centre[0], centre[1], r_outer + 1.0, full_shape)
    conf = bore.inlier_frac * float(np.exp(-bore.rms_px / max(0.5, 0.02 * bore.radius)))
    conf *= 1.0 if rim_ok else 0.7
    if size is not None:
        nominal = SCREW_SIZES[size].bore_mm / mm_per_px
        conf *= float(np.exp(-((bore_d - nominal) / (0.1 * nominal)) ** 2))
    if not complete:
        conf *= 0.3
    return DetectedHole(
        row_px=float(centre[0]), col_px=float(centre[1]), bore_px=float(bore_d),
        countersink_px=float(2 * rim.radius * m) if rim is not None else None, complete=bool(complete),
        size=size, confidence=float(np.clip(conf, 0.0, 1.0)), bore_row_px=float(to_full(bore.row)),
        bore_col_px=float(to_full(bore.col)),
        countersink_row_px=float(to_full(rim.row)) if rim is not None else float("nan"),
        countersink_col_px=float(to_full(rim.col)) if rim is not None else float("nan"))


def _rays(r: float) -> int:
    """Rays for an edge of radius r: about one per 3 px of circumference, 48..128."""
    return int(np.clip(2 * np.pi * r / 3.0, 48, 128)) // 8 * 8
