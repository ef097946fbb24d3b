"""Screw sequence: tour length against LKH-3 (elkai) and OR-Tools guided local search, and
against the paper's row-by-row order, at 100/500/1000 holes (Euclidean); planning time and
cycle time vs the baseline for a dense panel (ruckig cost, blow-feed and presenter feeders).

Imports the checkout it sits in; the tables also go to out/bench_sequence.txt. Our tours run on
the default kick budget (deterministic); times are wall seconds on a shared machine."""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.distance import cdist

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Tee, bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

from planning.panel_generators import clustered_panel, uniform_panel  # noqa: E402
from planning.sequence import Feeder, row_by_row  # noqa: E402
from planning.tsp import default_kicks, solve_tour, tour_cost  # noqa: E402


def lkh(D, runs=1):
    import elkai

    Di = np.round(D * 1000).astype(int)
    t = elkai.DistanceMatrix(Di.tolist()).solve_tsp(runs=runs)
    return t[:-1] if t[0] == t[-1] else t


def ortools(D, seconds):
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = len(D)
    Di = np.round(D * 1000).astype(np.int64)
    man = pywrapcp.RoutingIndexManager(n, 1, 0)
    r = pywrapcp.RoutingModel(man)
    cb = r.RegisterTransitCallback(lambda i, j: int(Di[man.IndexToNode(i), man.IndexToNode(j)]))
    r.SetArcCostEvaluatorOfAllVehicles(cb)
    prm = pywrapcp.DefaultRoutingSearchParameters()
    prm.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    prm.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    prm.time_limit.FromSeconds(int(seconds))
    sol = r.SolveWithParameters(prm)
    idx, tour = r.Start(0), []
    while not r.IsEnd(idx):
        tour.append(man.IndexToNode(idx))
        idx = sol.Value(r.NextVar(idx))
    return tour


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    print_ = Tee(bench_out("sequence") / "bench_sequence.txt")
    print_(checkout_line("planning"))
    print_(load_line() + " (times are comparable only as ratios within this run)")
    sizes = (100,) if args.quick else (100, 500, 1000)
    seeds = (0,) if args.quick else (0, 1)
    solve_tour(cdist(np.zeros((20, 2)) + np.arange(20)[:, None], np.zeros((20, 2)) + np.arange(20)[:, None]), iterations=10)
    print_(f"Euclidean closed tours, uniform random holes on 500 x 200 mm (lengths in mm); ours: default budget "
           f"({', '.join(f'{default_kicks(n)} kicks at {n}' for n in sizes)})")
    print_(f"{'holes':>5} {'seed':>4} {'ours':>9} {'t s':>5} {'LKH-3':>9} {'t s':>6} {'gap %':>6} "
          f"{'OR-Tools':>9} {'gap %':>6} {'row-by-row':>10} {'vs rows %':>9}")
    for n in sizes:
        for s in seeds:
            P = uniform_panel(n, seed=s).xy()
            D = cdist(P, P)
            t = time.perf_counter()
            _, ours = solve_tour(D, seed=s)
            t_ours = time.perf_counter() - t
            t = time.perf_counter()
            ref = tour_cost(D, lkh(D))
            t_lkh = time.perf_counter() - t
            ort = tour_cost(D, ortools(D, 1 if args.quick else 5))
            base = tour_cost(D, row_by_row(P, 5.0))
            print_(f"{n:>5} {s:>4} {ours:>9.1f} {t_ours:>5.2f} {ref:>9.1f} {t_lkh:>6.1f} {100 * (ours / ref - 1):>6.2f} "
                  f"{ort:>9.1f} {100 * (ort / ref - 1):>6.2f} {base:>10.1f} {100 * (1 - ours / base):>9.1f}")

    from planning.job import plan_job

    n = 150 if args.quick else 400
    panel = clustered_panel(n, seed=2)
    print_(f"\nFull plan, {panel.name} ({n} holes), ruckig move cost")
    print_(f"{'feeder':>9} {'photos':>6} {'grid':>5} {'cycle s':>8} {'baseline s':>10} {'less %':>6} "
          f"{'t layout':>8} {'t IK':>6} {'t seq':>6}")
    sizes_ = sorted({h.size for h in panel.holes})
    for feeder in (Feeder("blow"), Feeder("presenter", {sz: (60.0 + 90 * k, -40.0) for k, sz in enumerate(sizes_)})):
        plan = plan_job(panel, feeder=feeder)
        ts = plan.timing_s
        print_(f"{feeder.kind:>9} {len(plan.photos):>6} {len(plan.baseline_layout.photos):>5} {plan.cycle_time_s:>8.1f} "
              f"{plan.baseline_cycle_time_s:>10.1f} {100 * plan.reduction:>6.1f} {ts['layout']:>8.2f} {ts['ik']:>6.2f} "
              f"{ts['sequence']:>6.2f}")
    print_(f"(wall seconds on a shared machine, load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
