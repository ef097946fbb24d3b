"""Screw sequence: the order of photos and of the holes within them that minimises cycle time.

Cycle model (all move costs are ruckig rest-to-rest durations in joint space):

    home -> photo stop -> [ (feeder trip) -> camera over hole -> servo -> driver over hole
    -> screw ] for each hole of the photo -> next photo ... -> home

* blow-feed driver: no trips; a constant feed time per screw.
* presenter feeders (one per screw size, at given positions in {F}): before each hole the
  driver goes to the feeder of that hole's size and picks a screw, so the cost of going from
  hole i to hole j is  t(drv_i -> feeder(size_j)) + pick + t(feeder(size_j) -> cam_j), an
  asymmetric cost that depends on the mix of sizes.

Photos are ordered as a closed tour from home over the photo stops; then the holes of each photo
as an open path from its photo stop to the next photo's stop (``planning.tsp.solve_path``,
exact for <= 12 holes). The baseline is the paper's order: the overlapping grid's photos row by
row and the holes in each row by row (serpentine, rows ``row_band_mm`` tall).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .moves import duration_matrix, move_duration
from .tsp import solve_path, solve_tour, solve_tour_xy, tour_cost, tour_length_xy


@dataclass(frozen=True)
class CycleTimes:
    """Fixed process times (s) that do not depend on the order."""
    photo_s: float = 0.35          # exposure + hole detection of one sub-area photo
    servo_s: float = 0.9           # approximate + precise visual positioning over a hole
    screw_s: float = 1.2           # slide down, tighten, slide up
    blow_feed_s: float = 0.4       # blow-feed of one screw into the bit
    pick_s: float = 0.5            # pick one screw at a presenter feeder


@dataclass(frozen=True)
class Feeder:
    """``kind`` is "blow" or "presenter"; presenter positions are {F} coordinates (mm) of the
    pick point of each size's feeder, at the plate-surface height."""
    kind: str = "blow"
    positions_mm: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in ("blow", "presenter"):
            raise ValueError(f"feeder kind must be 'blow' or 'presenter', not {self.kind!r}")


BLOW_FEED = Feeder("blow")


# ------------------------------------------------------------------ orders without photos

def row_by_row(xy, row_band_mm=5.0, serpentine=True) -> np.ndarray:
    """The paper's order: rows of height ``row_band_mm`` from low y up, left to right (and
    right to left on every other row if ``serpentine``)."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    if len(xy) == 0:
        return np.zeros(0, int)
    band = np.floor((xy[:, 1] - xy[:, 1].min()) / row_band_mm).astype(int)
    rows = np.unique(band)
    out = []
    for k, r in enumerate(rows):
        idx = np.flatnonzero(band == r)
        idx = idx[np.argsort(xy[idx, 0], kind="stable")]
        if serpentine and k % 2:
            idx = idx[::-1]
        out.append(idx)
    return np.concatenate(out)


@dataclass
class HoleOrder:
    order: np.ndarray               # indices into the points, closed tour starting at order[0]
    tour_length_mm: float           # Euclidean length of that closed tour
    cost: float                     # the optimised cost (mm or s)
    cost_kind: str                  # "euclidean" or "ruckig"
    baseline_cost: float            # row-by-row with the same cost
    q: np.ndarray | None = None     # driver joint configurations (ruckig cost only)


def order_holes(points_mm, cost="euclidean", time_limit_s=None, seed=0, X_WF=None, plate_size_m=(0.5, 0.2, 0.005),
                q_seed=None, row_band_mm=5.0, iterations=None) -> HoleOrder:
    """Closed tour over the holes alone (blow-feed driver, no camera).

    ``cost="euclidean"``: plate distance in mm (the TSP-literature comparison), solved on the
    coordinates with no n x n matrix (memory linear in the holes);
    ``cost="ruckig"``: joint-space move time between the driver stops (s), from IK.
    ``iterations``: kicks of the tour search (default ``tsp.default_kicks(n)``);
    ``time_limit_s`` is deprecated and mapped to kicks at a fixed rate."""
    P = np.asarray(points_mm, float).reshape(-1, 2)
    base = row_by_row(P, row_band_mm)
    if cost == "euclidean":
        if len(P) == 0:
            return HoleOrder(np.zeros(0, int), 0.0, 0.0, cost, 0.0, None)
        from .tsp import kick_budget

        tour, c = solve_tour_xy(P, iterations=kick_budget(len(P), iterations, time_limit_s), seed=seed,
                                start=int(base[0]))
        return HoleOrder(tour, c, c, cost, tour_length_xy(P, base), None)
    elif cost == "ruckig":
        from .ik import _solver_for

        solver = _solver_for(X_WF, plate_size_m)
        Q = np.empty((len(P), 6))
        q = q_seed
        for i in base:                       # seed along the row-by-row order: one branch
            q = solver.driver(P[i], q).q
            Q[i] = q
        D = duration_matrix(Q)
    else:
        raise ValueError(f"cost must be 'euclidean' or 'ruckig', not {cost!r}")
    if len(P) == 0:
        return HoleOrder(np.zeros(0, int), 0.0, 0.0, cost, 0.0, Q)
    tour, c = solve_tour(D, time_limit_s=time_limit_s, seed=seed, start=int(base[0]), iterations=iterations)
    return HoleOrder(tour, tour_length_xy(P, tour), c, cost, tour_cost(D, base), Q)


# ------------------------------------------------------------------ the full job

@dataclass
class JobStops:
    """Joint configurations of every stop of a job (rows follow the photo / hole indices)."""
    home: np.ndarray              # (6,)
    photo: np.ndarray             # (n_photos, 6) camera over each photo centre
    camera: np.ndarray            # (n_holes, 6) camera over each hole
    driver: np.ndarray            # (n_holes, 6) driver over each hole
    sizes: list                   # screw size of each hole
    feeder: dict = field(default_factory=dict)   # size -> (6,) driver at that size's feeder


def _incoming(stops: JobStops, Q_from, holes, feeder: Feeder, times: CycleTimes):
    """(len(Q_from), len(holes)) time from each configuration to being over hole j with a screw."""
    if feeder.kind == "blow":
        return duration_matrix(Q_from, stops.camera[holes])
    out = np.empty((len(Q_from), len(holes)))
    for k, j in enumerate(holes):
        qf = stops.feeder[stops.sizes[j]]
        out[:, k] = move_duration(Q_from, qf[None, :]) + times.pick_s + move_duration(qf, stops.camera[j])
    return out


def photo_hole_order(stops: JobStops, photo, next_q, holes, feeder: Feeder, times: CycleTimes, seed=0):
    """Best order of ``holes`` from photo stop ``photo`` to configuration ``next_q``; (order, s)."""
    holes = np.asarray(holes, int)
    m = len(holes)
    # nodes: 0 = photo stop, 1..m = holes (enter at camera, leave at driver), m+1 = next stop
    C = np.full((m + 2, m + 2), 1e6)
    C[0, 1:m + 1] = _incoming(stops, stops.photo[photo][None, :], holes, feeder, times)[0]
    C[1:m + 1, 1:m + 1] = _incoming(stops, stops.driver[holes], holes, feeder, times)
    C[1:m + 1, m + 1] = move_duration(stops.driver[holes], next_q[None, :])
    if m == 0:
        C[0, 1] = move_duration(stops.photo[photo], next_q)
    np.fill_diagonal(C, 1e6)
    path, c = solve_path(C, seed=seed)
    return holes[path[1:-1] - 1], float(c)


def path_time(stops: JobStops, photo, next_q, order, feeder: Feeder, times: CycleTimes) -> float:
    """Move time of a given hole order inside one photo (same model as photo_hole_order)."""
    order = np.asarray(order, int)
    if len(order) == 0:
        return float(move_duration(stops.photo[photo], next_q))
    t = _incoming(stops, stops.photo[photo][None, :], order[:1], feeder, times)[0, 0]
    for a, b in zip(order[:-1], order[1:]):
        t += _incoming(stops, stops.driver[a][None, :], [b], feeder, times)[0, 0]
    return float(t + move_duration(stops.driver[order[-1]], next_q))


def fixed_time(n_photos, sizes, feeder: Feeder, times: CycleTimes, stops: JobStops) -> float:
    """Order-independent time: photos, servoing, camera->driver shift, screwing, feeding."""
    n = len(sizes)
    shift = float(np.sum(move_duration(stops.camera, stops.driver))) if n else 0.0
    feed = times.blow_feed_s * n if feeder.kind == "blow" else 0.0
    return n_photos * times.photo_s + n * (times.servo_s + times.screw_s) + shift + feed


@dataclass
class Sequence:
    photo_order: list             # indices into the photos
    holes: list                   # hole indices in screw order
    per_photo: list               # hole index lists, in photo_order
    move_time_s: float
    cycle_time_s: float


def sequence_job(stops: JobStops, photo_members, feeder: Feeder = BLOW_FEED, times: CycleTimes = CycleTimes(),
                 seed=0, iterations=None) -> Sequence:
    """Order photos (closed tour from home) and holes within each photo; predicted cycle time.
    ``iterations``: kicks of the photo-tour search (default ``tsp.default_kicks``); the hole
    paths inside the photos are exact or run their own fixed budget."""
    n_ph = len(photo_members)
    Q = np.vstack([stops.home[None, :], stops.photo])
    D = duration_matrix(Q)
    if n_ph + 1 > 3:
        tour, _ = solve_tour(D, seed=seed, start=0, iterations=iterations)
    else:
        tour = np.arange(n_ph + 1)
    order = [int(k) - 1 for k in tour[1:]]
    # the tour may run either way round: pick the direction that is cheaper with the holes
    best = None
    for direction in (order, order[::-1]):
        seq, per, total = [], [], 0.0
        for k, p in enumerate(direction):
            nxt = stops.photo[direction[k + 1]] if k + 1 < len(direction) else stops.home
            prev = stops.home if k == 0 else None
            if prev is not None:
                total += float(move_duration(prev, stops.photo[p]))
            hole_order, c = photo_hole_order(stops, p, nxt, photo_members[p], feeder, times, seed)
            total += c
            seq.extend(int(h) for h in hole_order)
            per.append([int(h) for h in hole_order])
        if best is None or total < best[2]:
            best = (list(direction), seq, total, per)
    photo_order, seq, move_t, per = best
    cyc = move_t + fixed_time(n_ph, stops.sizes, feeder, times, stops)
    return Sequence(photo_order, seq, per, move_t, cyc)


def baseline_sequence(stops: JobStops, photo_centres, photo_members, xy, feeder: Feeder = BLOW_FEED,
                      times: CycleTimes = CycleTimes(), row_band_mm=5.0) -> Sequence:
    """The paper's order for the given photos: photos row by row (raster, as A-B-C-D in its
    Fig. 11), holes within each photo row by row (serpentine)."""
    centres = np.asarray(photo_centres, float).reshape(-1, 2)
    order = list(np.lexsort((centres[:, 0], np.round(centres[:, 1], 6)))) if len(centres) else []
    total, seq, per = 0.0, [], []
    for k, p in enumerate(order):
        if k == 0:
            total += float(move_duration(stops.home, stops.photo[p]))
        members = np.asarray(photo_members[p], int)
        local = members[row_by_row(np.asarray(xy)[members], row_band_mm)] if len(members) else members
        nxt = stops.photo[order[k + 1]] if k + 1 < len(order) else stops.home
        total += path_time(stops, p, nxt, local, feeder, times)
        seq.extend(int(h) for h in local)
        per.append([int(h) for h in local])
    if not order:
        total = 0.0
    cyc = total + fixed_time(len(order), stops.sizes, feeder, times, stops)
    return Sequence([int(p) for p in order], seq, per, total, cyc)
