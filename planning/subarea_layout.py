"""Sub-area (photo) layout: the fewest camera footprints that cover every hole.

A photo centred at (cx, cy) covers hole i (countersink D_i) when
``|x_i - cx| <= W/2 - D_i/2 - m`` and ``|y_i - cy| <= H/2 - D_i/2 - m`` (W x H field of view at
the working height, margin m). Writing a_i, b_i for those half-widths, hole i is covered by every
centre in the box [x_i - a_i, x_i + a_i] x [y_i - b_i, y_i + b_i]: geometric set cover by
axis-aligned boxes.

Complete finite candidate set: any centre can be slid in +x until it reaches the smallest
right bound x_i + a_i among the holes it covers, without losing a hole, and likewise in +y.
So the centres cx in {x_i + a_i}, cy in {y_j + b_j} (with j inside i's strip) contain an optimal
cover. Duplicate and dominated (subset) candidates are dropped, then the exact set cover ILP is
solved with HiGHS (``scipy.optimize.milp``); on a time limit its dual bound is the proven lower
bound. The paper's overlapping grid (Fig. 11) and the greedy cover are kept for comparison.

Modules: ``layout_candidates`` (half-widths, the maximal candidate sets), ``layout_ilp`` (node
budgets, redundant rows, greedy, one group's ILP), ``layout_large`` (LP bound, tiles and
re-optimisation for large groups), ``layout_photos`` (assignment, re-centring, Fig. 1 risk);
this module splits the panel into independent groups and chooses the layout. Their public names
are re-exported here.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from models.errors import InputError

from .layout_candidates import _EPS, _as_matrix, _maximal_sets, candidate_sets, covers, half_widths  # noqa: F401
from .layout_ilp import (DEFAULT_NODE_LIMIT, NODES_PER_SECOND, _ilp_group, essential_rows,  # noqa: F401
                         greedy_cover, node_budget)
from .layout_large import (LNS_PASSES, TARGET_GAP, TILE_HOLES, TILE_MAX_NONZEROS, TILE_NODE_LIMIT,  # noqa: F401
                           TILE_PORTFOLIO, TILE_REL_GAP, WINDOW_HOLES, _large_group_cover, _lp, _tiles, lp_bound)
from .layout_photos import Photo, _photos, assign_nearest, constellation_ambiguity  # noqa: F401


@dataclass
class Layout:
    photos: list[Photo]
    method: str                   # "ilp", "greedy" or "grid"
    lower_bound: int              # proven lower bound on the number of photos
    optimal: bool
    solve_time_s: float
    n_candidates: int
    fov_mm: tuple[float, float]
    margin_mm: float
    info: dict = field(default_factory=dict)

    @property
    def n_photos(self) -> int:
        return len(self.photos)

    @property
    def gap(self) -> float:
        """Relative optimality gap (photos - bound) / photos."""
        return 0.0 if not self.photos else (len(self.photos) - self.lower_bound) / len(self.photos)


def cover_groups(A):
    """Independent groups of holes: connected components of the graph in which two holes are
    joined when one candidate covers both. No photo serves two groups, so the minimum cover is
    the sum of the groups' minima and so is any valid lower bound. Returns a list of
    (candidate indices, hole indices), largest first."""
    from scipy.sparse.csgraph import connected_components

    m, n = A.shape
    B = sp.bmat([[None, A.astype(np.int8)], [A.T.astype(np.int8), None]], format="csr")
    k, lab = connected_components(B, directed=False)
    cand_lab, hole_lab = lab[:m], lab[m:]
    c_order, h_order = np.argsort(cand_lab, kind="stable"), np.argsort(hole_lab, kind="stable")
    c_split = np.searchsorted(cand_lab[c_order], np.arange(k + 1))
    h_split = np.searchsorted(hole_lab[h_order], np.arange(k + 1))
    groups = [(c_order[c_split[g]:c_split[g + 1]], h_order[h_split[g]:h_split[g + 1]]) for g in range(k)]
    groups = [gr for gr in groups if len(gr[1])]
    groups.sort(key=lambda gr: (-len(gr[1]), int(gr[1][0])))
    return groups


def ilp_cover(A, time_limit_s=None, node_limit=None, progress=None, window_holes=None, xy=None, centres=None):
    """Minimum set cover on the candidate matrix A (M x N), group by independent group
    (``cover_groups``). A group of up to ``window_holes`` holes (default ``WINDOW_HOLES``) is one
    HiGHS ILP (``scipy.optimize.milp``) on a branch-and-bound node budget: a deterministic work
    limit, so the same panel gives the same photos under any machine load. A larger group is
    covered tile by tile and re-optimised (``_large_group_cover``), bounded by its LP relaxation. A group that
    runs out of nodes keeps its best cover (ILP incumbent or greedy) and its dual bound.
    Returns (chosen indices, lower bound, optimal?, status message)."""
    m, n = A.shape
    if n == 0:
        return np.zeros(0, int), 0, True, "empty"
    nodes = node_budget(node_limit, time_limit_s)
    window = int(window_holes or WINDOW_HOLES)
    A = A.tocsr()
    chosen, lb, n_opt, n_big = [], 0, 0, 0
    groups = cover_groups(A)
    for g, (cand, holes) in enumerate(groups):
        Ag = A[cand][:, holes]
        if len(holes) <= window:
            ch, lb_g, opt_g, _ = _ilp_group(Ag, nodes)
        else:
            n_big += 1
            pts = np.asarray(xy, float)[holes] if xy is not None else np.column_stack([np.arange(len(holes)), np.zeros(len(holes))])
            cen = np.asarray(centres, float)[cand] if centres is not None else pts[Ag.tocsr().indices[Ag.tocsr().indptr[:-1]]]
            ch, lb_g = _large_group_cover(Ag, cen, pts, TILE_HOLES, nodes)
            opt_g = lb_g >= len(ch)
        chosen.append(cand[ch])
        lb += lb_g
        n_opt += opt_g
        if progress is not None:
            progress(g + 1, len(groups))
    chosen = np.sort(np.concatenate(chosen))
    optimal = n_opt == len(groups)
    msg = (f"{len(groups)} independent groups, {n_opt} solved to optimality"
           + ("" if optimal else f", {len(groups) - n_opt} not closed ({n_big} above {window} holes: tiles + LP bound)"))
    return chosen, (len(chosen) if optimal else lb), optimal, msg


def grid_centres(extent_mm, fov_mm, margin_mm, max_countersink_mm):
    """The paper's overlapping grid (Fig. 11): the fewest evenly spaced centres whose covered
    boxes (for the largest countersink) tile ``extent_mm = (x0, y0, x1, y1)``; neighbouring
    footprints overlap by at least the largest countersink plus twice the margin."""
    x0, y0, x1, y1 = extent_mm
    a, b = (v[0] for v in half_widths([max_countersink_mm], fov_mm, margin_mm))
    out = []
    for lo, hi, h in ((x0, x1, a), (y0, y1, b)):
        k = max(1, math.ceil((hi - lo) / (2 * h) - 1e-9)) if h > 0 else 1
        out.append(np.array([0.5 * (lo + hi)]) if k == 1 else np.linspace(lo + h, hi - h, k))
    gx, gy = np.meshgrid(out[0], out[1])
    return np.column_stack([gx.ravel(), gy.ravel()])   # row by row: y outer, x inner


def subarea_layout(panel, fov_mm, margin_mm=1.0, method="ilp", time_limit_s=None, match_tol_mm=1.0,
                   node_limit=None) -> Layout:
    """Choose the photos for ``panel``: ``method`` is "ilp" (exact, or bounded on a node
    budget), "greedy" or "grid" (the paper's overlapping grid over the plate).
    ``node_limit``: branch-and-bound nodes per independent group of holes (default
    ``DEFAULT_NODE_LIMIT``); ``time_limit_s`` is deprecated and mapped to nodes at a fixed rate.
    ``solve_time_s`` is reported for information only: nothing depends on it."""
    xy = panel.xy()
    ids = [h.id for h in panel.holes]
    sizes = np.array([h.size for h in panel.holes])
    D = np.array([h.countersink_mm for h in panel.holes], dtype=float)
    a, b = half_widths(D, fov_mm, margin_mm, panel.name)
    t0 = time.perf_counter()
    if len(xy) == 0:
        return Layout([], method, 0, True, 0.0, 0, tuple(fov_mm), margin_mm)
    if method == "grid":
        centres = _grid_for_panel(panel, D, fov_mm, margin_mm)
        photos = _photos(xy, sizes, ids, a, b, centres, fov_mm, match_tol_mm)
        return Layout(photos, "grid", 0, False, time.perf_counter() - t0, len(centres), tuple(fov_mm), margin_mm,
                      {"grid_photos_including_empty": len(centres)})
    centres, A = candidate_sets(xy, a, b)
    t_cand = time.perf_counter() - t0
    if method == "greedy":
        chosen = greedy_cover(A)
        lb, optimal, msg = 0, False, "greedy"
    elif method == "ilp":
        chosen, lb, optimal, msg = ilp_cover(A, node_limit=node_budget(node_limit, time_limit_s), xy=xy, centres=centres)
    else:
        raise InputError(panel.name, "method", f"unknown layout method {method!r} (ilp, greedy, grid)")
    sel = centres[chosen]
    info = {"candidate_time_s": t_cand, "solver": msg, "source": method}
    if method == "ilp" and not optimal:
        # node budget: keep the best known cover (per-group ILP incumbents or greedy, global greedy, grid)
        for name, alt in (("greedy", centres[greedy_cover(A)]), ("grid", _grid_for_panel(panel, D, fov_mm, margin_mm))):
            alt = alt[np.unique(assign_nearest(xy, a, b, alt))]
            if len(alt) < len(sel):
                sel, info["source"] = alt, name
    # keep the chosen photos in row-by-row order of their centres, for readable output
    sel = sel[np.lexsort((sel[:, 0], sel[:, 1]))]
    photos = _photos(xy, sizes, ids, a, b, sel, fov_mm, match_tol_mm)
    return Layout(photos, method, lb, optimal, time.perf_counter() - t0, A.shape[0], tuple(fov_mm), margin_mm, info)


def _grid_for_panel(panel, D, fov_mm, margin_mm):
    from models.panel import EDGE_CLEARANCE_MM

    r = 0.5 * D.min() + EDGE_CLEARANCE_MM
    return grid_centres((r, r, panel.width_mm - r, panel.height_mm - r), fov_mm, margin_mm, D.max())
