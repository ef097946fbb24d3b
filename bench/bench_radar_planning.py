"""Planning at radar scale: photo layout for 5,000 holes (proven gap), screw order for 10,000
holes against LKH-3, and memory per hole at several sizes.

Layout: the ILP planner (independent groups, tiles + re-optimisation, certified LP bound) on
radar plates (a lattice of module footprints, border screws, a few random holes) at 5,000
holes, and, for honesty, on the clustered and uniform generators at the same hole density
(2,000 holes: at 5,000 they take minutes and the gap is far above 1 %); beside the paper's
grid and the greedy cover measured in the same run. Tour: ``solve_tour_xy`` (coordinates, no
matrix) against LKH-3 (elkai's LKH-3.0.8, one run, ``LKH_PARAMS``; cached in bench/lkh_reference.json
with its binary, parameters, date and load unless ``--lkh`` recomputes it) and the paper's row-by-row order.
Memory: peak RSS of one planning call in a fresh process above the RSS just before it, per hole.

Every algorithm runs on a deterministic work budget (nodes, kicks); the times printed are CPU
seconds of this process (all threads) and wall seconds, both as measured on a shared machine.
Outputs: out/bench_radar_planning.json (and the printed tables).

    python bench/bench_radar_planning.py [--quick] [--no-lkh | --lkh] [--part layout|tour|memory ...]
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from planning import layout_large as LL  # noqa: E402
from planning.job import DEFAULT_FOV_MM  # noqa: E402
from planning.panel_generators import clustered_panel, radar_panel, uniform_panel  # noqa: E402
from planning.sequence import row_by_row  # noqa: E402
from planning.subarea_layout import subarea_layout  # noqa: E402
from planning.tsp import default_kicks, solve_tour_xy, tour_length_xy  # noqa: E402

OUT = ROOT / "out"


def _clock():
    return time.process_time(), time.perf_counter()


def _since(t):
    c, w = _clock()
    return c - t[0], w - t[1]


def layout_panel(kind, n, seed):
    if kind == "radar":
        return radar_panel(n, seed=seed)
    # the same hole density as the radar plate of that size (about 1 hole per 170 mm^2)
    side = np.sqrt(n * 170.0 / 1.5)
    W, H = round(1.5 * side), round(side)
    if kind == "clustered":
        return clustered_panel(n, W, H, seed=seed, n_clusters=max(2, n // 25))
    return uniform_panel(n, W, H, seed=seed)


def bench_layout(n, kinds, seeds, rows):
    print(f"\nPhoto layout, {n} holes, FOV {DEFAULT_FOV_MM[0]:.1f} x {DEFAULT_FOV_MM[1]:.1f} mm, margin 1 mm "
          f"(CPU s = this process, all threads; wall s on the shared machine)")
    print(f"{'panel':>10} {'seed':>4} {'plate mm':>11} {'photos':>6} {'bound':>5} {'gap %':>6} {'CPU s':>6} {'wall s':>6} "
          f"{'grid':>5} {'greedy':>6} {'ILP/grid':>8} {'ILP/greedy':>10} {'before':>6} {'gap %':>6} {'CPU s':>7}  groups "
          f"(before: the last release, without the photo neighbourhoods)")
    for kind in kinds:
        for seed in seeds:
            p = layout_panel(kind, n, seed)
            t = _clock()
            lay = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "ilp")
            cpu, wall = _since(t)
            # the baseline in the same run: the last release's large-group path (tiles among the LP's
            # candidates, 800 then 1000 holes, without the photo neighbourhoods)
            keep = LL.NEIGHBOUR_REOPTIMISE, LL.TILE_PORTFOLIO
            LL.NEIGHBOUR_REOPTIMISE, LL.TILE_PORTFOLIO = False, (1000,)
            try:
                t = _clock()
                old = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "ilp")
                cpu_old, _ = _since(t)
            finally:
                LL.NEIGHBOUR_REOPTIMISE, LL.TILE_PORTFOLIO = keep
            grid = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "grid")
            greedy = subarea_layout(p, DEFAULT_FOV_MM, 1.0, "greedy")
            row = {"panel": kind, "seed": seed, "holes": len(p.holes), "plate_mm": [p.width_mm, p.height_mm],
                   "photos": lay.n_photos, "lower_bound": lay.lower_bound, "gap": lay.gap, "cpu_s": cpu,
                   "wall_s": wall, "grid_photos": grid.n_photos, "greedy_photos": greedy.n_photos,
                   "solver": lay.info.get("solver", ""), "previous_photos": old.n_photos, "previous_gap": old.gap,
                   "previous_cpu_s": cpu_old}
            rows.append(row)
            print(f"{kind:>10} {seed:>4} {p.width_mm:>5.0f}x{p.height_mm:<5.0f} {lay.n_photos:>6} {lay.lower_bound:>5} "
                  f"{100 * lay.gap:>6.2f} {cpu:>6.2f} {wall:>6.2f} {grid.n_photos:>5} {greedy.n_photos:>6} "
                  f"{lay.n_photos / grid.n_photos:>8.3f} {lay.n_photos / greedy.n_photos:>10.3f} "
                  f"{old.n_photos:>6} {100 * old.gap:>6.2f} {cpu_old:>7.2f}  {row['solver']}",
                  flush=True)


LKH_PARAMS = {"RUNS": 1, "MAX_TRIALS": 1000, "CANDIDATE_SET_TYPE": "POPMUSIC", "INITIAL_PERIOD": 1000, "SEED": 1}
LKH_CACHE = ROOT / "bench" / "lkh_reference.json"


def _lkh_binary():
    import elkai
    from importlib.metadata import version

    return f"elkai {version('elkai')} (LKH-3.0.8 compiled in), in-process"


def lkh_tour(P, params=None):
    """LKH-3 through elkai's LKH entry point with explicit parameters (one run, a bounded trial
    budget; POPMUSIC candidates: LKH's default alpha candidates need an O(n^2) subgradient
    ascent that did not finish in 15 CPU minutes at 10,000 points). Coordinates in micrometres
    (EUC_2D rounds distances to integers)."""
    from elkai import _elkai

    params = {**LKH_PARAMS, **(params or {})}
    par = "".join(f"{k} = {v}\n" for k, v in params.items()) + "PROBLEM_FILE = :stdin:\n"
    prob = (f"TYPE : TSP\nDIMENSION : {len(P)}\nEDGE_WEIGHT_TYPE : EUC_2D\nNODE_COORD_SECTION\n"
            + "".join(f"{i + 1} {x * 1000:.0f} {y * 1000:.0f}\n" for i, (x, y) in enumerate(P)))
    return np.asarray(_elkai.solve_problem(par, prob), dtype=int) - 1


def _panel_key(kind, P):
    import hashlib

    return f"{kind}-{len(P)}-{hashlib.sha1(np.ascontiguousarray(np.round(P, 6)).tobytes()).hexdigest()[:12]}"


def lkh_reference(kind, P, recompute):
    """LKH-3's tour length for this panel: recomputed (and appended to ``LKH_CACHE`` with the
    binary, parameters, date and load) when ``recompute``, else the latest cached record,
    labelled as cached; None if neither. Records are only appended, never replaced."""
    key = _panel_key(kind, P)
    cache = json.loads(LKH_CACHE.read_text()) if LKH_CACHE.exists() else {}
    if not recompute:
        return cache[key][-1] if cache.get(key) else None
    load = os.getloadavg()[0]
    t = _clock()
    L = tour_length_xy(P, lkh_tour(P))
    cpu, wall = _since(t)
    rec = {"lkh_mm": L, "cpu_s": cpu, "wall_s": wall, "params": LKH_PARAMS, "binary": _lkh_binary(),
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "load_average": load, "source": "cached"}
    store_lkh_reference(key, rec)
    return {**rec, "source": "computed"}


def store_lkh_reference(key, rec):
    """Append one LKH record to ``LKH_CACHE`` (atomic rename, fsynced)."""
    cache = json.loads(LKH_CACHE.read_text()) if LKH_CACHE.exists() else {}
    cache.setdefault(key, []).append(rec)
    tmp = LKH_CACHE.with_suffix(".tmp")
    with open(tmp, "w") as f:
        f.write(json.dumps(cache, indent=1, sort_keys=True) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, LKH_CACHE)


def bench_tour(n, seeds, lkh_mode, rows, kinds=("radar", "uniform")):
    """lkh_mode: "cached" (read ``LKH_CACHE``), "recompute" or "off"."""
    try:
        import elkai  # noqa: F401
    except ImportError:
        if lkh_mode == "recompute":
            print("elkai (LKH-3) is not importable: install the bench extras; LKH recomputation skipped")
            lkh_mode = "cached"
    print(f"\nScrew order, {n} holes, Euclidean closed tour (mm); ours: {default_kicks(n)} kicks (default budget); "
          f"LKH-3: {' '.join(f'{k}={v}' for k, v in LKH_PARAMS.items())} ({lkh_mode})")
    print(f"{'panel':>8} {'seed':>4} {'ours mm':>10} {'CPU s':>6} {'wall s':>6} {'LKH-3 mm':>10} {'CPU s':>7} "
          f"{'wall s':>7} {'vs LKH %':>8} {'rows mm':>10} {'vs rows %':>9}  LKH source")
    for kind in kinds:
        for seed in seeds:
            P = layout_panel(kind, n, seed).xy()
            t = _clock()
            tour, L = solve_tour_xy(P, seed=seed)
            cpu, wall = _since(t)
            assert sorted(tour) == list(range(len(P)))
            base = tour_length_xy(P, row_by_row(P, 5.0))
            ref = None if lkh_mode == "off" else lkh_reference(kind, P, lkh_mode == "recompute")
            nan = float("nan")
            lkh_mm, lkh_cpu, lkh_wall = (ref["lkh_mm"], ref["cpu_s"], ref["wall_s"]) if ref else (nan, nan, nan)
            label = (f"{ref['source']}: {ref['binary']}, {ref['date']}, load {ref['load_average']:.1f}" if ref
                     else ("not run" if lkh_mode == "off" else "no cached reference (run with --lkh)"))
            rows.append({"panel": kind, "seed": seed, "holes": len(P), "ours_mm": L, "cpu_s": cpu, "wall_s": wall,
                         "lkh_mm": lkh_mm, "lkh_cpu_s": lkh_cpu, "lkh_wall_s": lkh_wall, "rows_mm": base,
                         "lkh": ref})
            print(f"{kind:>8} {seed:>4} {L:>10.1f} {cpu:>6.2f} {wall:>6.2f} {lkh_mm:>10.1f} {lkh_cpu:>7.1f} "
                  f"{lkh_wall:>7.1f} {100 * (L / lkh_mm - 1):>8.2f} {base:>10.1f} {100 * (1 - L / base):>9.1f}  {label}",
                  flush=True)


def _status_kb(field):
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def _reset_peak():
    """Reset the RSS high-water mark (Linux: ``5 > /proc/self/clear_refs``), so the peak that
    follows belongs to the planner, not to the imports or the JIT."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def memory_child(what, n):
    """Run in a fresh process: peak RSS of one planning call above the RSS just before it."""
    P = layout_panel("radar", n, 0)
    if what == "tour":
        solve_tour_xy(P.xy()[:50], iterations=10)          # JIT load, outside the measurement
    else:
        subarea_layout(layout_panel("radar", 300, 1), DEFAULT_FOV_MM, 1.0, "ilp")
    reset = _reset_peak()
    base = _status_kb("VmRSS")
    if what == "tour":
        solve_tour_xy(P.xy(), seed=0)
    else:
        subarea_layout(P, DEFAULT_FOV_MM, 1.0, "ilp")
    print(json.dumps({"what": what, "holes": len(P.holes), "base_kb": base, "peak_kb": _status_kb("VmHWM"),
                      "peak_reset": reset}))


def bench_memory(sizes, rows):
    print("\nMemory: peak RSS of one planning call above the RSS before it (fresh process, after imports and JIT; "
          "radar plates)")
    print(f"{'planner':>8} {'holes':>6} {'extra MB':>9} {'kB/hole':>8}")
    for what, ns in sizes.items():
        for n in ns:
            out = subprocess.run([sys.executable, __file__, "--memory-child", what, str(n)], capture_output=True,
                                 text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
            if out.returncode != 0:
                print(f"{what:>8} {n:>6} failed: {out.stderr.strip().splitlines()[-1:]}")
                continue
            r = json.loads(out.stdout.strip().splitlines()[-1])
            extra = (r["peak_kb"] - r["base_kb"]) / 1024
            rows.append({**r, "extra_mb": extra, "kb_per_hole": 1024 * extra / r["holes"]})
            print(f"{what:>8} {r['holes']:>6} {extra:>9.1f} {1024 * extra / r['holes']:>8.2f}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one seed, 2,000 / 4,000 holes, radar panels only")
    ap.add_argument("--no-lkh", action="store_true", help="no LKH-3 column at all")
    ap.add_argument("--lkh", action="store_true",
                    help=f"recompute LKH-3 (tens of minutes at 10,000 holes on a loaded machine) and store it in "
                         f"{LKH_CACHE.relative_to(ROOT)}; default: read that cache, labelled as cached")
    ap.add_argument("--part", choices=("layout", "tour", "memory"), action="append",
                    help="run only this part (repeatable; default: all three)")
    ap.add_argument("--memory-child", nargs=2, metavar=("WHAT", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_child:
        memory_child(args.memory_child[0], int(args.memory_child[1]))
        return 0
    OUT.mkdir(exist_ok=True)
    solve_tour_xy(np.random.default_rng(0).uniform(0, 100, (60, 2)), iterations=10)     # JIT outside the timings
    subarea_layout(radar_panel(300, seed=1), DEFAULT_FOV_MM, 1.0, "ilp")
    print(f"load average at start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    result = {"layout": [], "tour": [], "memory": [], "command": " ".join([Path(sys.executable).name] + sys.argv)}
    parts = set(args.part or ("layout", "tour", "memory"))
    lkh_mode = "off" if args.no_lkh else ("recompute" if args.lkh else "cached")
    if args.quick:
        if "layout" in parts:
            bench_layout(2000, ("radar",), (0,), result["layout"])
        if "tour" in parts:
            bench_tour(4000, (0,), lkh_mode, result["tour"])
        if "memory" in parts:
            bench_memory({"layout": (500, 2000), "tour": (1000, 4000)}, result["memory"])
    else:
        if "layout" in parts:
            # tile sizes chosen on seeds 0-2; 3, 4 held out before the LP-support restriction (and looked
            # at while it was built); 5-14 held out from it (8, 9 looked at for the portfolio's length);
            # the photo neighbourhoods chosen on 0-14; 15-29 looked at once (with the portfolio); 30-44 never
            bench_layout(5000, ("radar",), tuple(range(45)), result["layout"])
            bench_layout(2000, ("clustered", "uniform"), (0,), result["layout"])
        if "tour" in parts:
            bench_tour(10000, (0,), lkh_mode, result["tour"])
        if "memory" in parts:
            bench_memory({"layout": (1000, 2500, 5000), "tour": (1000, 2500, 5000, 10000)}, result["memory"])
    path = OUT / ("bench_radar_planning.json" if not args.part else f"bench_radar_planning_{'_'.join(sorted(parts))}.json")
    path.write_text(json.dumps(result, indent=1))
    print(f"\nwrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
