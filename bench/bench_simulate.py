"""Whole-cell simulation speed: simulated cycle time against wall-clock time (the real-time
factor RTF = sim / wall; > 1 is faster than real time) for the paper plate (``default``, the
full 10 MP camera) and the dense panel, plus a cProfile of one short run so the hot spots
are visible.

``--quick`` runs 3 holes of each; the full run does every hole (the whole default run, the
issue's "faster than real time" goal). Wall time is split into the diagram build, the run up
to the first screw (framing, calibration, plan, first photo) and the per-hole steady state.
"""
from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import pstats
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import bench_out, checkout_line, load_line  # noqa: E402  (puts this checkout first)

from cell.simulate import LOG, read_log, run_simulation  # noqa: E402

CASES = (("paper plate", "default"), ("dense panel", "dense40"))


def timed_run(scenario: str, max_holes: int | None, out: Path) -> dict:
    """One run without playback or plots (what the bench measures is the cell simulation)."""
    sink = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(sink):
        report = run_simulation(scenario, out, playback=False, plots=False, progress=False,
                                max_holes=max_holes, stream=sink)
    total_wall = time.perf_counter() - t0
    s = report["summary"]
    holes = [r for r in read_log(out / LOG, warn=lambda m: None) if r.get("type") == "hole"]
    steady_wall = [r["timings"]["wall_s"] for r in holes[1:]]
    steady_sim = [r["timings"]["cycle_s"] for r in holes[1:] if r["timings"].get("cycle_s")]
    first_wall = holes[0]["timings"]["wall_s"] if holes else float("nan")
    return {"scenario": scenario, "holes": len(holes), "ok": s["ok"], "sim_s": s["sim_time_s"], "wall_s": total_wall,
            "build_s": s["build_time_s"], "to_first_hole_wall_s": first_wall,
            "hole_wall_s": sum(steady_wall) / len(steady_wall) if steady_wall else float("nan"),
            "hole_sim_s": sum(steady_sim) / len(steady_sim) if steady_sim else float("nan"),
            "rtf": s["sim_time_s"] / total_wall, "rtf_loop": s["real_time_factor"], "error": s.get("error")}


def profile_run(scenario: str, max_holes: int, out: Path, top: int = 15) -> str:
    prof = cProfile.Profile()
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink):
        prof.enable()
        run_simulation(scenario, out, playback=False, plots=False, progress=False, max_holes=max_holes, stream=sink)
        prof.disable()
    text = io.StringIO()
    st = pstats.Stats(prof, stream=text).strip_dirs()
    st.sort_stats("cumulative").print_stats(top)
    text.write("\n--- by own time (tottime) ---\n")
    st.sort_stats("tottime").print_stats(10)
    text.write("\n--- who calls the top 3 by own time ---\n")
    st.print_callers(3)
    lines = [ln for ln in text.getvalue().splitlines() if ln.strip() and not ln.startswith("   Ordered by")]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 holes per panel")
    ap.add_argument("--max-holes", type=int, default=None, help="holes per panel (default: 3 quick, all full)")
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON (always written to the run folder)")
    args = ap.parse_args(argv)
    max_holes = args.max_holes if args.max_holes is not None else (3 if args.quick else None)
    rows = []
    tmp = bench_out("simulate", fresh=True)   # the runs' records are kept: out/bench/simulate/<stamp>/
    print(checkout_line("cell"))
    print(load_line())
    print(f"runs in {tmp}")
    for label, scen in CASES:
        r = timed_run(scen, max_holes, Path(tmp) / scen)
        r["label"] = label
        rows.append(r)
        print(f"  ran {label} ({scen}): {r['holes']} holes, {r['wall_s']:.0f} s wall", flush=True)
    print(f"\nWhole-cell simulation speed ({'quick: ' if args.quick else ''}{max_holes or 'all'} holes per panel; "
          "RTF = simulated / wall-clock time, > 1 = faster than real time)")
    head = (f"{'panel':<12} {'scenario':<9} {'holes':>5} {'ok':>3} {'sim s':>7} {'wall s':>7} {'RTF':>5} "
            f"{'build s':>7} {'1st hole wall s':>15} {'s/hole sim':>10} {'s/hole wall':>11} {'hole RTF':>8}")
    print(head)
    print("-" * len(head))
    for r in rows:
        hole_rtf = r["hole_sim_s"] / r["hole_wall_s"] if r["hole_wall_s"] == r["hole_wall_s"] and r["hole_wall_s"] > 0 else float("nan")
        print(f"{r['label']:<12} {r['scenario']:<9} {r['holes']:>5} {r['ok']:>3} {r['sim_s']:>7.1f} {r['wall_s']:>7.1f} "
              f"{r['rtf']:>5.2f} {r['build_s']:>7.1f} {r['to_first_hole_wall_s']:>15.1f} {r['hole_sim_s']:>10.2f} "
              f"{r['hole_wall_s']:>11.2f} {hole_rtf:>8.2f}" + (f"  stopped: {r['error']}" if r["error"] else ""))
    print("(1st hole wall s: framing, nine-point and offset calibration, plan and the first screw; "
          "s/hole: the steady state after it)")
    (tmp / "rows.json").write_text(json.dumps(rows, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    if not args.no_profile:
        scen, n = CASES[0][1], 1
        print(f"\nProfile: {scen}, {n} hole (cProfile, top 15 by cumulative time)")
        print(profile_run(scen, n, Path(tmp) / "profile"))
    return 0 if all(r["holes"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
