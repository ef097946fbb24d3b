"""Run every ``bench/bench_*.py`` one after another (``--quick`` passed on if given), each
one's output shown as it comes and kept in ``out/bench/logs/<stamp>/<bench>.txt``; exit non-zero
if any of them fails. Every bench imports this checkout (``bench/_common.py``)."""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH_DIR))
from _common import REPO, bench_out, load_line  # noqa: E402


def bench_scripts(pattern: str = "bench_*.py") -> list[Path]:
    return sorted(BENCH_DIR.glob(pattern))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="pass --quick to every bench")
    ap.add_argument("-k", metavar="SUBSTRING", help="only benches whose file name contains this")
    args = ap.parse_args(argv)
    scripts = [p for p in bench_scripts() if not args.k or args.k in p.name]
    if not scripts:
        print("run_all: no bench scripts found", file=sys.stderr)
        return 1
    results = []
    logs = bench_out("logs", fresh=True)
    print(f"run_all: {len(scripts)} benches of {REPO}; {load_line()}; logs in {logs}", flush=True)
    for path in scripts:
        cmd = [sys.executable, "-u", str(path)] + (["--quick"] if args.quick else [])
        print(f"\n===== {path.name}{' --quick' if args.quick else ''} =====", flush=True)
        t0 = time.perf_counter()
        with open(logs / f"{path.stem}.txt", "w", encoding="utf-8") as log:
            proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                    env=dict(os.environ, PYTHONPATH=os.pathsep.join(
                                        [str(REPO)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])))
            for line in proc.stdout:
                sys.stdout.write(line)
                sys.stdout.flush()
                log.write(line)
            rc = proc.wait()
        dt = time.perf_counter() - t0
        results.append((path.name, rc, dt))
        print(f"===== {path.name}: {'ok' if rc == 0 else f'FAILED (exit {rc})'} in {dt:.0f} s =====", flush=True)
    print("\nbench summary")
    for name, rc, dt in results:
        print(f"  {name:<32} {'ok' if rc == 0 else f'FAILED ({rc})':<12} {dt:7.0f} s")
    (logs / "summary.txt").write_text("".join(f"{n} {rc} {dt:.0f}\n" for n, rc, dt in results))
    failed = [n for n, rc, _ in results if rc != 0]
    if failed:
        print(f"run_all: {len(failed)} bench(es) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
