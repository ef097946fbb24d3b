"""The order-dependent part of the predicted cycle as lookup tables, and the local search
that orders the holes on it (deterministic: a fixed iteration budget)."""
from __future__ import annotations


import numpy as np

from .cycle_clock import CellTiming
from .cycle_holes import HoleStops
from .cycle_process import flip_j6
from .moves import move_duration


# ---------------------------------------------------------------------------- the order
def _ticks(cell, d):
    return np.ceil(np.asarray(d, float) / cell.tick_s - 1e-9) * cell.tick_s


def _moves(cell: CellTiming, Q0, Q1, settle, still=True, T=None, extra_s=0.0):
    """(n, m) move times Q0[a] -> Q1[b] in ticks, with the settling the clock gives them."""
    table = np.array(cell.still_s, float).T if cell.still_s else None
    if T is None:
        T = move_duration(np.asarray(Q0)[:, None, :], np.asarray(Q1)[None, :, :])
    extra = (np.maximum(settle, np.interp(T, *table) + extra_s) if (still and table is not None)
             else np.full_like(T, settle))
    return np.where(T > 0, _ticks(cell, T + extra), _ticks(cell, settle))


def shot_s(cell: CellTiming) -> float:
    """A sub-area photo's fixed part: ik, the frame, detection and registration, in ticks."""
    look = cell.detect_s(cell.image_pixels, cell.holes_per_subarea_view) + cell.register_s
    return float(_ticks(cell, cell.ik_s) + cell.tick_s + _ticks(cell, look))


def batch_costs(cell: CellTiming, stops: HoleStops, photo_of):
    """The order-dependent tables inside a batch (``Process.batch_holes``), per camera
    orientation o of the batch: ``cam[o][i, j]`` from the camera over i to the first stop of
    j, ``cam_via[o][i, j]`` the same through j's sub-area photo, ``leg[o][j, i]`` the driver
    leg from the driver over j back to the driver over i (both half a turn of J6 from their
    camera stops, the same way: the move is the camera stops' own), until the slide is down
    (``CellTiming.leg_slide_at_s``)."""
    n = len(stops.sizes)
    photo_k = np.asarray([photo_of[i] for i in range(n)])
    p = cell.process
    cam, cam_via, leg = {}, {}, {}
    for o in (1, -1):
        C, F, P = stops.cam[o], stops.first[o], stops.photo[o][photo_k]
        cam[o] = _moves(cell, C, F, cell.settle("servo"))
        cam_via[o] = _moves(cell, C, P, cell.settle("photo"), p.photo_still) + shot_s(cell) + \
            np.diag(_moves(cell, P, F, cell.settle("servo")))[None, :]
        T = move_duration(C[:, None, :], C[None, :, :])
        done = _moves(cell, C, C, cell.settle("offset"), p.offset_still, T=T, extra_s=cell.leg_still_s)
        at = np.vectorize(cell.leg_slide_at_s)(T) if p.slide_overlap else np.zeros_like(T)
        slide = _ticks(cell, at) + cell.slide_full_s()
        seat = np.where(slide > done, _ticks(cell, cell.seat_still_s), 0.0)
        leg[o] = _ticks(cell, cell.ik_s) + done + _ticks(cell, np.maximum(0.0, slide - done)) + seat
    return cam, cam_via, leg


def travel_costs(cell: CellTiming, stops: HoleStops, photo_of, q_start):
    """The order-dependent part of the predicted cycle as lookup tables, per orientation o of
    the hole arrived at: ``hop[o][i, j]`` from the driver over i (camera orientation -o) to
    the first stop of j; ``via[o][i, j]`` the same through j's sub-area photo (taken on the
    way); feeding on the way (fast, presenter) goes through j's feeder. ``start_hop``,
    ``start_via``: from ``q_start`` (orientation +1). Each move in ticks with the arm's
    settling, as the clock runs it."""
    n = len(stops.sizes)
    shot = shot_s(cell)

    def moves(Q0, Q1, settle, still=True):
        return _moves(cell, Q0, Q1, settle, still)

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


def batch_order_cost(hop, via, photo_of, order, start_hop, start_via, batch, k):
    """Order-dependent seconds of ``order`` done in batches of ``k`` (``batch``: the tables of
    ``batch_costs``): each batch's camera path in order (photos on first need), its driver legs
    back; the next batch starts from the driver over the batch's first hole, its camera in the
    other orientation (``hop``/``via`` as for single holes)."""
    cam, cam_via, leg = batch
    seen, t, o, prev = set(), 0.0, 1, None
    for b0 in range(0, len(order), k):
        B = order[b0:b0 + k]
        for m, j in enumerate(B):
            new = photo_of[j] not in seen
            seen.add(photo_of[j])
            if m == 0:
                t += ((start_via if new else start_hop)[j] if prev is None else (via if new else hop)[o][prev, j])
            else:
                t += (cam_via if new else cam)[o][B[m - 1], j] + leg[o][j, B[m - 1]]
        prev, o = B[0], -o
    return float(t)


def optimise_order(hop, via, photo_of, order, start_hop, start_via, iterations=3000, seed=0, cost_fn=None):
    """Local search on the predicted cycle's order-dependent part (segment reversals, moves
    of one hole, swaps) on a fixed iteration budget: deterministic for a seed. ``cost_fn``
    (order -> s): another cost of the order (default ``order_cost`` on the tables)."""
    rng = np.random.default_rng(seed)
    best = list(order)
    if cost_fn is None:
        def cost_fn(o):
            return order_cost(hop, via, photo_of, o, start_hop, start_via)
    cost = cost_fn(best)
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
        c = cost_fn(cand)
        if c < cost - 1e-9:
            best, cost = cand, c
    return best, cost
