"""Window edges per side of the taught median, and placed between taught good and failure runs.

Why per side (``acc["sides"] = "mondrian"``, the default since this pass): a component's score is
its deviation from the taught median over the largest deviation the good runs showed *on that
side*, but one pooled radius then served both sides, and the more spread side set it. CS351's angle
to the threshold torque is the case: its good runs end a few degrees after the program's 1,504 deg
step on the early side and spread over 400 deg on the late side, so the pooled radius opened the
early edge to where the thread-forming aborts lie. Mondrian conformal calibration (the category
is the side) takes each edge from the leave-one-out scores of the good runs on that side alone:
given the side, a fresh good run exceeds its edge with probability <= alpha / m when alpha is
attainable (about twice as many good runs are needed as pooled), and below that the largest
score there plus the tail weight's step to the side's own fitted exponential tail
(``conformal.radius``). The shape has one side.

Why placed (``acc["failure_edges"]``, labelled teaching, a variant measured in the bench): a
taught failure beyond every taught good run on one side shows where failures lie there. ``"cap"``:
a failure the other components would pass pulls that edge to halfway between the most extreme good
run and it (the maximum-margin point); where failures lie beyond but other components stop them,
the edge may widen to the full tail (weight 1) but no further than halfway to the nearest of them;
``"any"``: every failure beyond pulls the edge to halfway. A failure that stopped after another
number of phases than every good run bounds nothing (like-with-like already rejects it).

Edges are in score units (``conformal.score``): [edge below the median, edge above it] per component.
"""
from __future__ import annotations

import math

import numpy as np

FAILURE_EDGES = ("cap", "any")
# A side is calibrated on its own good runs when it has enough of them for the exponential tail's
# fit (``conformal.TAIL_MIN_EXCESSES`` exceedances over the next score); fewer: pooled, as before.
MIN_SIDE_RUNS = 5


def _cols(acc):
    return [[math.inf if x is None else float(x) for x in c] for c in acc["component_scores"]]


def side_radii(acc: dict, alpha: float, weights: list[float]) -> list[list[float]]:
    """[radius below, radius above] per component, each calibrated on the taught good runs that
    lay on that side of the median, at alpha / m with the component's tail weight on that side
    (``weights[j]``: one number for both sides or a pair (below, above))."""
    from .conformal import radius
    cols = _cols(acc)
    m = sum(1 for c in cols if c)
    csd = acc.get("component_sides") or [[1] * len(c) for c in cols]
    out = []
    for j, col in enumerate(cols):
        if not col:
            out.append([math.inf, math.inf])
            continue
        e = []
        w = weights[j] if isinstance(weights[j], (list, tuple)) else (weights[j], weights[j])
        for si, s in enumerate((-1, 1)):
            sc = [x for x, sd in zip(col, csd[j]) if sd == s]
            if j == 0 or len(sc) < MIN_SIDE_RUNS:
                sc = col                # the shape has one side; too few runs on this side: pooled
            sc = [x for x in sc if np.isfinite(x)]
            e.append(radius(sc or [-math.inf], alpha / max(m, 1), float(w[si]))[0])
        out.append(e)
    return out


def side_p_value(comps: list[float], sds: list[int], acc: dict) -> float:
    """Bonferroni p-value of the curve with each component ranked among the good runs on its side."""
    cols = _cols(acc)
    csd = acc.get("component_sides") or [[1] * len(c) for c in cols]
    m = sum(1 for c in cols if c)
    ps = []
    for j, (c, s) in enumerate(zip(comps, sds)):
        if not cols[j]:
            continue
        sc = [x for x, sd in zip(cols[j], csd[j]) if sd == s] if j > 0 else cols[j]
        if len(sc) < MIN_SIDE_RUNS:
            sc = cols[j]
        ps.append((1 + sum(1 for x in sc if x >= c)) / (len(sc) + 1))
    return float(min(1.0, max(m, 1) * min(ps, default=1.0)))


def beyond_every_run(comps: list[float], sds: list[int], acc: dict) -> bool:
    """Whether some component lies beyond every taught good run on its side (its smallest p)."""
    cols = _cols(acc)
    csd = acc.get("component_sides") or [[1] * len(c) for c in cols]
    for j, (c, s) in enumerate(zip(comps, sds)):
        sc = [x for x, sd in zip(cols[j], csd[j]) if sd == s] if j > 0 else cols[j]
        sc = sc if len(sc) >= MIN_SIDE_RUNS else cols[j]
        if sc and c > max(sc):
            return True
    return False


def placed_edges(acc: dict, base: list[list[float]], full: list[list[float]], mode: str = "cap") -> list[list[float]]:
    """Edges from ``base`` (the protocol's limits per side), moved by the taught failures that lie
    beyond every taught good run on a side (module docstring); ``full``: the limits at tail weight 1."""
    if mode not in FAILURE_EDGES:
        raise ValueError(f"failure_edges must be one of {', '.join(FAILURE_EDGES)}, got {mode!r}")
    cols = _cols(acc)
    m = len(cols)
    csd = acc.get("component_sides") or [[1] * len(c) for c in cols]
    fs = [[math.inf if x is None else float(x) for x in f][:m] for f in acc.get("failure_scores") or []]
    fsd = acc.get("failure_sides") or []

    def lim(k, sd):
        return base[k][1] if sd > 0 else base[k][0]
    out = []
    for j in range(m):
        e = []
        for si, s in enumerate((-1, 1)):
            r = base[j][si]
            g = max((c for c, sd in zip(cols[j], csd[j]) if sd == s and np.isfinite(c)), default=0.0)
            beyond = [(f, sd) for f, sd in zip(fs, fsd)
                      if sd[j] == s and np.isfinite(f[j]) and np.isfinite(f[0]) and f[j] > g]
            if mode == "any":
                near = [f[j] for f, _ in beyond]
            else:       # the failures only this edge would stop
                near = [f[j] for f, sd in beyond if all(f[k] <= lim(k, sd[k]) for k in range(m) if k != j)]
            top = max(full[j][si], r)
            if near and r > -math.inf:
                e.append(min(top, 0.5 * (g + min(near))))
            elif beyond:
                e.append(max(r, min(top, 0.5 * (g + min(f[j] for f, _ in beyond)))))
            else:
                e.append(r)
        out.append(e)
    return out


def edges_for(acc: dict, alpha: float, radii: list[float], m: int) -> list[list[float]] | None:
    """The per-side edges the acceptance record asks for (None: one pooled radius per component,
    as files written before)."""
    from .conformal import SMALL_N_TAIL, side_tail_weights
    if acc.get("combine", "bonferroni") != "bonferroni" or not (acc.get("sides") == "mondrian" or acc.get("failure_edges")):
        return None
    acc = dict(acc, component_scores=acc["component_scores"][:m])
    w = side_tail_weights(acc.get("margin", SMALL_N_TAIL), m)
    mond = acc.get("sides") == "mondrian"
    base = side_radii(acc, alpha, w) if mond else [[r, r] for r in radii[:m]]
    if acc.get("failure_edges") and acc.get("failure_scores"):
        full = side_radii(acc, alpha, [1.0] * m) if mond else [[r, r] for r in full_tail_radii(acc, alpha)]
        return placed_edges(acc, base, full, str(acc["failure_edges"]))
    return base


def side_exact(acc: dict, alpha: float, m: int) -> bool:
    """Whether alpha / m is attainable on every side (n_side + 1 >= m / alpha)."""
    cols = acc["component_scores"][:m]
    csd = acc.get("component_sides") or [[1] * len(c) for c in cols]
    k = sum(1 for c in cols if c)
    counts = [len(cols[0])]
    for j in range(1, len(cols)):
        for s in (-1, 1):
            c = sum(1 for sd in csd[j] if sd == s) if cols[j] else len(cols[0])
            counts.append(c if c >= MIN_SIDE_RUNS else len(cols[j]))
    return min(counts, default=0) + 1 >= max(k, 1) / alpha - 1e-9


def inside(comps: list[float], sds: list[int], edges: list[list[float]]) -> tuple[bool, int]:
    """(every component within its edge on its side, the component furthest beyond its edge)."""
    over = []
    for c, s, e in zip(comps, sds, edges):
        r = e[1] if s > 0 else e[0]
        over.append(c / r if r > 0 else (math.inf if c > 0 else 0.0))
    ok = all(c <= (e[1] if s > 0 else e[0]) for c, s, e in zip(comps, sds, edges))
    return ok, int(np.argmax(over))


def full_tail_radii(acc: dict, alpha: float) -> list[float]:
    """Pooled Bonferroni radii with tail weight 1 on every component."""
    from .conformal import radius
    cols = _cols(acc)
    m = sum(1 for c in cols if c)
    return [radius([x for x in col if np.isfinite(x)] or [-math.inf], alpha / max(m, 1), 1.0)[0] if col else math.inf
            for col in cols]
