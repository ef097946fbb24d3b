"""Photos: exact ILP vs the paper's overlapping grid and the greedy cover, with solve times,
at 50/150/300/1000 holes on uniform, clustered and edge-heavy panels (500 x 200 mm).

Imports the checkout it sits in; the table also goes to out/bench_layout.txt."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Tee, bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

from planning.job import DEFAULT_FOV_MM  # noqa: E402
from planning.panel_generators import GENERATORS  # noqa: E402
from planning.subarea_layout import subarea_layout  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--node-limit", type=int, default=None,
                    help="branch-and-bound nodes per independent group (default: the planner's)")
    ap.add_argument("--time-limit", type=float, default=None, help="deprecated: mapped to a node budget")
    args = ap.parse_args(argv)
    out = Tee(bench_out("layout") / "bench_layout.txt")
    out(checkout_line("planning"))
    out(load_line() + " (times are comparable only as ratios within this run)")
    sizes = (50, 150) if args.quick else (50, 150, 300, 1000)
    out(f"FOV {DEFAULT_FOV_MM[0]:.1f} x {DEFAULT_FOV_MM[1]:.1f} mm, margin 1 mm")
    out(f"{'holes':>5} {'layout':>9} {'ILP':>4} {'bound':>5} {'opt':>4} {'t_ILP s':>8} {'grid':>5} {'greedy':>6} "
          f"{'t_greedy':>8} {'ILP/grid':>8} {'ILP/greedy':>10} {'cands':>6} {'amb max':>7}")
    for n in sizes:
        for name, gen in GENERATORS.items():
            p = gen(n, seed=1)
            t = time.perf_counter()
            ilp = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "ilp", time_limit_s=args.time_limit, node_limit=args.node_limit)
            t_ilp = time.perf_counter() - t
            t = time.perf_counter()
            gr = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "greedy")
            t_gr = time.perf_counter() - t
            grid = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "grid")
            amb = max(ph.ambiguity for ph in ilp.photos)
            out(f"{n:>5} {name:>9} {ilp.n_photos:>4} {ilp.lower_bound:>5} {str(ilp.optimal)[0]:>4} {t_ilp:>8.3f} "
                  f"{grid.n_photos:>5} {gr.n_photos:>6} {t_gr:>8.3f} {ilp.n_photos / grid.n_photos:>8.2f} "
                  f"{ilp.n_photos / gr.n_photos:>10.2f} {ilp.n_candidates:>6} {amb:>7.2f}")
    out(f"(times: wall seconds on a shared machine, load {os.getloadavg()[0]:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
