"""Hole detection against a tuned cv2.HoughCircles, both scored on the same exact truth, at the
station's 3664 x 2748 frame and the fast 916 x 687 one, on one core.

The baseline is what a competent user would run: grey image, Gaussian blur (sigma 1 or 2) or
a 5 px median, radius range from the screw sizes' bores, minimum distance from the smallest
countersink, and Canny / accumulator thresholds and accumulator resolution chosen by a grid
search on *tuning* frames (same conditions, other seeds and layouts) that are never scored.
Both are scored on the scored frames: holes found / missed, false positives, centre error
(px RMS and max over the complete holes found) and time (the blur is part of Hough's time).
Ratio = Hough time / detect time: > 1, detect_holes is faster; < 1, Hough is faster.

    python bench/bench_detect.py [--quick]
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from models.screw_sizes import SCREW_SIZES  # noqa: E402
from perception.holes import detect_holes  # noqa: E402
from perception.synthetic import (FAST_MM_PER_PX, FAST_SHAPE, FULL_MM_PER_PX, FULL_SHAPE,  # noqa: E402
                                  Conditions, random_layout, render_holes)

HARD = dict(texture_dn=6.0, noise_dn=4.0, ramp=0.4, vignetting=0.3)
CASES = {
    "clean": dict(),
    "ramp+vignette+noise+texture": dict(HARD),
    "dark chamfer": dict(chamfer=95.0, **HARD),
    "very dark chamfer": dict(chamfer=55.0, **HARD),
    "blur 2 px": dict(blur_px=2.0, **HARD),
    "dim 0.3": dict(exposure=0.3, **HARD),
}
SCALES = (("3664x2748", FULL_SHAPE, FULL_MM_PER_PX, 20), ("916x687", FAST_SHAPE, FAST_MM_PER_PX, 16))
BLURS = {"gauss s=1": lambda g: cv2.GaussianBlur(g, (0, 0), 1.0),
         "gauss s=2": lambda g: cv2.GaussianBlur(g, (0, 0), 2.0),
         "median 5": lambda g: cv2.medianBlur(g, 5)}
GRID = dict(param1=(50, 100), param2=(20, 30, 45, 60), dp=(1, 2))
QUICK_BLURS = ("gauss s=2", "median 5")


def frame(shape, s, n, cond_kw, seed):
    cond = Conditions(**cond_kw)
    cond.seed = seed
    layout = random_layout(np.random.default_rng(seed), shape, s, n=n, border_cut=3)
    return render_holes(layout, shape, s, cond)


def _grey(img):
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)


def hough_geometry(s):
    """What the user knows from the drawing: bore radii, smallest hole spacing."""
    bores = [v.bore_mm for v in SCREW_SIZES.values()]
    csk = min(v.countersink_mm for v in SCREW_SIZES.values())
    return dict(minRadius=int(0.5 * min(bores) / s * 0.85), maxRadius=int(np.ceil(0.5 * max(bores) / s * 1.15)),
                minDist=csk / s)


def hough(img, s, blur, param1, param2, dp):
    g = BLURS[blur](_grey(img))
    c = cv2.HoughCircles(g, cv2.HOUGH_GRADIENT, dp=dp, param1=param1, param2=param2, **hough_geometry(s))
    return [] if c is None else [(float(y), float(x)) for x, y, _ in c[0]]


def score(truth, centres):
    """Greedy one-to-one match of detections (row, col) to truth holes within half a bore.
    found/missed count complete holes; a detection on no hole is a false positive (one on a
    border-cut hole is neither); errors are of the complete holes found."""
    used, errs = set(), []
    for t in truth:
        if not t.complete:
            continue
        d = [(np.hypot(r - t.row_px, c - t.col_px), j) for j, (r, c) in enumerate(centres) if j not in used]
        d = [x for x in d if x[0] < 0.5 * t.bore_px]
        if d:
            e, j = min(d)
            used.add(j)
            errs.append(e)
    fp = 0
    for j, (r, c) in enumerate(centres):
        if j in used:
            continue
        if not any(np.hypot(r - t.row_px, c - t.col_px) < 0.5 * t.countersink_px for t in truth if not t.complete):
            fp += 1
    n = sum(t.complete for t in truth)
    return {"found": len(errs), "missed": n - len(errs), "fp": fp, "n": n, "errs": np.array(errs)}


def tune(frames, s, blurs):
    """Grid search on the tuning frames: most (found - false positives), then lowest centre
    RMS, then least time. Each frame is blurred once per blur."""
    best = None
    for blur in blurs:
        g = [(BLURS[blur](_grey(img)), truth) for img, truth in frames]
        for p1, p2, dp in itertools.product(GRID["param1"], GRID["param2"], GRID["dp"]):
            good, errs, t_sum = 0, [], 0.0
            for gi, truth in g:
                t0 = time.perf_counter()
                c = cv2.HoughCircles(gi, cv2.HOUGH_GRADIENT, dp=dp, param1=p1, param2=p2, **hough_geometry(s))
                t_sum += time.perf_counter() - t0
                r = score(truth, [] if c is None else [(float(y), float(x)) for x, y, _ in c[0]])
                good += r["found"] - r["fp"]
                errs.append(r["errs"])
            e = np.concatenate(errs)
            rms = float(np.sqrt(np.mean(e ** 2))) if len(e) else np.inf
            key = (-good, rms, t_sum)
            if best is None or key < best[0]:
                best = (key, dict(blur=blur, param1=p1, param2=p2, dp=dp))
    return best[1]


def best_time(fn, reps):
    best, out = np.inf, None
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="three conditions, two tuning frames, two blurs")
    ap.add_argument("--frames", type=int, default=1, help="scored frames per condition (seeds 100 + i + 10 k)")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    print(checkout_line("perception"))
    print(load_line() + " (times are comparable only as ratios within this run)")
    reps = 2 if args.quick else 3
    cases = dict(list(CASES.items())[:2] + [list(CASES.items())[3]]) if args.quick else CASES
    tune_cases = dict(list(CASES.items())[:2]) if args.quick else CASES
    blurs = QUICK_BLURS if args.quick else tuple(BLURS)
    rows, summary = [], {}
    for label, shape, s, n in SCALES:
        t0 = time.perf_counter()
        tuning = [frame(shape, s, n, kw, 900 + list(CASES).index(name)) for name, kw in tune_cases.items()]
        prm = tune(tuning, s, blurs)
        print(f"\n{label}: HoughCircles tuned on {len(tuning)} separate frames ({', '.join(tune_cases)}; seeds 900+) "
              f"in {time.perf_counter() - t0:.0f} s: {prm['blur']}, param1 {prm['param1']}, param2 {prm['param2']}, "
              f"dp {prm['dp']}, radius {hough_geometry(s)['minRadius']}-{hough_geometry(s)['maxRadius']} px, "
              f"minDist {hough_geometry(s)['minDist']:.0f} px")
        print(f"{'condition':<28} {'holes':>5} | {'detect: found':>13} {'fp':>3} {'rms px':>7} {'max px':>7} {'size':>5} "
              f"{'ms':>7} | {'hough: found':>12} {'fp':>4} {'rms px':>7} {'max px':>7} {'ms':>7} | {'ratio':>6}")
        for (name, kw), k in itertools.product(cases.items(), range(args.frames)):
            # seed from the condition's place in CASES: --quick scores the same frames
            img, truth = frame(shape, s, n, kw, 100 + list(CASES).index(name) + 10 * k)
            if k:
                name = f"{name} #{k + 1}"
            # interleaved, best of reps: a load change hits both alike
            t_det = t_h = np.inf
            for _ in range(reps):
                td, det = best_time(lambda: detect_holes(img, mm_per_px=s), 1)
                th, hc = best_time(lambda: hough(img, s, **prm), 1)
                t_det, t_h = min(t_det, td), min(t_h, th)
            rd = score(truth, [(h.row_px, h.col_px) for h in det])
            rh = score(truth, hc)
            sizes = 0
            for t in truth:
                if t.complete:
                    m = [h for h in det if np.hypot(h.row_px - t.row_px, h.col_px - t.col_px) < 0.5 * t.bore_px]
                    sizes += bool(m) and m[0].size == t.size
            row = {"frame": label, "condition": name, "holes": rd["n"],
                   "detect": {"found": rd["found"], "fp": rd["fp"], "rms_px": _rms(rd["errs"]), "max_px": _max(rd["errs"]),
                              "size_right": int(sizes), "ms": 1e3 * t_det},
                   "hough": {"found": rh["found"], "fp": rh["fp"], "rms_px": _rms(rh["errs"]), "max_px": _max(rh["errs"]),
                             "ms": 1e3 * t_h, "params": prm},
                   "ratio": t_h / t_det, "errs_detect": rd["errs"].tolist(), "errs_hough": rh["errs"].tolist()}
            rows.append(row)
            d, h = row["detect"], row["hough"]
            print(f"{name:<28} {rd['n']:>5} | {d['found']:>10}/{rd['n']:<2} {d['fp']:>3} {d['rms_px']:7.4f} {d['max_px']:7.4f} "
                  f"{sizes:>2}/{rd['n']:<2} {d['ms']:7.1f} | {h['found']:>9}/{rd['n']:<2} {h['fp']:>4} {h['rms_px']:7.3f} "
                  f"{h['max_px']:7.3f} {h['ms']:7.1f} | {row['ratio']:6.2f}")
        sel = [r for r in rows if r["frame"] == label]
        summary[label] = _summary(sel)
    print()
    for label, sm in summary.items():
        print(f"{label}: detect_holes found {sm['det_found']}/{sm['n']} (fp {sm['det_fp']}), centre rms {sm['det_rms']:.4f} px, "
              f"max {sm['det_max']:.4f} px; tuned Hough found {sm['h_found']}/{sm['n']} (fp {sm['h_fp']}), rms "
              f"{sm['h_rms']:.3f} px, max {sm['h_max']:.3f} px; detect {sm['det_ms_lo']:.0f}-{sm['det_ms_hi']:.0f} ms per frame; "
              f"Hough/detect time {sm['ratio_lo']:.2f}-{sm['ratio_hi']:.2f}")
        acc = f"detect_holes is {sm['h_rms'] / sm['det_rms']:.0f}x more accurate and also gives sizes and rims"
        if sm["ratio_hi"] < 1.0:
            print(f"  -> at {label} the tuned Hough is FASTER than detect_holes on every frame (by "
                  f"{1.0 / sm['ratio_hi']:.1f}-{1.0 / sm['ratio_lo']:.1f}x); {acc}")
        elif sm["ratio_lo"] < 1.0:
            print(f"  -> at {label} the tuned Hough is faster on some frames (ratio {sm['ratio_lo']:.2f}-"
                  f"{sm['ratio_hi']:.2f}): detect_holes has no reliable speed advantage here; {acc}")
        if sm["det_found"] < sm["n"] or sm["det_fp"]:
            print(f"  -> detect_holes MISSED {sm['n'] - sm['det_found']} and falsely found {sm['det_fp']} at {label}")
    (bench_out("detect") / "detect.json").write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))
    return 0


def _rms(e):
    return float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan")


def _max(e):
    return float(e.max()) if len(e) else float("nan")


def _summary(sel):
    ed = np.concatenate([np.array(r["errs_detect"]) for r in sel])
    eh = np.concatenate([np.array(r["errs_hough"]) for r in sel])
    return {"n": sum(r["holes"] for r in sel), "det_found": sum(r["detect"]["found"] for r in sel),
            "det_fp": sum(r["detect"]["fp"] for r in sel), "det_rms": _rms(ed), "det_max": _max(ed),
            "h_found": sum(r["hough"]["found"] for r in sel), "h_fp": sum(r["hough"]["fp"] for r in sel),
            "h_rms": _rms(eh), "h_max": _max(eh), "ratio_lo": min(r["ratio"] for r in sel),
            "ratio_hi": max(r["ratio"] for r in sel), "det_ms_lo": min(r["detect"]["ms"] for r in sel),
            "det_ms_hi": max(r["detect"]["ms"] for r in sel)}


if __name__ == "__main__":
    sys.exit(main())
