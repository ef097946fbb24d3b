"""How many good runs this accept region will reject: a leave-one-out estimate at teaching time.

Why: with fewer good runs than the significance needs (n + 1 < m / alpha per side of every
window), the limits are the largest taught deviations plus a tail step, and alpha no longer says
what the false-reject rate is -- it is set by n (about m / (n + 1) at the largest deviations) and
by how far the tails reach. The process engineer needs that number before the line runs, and
needs to know how many more good runs would bring it down. Each taught good run is judged against
the region its n - 1 companions give (their calibration scores and sides, the same tails and
edges as the verdict, ``conformal.decide`` and ``edges.edges_for``, calibrated again without it):
the fraction it rejects estimates the rate for a fresh good run against n - 1 runs (the
conformal argument: the left-out run is exchangeable with a fresh one), so slightly pessimistic
for n. The companions' shape distances are the leave-one-out ones of the fit (templates refitted
without each run, the left-out run still among the others' templates); labelled teaching's
failure bounds and the shape rule "nearer to a taught failure run than to any good run" are not
part of it (they can only reject more). Measured against fresh good runs in
``bench/bench_quality_cases.py --expected``.
"""
from __future__ import annotations

import math

import numpy as np

from models.intervals import wilson_interval

from . import conformal, edges

# at most this many runs are left out in turn (evenly spread over the taught ones): each is a fresh
# run to its companions either way, so a subset estimates the same rate; n recalibrations of n
# runs each would cost O(n^3) on the hundreds of runs a split-conformal calibration may have
MAX_LEFT_OUT = 100


def _companions(acc: dict, i: int, alpha: float) -> dict:
    """The accept record the taught good runs but ``i`` give: calibrated again on their shape
    distances and level features (``conformal.calibrate``), with the record's tails and sides."""
    d = [math.inf if x is None else float(x) for x in acc["d_loo"]]
    F = acc["feature_loo"]
    keep = [j for j in range(len(d)) if j != i]
    use_level = acc.get("scale_low", [0])[0] is not None
    rest = conformal.calibrate(np.array([d[j] for j in keep]), np.array([F[j] for j in keep], float), alpha,
                               use_level, acc.get("combine", conformal.COMBINE), threshold_Nm=acc.get("angle_threshold_Nm"),
                               snug_Nm=acc.get("clamp_snug_Nm"))
    for key in ("margin", "sides", "failure_edges"):
        if key in acc:
            rest[key] = acc[key]
        else:
            rest.pop(key, None)
    return rest


def outside(acc: dict, d: float | None, feats, alpha: float) -> bool:
    """Whether a good run with shape distance ``d`` and level features ``feats`` falls outside
    the accept region of ``acc`` (the verdict's components, tails and per-side edges)."""
    _, cs, cf = conformal.score(math.inf if d is None else float(d), feats, acc)
    comps = ([cs] + cf)[:len(acc["component_scores"])]
    sds = conformal.sides(feats, acc)[:len(comps)]
    inside, _, radii, _, _ = conformal.decide(comps, acc, alpha)
    placed = edges.edges_for(acc, alpha, radii, len(comps))
    if placed is not None:
        inside, _ = edges.inside(comps, sds, placed)
    return not inside


def rejected_alone(acc: dict, i: int, alpha: float) -> bool:
    """Whether taught good run ``i`` falls outside the region of the other runs."""
    return outside(_companions(acc, i, alpha), acc["d_loo"][i], acc["feature_loo"][i], alpha)


def expected_false_reject(acc: dict, alpha: float | None = None) -> tuple[float, int, int]:
    """(estimated false-reject rate, left-out good runs rejected by their companions' region, runs
    left out: all of them, or MAX_LEFT_OUT spread over them)."""
    n = int(acc.get("n", 0)) if acc else 0
    if n < 3 or not acc.get("d_loo") or not acc.get("feature_loo"):
        return math.nan, 0, n
    a = float(acc["alpha"] if alpha is None else alpha)
    left_out = range(n) if n <= MAX_LEFT_OUT else np.linspace(0, n - 1, MAX_LEFT_OUT).round().astype(int)
    k = sum(rejected_alone(acc, int(i), a) for i in left_out)
    return k / len(left_out), k, len(left_out)


def sentence(acc: dict) -> str:
    """What ``quality fit`` prints about it."""
    fr, k, n = expected_false_reject(acc)
    if not math.isfinite(fr):
        return "expected false rejects: too few good runs to estimate"
    lo, hi = wilson_interval(k, n)
    m = int(acc["n"])
    return (f"expected false rejects of good runs: {100 * fr:.1f} % ({k} of {n} taught good runs left out in turn fall "
            f"outside the region their {m - 1} companions give; 95 % interval {100 * lo:.1f}-{100 * hi:.1f} %)")
