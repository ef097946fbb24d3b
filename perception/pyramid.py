"""Coarse candidate search for dark round things (bores, marker discs) on a bright plate.

Why: a 10 MP frame is too big to search at full resolution in 100 ms, and a hole is large, so
candidates are found on an area-downsampled level and only refined at full resolution.
Uneven lighting, vignetting and dim exposure are divided out by a local "plate brightness"
estimate (a grey closing larger than any dark feature, i.e. the bright envelope), so a single
ratio threshold works everywhere in the frame.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# The station camera sees about 64 mm across (3664 px at 0.0175 mm/px); used to guess the scale
# of an image when none is given.
NOMINAL_FOV_MM = 3664 * 0.0175
COARSE_MM_PER_PX = 0.14


def to_grey(image) -> np.ndarray:
    """2-D uint8/uint16/float grey view of a grey, BGR, BGRA/RGBA image (channel mean: the
    order does not matter for a grey metal part)."""
    img = np.asarray(image)
    if img.ndim == 3:
        if img.shape[2] == 1:
            img = img[:, :, 0]
        else:
            img = img[:, :, :3]
            if img.dtype == np.uint8:
                img = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGR2GRAY)
            else:
                img = img.mean(axis=2)
    if img.ndim != 2:
        raise ValueError(f"expected a 2-D grey or 3-D colour image, got shape {img.shape}")
    if img.dtype == np.uint16:
        img = (img / 257.0).astype(np.float32)
    elif img.dtype not in (np.uint8, np.float32):
        img = img.astype(np.float32)
    return np.ascontiguousarray(img)


def scale_guess(shape, mm_per_px=None) -> float:
    return float(mm_per_px) if mm_per_px else NOMINAL_FOV_MM / shape[1]


def coarse_factor(mm_per_px: float) -> int:
    return max(1, int(COARSE_MM_PER_PX / mm_per_px + 1e-9))


def downsample(grey: np.ndarray, f: int) -> np.ndarray:
    """Area downsampling by an integer factor; coarse pixel i's centre is full pixel i*f + (f-1)/2."""
    if f == 1:
        return grey.astype(np.float32)
    H, W = grey.shape
    h, w = H // f, W // f
    if h == 0 or w == 0:       # cv2.resize would assert; the caller (detect) says "too small"
        raise ValueError(f"image {W}x{H} px is smaller than the coarse search factor {f} at this scale")
    return cv2.resize(grey[:h * f, :w * f], (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)


def coarse_to_full(rc, f: int):
    return rc[0] * f + (f - 1) / 2.0, rc[1] * f + (f - 1) / 2.0


def plate_brightness(coarse: np.ndarray, feature_px: float) -> np.ndarray:
    """Local bright envelope: grey closing by a square larger than ``feature_px`` (coarse px),
    computed on a 4x smaller level and smoothed, then brought back to the coarse size."""
    h, w = coarse.shape
    g = 4 if min(h, w) >= 64 else 1
    small = cv2.resize(coarse, (max(w // g, 1), max(h // g, 1)), interpolation=cv2.INTER_AREA)
    k = int(np.ceil(feature_px / g)) | 1
    k = max(k, 3)
    se = cv2.getStructuringElement(cv2.MORPH_RECT, (k, k))
    env = cv2.morphologyEx(small, cv2.MORPH_CLOSE, se, borderType=cv2.BORDER_REPLICATE)
    env = cv2.blur(env, (k, k), borderType=cv2.BORDER_REPLICATE)
    return cv2.resize(env, (w, h), interpolation=cv2.INTER_LINEAR)


@dataclass
class Blob:
    row: float          # full-resolution pixel coordinates
    col: float
    radius: float       # equivalent-area radius, full-resolution px
    fill: float         # area / area of the circle through the bounding box
    touches_border: bool
    darkness: float     # median ratio to the plate brightness inside the blob


def dark_blobs(grey: np.ndarray, factor: int, min_radius_px: float, max_radius_px: float,
               ratio_threshold: float = 0.45, min_level: float = 6.0):
    """Dark blobs (ratio to local plate brightness below ``ratio_threshold``) whose equivalent
    radius is in [min_radius_px, max_radius_px] (full-resolution px)."""
    coarse = downsample(grey, factor)
    env = plate_brightness(coarse, 2.2 * max_radius_px / factor + 2)
    mask = ((coarse < ratio_threshold * env) & (env > min_level)).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))   # drop speckle
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask, connectivity=8)
    h, w = coarse.shape
    out = []
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        r_eq = np.sqrt(area / np.pi) * factor
        touches = x == 0 or y == 0 or x + bw >= w or y + bh >= h
        r_box = 0.5 * max(bw, bh) * factor
        if not touches and not (min_radius_px <= r_eq <= max_radius_px):
            continue
        if touches and not (min_radius_px <= r_box <= max_radius_px * 1.2):
            continue
        fill = area / (np.pi * (0.5 * max(bw, bh)) ** 2)
        sl = labels[y:y + bh, x:x + bw] == i
        dark = float(np.median(coarse[y:y + bh, x:x + bw][sl] / np.maximum(env[y:y + bh, x:x + bw][sl], 1e-3)))
        r, c = coarse_to_full((cents[i][1], cents[i][0]), factor)
        out.append(Blob(float(r), float(c), float(r_eq if not touches else r_box), float(fill), bool(touches), dark))
    return out
