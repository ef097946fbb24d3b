"""Fréchet speed: quality.frechet_distance vs similaritymeasures and frechetdist on the same
random-walk curves; per-call overhead at 100x100; nearest-of-8-templates search vs brute force."""
import argparse
import time

import numpy as np

from quality import TemplateIndex, frechet_distance


def _t(fn, reps):
    fn()
    t = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t) / reps


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    n = 1000
    P = np.cumsum(rng.normal(size=(n, 2)), 0)
    Q = np.cumsum(rng.normal(size=(n, 2)), 0)
    ours = _t(lambda: frechet_distance(P, Q), 20 if a.quick else 100)
    rows = [("quality.frechet_distance", n, ours, frechet_distance(P, Q))]
    import similaritymeasures
    m = 300 if a.quick else 1000  # similaritymeasures is O(mn) in Python: smaller side for --quick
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
          f" vs frechetdist: {(fd / k / k) / (rows[4][2] / k / k):.0f}x")
    P1, Q1 = P[:100], Q[:100]
    print(f"per call at 100x100: {_t(lambda: frechet_distance(P1, Q1), 20000 if not a.quick else 2000) * 1e6:.2f} us")
    # nearest of 8 templates, 1000-point curves
    T = [np.cumsum(rng.normal(size=(n, 2)), 0) for _ in range(8)]
    idx = TemplateIndex(T)
    queries = [T[i % 8] + rng.normal(scale=0.5, size=(n, 2)) for i in range(8 if a.quick else 32)]
    t = time.perf_counter()
    brute = [int(np.argmin([frechet_distance(q, x) for x in T])) for q in queries]
    tb = (time.perf_counter() - t) / len(queries)
    idx.nearest(queries[0])
    t = time.perf_counter()
    fast = [idx.nearest(q) for q in queries]
    tf = (time.perf_counter() - t) / len(queries)
    exact = all(f[0] == b for f, b in zip(fast, brute)) and all(
        abs(f[1] - frechet_distance(q, T[f[0]])) < 1e-12 for f, q in zip(fast, queries))
    print(f"nearest-of-8 (1000 pts): brute {tb * 1e3:.3f} ms/query ({1 / tb:.0f} curves/s), "
          f"pruned {tf * 1e3:.3f} ms/query ({1 / tf:.0f} curves/s), speed-up {tb / tf:.1f}x, exact={exact}")


if __name__ == "__main__":
    main()
