"""Photos: exact ILP vs the paper's overlapping grid and the greedy cover, with solve times,
at 50/150/300/1000 holes on uniform, clustered and edge-heavy panels (500 x 200 mm)."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

from planning.job import DEFAULT_FOV_MM  # noqa: E402
from planning.panel_generators import GENERATORS  # noqa: E402
from planning.subarea_layout import subarea_layout  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--time-limit", type=float, default=10.0, help="ILP time limit for > 300 holes")
    args = ap.parse_args(argv)
    sizes = (50, 150) if args.quick else (50, 150, 300, 1000)
    print(checkout_line("planning"))
    print(load_line() + " (times are comparable only as ratios within this run)")
    rows = []
    print(f"FOV {DEFAULT_FOV_MM[0]:.1f} x {DEFAULT_FOV_MM[1]:.1f} mm, margin 1 mm")
    print(f"{'holes':>5} {'layout':>9} {'ILP':>4} {'bound':>5} {'opt':>4} {'t_ILP s':>8} {'grid':>5} {'greedy':>6} "
          f"{'t_greedy':>8} {'ILP/grid':>8} {'ILP/greedy':>10} {'cands':>6} {'amb max':>7}")
    for n in sizes:
        for name, gen in GENERATORS.items():
            p = gen(n, seed=1)
            limit = 2.0 if n <= 300 else args.time_limit
            t = time.perf_counter()
            ilp = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "ilp", time_limit_s=limit)
            t_ilp = time.perf_counter() - t
            t = time.perf_counter()
            gr = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "greedy")
            t_gr = time.perf_counter() - t
            grid = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "grid")
            amb = max(ph.ambiguity for ph in ilp.photos)
            rows.append({"holes": n, "layout": name, "ilp": ilp.n_photos, "bound": ilp.lower_bound, "optimal": ilp.optimal,
                         "t_ilp_s": t_ilp, "grid": grid.n_photos, "greedy": gr.n_photos, "t_greedy_s": t_gr,
                         "candidates": ilp.n_candidates, "ambiguity_max": amb})
            print(f"{n:>5} {name:>9} {ilp.n_photos:>4} {ilp.lower_bound:>5} {str(ilp.optimal)[0]:>4} {t_ilp:>8.3f} "
                  f"{grid.n_photos:>5} {gr.n_photos:>6} {t_gr:>8.3f} {ilp.n_photos / grid.n_photos:>8.2f} "
                  f"{ilp.n_photos / gr.n_photos:>10.2f} {ilp.n_candidates:>6} {amb:>7.2f}")
    (bench_out("layout") / "layout.json").write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
