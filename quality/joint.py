"""The joint conformal test (``acc["combine"] = "joint"``, a measured variant, not the default):
ONE conformal test of T = -log(min_j p_j) over the components, each p_j continuous beyond its
largest calibration score by the fitted exponential tail. Split from quality/conformal.py (its
names are re-exported there); see that module's docstring and docs/quality.md for the measurement.
"""
from __future__ import annotations

import functools
import math

import numpy as np


def _tail_scale(s: np.ndarray) -> float:
    """Scale of the exponential tail fitted to the top scores (as ``radius``): the mean excess of
    the top quarter (at least ``TAIL_MIN_EXCESSES``) over the next score; 0 without three scores."""
    n = s.size
    if n < 3:
        return 0.0
    from .conformal import TAIL_MIN_EXCESSES
    kt = min(max(TAIL_MIN_EXCESSES, math.ceil(n / 4)), n - 1)
    return float(np.mean(s[n - kt:] - s[n - kt - 1]))


def component_p(score: float, scores) -> float:
    """A component's p-value against its calibration scores, continuous beyond the largest:
    (1 + #{S >= s}) / (m + 1) inside the scores, then 1/(m + 1) x exp(-(s - max S) / g) with g the
    fitted exponential tail's scale. Why the tail: with few good runs every curve beyond the
    largest score would tie at 1/(m + 1); the tail ranks them, so the joint score below is
    continuous and its own conformal test is not a tie of m components."""
    s = np.sort(np.asarray([x for x in scores if np.isfinite(x)], dtype=float))
    m = len(scores)
    if not np.isfinite(score):
        return 0.0
    if s.size and score > s[-1]:
        g = max(_tail_scale(s), 1e-9 * max(abs(float(s[-1])), 1.0))
        return float(math.exp(-(score - s[-1]) / g) / (m + 1))
    return float((1 + sum(1 for x in scores if x >= score)) / (m + 1))


def joint_scores(cols: list[list[float]]) -> np.ndarray:
    """Leave-one-out joint score of every calibration run: -log of its smallest component p-value
    against the *other* runs' component scores (so it is computed as a fresh run's is)."""
    return np.array(_joint_scores(tuple(tuple(c) for c in cols if c)))


@functools.lru_cache(maxsize=64)
def _joint_scores(cols: tuple) -> tuple:
    used = [list(c) for c in cols]
    n = len(used[0]) if used else 0
    out = np.zeros(n)
    for i in range(n):
        ps = [component_p(c[i], c[:i] + c[i + 1:]) for c in used]
        p = min(ps) if ps else 1.0
        out[i] = math.inf if p <= 0 else -math.log(p)
    return tuple(out)


def _component_radius(scores, p_star: float) -> float:
    """Largest component score whose ``component_p`` is still >= p_star (the inverse)."""
    s = np.sort(np.asarray([x for x in scores if np.isfinite(x)], dtype=float))
    m = len(scores)
    if not s.size:
        return math.inf if any(not np.isfinite(x) for x in scores) else -math.inf
    if p_star <= 0:
        return math.inf
    if p_star < 1.0 / (m + 1):
        g = max(_tail_scale(s), 1e-9 * max(abs(float(s[-1])), 1.0))
        return float(s[-1] + g * math.log(1.0 / ((m + 1) * p_star)))
    k = math.ceil(p_star * (m + 1) - 1 - 1e-9)     # need #{S >= s} >= k
    desc = sorted(scores, key=lambda x: -x if np.isfinite(x) else -math.inf)
    if k <= 0:
        return float(s[-1])
    return float(desc[k - 1]) if k <= len(desc) else -math.inf


def decide_joint(comps, cols, alpha: float, mgs):
    """One conformal test of the joint score T = -log(min_j p_j) (``combine = "joint"``): the
    calibration runs' T are leave-one-out, so a fresh good run's T ranks uniformly among them and
    p = (1 + #{T_i >= T}) / (n + 1), floor 1/(n + 1) once (Bonferroni: m / (n + 1)). The radius on T
    (with the exponential tail of weight max(tail weights) when alpha < 1/(n + 1)) is turned back
    into one radius per component, so windows and taught-failure bounds read as before."""
    from .conformal import p_value, radius
    used = [j for j, col in enumerate(cols) if col]
    if not used:
        return True, 1.0, [math.inf] * len(comps), 0, False
    T_cal = joint_scores([cols[j] for j in used])
    ps = {j: component_p(comps[j], cols[j]) for j in used}
    pmin = min(ps.values())
    T = math.inf if pmin <= 0 else -math.log(pmin)
    fin = T_cal[np.isfinite(T_cal)]
    R, exact = radius(fin if fin.size else [-math.inf], alpha, max(mgs[j] for j in used))
    # and no component beyond its own tail's alpha level: one outlying calibration run (CS351 as
    # plain CSV: a good run at twice the next shape distance, T = 8) must not open every window
    R = min(R, -math.log(alpha))
    p_star = math.exp(-R) if np.isfinite(R) else 0.0
    radii = [_component_radius(col, p_star) if col else math.inf for col in cols]
    # component j reaches beyond its largest calibration score only tail weight w_j of the way
    # to that edge (w = 0: the largest taught deviation, as Bonferroni's windows)
    for j in used:
        top = max((x for x in cols[j] if np.isfinite(x)), default=None)
        if top is not None and radii[j] > top:
            radii[j] = top + mgs[j] * (radii[j] - top)
    inside = all(comps[j] <= radii[j] for j in used)
    worst = min(used, key=lambda j: ps[j])
    return bool(T <= R and inside), p_value(T, T_cal), radii, int(worst), exact
