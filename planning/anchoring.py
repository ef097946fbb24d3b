"""Screw order for a board with no fixture: pin it first, then keep the tour.

A loose board turns under a tightening torque M when M exceeds what holds it: carrier friction
under its weight and the bit's press force, plus the grip of the screws already tight. For a
pure couple the holding couple is min over centres c of sum_i c_i |p_i - c| (+ the tightened
screws' torsional grip): every friction point slides at |p_i - c| omega about c, so this is a
Fermat-Weber problem (``breakaway_couple_Nm``). One tight screw is a pivot (its lateral grip
puts c on it, only its torsional grip and the carrier's friction about it remain); two far-apart
tight screws lock the board (their lateral grip times their distance).

``anchored_order`` is a pure function of the holes, a base order (the cycle-time tour) and the
board model (``BoardModel``, numbers from ``cell.board``). It first asks the board physics
whether the board can move at all in the base order (some screw's torque at or above the couple
holding the board when it is tightened); if not, the cycle-optimal base order is kept, or, given
the cycle model's loose-cell cost, re-planned on it when the board cannot move in that order
either (the tour was optimised for a photo on first need; the loose cell photographs at every
visit).
Otherwise the first screw is the one the board holds (M / hold below ``RISK_RATIO``) earliest in
the tour, the second the farthest from it that holds, and then the tour, deferring any hole that
may turn the board until more screws hold it. It reports what the order buys (predicted slips, worst torque-to-hold ratio) and costs
(extra travel and time against the base order), both for the base order and for its own.

Moving the anchors out of their places in the tour shifts every hole between their old places
by one or two positions, and with one hole per J6 half turn the camera orientation alternates
hole by hole: a one-place shift flips the half-turn parity of that whole stretch (on the paper
plate at mu 0.05, 17 holes at 6.6 s instead of 4.8 s, +21 s against a travel estimate of
+0.34 s). Given the cycle-time model's own order cost (``order_cost_s``, e.g.
``loose_order_cost`` on the plan's tables), the holes after the anchors are therefore
re-planned on that cost once the prefix locks the board (``locked_prefix``: the holding couple
only grows with more screws tight, so any order of the rest is then as safe as the naive one).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

RISK_RATIO = 0.8             # torque / holding couple above which a screw may turn the board: friction
                             # coefficients scatter by +-20 % (VDI 2230 gives mu ranges, not values)
KEEP_RATIO = 1.0             # the base order is kept unless a screw's torque reaches its holding couple: reordering
                             # costs cycle time on every panel, while a board that does move is measured and
                             # re-found by the controller (cell.steps.drift); pass keep_below=RISK_RATIO for margin
TRAVEL_MM_PER_S = 250.0      # tool travel between stops (the arm's point-to-point average on the plate)
PHOTO_VISIT_S = 1.0          # an extra sub-area photo: settle, frame, detection and registration


@dataclass
class BoardModel:
    """What the planner knows about the loose board (SI units, board frame {F} in m)."""
    width_m: float
    height_m: float
    weight_N: float
    mu_static: float
    press_force_N: float
    torque_Nm: dict              # screw size -> couple its tightening puts into the board
    grip: dict                   # screw size -> (lateral N, torsional N m) of a tight screw
    cell_m: float = 0.025


@dataclass
class AnchorPlan:
    order: list
    report: dict = field(default_factory=dict)


def breakaway_couple_Nm(points, caps, iterations: int = 200):
    """min over c of sum_i caps_i |p_i - c| and the minimiser c (Weiszfeld, fixed budget; a
    point heavier than the others' pull is the minimiser itself, checked explicitly)."""
    P = np.asarray(points, float).reshape(-1, 2)
    w = np.asarray(caps, float).reshape(-1)

    def cost(c):
        return float(np.sum(w * np.hypot(P[:, 0] - c[0], P[:, 1] - c[1])))

    c = (w[:, None] * P).sum(0) / w.sum()
    for _ in range(iterations):
        d = np.maximum(np.hypot(P[:, 0] - c[0], P[:, 1] - c[1]), 1e-12)
        c_new = (w[:, None] * P / d[:, None]).sum(0) / (w / d).sum()
        done = np.hypot(*(c_new - c)) < 1e-10
        c = c_new
        if done:
            break
    best, centre = cost(c), c
    heavy = np.argsort(-w)[:64]      # candidates for a non-smooth minimum at a point
    for k in heavy:
        v = cost(P[k])
        if v < best:
            best, centre = v, P[k]
    return best, np.asarray(centre)


def support_grid(model: BoardModel):
    nx, ny = max(1, round(model.width_m / model.cell_m)), max(1, round(model.height_m / model.cell_m))
    xs = (np.arange(nx) + 0.5) * model.width_m / nx
    ys = (np.arange(ny) + 0.5) * model.height_m / ny
    P = np.array([(x, y) for y in ys for x in xs])
    return P, np.full(len(P), model.weight_N / len(P))


def holding_couple_Nm(model: BoardModel, xy_m, sizes, k: int, pinned=()):
    """The couple that holds the board while hole k is tightened with holes ``pinned`` tight."""
    P, n = support_grid(model)
    pts, caps, torsion = [P], [model.mu_static * n], 0.0
    xy_m = np.asarray(xy_m, float).reshape(-1, 2)
    if model.press_force_N > 0:
        pts.append(xy_m[k][None, :])
        caps.append([model.mu_static * model.press_force_N])
    for j in pinned:
        lat, tor = model.grip[sizes[j]]
        pts.append(xy_m[j][None, :])
        caps.append([lat])
        torsion += tor
    tau, c = breakaway_couple_Nm(np.vstack(pts), np.concatenate(caps))
    return tau + torsion, c


def slip_ratios(model: BoardModel, xy_m, sizes, order) -> list:
    """M / hold at each screw of ``order`` (indices), every earlier screw tight."""
    out, pinned = [], []
    for k in order:
        tau, _ = holding_couple_Nm(model, xy_m, sizes, k, pinned)
        out.append(model.torque_Nm[sizes[k]] / tau)
        pinned.append(k)
    return out


def path_mm(xy_mm, order) -> float:
    P = np.asarray(xy_mm, float)[list(order)]
    return float(np.hypot(*np.diff(P, axis=0).T).sum()) if len(P) > 1 else 0.0


def _visits(order, photo_of):
    return sum(1 for i, k in enumerate(order) if i == 0 or photo_of[k] != photo_of[order[i - 1]])


def board_can_move(ratios, keep_below: float = KEEP_RATIO) -> bool:
    """Whether the board physics lets the board move in an order: some screw's torque reaches
    ``keep_below`` times the couple that holds the board when it is tightened (``slip_ratios``)."""
    return bool(len(ratios)) and max(ratios) >= keep_below


def loose_order_cost(tables: dict, photo_of, order) -> float:
    """The cycle-time model's order-dependent seconds of ``order`` (hole indices) as the loose
    board runs it (``tables``: ``Plan.order_tables``, ``planning.cycle_order.travel_costs``):
    one hole per J6 half turn, the camera orientation alternating hole by hole from +1, and a
    sub-area photo at every visit of a photo (``photo_of``: index -> photo; the loose cell
    re-photographs when it comes back, the board may have moved since)."""
    hop, via, sh, sv = tables["hop"], tables["via"], tables["start_hop"], tables["start_via"]
    t, o, prev = 0.0, 1, None
    for j in order:
        if prev is None:
            t += sv[j]
        else:
            t += (via if photo_of[j] != photo_of[prev] else hop)[o][prev, j]
        prev, o = j, -o
    return float(t)


def locked_prefix(model: BoardModel, xy_m, sizes, order) -> int:
    """The shortest prefix of ``order`` (at least its two anchors) after which every remaining
    screw is below ``RISK_RATIO`` of its holding couple with only the prefix tight; len(order)
    if none. The couple only grows with more screws tight (more terms in the Fermat-Weber sum,
    more torsional grip), so the rest may then go in any order."""
    for m in range(min(2, len(order)), len(order) + 1):
        pinned = list(order[:m])
        if all(model.torque_Nm[sizes[k]] < RISK_RATIO * holding_couple_Nm(model, xy_m, sizes, k, pinned)[0]
               for k in order[m:]):
            return m
    return len(order)


def replan_rest(order, m: int, order_cost_s, iterations: int | None = None, seed: int = 0):
    """``order`` with its first ``m`` holes kept and the rest re-ordered by the cycle-time
    model's local search (``planning.cycle_order.optimise_order``: fixed budget, deterministic)
    on ``order_cost_s`` of the whole order; never costlier than ``order`` by that cost."""
    from .cycle_order import optimise_order

    prefix, rest = list(order[:m]), list(order[m:])
    n = len(rest)
    budget = iterations if iterations is not None else min(20000, 60 * n * n)
    best, _ = optimise_order(None, None, None, rest, None, None, iterations=budget, seed=seed,
                             cost_fn=lambda r: order_cost_s(prefix + list(r)))
    return prefix + list(best), budget


def anchored_order(ids, xy_mm, sizes, base_order, model: BoardModel, photo_of=None, lookahead: int = 0,
                   keep_below: float = KEEP_RATIO, order_cost_s=None, replan_iterations: int | None = None) -> AnchorPlan:
    """The pinning-aware order of ``base_order`` (ids). The base order (the cycle-optimal tour)
    is kept as it is when the board cannot move in it (``board_can_move``: every torque below
    ``keep_below`` of its holding couple); otherwise anchors are chosen with the margin
    ``RISK_RATIO``. ``photo_of`` (id -> photo index), if given, counts the extra photo visits
    in the time cost. ``lookahead`` bounds how far a hole predicted to slip may be deferred
    (0: any distance). ``order_cost_s`` (hole indices -> s), the cycle-time model's order cost:
    the holes after the locking prefix are re-planned on it (``replan_rest``) and the report's
    ``cycle_model`` gives the base, naive-insertion and re-planned orders' predicted seconds."""
    index = {h: i for i, h in enumerate(ids)}
    base = [index[h] for h in base_order]
    xy_mm = np.asarray(xy_mm, float).reshape(-1, 2)
    xy = xy_mm * 1e-3
    if not base:
        return AnchorPlan([], {})
    pos = {k: n for n, k in enumerate(base)}
    base_ratios = slip_ratios(model, xy, sizes, base)
    if not board_can_move(base_ratios, keep_below):   # the board physics: nothing moves it in the base order
        order = list(base)
    else:
        def ratio(k, pinned):
            return model.torque_Nm[sizes[k]] / holding_couple_Nm(model, xy, sizes, k, pinned)[0]

        first_ratio = {k: ratio(k, []) for k in base}
        # the first screw: the earliest in the tour that the board holds, else the best held
        first = min(base, key=lambda k: (first_ratio[k] >= RISK_RATIO, pos[k] if first_ratio[k] < RISK_RATIO else first_ratio[k]))
        order = [first]
        rest = [k for k in base if k != first]
        if rest:       # the second: the farthest from the first that holds with it
            second = min(rest, key=lambda k: (ratio(k, [first]) >= RISK_RATIO, -np.hypot(*(xy[k] - xy[first]))))
            order.append(second)
            rest.remove(second)
        while rest:    # then the tour, deferring a screw that may turn the board until more hold it
            limit = len(rest) if lookahead <= 0 else min(len(rest), lookahead)
            pick = next((k for k in rest[:limit] if ratio(k, order) < RISK_RATIO), rest[0])
            order.append(pick)
            rest.remove(pick)
    naive, cycle = list(order), None
    if order_cost_s is not None:
        base_s, naive_s = order_cost_s(base), order_cost_s(naive)
        m, budget = len(order), 0
        if order == list(base) and len(base) > 2:
            # the board cannot move in the tour: the tour itself re-planned on the loose cell's
            # cost (its photo at every visit), kept if the board cannot move in it either
            cand, budget = replan_rest(base, 0, order_cost_s, replan_iterations)
            if order_cost_s(cand) < base_s and not board_can_move(slip_ratios(model, xy, sizes, cand), keep_below):
                order, m = cand, 0
        elif order != list(base):
            m = locked_prefix(model, xy, sizes, order)
            if m < len(order) - 1:
                order, budget = replan_rest(order, m, order_cost_s, replan_iterations)
        anchored_s = order_cost_s(order)
        cycle = {"base_s": base_s, "naive_s": naive_s, "anchored_s": anchored_s, "extra_s": anchored_s - base_s,
                 "naive_extra_s": naive_s - base_s, "locked_prefix": m, "replanned": order != naive,
                 "iterations": budget, "naive_order": [ids[k] for k in naive]}
    report = {"base_can_move": board_can_move(base_ratios, keep_below), "kept_base": order == list(base),
              "tour_replanned": bool(order != list(base) and not board_can_move(base_ratios, keep_below)),
              "keep_below": float(keep_below),
              "base": _cost(model, xy, xy_mm, sizes, base, photo_of, ids),
              "anchored": _cost(model, xy, xy_mm, sizes, order, photo_of, ids),
              "anchors": [ids[order[0]], ids[order[1]]] if len(order) > 1 else [ids[order[0]]]}
    b, a = report["base"], report["anchored"]
    report["extra_travel_mm"] = a["travel_mm"] - b["travel_mm"]
    report["extra_time_s"] = a["time_s"] - b["time_s"]       # the travel estimate (TRAVEL_MM_PER_S, PHOTO_VISIT_S)
    report["cycle_model"] = cycle                            # the cycle-time model's (None without order_cost_s)
    report["predicted_extra_cycle_s"] = None if cycle is None else cycle["extra_s"]
    return AnchorPlan([ids[k] for k in order], report)


def _cost(model, xy, xy_mm, sizes, order, photo_of, ids):
    r = slip_ratios(model, xy, sizes, order)
    visits = _visits([ids[k] for k in order], photo_of) if photo_of else 0
    travel = path_mm(xy_mm, order)
    return {"predicted_slips": int(sum(x >= 1.0 for x in r)), "at_risk": int(sum(x >= RISK_RATIO for x in r)),
            "worst_torque_to_hold": float(max(r)),
            "first_slip": next((ids[k] for k, x in zip(order, r) if x >= 1.0), None),
            "travel_mm": travel, "photo_visits": visits,
            "time_s": travel / TRAVEL_MM_PER_S + visits * PHOTO_VISIT_S}
