"""Nine-point marker centre (``perception.marker.find_marker_center``) against the baseline a
competent user would write: Gaussian blur, Otsu threshold, the roundest dark blob of plausible
size inside a bright surround, its centroid (image moments), on the same exactly drawn markers
(``perception.synthetic.render_marker``). Error in px against the exact disc centre; times per
frame on one core; ratio = baseline time / ours (< 1: the baseline is faster).

    python bench/bench_marker.py [--quick]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import checkout_line, load_line  # noqa: E402  (puts this checkout first)

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from perception.marker import find_marker_center  # noqa: E402
from perception.synthetic import FAST_SHAPE, FULL_SHAPE, Conditions, render_marker  # noqa: E402

HARD = dict(texture_dn=6.0, noise_dn=4.0, ramp=0.4, vignetting=0.3)
CASES = [  # (frame, mm/px, condition name, conditions) -- the docs/perception.md conditions
    ("3664x2748", 0.0175, "clean", dict()),
    ("3664x2748", 0.0175, "ramp+vignette+noise+texture", dict(HARD)),
    ("3664x2748", 0.0175, "blur 2 px", dict(blur_px=2.0, **HARD)),
    ("3664x2748", 0.0175, "dim 0.35", dict(exposure=0.35, **HARD)),
    ("3664x2748", 0.07, "far (0.07 mm/px)", dict(HARD)),
    ("916x687", 0.07, "clean", dict()),
    ("916x687", 0.07, "ramp+vignette+noise+texture", dict(HARD)),
    ("916x687", 0.07, "blur 1.2 px", dict(blur_px=1.2, **HARD)),
    ("916x687", 0.07, "dim 0.35", dict(exposure=0.35, **HARD)),
]
SHAPES = {"3664x2748": FULL_SHAPE, "916x687": FAST_SHAPE}


def baseline_centre(img, mm_per_px, disc_mm=6.0):
    """Blur, Otsu, dark connected components of the disc's area (+-50 %), roundest first;
    the centroid of the blob's pixels (what cv2 tutorials do)."""
    g = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    g = cv2.GaussianBlur(g, (0, 0), 1.5)
    _, bw = cv2.threshold(g, 0, 255, cv2.THRESH_BINARY_INV + cv2.THRESH_OTSU)
    n, lab, stats, cent = cv2.connectedComponentsWithStats(bw, connectivity=8)
    area = np.pi * (0.5 * disc_mm / mm_per_px) ** 2
    best, best_fill = None, 0.0
    for k in range(1, n):
        x, y, w, h, a = stats[k]
        if not 0.5 * area <= a <= 1.5 * area or x == 0 or y == 0 or x + w >= g.shape[1] or y + h >= g.shape[0]:
            continue
        fill = a / (np.pi * 0.25 * w * h)
        if fill > best_fill and 0.8 < w / h < 1.25:
            best, best_fill = k, fill
    if best is None:
        return None
    m = cv2.moments((lab == best).astype(np.uint8), binaryImage=True)
    return m["m01"] / m["m00"], m["m10"] / m["m00"]      # (row, col)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two markers per case instead of six")
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    print(checkout_line("perception"))
    print(load_line() + " (times are comparable only as ratios within this run)")
    per = 2 if a.quick else 6
    print(f"{'frame':<10} {'mm/px':>6} {'condition':<28} | {'ours: max px':>12} {'rms px':>7} {'ms':>6} | "
          f"{'baseline: found':>15} {'max px':>7} {'rms px':>7} {'ms':>6} | {'ratio':>5}")
    all_ours, all_base, ratios, t_ours_all = [], [], [], []
    for i, (frame, s, name, kw) in enumerate(CASES):
        shape = SHAPES[frame]
        rng = np.random.default_rng(300 + i)
        eo, eb, to, tb, found = [], [], 0.0, 0.0, 0
        for k in range(per):
            cond = Conditions(seed=int(rng.integers(1 << 30)), **kw)
            centre = (rng.uniform(0.25, 0.75) * shape[0], rng.uniform(0.25, 0.75) * shape[1])
            img, truth = render_marker(centre, shape, s, cond, square_angle_deg=rng.uniform(0, 90))
            t = time.perf_counter()
            got = find_marker_center(img, mm_per_px=s)
            t1 = time.perf_counter()
            base = baseline_centre(img, s)
            t2 = time.perf_counter()
            to += t1 - t
            tb += t2 - t1
            eo.append(np.hypot(got[0] - truth[0], got[1] - truth[1]))
            if base is not None:
                found += 1
                eb.append(np.hypot(base[0] - truth[0], base[1] - truth[1]))
        eo, eb = np.array(eo), np.array(eb)
        all_ours.append(eo)
        all_base.append(eb)
        ratios.append(tb / to)
        t_ours_all.append(1e3 * to / per)
        bmax = f"{eb.max():7.3f}" if len(eb) else "      -"
        brms = f"{np.sqrt(np.mean(eb ** 2)):7.3f}" if len(eb) else "      -"
        print(f"{frame:<10} {s:>6.4f} {name:<28} | {eo.max():12.4f} {np.sqrt(np.mean(eo ** 2)):7.4f} {1e3 * to / per:6.1f} | "
              f"{found:>12}/{per:<2} {bmax} {brms} {1e3 * tb / per:6.1f} | {tb / to:5.2f}")
    eo, eb = np.concatenate(all_ours), np.concatenate(all_base)
    print(f"\nfind_marker_center: {len(eo)} markers, error {eo.min():.3f}-{eo.max():.3f} px, rms {np.sqrt(np.mean(eo ** 2)):.3f} px, "
          f"{min(t_ours_all):.0f}-{max(t_ours_all):.0f} ms per frame; baseline (Otsu + centroid): found {len(eb)}/{len(eo)}, "
          f"rms {np.sqrt(np.mean(eb ** 2)):.3f} px, max {eb.max():.3f} px; baseline/ours time {min(ratios):.2f}-{max(ratios):.2f}")
    if min(ratios) < 1.0:
        print("  -> the baseline is faster on some frames; find_marker_center is the more accurate")
    return 0


if __name__ == "__main__":
    sys.exit(main())
