"""The order-dependent part of the predicted cycle as lookup tables, and the local search
that orders the holes on it (deterministic: a fixed iteration budget)."""
from __future__ import annotations

import math

import numpy as np

from .cycle_clock import CellTiming
from .cycle_holes import HoleStops
from .cycle_process import flip_j6
from .moves import move_duration


# ---------------------------------------------------------------------------- the order
def travel_costs(cell: CellTiming, stops: HoleStops, photo_of, q_start):
    """The order-dependent part of the predicted cycle as lookup tables, per orientation o of
    the hole arrived at: ``hop[o][i, j]`` from the driver over i (camera orientation -o) to
    the first stop of j; ``via[o][i, j]`` the same through j's sub-area photo (taken on the
    way); feeding on the way (fast, presenter) goes through j's feeder. ``start_hop``,
    ``start_via``: from ``q_start`` (orientation +1). Each move in ticks with the arm's
    settling, as the clock runs it."""
    n = len(stops.sizes)
    tick = cell.tick_s
    look = cell.detect_s(cell.image_pixels, cell.holes_per_subarea_view) + cell.register_s
    shot = math.ceil(cell.ik_s / tick - 1e-9) * tick + tick + math.ceil(look / tick - 1e-9) * tick   # ik, photo, detection
    table = np.array(cell.still_s, float).T if cell.still_s else None

    def moves(Q0, Q1, settle, still=True):
        T = move_duration(np.asarray(Q0)[:, None, :], np.asarray(Q1)[None, :, :])
        extra = np.maximum(settle, np.interp(T, *table)) if (still and table is not None) else np.full_like(T, settle)
        return np.where(T > 0, np.ceil((T + extra) / tick - 1e-9) * tick, np.ceil(settle / tick - 1e-9) * tick)

    photo_k = np.asarray([photo_of[i] for i in range(n)])
    feed = bool(stops.feeder) and cell.process.slide_overlap

    def costs(src, o):
        dest = stops.first[o]
        if feed:
            F = np.array([stops.feeder[o][s] for s in stops.sizes])
            h = moves(src, F, 0.0) + np.diag(moves(F, dest, cell.settle("servo")))[None, :]
        else:
            h = moves(src, dest, cell.settle("servo"))
        P = stops.photo[o][photo_k]
        v = moves(src, P, cell.settle("photo"), cell.process.photo_still) + shot + \
            np.diag(moves(P, dest, cell.settle("servo")))[None, :]
        return h, v

    hop, via = {}, {}
    for o in (1, -1):
        drv = np.array([flip_j6(q) for q in stops.cam[-o]])     # the driver after the screw before
        hop[o], via[o] = costs(drv, o)
    sh, sv = costs(np.asarray(q_start, float)[None, :], 1)
    return hop, via, sh[0], sv[0]


def order_cost(hop, via, photo_of, order, start_hop, start_via):
    """Order-dependent seconds of ``order`` (photos on first need, orientation alternating)."""
    seen, t, o, prev = set(), 0.0, 1, None
    for j in order:
        new = photo_of[j] not in seen
        seen.add(photo_of[j])
        if prev is None:
            t += (start_via if new else start_hop)[j]
        else:
            t += (via if new else hop)[o][prev, j]
        prev, o = j, -o
    return float(t)


def optimise_order(hop, via, photo_of, order, start_hop, start_via, iterations=3000, seed=0):
    """Local search on the predicted cycle's order-dependent part (segment reversals, moves
    of one hole, swaps) on a fixed iteration budget: deterministic for a seed."""
    rng = np.random.default_rng(seed)
    best = list(order)
    cost = order_cost(hop, via, photo_of, best, start_hop, start_via)
    n = len(best)
    if n < 3:
        return best, cost
    for _ in range(iterations):
        i, j = sorted(rng.choice(n, 2, replace=False))
        cand = list(best)
        r = rng.random()
        if r < 0.4:
            cand[i:j + 1] = cand[i:j + 1][::-1]
        elif r < 0.8:
            cand.insert(j, cand.pop(i))
        else:
            cand[i], cand[j] = cand[j], cand[i]
        c = order_cost(hop, via, photo_of, cand, start_hop, start_via)
        if c < cost - 1e-9:
            best, cost = cand, c
    return best, cost
