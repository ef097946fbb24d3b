"""Travelling-salesman heuristics for the screw sequence (numba).

* ``solve_tour(D)``: closed tour on a symmetric cost matrix; ``solve_tour_xy(P)``: the same on
  plate coordinates (Euclidean, mm) without any n x n matrix, so memory stays linear (10,000
  holes need no 800 MB matrix). Construction: nearest neighbour (a spatial grid in the
  coordinate form). Then 2-opt and Or-opt (segments of 1-3, both orientations) on K-nearest
  neighbour lists with don't-look bits (an active-node queue), then iterated local search:
  a local segment-swap kick (a double bridge on three short consecutive segments), local
  search from the six touched nodes, keep if shorter, else undo. Every move is one, two or
  three 2-opt reversals of the shorter side, logged in a journal, so a rejected kick is undone
  in the time it took and no step costs O(n).
* ``solve_path(C)`` (``tsp_path``): open path from node 0 to node n-1 on an asymmetric matrix (the holes of
  one photo: entered at the camera stop, left at the driver stop). Exact Held-Karp dynamic
  programming for <= 12 free stops, else 2-opt (reversal costs by prefix sums) and Or-opt
  with the same iterated local search.

Modules: ``tsp_construct`` (neighbour lists, nearest-neighbour starts), ``tsp_search`` (the
numba local search and kicks), ``tsp_path`` (Held-Karp, asymmetric open paths); this module
holds the budgets and the entry points and re-exports the rest.

Reproducible: every search runs on an iteration budget (kicks), never on the wall clock, so the
same input and seed give the same tour on any machine under any load. ``time_limit_s`` is still
accepted (deprecated) and mapped to kicks at ``KICKS_PER_SECOND``, a fixed constant.
"""
from __future__ import annotations

import warnings

import numpy as np

from .tsp_construct import _grid_nearest_neighbour, _nearest_neighbour, neighbour_lists, neighbour_lists_xy
from .tsp_path import (EXACT_MAX_STOPS, _held_karp, _held_karp_closed, _path_cost, _path_ils,  # noqa: F401
                       _path_local_search, solve_closed_asymmetric, solve_path)
from .tsp_search import _ils, _local_search  # noqa: F401

KICKS_PER_NODE = 100          # default budget: kicks = KICKS_PER_NODE * n, within the bounds below
MIN_KICKS, MAX_KICKS = 2_000, 300_000
KICKS_PER_SECOND = 60_000     # deprecated time_limit_s -> kicks (measured rate, 1000 holes, this machine)
_NO_D = np.zeros((0, 0))
_NO_X = np.zeros((0, 2))


def default_kicks(n: int) -> int:
    """The deterministic default budget of the iterated local search for n nodes."""
    return int(min(MAX_KICKS, max(MIN_KICKS, KICKS_PER_NODE * n)))


def kick_budget(n: int, iterations=None, time_limit_s=None) -> int:
    """Kicks to run: ``iterations`` if given, else the deprecated ``time_limit_s`` mapped at
    ``KICKS_PER_SECOND`` (never measured at run time), else ``default_kicks(n)``."""
    if iterations is not None:
        return max(0, int(iterations))
    if time_limit_s is not None:
        warnings.warn("time_limit_s is deprecated: the tour search runs on an iteration budget "
                      "(iterations=); it is mapped to kicks at a fixed rate", DeprecationWarning, stacklevel=3)
        return max(0, int(round(KICKS_PER_SECOND * float(time_limit_s))))
    return default_kicks(n)


def tour_cost(D, tour, closed=True) -> float:
    t = np.asarray(tour)
    c = float(D[t[:-1], t[1:]].sum())
    return c + float(D[t[-1], t[0]]) if closed else c


def tour_length_xy(P, tour, closed=True) -> float:
    """Euclidean length of a tour over the points P (no distance matrix)."""
    P = np.asarray(P, float)
    t = np.asarray(tour, int)
    if len(t) < 2:
        return 0.0
    Q = P[t]
    L = float(np.hypot(*(Q[1:] - Q[:-1]).T).sum())
    return L + float(np.hypot(*(Q[0] - Q[-1]))) if closed else L


def _rotate(tour, start):
    i = int(np.flatnonzero(tour == start)[0])
    return np.roll(tour, -i)


def solve_tour(D, time_limit_s=None, seed=0, k=10, start=0, iterations=None):
    """Closed tour on the symmetric matrix D; returns (tour starting at ``start``, cost).
    ``iterations``: kicks of the iterated local search (default ``default_kicks(n)``);
    ``time_limit_s`` is deprecated and mapped to kicks (see ``kick_budget``)."""
    D = np.ascontiguousarray(D, dtype=np.float64)
    n = D.shape[0]
    if n <= 3:
        t = np.arange(n)
        return t, tour_cost(D, t) if n else 0.0
    if n - 1 <= EXACT_MAX_STOPS:
        path, c = _held_karp_closed(D, start)
        return path, c
    iters = kick_budget(n, iterations, time_limit_s)
    neigh = neighbour_lists(D, k)
    tour = _nearest_neighbour(D, start)
    seed_ = int(np.random.default_rng(seed).integers(2**31 - 1))
    _ils(D, _NO_X, neigh, tour, tour_cost(D, tour), iters, seed_, 50)
    tour = _rotate(tour, start)
    return tour, tour_cost(D, tour)


def solve_tour_xy(P, iterations=None, seed=0, k=10, start=0):
    """Closed Euclidean tour over the points P (n, 2) without a distance matrix: memory O(n k).
    Returns (tour starting at ``start``, length)."""
    X = np.ascontiguousarray(np.asarray(P, dtype=np.float64).reshape(-1, 2))
    n = len(X)
    if n - 1 <= EXACT_MAX_STOPS:
        D = np.hypot(X[:, None, 0] - X[None, :, 0], X[:, None, 1] - X[None, :, 1])
        return solve_tour(D, seed=seed, start=start, iterations=0)
    iters = kick_budget(n, iterations)
    neigh = neighbour_lists_xy(X, k)
    tour = _grid_nearest_neighbour(X, start)
    seed_ = int(np.random.default_rng(seed).integers(2**31 - 1))
    _ils(_NO_D, X, neigh, tour, tour_length_xy(X, tour), iters, seed_, 50)
    tour = _rotate(tour, start)
    return tour, tour_length_xy(X, tour)
