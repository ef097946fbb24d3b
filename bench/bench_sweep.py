"""Sweep scaling on Ray: the same sweep with 1 and with 2 workers, one after the other in one
run, each as ``screwcell sweep`` in its own process with its own embedded Ray (start-up
included: it is part of what a user waits for). Prints both wall times, the speed-up
wall(1) / wall(2) against the issue's target of 1.6, the load average around each run (the
figure means little on a machine other jobs are using), and whether the two sweeps gave the
same result for every configuration (wall times aside).

``--quick``: 4 configurations (arm 0 and 2 mm x plate 0:0 and 3:1) of 1 hole on ``fast``.
Full: 8 configurations (arm 0 2 4 6 mm x plate 0:0 and 5:2) of 2 holes.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1.6
WALL_KEYS = {"wall_time_s", "real_time_factor", "config_wall_s", "worker"}


def run_sweep(workers: int, out: Path, scenario: str, arms, plates, holes: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + (os.pathsep + os.environ["PYTHONPATH"] if os.environ.get("PYTHONPATH") else ""))
    env.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
    cmd = [sys.executable, "-m", "cell.cli", "sweep", "--scenario", scenario, "--arm-error-mm", *arms,
           "--plate-error", *plates, "--max-holes", str(holes), "--workers", str(workers), "--out", str(out)]
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode not in (0, 1):
        sys.stderr.write(p.stderr)
        raise SystemExit(f"bench_sweep: sweep with {workers} worker(s) failed (exit {p.returncode})")
    data = json.loads((out / "sweep.json").read_text())
    cfg_wall = [c["config_wall_s"] for c in data["configs"]]
    return {"workers": workers, "wall_s": wall, "load": (load0, os.getloadavg()[0]), "data": data,
            "config_wall_mean_s": sum(cfg_wall) / len(cfg_wall), "cmd": "screwcell " + " ".join(cmd[3:])}


def comparable(data: dict):
    return [{k: v for k, v in c.items() if k not in WALL_KEYS} for c in data["configs"]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 configurations of 1 hole")
    ap.add_argument("--scenario", default="fast")
    args = ap.parse_args(argv)
    if args.quick:
        arms, plates, holes = ["0", "2"], ["0:0", "3:1"], 1
    else:
        arms, plates, holes = ["0", "2", "4", "6"], ["0:0", "5:2"], 2
    n = len(arms) * len(plates)
    print(f"bench_sweep: {n} configurations of {holes} hole(s) on {args.scenario!r}, {os.cpu_count()} cores; "
          f"1 worker, then 2 workers")
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as d:
        one = run_sweep(1, Path(d) / "w1", args.scenario, arms, plates, holes)
        two = run_sweep(2, Path(d) / "w2", args.scenario, arms, plates, holes)
    same = comparable(one["data"]) == comparable(two["data"])
    print(f"{'workers':>8} {'wall s':>8} {'per config s':>13} {'load before/after':>18}")
    for r in (one, two):
        print(f"{r['workers']:>8} {r['wall_s']:>8.1f} {r['config_wall_mean_s']:>13.1f} "
              f"{r['load'][0]:>8.1f} / {r['load'][1]:<7.1f}")
    ratio = one["wall_s"] / two["wall_s"]
    print(f"speed-up 1 -> 2 workers: {ratio:.2f}x (target >= {TARGET}x: {'met' if ratio >= TARGET else 'NOT met'}"
          f"{'' if max(one['load'] + two['load']) < 1.5 else '; machine loaded by other jobs, see the load average'})")
    print(f"results identical with 1 and 2 workers (wall times aside): {'yes' if same else 'NO'}")
    print(f"each run: {two['cmd']}  (and --workers 1)")
    print(f"reproduce: python bench/bench_sweep.py{' --quick' if args.quick else ''}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
