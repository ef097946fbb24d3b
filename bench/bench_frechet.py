"""Fréchet speed: quality.frechet_distance against similaritymeasures and frechetdist on the same
random-walk curves, the per-call overhead at 100 x 100, and the nearest-of-8-templates search
(``quality.TemplateIndex``) against brute force (8 exact distances, take the least) case by case:
on the real CS351 runs (templates fitted from other runs; good queries, bad queries and unrelated
curves separately) and on random walks from the best case (a template plus small noise) to the
worst (an unrelated curve). Ratio > 1: the pruned search is faster; < 1: it loses.

    python bench/bench_frechet.py [--quick]
"""
from __future__ import annotations

import argparse
import glob
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

from models import tightening_data_dir  # noqa: E402
from quality import TemplateIndex, fit_templates, frechet_distance, read_cs351_json  # noqa: E402

N_TEMPLATES = 8
N_TRAIN = 50                 # the README's "templates from 50 runs" setting
POINTS_PER_PHASE = 150       # global-mode templates of 4 phase scales: 600 points, like a CS351 run


def _t(fn, reps):
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def dp_speed(quick: bool, rng) -> None:
    n = 1000
    P = np.cumsum(rng.normal(size=(n, 2)), 0)
    Q = np.cumsum(rng.normal(size=(n, 2)), 0)
    ours = _t(lambda: frechet_distance(P, Q), 20 if quick else 100)
    rows = [("quality.frechet_distance", n, ours, frechet_distance(P, Q))]
    import similaritymeasures
    m = 300 if quick else 1000  # similaritymeasures is O(mn) in Python: smaller side for --quick
    Ps, Qs = P[:m], Q[:m]
    sm = _t(lambda: similaritymeasures.frechet_dist(Ps, Qs), 1)
    rows.append(("similaritymeasures.frechet_dist", m, sm, similaritymeasures.frechet_dist(Ps, Qs)))
    rows.append(("  (ours on the same size)", m, _t(lambda: frechet_distance(Ps, Qs), 50), frechet_distance(Ps, Qs)))
    import frechetdist
    k = 200  # frechetdist recurses in Python: limited by the recursion depth
    fd = _t(lambda: frechetdist.frdist(P[:k], Q[:k]), 1)
    rows.append(("frechetdist.frdist", k, fd, frechetdist.frdist(P[:k], Q[:k])))
    rows.append(("  (ours on the same size)", k, _t(lambda: frechet_distance(P[:k], Q[:k]), 200), frechet_distance(P[:k], Q[:k])))
    print(f"{'implementation':34s} {'n x n':>10s} {'time':>12s} {'ns/cell':>10s} {'value':>12s}")
    for name, size, t, v in rows:
        print(f"{name:34s} {size:>4d}x{size:<5d} {t * 1e3:10.3f}ms {t / size / size * 1e9:10.3f} {v:12.6f}")
    print(f"speed-up vs similaritymeasures (ns/cell): {(sm / m / m) / (rows[2][2] / m / m):.0f}x;"
          f" vs frechetdist: {(fd / k / k) / (rows[4][2] / k / k):.0f}x  (values agree: "
          f"{abs(rows[1][3] - rows[2][3]) < 1e-9 and abs(rows[3][3] - rows[4][3]) < 1e-9})")
    P1, Q1 = P[:100], Q[:100]
    print(f"per call at 100x100: {_t(lambda: frechet_distance(P1, Q1), 2000 if quick else 20000) * 1e6:.2f} us")


def nearest_case(T: list, queries: list) -> dict:
    """Brute force and the pruned index on the same queries, timed back to back per query (so a
    change of machine load hits both alike): per-query times, and whether the index returned the
    brute-force nearest and its exact distance for every query."""
    idx = TemplateIndex(T)
    idx.nearest(queries[0])
    frechet_distance(queries[0], T[0])            # both compiled before timing
    tb = tf = 0.0
    exact = True
    for q in queries:
        t = time.perf_counter()
        d = [frechet_distance(q, x) for x in T]
        t1 = time.perf_counter()
        k, dk, _ = idx.nearest(q)
        t2 = time.perf_counter()
        tb += t1 - t
        tf += t2 - t1
        exact &= k == int(np.argmin(d)) and abs(dk - min(d)) <= 1e-9 * max(1.0, min(d))
    n = len(queries)
    return {"n": n, "brute_ms": 1e3 * tb / n, "index_ms": 1e3 * tf / n, "ratio": tb / tf, "exact": bool(exact),
            "points": int(np.median([len(q) for q in queries])), "template_points": int(np.median([len(x) for x in T]))}


def real_cases(quick: bool, rng) -> list[tuple[str, dict]]:
    """Templates fitted (global mode: one curve per template) from N_TRAIN CS351 runs; queries
    are other runs, normalised the same way: good (OK) runs, bad (NOK) runs, and unrelated
    curves (random walks spanning the same normalised box)."""
    data = tightening_data_dir()
    files = sorted(glob.glob(f"{data}/*.json")) if data else []
    if not files:
        print("real CS351 runs not found (set SCREWCELL_TIGHTENING_DATA): real-curve cases skipped")
        return []
    curves = [read_cs351_json(f) for f in files]
    y = np.array([c.label for c in curves])
    pick = np.random.default_rng([N_TRAIN, 14])
    train = pick.choice(len(curves), N_TRAIN, replace=False)
    if not (y[train] == "nok").any():
        train[0] = pick.choice(np.nonzero(y == "nok")[0])
    ts = fit_templates([curves[i] for i in train], mode="global", points_per_phase=POINTS_PER_PHASE,
                       max_per_class=N_TEMPLATES)
    # the N_TEMPLATES templates fitted from the most runs (a line keeps a handful per screw type)
    tpl = sorted(ts.templates, key=lambda t: -t.n_train)[:N_TEMPLATES]
    T = [np.ascontiguousarray(t.phases[0]) for t in tpl]
    labels = [t.label for t in tpl]
    norm = ts.normaliser
    print(f"\nreal curves: {len(files)} CS351 runs in {data}; {len(T)} templates (labels "
          f"{', '.join(f'{lab} x{labels.count(lab)}' for lab in sorted(set(labels)))}) fitted in global mode from "
          f"{N_TRAIN} random runs ({len(T[0])} points each); queries are the other runs ({len(norm.transform(curves[0])[0])} points)")
    rest = np.setdiff1d(np.arange(len(curves)), train)
    per = 24 if quick else 120
    good = [i for i in rest if y[i] == "ok"][:per]
    bad = [i for i in rest if y[i] == "nok"][:per]
    Qg = [np.ascontiguousarray(norm.transform(curves[i])[0]) for i in good]
    Qb = [np.ascontiguousarray(norm.transform(curves[i])[0]) for i in bad]
    lo = np.min([q.min(0) for q in Qg], 0)
    hi = np.max([q.max(0) for q in Qg], 0)
    Qu = []
    for _ in range(per):
        w = np.cumsum(rng.normal(size=(len(Qg[0]), 2)), 0)
        w = (w - w.min(0)) / np.maximum(np.ptp(w, 0), 1e-12)
        Qu.append(np.ascontiguousarray(lo + w * (hi - lo)))
    return [(f"CS351 good runs (OK, {len(Qg)})", nearest_case(T, Qg)),
            (f"CS351 bad runs (NOK, {len(Qb)})", nearest_case(T, Qb)),
            (f"unrelated curves ({len(Qu)} random walks in the same box)", nearest_case(T, Qu))]


def random_walk_cases(quick: bool, rng) -> list[tuple[str, dict]]:
    n = 1000
    T = [np.cumsum(rng.normal(size=(n, 2)), 0) for _ in range(N_TEMPLATES)]
    k = 8 if quick else 32
    out = []
    for name, make in (
            ("template + noise 0.5 (the old bench: best case)", lambda i: T[i % 8] + rng.normal(scale=0.5, size=(n, 2))),
            ("template + noise 2.0", lambda i: T[i % 8] + rng.normal(scale=2.0, size=(n, 2))),
            ("template + its own random walk", lambda i: T[i % 8] + np.cumsum(rng.normal(scale=0.3, size=(n, 2)), 0)),
            ("unrelated random walk", lambda i: np.cumsum(rng.normal(size=(n, 2)), 0))):
        out.append((name, nearest_case(T, [make(i) for i in range(k)])))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller sizes and fewer queries")
    a = ap.parse_args(argv)
    print(checkout_line("quality"))
    print(load_line())
    rng = np.random.default_rng(0)
    dp_speed(a.quick, rng)
    rows = real_cases(a.quick, rng)
    print("\nrandom walks, 1000 points, 8 templates:")
    rows += random_walk_cases(a.quick, rng)
    print(f"\nnearest of {N_TEMPLATES} templates: brute force (8 exact distances) vs quality.TemplateIndex, same queries")
    print(f"{'case':58s} {'q/T pts':>9s} {'brute ms':>9s} {'index ms':>9s} {'ratio':>6s} {'exact':>6s}")
    lines = []
    for name, r in rows:
        verdict = "" if r["ratio"] >= 1.0 else "  <- the index LOSES to brute force here"
        line = (f"{name:58s} {r['points']:>4d}/{r['template_points']:<4d} {r['brute_ms']:9.3f} {r['index_ms']:9.3f} {r['ratio']:6.2f} "
                f"{str(r['exact']):>6s}{verdict}")
        print(line)
        lines.append(line)
    (bench_out("frechet") / "nearest.txt").write_text("\n".join(lines) + "\n")
    print("(ratio = brute / index time per query; the verdict pipeline itself compares phase by phase and does not "
          "use TemplateIndex)")
    return 0 if all(r["exact"] for _, r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
