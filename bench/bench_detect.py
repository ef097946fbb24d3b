"""Hole detection speed and accuracy on 3664x2748 (and 916x687) synthetic frames, on one core,
against cv2.HoughCircles on the same frame (ratio > 1 means detect_holes is faster).

    python bench/bench_detect.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from perception.holes import detect_holes  # noqa: E402
from perception.synthetic import (FAST_MM_PER_PX, FAST_SHAPE, FULL_MM_PER_PX, FULL_SHAPE,  # noqa: E402
                                  Conditions, random_layout, render_holes)

HARD = dict(texture_dn=6.0, noise_dn=4.0, ramp=0.4, vignetting=0.3)
CASES = {
    "clean": Conditions(),
    "ramp+vignette+noise+texture": Conditions(**HARD),
    "dark chamfer": Conditions(chamfer=95.0, **HARD),
    "very dark chamfer": Conditions(chamfer=55.0, **HARD),
    "blur 2 px": Conditions(blur_px=2.0, **HARD),
    "dim 0.3": Conditions(exposure=0.3, **HARD),
}


def _hough(img, mm_per_px):
    g = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    rmin = int(0.5 * 1.6 / mm_per_px * 0.8)
    rmax = int(0.5 * 4.2 / mm_per_px * 1.2)
    return cv2.HoughCircles(g, cv2.HOUGH_GRADIENT, dp=2, minDist=2 * rmin, param1=100, param2=40,
                            minRadius=rmin, maxRadius=rmax)


def _time(fn, reps):
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def _score(truth, det):
    errs, sizes, missed = [], 0, 0
    for t in truth:
        if not t.complete:
            continue
        c = [(np.hypot(h.row_px - t.row_px, h.col_px - t.col_px), h) for h in det]
        c = [x for x in c if x[0] < 0.5 * t.bore_px]
        if not c:
            missed += 1
            continue
        e, h = min(c, key=lambda x: x[0])
        errs.append(e)
        sizes += h.size == t.size
    return np.array(errs), sizes, missed


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two conditions, fewer repetitions")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    reps = 2 if args.quick else 5
    cases = dict(list(CASES.items())[:2]) if args.quick else CASES
    print(f"{'frame':>10} {'condition':<28} {'holes':>5} {'miss':>4} {'rms px':>7} {'max px':>7} "
          f"{'size':>6} {'detect ms':>9} {'hough ms':>9} {'ratio':>6}")
    worst_ms = 0.0
    all_errs = []
    for shape, s in ((FULL_SHAPE, FULL_MM_PER_PX), (FAST_SHAPE, FAST_MM_PER_PX)):
        for i, (name, cond) in enumerate(cases.items()):
            cond.seed = 100 + i
            rng = np.random.default_rng(cond.seed)
            layout = random_layout(rng, shape, s, n=20 if shape == FULL_SHAPE else 16, border_cut=3)
            img, truth = render_holes(layout, shape, s, cond)
            t_det, det = _time(lambda: detect_holes(img, mm_per_px=s), reps)
            t_hough, _ = _time(lambda: _hough(img, s), max(1, reps // 2))
            errs, sizes, missed = _score(truth, det)
            all_errs.append(errs)
            n = sum(t.complete for t in truth)
            if shape == FULL_SHAPE:
                worst_ms = max(worst_ms, 1e3 * t_det)
            print(f"{shape[1]}x{shape[0]:<5} {name:<28} {n:>5} {missed:>4} {np.sqrt(np.mean(errs ** 2)):7.4f} "
                  f"{errs.max():7.4f} {sizes:>3}/{n:<2} {1e3 * t_det:9.1f} {1e3 * t_hough:9.1f} "
                  f"{t_hough / t_det:6.2f}")
    e = np.concatenate(all_errs)
    print(f"\nall complete holes: {len(e)}, centre error rms {np.sqrt(np.mean(e ** 2)):.4f} px, "
          f"max {e.max():.4f} px; slowest 10 MP frame {worst_ms:.1f} ms (target <= 100 ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
