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
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numba as nb
import numpy as np
import scipy.sparse as sp
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.spatial import cKDTree

from models.errors import InputError

_EPS = 1e-9


@dataclass(frozen=True)
class Photo:
    """One sub-area: where the camera looks and the holes it is responsible for."""
    center_mm: tuple[float, float]
    hole_ids: tuple[str, ...]
    hole_index: tuple[int, ...]
    landing_tolerance_mm: float   # see constellation_ambiguity
    ambiguity: float              # 0 = unique constellation .. 1 = a shifted copy matches all holes
    ambiguity_shift_mm: float     # length of the worst shift (nan if none)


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


def half_widths(countersink_mm, fov_mm, margin_mm, source="layout"):
    """(a_i, b_i): how far the photo centre may be from hole i in x and y."""
    W, H = (float(v) for v in fov_mm)
    D = np.asarray(countersink_mm, dtype=float)
    a = W / 2 - D / 2 - margin_mm
    b = H / 2 - D / 2 - margin_mm
    if np.any(a < 0) or np.any(b < 0):
        raise InputError(source, "fov_mm", f"a {W} x {H} mm field of view with {margin_mm} mm margin "
                                           f"cannot hold a {D.max()} mm countersink")
    return a, b


def covers(center, xy, a, b) -> np.ndarray:
    """Boolean mask of the holes a photo at ``center`` covers (the issue's rule)."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return (np.abs(xy[:, 0] - center[0]) <= a + 1e-7) & (np.abs(xy[:, 1] - center[1]) <= b + 1e-7)


def candidate_sets(xy, a, b):
    """The complete finite candidate set, reduced to maximal sets: (centres (M, 2), sparse
    coverage matrix A (M, N) bool).

    Centres start at cx = x_i + a_i, cy = y_j + b_j. A set S is kept only if no other hole's
    box meets the region R_S of centres that cover all of S (else S plus that hole is
    realisable, and sliding puts a superset in the list). Each kept centre is moved to the
    middle of R_S: the same holes, with the most slack. Strips, rows and the maximality test
    use sorted windows and a grid of hole boxes, so the work grows with n times the holes near
    one photo, not n^2."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    n = len(xy)
    if n == 0:
        return _as_matrix([], [], 0)
    idx, ptr, cen = _maximal_sets(np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1]),
                                  np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float), _EPS)
    sets, centres, seen = [], [], set()
    for k in range(len(ptr) - 1):
        members = idx[ptr[k]:ptr[k + 1]]
        key = members.tobytes()
        if key in seen:
            continue
        seen.add(key)
        sets.append(members)
        centres.append(cen[k])
    return _as_matrix(sets, centres, n)


@nb.njit(cache=True)
def _maximal_sets(x, y, a, b, eps):
    """Every maximal coverable set (sorted hole indices, CSR) and the middle of its centre region;
    a set may appear more than once."""
    n = x.shape[0]
    amax, bmax = a.max(), b.max()
    ox = np.argsort(x)
    xs = x[ox]
    # grid of holes for the maximality test: cells 2 amax x 2 bmax
    x0, y0 = x.min(), y.min()
    cwx, cwy = max(2 * amax, 1e-6), max(2 * bmax, 1e-6)
    gx = int((x.max() - x0) / cwx) + 1
    gy = int((y.max() - y0) / cwy) + 1
    cell = np.empty(n, np.int64)
    cnt = np.zeros(gx * gy + 1, np.int64)
    for i in range(n):
        c = int((x[i] - x0) / cwx) * gy + int((y[i] - y0) / cwy)
        cell[i] = c
        cnt[c + 1] += 1
    first = np.cumsum(cnt)
    fill = first[:-1].copy()
    items = np.empty(n, np.int64)
    for i in range(n):
        items[fill[cell[i]]] = i
        fill[cell[i]] += 1
    cap = 16 * n + 64
    out = np.empty(cap, np.int64)
    ptr = [0]
    cen_x = [0.0]
    cen_y = [0.0]
    cen_x.pop()
    cen_y.pop()
    m_out = 0
    cxs = np.unique(x + a)
    strip = np.empty(n, np.int64)
    for cx in cxs:
        lo = np.searchsorted(xs, cx - amax - eps)
        hi = np.searchsorted(xs, cx + amax + eps, side="right")
        ns = 0
        for k in range(lo, hi):
            i = ox[k]
            if abs(x[i] - cx) <= a[i] + eps:
                strip[ns] = i
                ns += 1
        if ns == 0:
            continue
        st = strip[:ns].copy()
        sy = y[st]
        o = np.argsort(sy)
        st = st[o]
        sy = sy[o]
        cys = np.unique(sy + b[st])
        for cy in cys:
            l0 = np.searchsorted(sy, cy - bmax - eps)
            h0 = np.searchsorted(sy, cy + bmax + eps, side="right")
            m = 0
            lo_x, hi_x, lo_y, hi_y = -np.inf, np.inf, -np.inf, np.inf
            for k in range(l0, h0):
                i = st[k]
                if abs(y[i] - cy) <= b[i] + eps:
                    m += 1
                    lo_x = max(lo_x, x[i] - a[i])
                    hi_x = min(hi_x, x[i] + a[i])
                    lo_y = max(lo_y, y[i] - b[i])
                    hi_y = min(hi_y, y[i] + b[i])
            if m == 0:
                continue
            # maximal: no box other than the members' meets R_S
            meets = 0
            i0 = max(0, int((lo_x - amax - eps - x0) / cwx))
            i1 = min(gx - 1, int((hi_x + amax + eps - x0) / cwx))
            j0 = max(0, int((lo_y - bmax - eps - y0) / cwy))
            j1 = min(gy - 1, int((hi_y + bmax + eps - y0) / cwy))
            for ci in range(i0, i1 + 1):
                for cj in range(j0, j1 + 1):
                    cc = ci * gy + cj
                    for q in range(first[cc], first[cc + 1]):
                        k = items[q]
                        if (x[k] - a[k] <= hi_x + eps and x[k] + a[k] >= lo_x - eps
                                and y[k] - b[k] <= hi_y + eps and y[k] + b[k] >= lo_y - eps):
                            meets += 1
                    if meets > m:
                        break
                if meets > m:
                    break
            if meets != m:
                continue
            if m_out + m > cap:
                cap = 2 * (m_out + m)
                bigger = np.empty(cap, np.int64)
                bigger[:m_out] = out[:m_out]
                out = bigger
            t = m_out
            for k in range(l0, h0):
                i = st[k]
                if abs(y[i] - cy) <= b[i] + eps:
                    out[t] = i
                    t += 1
            out[m_out:t] = np.sort(out[m_out:t])
            m_out = t
            ptr.append(m_out)
            cen_x.append(0.5 * (lo_x + hi_x))
            cen_y.append(0.5 * (lo_y + hi_y))
    cen = np.empty((len(cen_x), 2))
    for k in range(len(cen_x)):
        cen[k, 0] = cen_x[k]
        cen[k, 1] = cen_y[k]
    return out[:m_out], np.array(ptr, np.int64), cen


def _as_matrix(sets, centres, n):
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    indptr = np.cumsum([0] + [len(s) for s in sets])
    indices = np.concatenate(sets) if sets else np.zeros(0, int)
    A = sp.csr_matrix((np.ones(len(indices), dtype=bool), indices, indptr), shape=(len(sets), n))
    return centres, A


def essential_rows(A) -> np.ndarray:
    """Holes worth a cover constraint: hole j can be dropped when some hole i is covered only
    by candidates that also cover j (covering i then covers j)."""
    At = A.T.tocsr().astype(np.int32)
    deg = np.diff(At.indptr)
    inter = (At @ At.T).tocoo()
    i, j, v = inter.row, inter.col, inter.data
    # C_i subset of C_j  <=>  |C_i & C_j| == |C_i|; drop j (ties: keep the lower index)
    red = (i != j) & (v == deg[i]) & ((deg[j] > deg[i]) | ((deg[j] == deg[i]) & (i < j)))
    keep = np.ones(A.shape[1], dtype=bool)
    keep[j[red]] = False
    return np.flatnonzero(keep)


DEFAULT_NODE_LIMIT = 2000    # branch-and-bound nodes per independent group of holes
NODES_PER_SECOND = 1000      # deprecated time_limit_s -> node_limit, a fixed rate (never measured at run time)


def node_budget(node_limit=None, time_limit_s=None) -> int:
    """Branch-and-bound nodes per group: ``node_limit`` if given, else the deprecated
    ``time_limit_s`` at ``NODES_PER_SECOND``, else ``DEFAULT_NODE_LIMIT``."""
    if node_limit is not None:
        return max(1, int(node_limit))
    if time_limit_s is not None:
        warnings.warn("time_limit_s is deprecated: the photo ILP runs on a node budget (node_limit=); "
                      "it is mapped to nodes at a fixed rate", DeprecationWarning, stacklevel=3)
        return max(1, int(round(NODES_PER_SECOND * float(time_limit_s))))
    return DEFAULT_NODE_LIMIT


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


def _ilp_group(A, node_limit, rel_gap=0.0):
    """Minimum cover of one group: (chosen rows of A, integer lower bound, optimal?, status)."""
    m, n = A.shape
    if m == 1:
        return np.zeros(1, int), 1, True, 0
    rows = essential_rows(A)
    cons = LinearConstraint(A.T.tocsr()[rows].astype(float), lb=np.ones(len(rows)), ub=np.full(len(rows), np.inf))
    res = milp(np.ones(m), constraints=cons, integrality=np.ones(m), bounds=Bounds(0, 1),
               options={"node_limit": int(node_limit), "disp": False, "mip_rel_gap": float(rel_gap)})
    greedy = greedy_cover(A)
    chosen = np.flatnonzero(res.x > 0.5) if res.x is not None else greedy
    if len(greedy) < len(chosen):
        chosen = greedy
    bound = getattr(res, "mip_dual_bound", None)
    lb = int(math.ceil(bound - 1e-6)) if bound is not None and np.isfinite(bound) else 1
    lb = max(1, min(lb, len(chosen)))
    return chosen, lb, bool(res.status == 0 or lb >= len(chosen)), res.status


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


WINDOW_HOLES = 400           # groups up to this size are one ILP; larger ones go tile by tile
TILE_HOLES = 1500            # holes per tile of a large group (re-optimisation tiles: twice that)
LNS_PASSES = 2               # re-optimisation sweeps over a large group (two tile offsets each)
TILE_NODE_LIMIT = 100        # nodes per tile ILP (no optimality is claimed for a large group)
TILE_REL_GAP = 0.01          # a tile ILP stops within 1 % of its own bound


def _lp(A):
    """LP relaxation (HiGHS interior point): (certified integer bound, primal x). The bound comes
    from the dual: any y >= 0 with A y <= 1 on every candidate proves sum(y) photos, so the
    solver's dual is scaled to be exactly feasible before it is summed (no tolerance can
    overclaim)."""
    from scipy.optimize import linprog

    m, n = A.shape
    A = A.tocsr().astype(float)
    res = linprog(np.ones(m), A_ub=-A.T.tocsr(), b_ub=-np.ones(n), bounds=(0, None), method="highs-ipm")
    if res.status != 0:
        return 1, np.zeros(m)
    y = np.maximum(-np.asarray(res.ineqlin.marginals, float), 0.0)
    load = float((A @ y).max()) if m else 1.0
    return max(1, int(math.ceil(y.sum() / max(1.0, load) - 1e-9))), np.asarray(res.x, float)


def _tiles(pts, holes_per_tile, offset=0.0):
    """Tile index of each point on a square grid sized for about ``holes_per_tile`` points per
    tile, shifted by ``offset`` tiles; tiles are numbered row by row, serpentine."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    area = max(float(np.prod(np.maximum(hi - lo, 1.0))), 1.0)
    s = math.sqrt(area * holes_per_tile / max(len(pts), 1))
    ij = np.floor((pts - lo) / s + offset).astype(int)
    ncol = int(ij[:, 0].max()) + 1
    col = np.where(ij[:, 1] % 2 == 0, ij[:, 0], ncol - 1 - ij[:, 0])
    return ij[:, 1] * ncol + col


def _large_group_cover(A, centres, xy, window, nodes):
    """Cover a group too large for one ILP; returns (chosen rows of A, certified LP bound).

    1. LP relaxation: its certified bound, and every candidate at x = 1 is taken.
    2. The remaining holes tile by tile (about ``window`` = ``TILE_HOLES`` holes each): an exact ILP over every
       candidate that covers one of the tile's still uncovered holes.
    3. ``LNS_PASSES`` re-optimisation sweeps over tiles at two offsets: the photos centred in a
       tile, and the holes only they cover, are re-solved exactly; kept only if fewer.
    All steps are deterministic work; no optimality claim beyond the bound."""
    m, n = A.shape
    Ar, Ac = A.tocsr(), A.tocsc()
    lb, x = _lp(Ar)
    count = np.zeros(n, dtype=np.int64)
    chosen = np.zeros(m, dtype=bool)

    def take(rows, sign=1):
        for k in rows:
            chosen[k] = sign > 0
            count[Ar.indices[Ar.indptr[k]:Ar.indptr[k + 1]]] += sign

    def solve(holes):
        sub = Ac[:, holes].tocsr()
        cand = np.flatnonzero(np.diff(sub.indptr) > 0)
        ch, _, _, _ = _ilp_group(sub[cand], min(nodes, TILE_NODE_LIMIT), TILE_REL_GAP)
        return cand[ch]

    take(np.flatnonzero(x > 1 - 1e-6))
    tile = _tiles(xy, window)
    for t in np.unique(tile):
        todo = np.flatnonzero((tile == t) & (count == 0))
        if len(todo):
            take(solve(todo))
    ctile_base = centres
    for _ in range(LNS_PASSES):
        for off in (0.5, 0.0):
            pts = np.vstack([xy, ctile_base])
            tiles_all = _tiles(pts, 2 * window, off)
            ct = tiles_all[n:]
            for t in np.unique(ct[chosen]):
                P = np.flatnonzero(chosen & (ct == t))
                if len(P) < 2:
                    continue
                own = np.zeros(n, dtype=np.int64)
                for k in P:
                    own[Ar.indices[Ar.indptr[k]:Ar.indptr[k + 1]]] += 1
                excl = np.flatnonzero((own > 0) & (own == count))
                if len(excl) == 0:
                    take(P, -1)
                    continue
                new = solve(excl)
                if len(new) < len(P):
                    take(P, -1)
                    take(new)
    out = np.flatnonzero(chosen)
    return out, min(lb, len(out))


def lp_bound(A) -> int:
    """ceil of the LP relaxation, certified from the dual (``_lp``): a proven lower bound."""
    return _lp(A)[0] if A.shape[1] else 0


def greedy_cover(A) -> np.ndarray:
    """Classic greedy set cover (ln N approximation): the candidate covering most uncovered holes."""
    A = A.tocsr()
    m, n = A.shape
    uncovered = np.ones(n, dtype=bool)
    chosen = []
    AT = A.astype(np.int32)
    while uncovered.any():
        gains = AT @ uncovered.astype(np.int32)
        k = int(np.argmax(gains))
        if gains[k] == 0:
            raise RuntimeError("candidate set does not cover every hole")
        chosen.append(k)
        uncovered[A.indices[A.indptr[k]:A.indptr[k + 1]]] = False
    return np.array(chosen, dtype=int)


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


def assign_nearest(xy, a, b, centres):
    """Each hole goes to the covering photo whose centre is nearest (edge holes image worse).
    Only centres within hypot(a_i, b_i) can cover hole i: a KD-tree finds them, so memory stays
    linear in the holes."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    owner = np.full(len(xy), -1, dtype=int)
    if len(centres) == 0:
        if len(xy):
            raise RuntimeError("hole 0 is covered by no photo")
        return owner
    near = cKDTree(centres).query_ball_point(xy, r=np.hypot(a, b) + 1e-6)
    for i, ks in enumerate(near):
        if not ks:
            continue
        ks = np.asarray(ks, dtype=int)
        c = centres[ks]
        ok = (np.abs(c[:, 0] - xy[i, 0]) <= a[i] + 1e-7) & (np.abs(c[:, 1] - xy[i, 1]) <= b[i] + 1e-7)
        if ok.any():
            d = np.where(ok, np.hypot(c[:, 0] - xy[i, 0], c[:, 1] - xy[i, 1]), np.inf)
            j = np.flatnonzero(d == d.min())
            owner[i] = int(ks[j].min())          # ties: the lowest centre index, as argmin did
    if np.any(owner < 0):
        raise RuntimeError(f"hole {int(np.flatnonzero(owner < 0)[0])} is covered by no photo")
    return owner


def constellation_ambiguity(xy, sizes, members, fov_mm, center, match_tol_mm=1.0, max_shift_mm=None, tree=None):
    """Fig. 1 risk of one photo, as two numbers.

    * ``landing_tolerance_mm``: the largest camera landing error e for which the servo's rule
      "the hole nearest the image centre is the target" still picks the right hole for every
      hole of this photo: min over its holes of min(half the distance to the nearest other panel
      hole, the distance the hole can move before it leaves the field of view).
    * ``ambiguity``: self-similarity of the constellation. For every shift t (a difference
      p_j - p_i between a hole of the photo and any same-size panel hole with |t| <= max_shift,
      default min(W, H)/2), the fraction of the photo's holes that land within ``match_tol_mm``
      of a same-size hole after the shift. The maximum over t: 0 means no shifted copy of the
      pattern fits anything but itself, 1 means a position error of |t| would be invisible
      (a regular grid with pitch |t|). ``ambiguity_shift_mm`` is that |t|.
    """
    xy = np.asarray(xy, dtype=float)
    sizes = np.asarray(sizes)
    members = np.asarray(members, dtype=int)
    W, H = fov_mm
    if max_shift_mm is None:
        max_shift_mm = 0.5 * min(W, H)
    tree = cKDTree(xy) if tree is None else tree
    P = xy[members]
    if len(xy) > 1:
        dnn, _ = tree.query(P, k=2)
        half_nn = 0.5 * dnn[:, 1]
    else:
        half_nn = np.full(len(P), np.inf)
    in_view = np.minimum(W / 2 - np.abs(P[:, 0] - center[0]), H / 2 - np.abs(P[:, 1] - center[1]))
    landing = float(np.min(np.minimum(half_nn, in_view))) if len(P) else float("nan")
    if len(P) == 0:
        return landing, 0.0, float("nan")
    nb = tree.query_ball_point(P, r=max_shift_mm)
    shifts = []
    for i, js in enumerate(nb):
        js = [j for j in js if j != members[i] and sizes[j] == sizes[members[i]]]
        if js:
            shifts.append(xy[js] - P[i])
    if not shifts:
        return landing, 0.0, float("nan")
    T = np.unique(np.round(np.concatenate(shifts) / (0.5 * match_tol_mm)) * (0.5 * match_tol_mm), axis=0)
    Q = (P[None, :, :] + T[:, None, :]).reshape(-1, 2)
    dist, idx = tree.query(Q, k=1, distance_upper_bound=match_tol_mm)
    hit = np.isfinite(dist)
    idx = np.where(hit, idx, 0)
    hit &= sizes[idx] == np.tile(sizes[members], len(T))
    frac = hit.reshape(len(T), len(P)).mean(axis=1)
    # the worst shift; among equally bad ones the shortest (the smallest invisible error)
    norms = np.hypot(T[:, 0], T[:, 1])
    worst = np.flatnonzero(frac >= frac.max() - 1e-12)
    k = int(worst[np.argmin(norms[worst])])
    return landing, float(frac[k]), float(norms[k])


def _photos(panel_xy, sizes, ids, a, b, centres, fov_mm, match_tol_mm):
    owner = assign_nearest(panel_xy, a, b, centres)
    by_owner = np.argsort(owner, kind="stable")
    split = np.searchsorted(owner[by_owner], np.arange(len(centres) + 1))
    tree = cKDTree(panel_xy)
    photos = []
    x, y = panel_xy[:, 0], panel_xy[:, 1]
    for k, c in enumerate(centres):
        members = by_owner[split[k]:split[k + 1]]
        if members.size == 0:
            continue    # every hole is nearer another photo: this one is redundant
        # re-centre on the middle of its own holes, as far as they all stay covered
        lo_x, hi_x = np.max(x[members] - a[members]), np.min(x[members] + a[members])
        lo_y, hi_y = np.max(y[members] - b[members]), np.min(y[members] + b[members])
        mid = (0.5 * (x[members].min() + x[members].max()), 0.5 * (y[members].min() + y[members].max()))
        c = (float(np.clip(mid[0], lo_x, hi_x)), float(np.clip(mid[1], lo_y, hi_y)))
        land, amb, shift = constellation_ambiguity(panel_xy, sizes, members, fov_mm, c, match_tol_mm, tree=tree)
        photos.append(Photo((float(c[0]), float(c[1])), tuple(ids[i] for i in members),
                            tuple(int(i) for i in members), land, amb, shift))
    return photos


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
