"""What every bench shares: it measures the checkout it sits in (not an installed copy) and
writes under that checkout's ``out/bench/``.

Import it first, before any project module::

    from _common import REPO, bench_out, checkout_line   # puts REPO first on sys.path
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if not sys.path or Path(sys.path[0] or ".").resolve() != REPO:
    sys.path.insert(0, str(REPO))
os.environ.setdefault("DRAKE_ALLOW_NETWORK", "meshcat")
os.environ.setdefault("MPLBACKEND", "Agg")


def bench_out(name: str, fresh: bool = False) -> Path:
    """``out/bench/<name>/`` of this checkout (created). ``fresh``: a new time-stamped folder
    inside it, so a rerun never overwrites an earlier run's records."""
    d = REPO / "out" / "bench" / name
    if fresh:
        d = d / f"{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}-{os.getpid()}"
    d.mkdir(parents=True, exist_ok=True)
    return d


def checkout_line(module: str = "perception") -> str:
    """One line naming the code measured: the imported package's folder and the git commit,
    so a printed figure can be traced to the code that produced it."""
    mod = __import__(module)
    where = Path(mod.__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip() or "?"
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev, dirty = "?", ""
    note = "" if where == REPO else f"  WARNING: not this checkout ({REPO})"
    return f"code: {where} at {rev}{' (modified)' if dirty else ''}{note}"


def run_child(checkout: Path, args: list, what: str, **env_extra):
    """``python args...`` in a child process on ``checkout`` (its tree first on the path): the
    way a bench runs another checkout's code, or its own from a clean interpreter. Returns
    (the completed process, wall s, CPU s of the child from ``getrusage``); a failing child is
    a RuntimeError naming ``what`` with the child's last line."""
    import resource

    env = dict(os.environ, PYTHONPATH=str(checkout), DRAKE_ALLOW_NETWORK="meshcat", **env_extra)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    res = subprocess.run([sys.executable, *args], cwd=str(checkout), env=env, capture_output=True, text=True)
    wall = time.perf_counter() - w0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise RuntimeError(f"{what} failed: {res.stderr.strip().splitlines()[-1:]}")
    return res, wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def load_line() -> str:
    """The machine's load when the bench ran: timings are only comparable as ratios."""
    try:
        la = os.getloadavg()
        return f"machine: {os.cpu_count()} cores, load average {la[0]:.1f} / {la[1]:.1f} / {la[2]:.1f}"
    except OSError:
        return f"machine: {os.cpu_count()} cores"


class Tee:
    """print() to the terminal and to a file (a bench's printed record under ``out/bench/``)."""

    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.f = open(path, "w")

    def __call__(self, *a, **kw):
        print(*a, **kw, flush=True)
        print(*a, **kw, file=self.f, flush=True)
