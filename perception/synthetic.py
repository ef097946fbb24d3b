"""Synthetic camera images of threaded holes and calibration markers with exact ground truth,
for tests and benchmarks of ``perception``.

Shapes are drawn with exact sub-pixel geometry: each pixel is split into SxS sub-pixels, each
sub-pixel gets the anti-aliased coverage of every disc from its signed distance, and the SxS
block is averaged (area downsampling, as a sensor integrates light). Pixel (0, 0)'s centre is
(row 0.0, col 0.0), so pixel (i, j) covers [i - 0.5, i + 0.5] x [j - 0.5, j + 0.5]. Only the
patch around each shape is supersampled, which keeps 10 MP frames cheap to make.

The hole model: a dark tap-drill bore inside a 90 deg countersink chamfer on brushed aluminium,
ring-lit. The chamfer may image brighter or darker than the flat face (``chamfer``), with a
ring-light azimuthal shading and a radial gradient, both symmetric enough not to move the
circle centres (ground truth stays the geometric centre).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from models.screw_sizes import SCREW_SIZES

FULL_SHAPE = (2748, 3664)       # station camera, rows x cols
FULL_MM_PER_PX = 0.0175
FAST_SHAPE = (687, 916)
FAST_MM_PER_PX = 0.07


@dataclass(frozen=True)
class HoleTruth:
    row_px: float
    col_px: float
    size: str
    bore_px: float
    countersink_px: float
    complete: bool


@dataclass
class Conditions:
    """Image-formation nuisances; the defaults are a clean, well-exposed frame."""
    surface: float = 165.0          # flat face grey level
    bore: float = 22.0              # bore grey level
    chamfer: float = 215.0          # chamfer ring mean grey level (brighter or darker than surface)
    chamfer_shading: float = 0.12   # ring-light azimuthal modulation, fraction of chamfer level
    ramp: float = 0.0               # illumination ramp across the frame (0.4 = 40 %)
    ramp_angle_deg: float = 0.0
    vignetting: float = 0.0         # corner fall-off fraction
    exposure: float = 1.0           # gain; < 1 is dim
    noise_dn: float = 0.0           # Gaussian sensor noise sigma, DN
    blur_px: float = 0.0            # Gaussian blur sigma, px
    texture_dn: float = 0.0         # brushed-metal streak amplitude, DN
    texture_angle_deg: float = 0.0
    seed: int = 0
    colour: bool = False


def _coverage_patch(r0, c0, h, w, discs, S):
    """Levels of a patch whose pixel (0, 0) is image pixel (r0, c0), drawing ``discs`` in order:
    each (row, col, radius, level_fn) overwrites with its area coverage; level_fn(dr, dc, d) is
    the level at offsets from the disc centre. Pixels the edge crosses are split into SxS
    sub-pixels, each anti-aliased over its own width, and averaged (area sampling)."""
    R, C = np.meshgrid(r0 + np.arange(h, dtype=np.float64), c0 + np.arange(w, dtype=np.float64), indexing="ij")
    off = (np.arange(S) + 0.5) / S - 0.5
    offr, offc = [a.reshape(1, -1) for a in np.meshgrid(off, off, indexing="ij")]
    acc = np.zeros((h, w), np.float32)
    wsum = np.zeros((h, w), np.float32)
    for (cr, ccn, rad, level_fn) in discs:
        dr, dc = R - cr, C - ccn
        d = np.hypot(dr, dc)
        cov = (d < rad).astype(np.float64)
        edge = np.abs(d - rad) < 0.75
        if edge.any():
            er, ec = dr[edge][:, None] + offr, dc[edge][:, None] + offc
            cov[edge] = np.clip((rad - np.hypot(er, ec)) * S + 0.5, 0.0, 1.0).mean(axis=1)
        cov = cov.astype(np.float32)
        lvl = level_fn(dr, dc, d).astype(np.float32)
        acc = acc * (1 - cov) + lvl * cov
        wsum = wsum * (1 - cov) + cov
    return acc, wsum


def _paste(img, r0, c0, acc, wsum):
    """Blend a rendered patch (premultiplied levels + coverage) into the clipped image."""
    H, W = img.shape
    h, w = acc.shape
    a0, b0 = max(r0, 0), max(c0, 0)
    a1, b1 = min(r0 + h, H), min(c0 + w, W)
    if a0 >= a1 or b0 >= b1:
        return
    sl = (slice(a0 - r0, a1 - r0), slice(b0 - c0, b1 - c0))
    img[a0:a1, b0:b1] = img[a0:a1, b0:b1] * (1 - wsum[sl]) + acc[sl]


def background(shape, cond: Conditions, rng) -> np.ndarray:
    """Flat face with brushed streaks (float32, before gain and noise)."""
    H, W = shape
    img = np.full(shape, cond.surface, np.float32)
    if cond.texture_dn > 0:
        # Streaks: fine random variation across the brushing direction, long correlation along it.
        n_across = max(H, W)
        streak = rng.standard_normal((n_across, max(W // 48, 4))).astype(np.float32)
        streak = cv2.resize(streak, (max(H, W) * 2, n_across), interpolation=cv2.INTER_CUBIC)
        streak = cv2.GaussianBlur(streak, (0, 0), 0.7)
        if cond.texture_angle_deg:
            M = cv2.getRotationMatrix2D((streak.shape[1] / 2, streak.shape[0] / 2), cond.texture_angle_deg, 1.0)
            streak = cv2.warpAffine(streak, M, (streak.shape[1], streak.shape[0]), borderMode=cv2.BORDER_REFLECT)
        streak = streak[:H, :W]
        img += cond.texture_dn * streak / max(float(streak.std()), 1e-6)
    return img


def finish(img: np.ndarray, cond: Conditions, rng) -> np.ndarray:
    """Camera effects on a float image: blur, illumination ramp, vignetting, exposure, noise,
    8-bit quantisation (and optional colour)."""
    H, W = img.shape
    if cond.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), cond.blur_px)
    if cond.ramp or cond.vignetting or cond.exposure != 1.0:
        u = (np.arange(W, dtype=np.float32) - (W - 1) / 2) / (W / 2)
        v = (np.arange(H, dtype=np.float32) - (H - 1) / 2) / (H / 2)
        a = np.radians(cond.ramp_angle_deg)
        t = (np.cos(a) * u[None, :] + np.sin(a) * v[:, None]) / (abs(np.cos(a)) + abs(np.sin(a)))
        gain = cond.exposure * (1.0 - cond.ramp * (t + 1) / 2) * (1.0 - cond.vignetting * (u[None, :] ** 2 + v[:, None] ** 2) / 2)
        img = img * gain.astype(np.float32)
    if cond.noise_dn > 0:
        img = img + rng.standard_normal(img.shape, dtype=np.float32) * cond.noise_dn
    out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    if cond.colour:
        out = cv2.cvtColor(out, cv2.COLOR_GRAY2BGR)
    return out


def _hole_discs(row, col, size, mm_per_px, cond: Conditions, phase):
    s = SCREW_SIZES[size]
    rb, rc = 0.5 * s.bore_mm / mm_per_px, 0.5 * s.countersink_mm / mm_per_px
    ch, amp = cond.chamfer, cond.chamfer_shading

    def chamfer_level(dr, dc, d):
        # Azimuthal ring-light shading (cos 2 theta: symmetric, so it cannot shift a centre)
        # and a mild radial gradient across the cone.
        th = np.arctan2(dr, dc)
        radial = 1.0 + 0.08 * ((d - rb) / max(rc - rb, 1e-6) - 0.5)
        return ch * (1.0 + amp * np.cos(2 * (th - phase))) * radial

    return rb, rc, [(row, col, rc, chamfer_level),
                    (row, col, rb, lambda dr, dc, d: np.full(d.shape, cond.bore))]


def render_holes(holes, shape=FULL_SHAPE, mm_per_px=FULL_MM_PER_PX, cond: Conditions | None = None,
                 supersample: int = 4):
    """Image of holes [(row_px, col_px, size), ...] and their HoleTruth list (complete = the
    whole countersink lies inside the frame)."""
    cond = cond or Conditions()
    rng = np.random.default_rng(cond.seed)
    img = background(shape, cond, rng)
    H, W = shape
    truth = []
    for (row, col, size) in holes:
        rb, rc, discs = _hole_discs(row, col, size, mm_per_px, cond, rng.uniform(0, np.pi))
        r0, c0 = int(np.floor(row - rc)) - 2, int(np.floor(col - rc)) - 2
        n = int(np.ceil(2 * rc)) + 5
        acc, wsum = _coverage_patch(r0, c0, n, n, discs, supersample)
        _paste(img, r0, c0, acc, wsum)
        complete = (row - rc >= -0.5) and (col - rc >= -0.5) and (row + rc <= H - 0.5) and (col + rc <= W - 0.5)
        truth.append(HoleTruth(float(row), float(col), size, 2 * rb, 2 * rc, bool(complete)))
    return finish(img, cond, rng), truth


def random_layout(rng, shape=FULL_SHAPE, mm_per_px=FULL_MM_PER_PX, n=12, sizes=None,
                  gap_mm=1.0, border_cut=0, max_tries=5000):
    """Non-overlapping random holes [(row, col, size)], countersinks at least ``gap_mm`` apart;
    ``border_cut`` of them straddle the frame border."""
    sizes = list(sizes or SCREW_SIZES)
    H, W = shape
    placed = []

    def fits(r, c, rc):
        return all(np.hypot(r - r2, c - c2) >= rc + rc2 + gap_mm / mm_per_px for r2, c2, rc2 in
                   [(p[0], p[1], 0.5 * SCREW_SIZES[p[2]].countersink_mm / mm_per_px) for p in placed])

    tries = 0
    while len(placed) < n + border_cut and tries < max_tries:
        tries += 1
        size = sizes[int(rng.integers(len(sizes)))]
        rc = 0.5 * SCREW_SIZES[size].countersink_mm / mm_per_px
        if len(placed) < border_cut:
            side = int(rng.integers(4))
            t = rng.uniform(0.15, 0.85)
            depth = rng.uniform(-0.4, 0.6) * rc
            r, c = [(depth, t * W), (H - 1 - depth, t * W), (t * H, depth), (t * H, W - 1 - depth)][side]
        else:
            m = rc + 3
            r, c = rng.uniform(m, H - 1 - m), rng.uniform(m, W - 1 - m)
        if fits(r, c, rc):
            placed.append((float(r), float(c), size))
    return placed


def render_marker(center, shape=FULL_SHAPE, mm_per_px=FULL_MM_PER_PX, cond: Conditions | None = None,
                  disc_mm=6.0, square_mm=14.0, square_level=235.0, disc_level=25.0,
                  square_angle_deg=0.0, supersample: int = 4):
    """Calibration marker: a dark disc of ``disc_mm`` on a bright square (rotated by
    ``square_angle_deg``) on the plate; returns the image and the exact disc centre (row, col)."""
    cond = cond or Conditions()
    rng = np.random.default_rng(cond.seed)
    img = background(shape, cond, rng)
    row, col = center
    half = 0.5 * square_mm / mm_per_px
    # The square: exact polygon coverage via supersampled fillPoly on the patch.
    S = 8
    r0, c0 = int(np.floor(row - 1.5 * half)), int(np.floor(col - 1.5 * half))
    n = int(np.ceil(3 * half)) + 2
    a = np.radians(square_angle_deg)
    corners = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    pts = corners @ rot.T + [col - c0, row - r0]          # (x=col, y=row) in patch pixels
    pts_ss = np.round(((pts + 0.5) * S - 0.5) * 256).astype(np.int32)
    mask = np.zeros((n * S, n * S), np.uint8)
    cv2.fillPoly(mask, [pts_ss.reshape(-1, 1, 2)], 255, lineType=cv2.LINE_8, shift=8)
    cov = mask.reshape(n, S, n, S).mean(axis=(1, 3)).astype(np.float32) / 255.0
    _paste(img, r0, c0, cov * square_level, cov)
    rd = 0.5 * disc_mm / mm_per_px
    m0r, m0c = int(np.floor(row - rd)) - 2, int(np.floor(col - rd)) - 2
    m = int(np.ceil(2 * rd)) + 5
    acc, wsum = _coverage_patch(m0r, m0c, m, m, [(row, col, rd, lambda dr, dc, d: np.full(d.shape, disc_level))],
                                supersample)
    _paste(img, m0r, m0c, acc, wsum)
    return finish(img, cond, rng), (float(row), float(col))
