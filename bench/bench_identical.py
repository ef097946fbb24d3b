"""Speed-ups with results identical: the same runs on this checkout and on another one (the
code before), compared record by record -- ``report.json``, ``log.jsonl`` and every curve CSV
parsed and compared with exact float equality, all keys but the machine's clock.

Each run is a child process (``run_simulation`` without playback or plots, which write
nothing that is compared); its CPU time comes from ``resource.getrusage``, so the ratio of the
two checkouts' CPU is printed beside the verdict. ``--old-runs DIR`` compares against runs
already made (e.g. by an earlier call with ``--keep``), without re-running the old checkout.

    python bench/bench_identical.py --old /path/to/old/checkout
    python bench/bench_identical.py --runs fast:2 --old-runs out/bench/identical/<stamp>/old
    python bench/bench_identical.py [--quick]     # no other checkout: each run twice on this one

Without ``--old`` / ``--old-runs`` (as ``make bench`` calls it) every run is made twice on this
checkout: the same scenario and seed must give the same run whatever the machine's load.

Exit status 0 only when every compared file is identical.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, bench_out, checkout_line, run_child  # noqa: E402

RUNS = ("fast:2", "unfixtured_fast:2", "faults:3")
# the only fields that depend on the machine's clock (cell.report.WALL_KEYS and the summary's)
CLOCK_KEYS = {"logged_at", "wall_s", "wall_time_s", "build_time_s", "real_time_factor", "started", "elapsed_s"}
CODE = ("import io, contextlib, sys; from cell.simulate import run_simulation; sink = io.StringIO()\n"
        "with contextlib.redirect_stdout(sink):\n"
        "    run_simulation(sys.argv[1], sys.argv[2], playback=False, plots=False, progress=False, max_holes=int(sys.argv[3]),"
        " stream=sink)\n")


def run(checkout: Path, scenario: str, holes: int, out: Path) -> float:
    """One run of ``checkout`` into ``out``; its CPU seconds."""
    _, _, cpu = run_child(checkout, ["-c", CODE, scenario, str(out), str(holes)], f"{checkout}: {scenario}",
                          OPENBLAS_NUM_THREADS="1")
    return cpu


def diff(a, b, path="", out=None, limit=20):
    """Every difference between two parsed JSON values (exact: floats compared with ==, NaN
    equal to NaN), clock keys skipped; returns the list of 'path: a != b' lines."""
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if k in CLOCK_KEYS:
                continue
            if k not in a or k not in b:
                out.append(f"{path}/{k}: only in {'new' if k in a else 'old'}")
                continue
            diff(a[k], b[k], f"{path}/{k}", out, limit)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
        for k, (x, y) in enumerate(zip(a, b)):
            diff(x, y, f"{path}[{k}]", out, limit)
    elif isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        pass
    elif type(a) is not type(b) or a != b:
        out.append(f"{path}: {a!r} != {b!r}")
    return out


def compare_runs(new: Path, old: Path) -> list:
    """Differences between two run folders: report.json, each log.jsonl line, each curve."""
    probs = diff(json.loads((new / "report.json").read_text()), json.loads((old / "report.json").read_text()), "report")
    la = [json.loads(x) for x in (new / "log.jsonl").read_text().splitlines() if x.strip()]
    lb = [json.loads(x) for x in (old / "log.jsonl").read_text().splitlines() if x.strip()]
    probs += diff(la, lb, "log")
    ca = sorted(p.name for p in (new / "curves").glob("*.csv")) if (new / "curves").is_dir() else []
    cb = sorted(p.name for p in (old / "curves").glob("*.csv")) if (old / "curves").is_dir() else []
    if ca != cb:
        probs.append(f"curves: {ca} != {cb}")
    for name in set(ca) & set(cb):
        if (new / "curves" / name).read_bytes() != (old / "curves" / name).read_bytes():
            probs.append(f"curves/{name} differs")
    return probs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default=",".join(RUNS), help="scenario:holes,... (default: %(default)s)")
    ap.add_argument("--old", metavar="DIR", help="the other checkout (run in the same call)")
    ap.add_argument("--old-runs", metavar="DIR", help="compare against the run folders <DIR>/<scenario> made before")
    ap.add_argument("--quick", action="store_true", help="fast:2 only")
    args = ap.parse_args(argv)
    if args.quick and args.runs == ",".join(RUNS):
        args.runs = "fast:2"
    twice = not (args.old or args.old_runs)
    if twice:
        print("no other checkout given: each run twice on this one (reproducibility)")
    tmp = bench_out("identical", fresh=True)
    print(checkout_line("cell"))
    print(f"runs in {tmp}")
    bad = 0
    for item in args.runs.split(","):
        scen, holes = item.split(":")
        new = tmp / "new" / scen
        cpu_new = run(REPO, scen, int(holes), new)
        cpu_old = None
        if args.old_runs:
            old = Path(args.old_runs) / scen
        elif twice:
            old = tmp / "again" / scen
            cpu_old = run(REPO, scen, int(holes), old)
        else:
            old = tmp / "old" / scen
            cpu_old = run(Path(args.old).resolve(), scen, int(holes), old)
        probs = compare_runs(new, old)
        bad += bool(probs)
        ratio = (f", CPU {cpu_new:.1f} / {cpu_old:.1f} s (first / second run)" if twice else
                 f", old / new CPU {cpu_old:.1f} / {cpu_new:.1f} s = {cpu_old / cpu_new:.2f}x" if cpu_old else f", CPU {cpu_new:.1f} s")
        print(f"{scen} ({holes} holes): {'IDENTICAL' if not probs else f'{len(probs)}+ DIFFERENCES'}{ratio}", flush=True)
        for p in probs:
            print(f"    {p}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
