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
from dataclasses import dataclass, field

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
    middle of R_S: the same holes, with the most slack."""
    xy = np.asarray(xy, dtype=float)
    n = len(xy)
    x, y = xy[:, 0], xy[:, 1]
    order_x = np.argsort(x)
    xs_sorted = x[order_x]
    amax = float(a.max())
    sets, centres, seen = [], [], set()
    for cx in np.unique(x + a):
        strip = np.flatnonzero(np.abs(x - cx) <= a + _EPS)
        if strip.size == 0:
            continue
        ys, bs = y[strip], b[strip]
        cys = np.unique(ys + bs)
        M = np.abs(ys[None, :] - cys[:, None]) <= bs[None, :] + _EPS          # (rows, strip)
        lo_x = np.where(M, (x - a)[strip][None, :], -np.inf).max(axis=1)
        hi_x = np.where(M, (x + a)[strip][None, :], np.inf).min(axis=1)
        lo_y = np.where(M, (ys - bs)[None, :], -np.inf).max(axis=1)
        hi_y = np.where(M, (ys + bs)[None, :], np.inf).min(axis=1)
        # holes whose x-box can meet some R_S: |x_k - cx| <= a_k + 2 amax
        w0, w1 = np.searchsorted(xs_sorted, [cx - 3 * amax, cx + 3 * amax])
        win = order_x[w0:w1]
        xw, yw, aw, bw = x[win], y[win], a[win], b[win]
        meets = ((xw[None, :] - aw[None, :] <= hi_x[:, None] + _EPS) & (xw[None, :] + aw[None, :] >= lo_x[:, None] - _EPS)
                 & (yw[None, :] - bw[None, :] <= hi_y[:, None] + _EPS) & (yw[None, :] + bw[None, :] >= lo_y[:, None] - _EPS))
        maximal = meets.sum(axis=1) == M.sum(axis=1)
        for r in np.flatnonzero(maximal):
            members = strip[M[r]]
            key = members.tobytes()
            if key in seen:
                continue
            seen.add(key)
            sets.append(members)
            centres.append((0.5 * (lo_x[r] + hi_x[r]), 0.5 * (lo_y[r] + hi_y[r])))
    return _as_matrix(sets, centres, n)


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


def ilp_cover(A, time_limit_s=2.0):
    """Exact minimum set cover on the candidate matrix A (M x N). Returns
    (chosen indices, lower bound, optimal?, solver status message)."""
    m, n = A.shape
    if n == 0:
        return np.zeros(0, int), 0, True, "empty"
    rows = essential_rows(A)
    cons = LinearConstraint(A.T.tocsr()[rows].astype(float), lb=np.ones(len(rows)), ub=np.full(len(rows), np.inf))
    res = milp(np.ones(m), constraints=cons, integrality=np.ones(m), bounds=Bounds(0, 1),
               options={"time_limit": float(time_limit_s), "disp": False, "mip_rel_gap": 0.0})
    if res.x is None:
        chosen = greedy_cover(A)
        bound = res.get("mip_dual_bound", None)
        lb = int(math.ceil(bound - 1e-6)) if bound is not None and np.isfinite(bound) else lp_bound(A)
        return chosen, lb, False, res.message
    chosen = np.flatnonzero(res.x > 0.5)
    bound = getattr(res, "mip_dual_bound", None)
    if bound is None or not np.isfinite(bound):
        bound = lp_bound(A)
    lb = int(math.ceil(bound - 1e-6))
    optimal = res.status == 0 or lb >= len(chosen)
    if optimal:
        lb = len(chosen)
    return chosen, lb, bool(optimal), res.message


def lp_bound(A) -> int:
    """ceil of the LP relaxation: a proven lower bound on the number of photos."""
    from scipy.optimize import linprog

    m, n = A.shape
    res = linprog(np.ones(m), A_ub=-A.T.tocsr().astype(float), b_ub=-np.ones(n), bounds=(0, 1), method="highs")
    return int(math.ceil(res.fun - 1e-6)) if res.status == 0 else 0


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
    """Each hole goes to the covering photo whose centre is nearest (edge holes image worse)."""
    xy = np.asarray(xy, dtype=float)
    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    d = np.hypot(xy[:, None, 0] - centres[None, :, 0], xy[:, None, 1] - centres[None, :, 1])
    cov = (np.abs(xy[:, None, 0] - centres[None, :, 0]) <= a[:, None] + 1e-7) & \
          (np.abs(xy[:, None, 1] - centres[None, :, 1]) <= b[:, None] + 1e-7)
    if not cov.any(axis=1).all():
        bad = int(np.flatnonzero(~cov.any(axis=1))[0])
        raise RuntimeError(f"hole {bad} is covered by no photo")
    d[~cov] = np.inf
    return np.argmin(d, axis=1)


def constellation_ambiguity(xy, sizes, members, fov_mm, center, match_tol_mm=1.0, max_shift_mm=None):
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
    tree = cKDTree(xy)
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
    photos = []
    x, y = panel_xy[:, 0], panel_xy[:, 1]
    for k, c in enumerate(centres):
        members = np.flatnonzero(owner == k)
        if members.size == 0:
            continue    # every hole is nearer another photo: this one is redundant
        # re-centre on the middle of its own holes, as far as they all stay covered
        lo_x, hi_x = np.max(x[members] - a[members]), np.min(x[members] + a[members])
        lo_y, hi_y = np.max(y[members] - b[members]), np.min(y[members] + b[members])
        mid = (0.5 * (x[members].min() + x[members].max()), 0.5 * (y[members].min() + y[members].max()))
        c = (float(np.clip(mid[0], lo_x, hi_x)), float(np.clip(mid[1], lo_y, hi_y)))
        land, amb, shift = constellation_ambiguity(panel_xy, sizes, members, fov_mm, c, match_tol_mm)
        photos.append(Photo((float(c[0]), float(c[1])), tuple(ids[i] for i in members),
                            tuple(int(i) for i in members), land, amb, shift))
    return photos


def subarea_layout(panel, fov_mm, margin_mm=1.0, method="ilp", time_limit_s=2.0, match_tol_mm=1.0) -> Layout:
    """Choose the photos for ``panel``: ``method`` is "ilp" (exact, or bounded on a time limit),
    "greedy" or "grid" (the paper's overlapping grid over the plate)."""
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
        chosen, lb, optimal, msg = ilp_cover(A, max(0.05, time_limit_s - t_cand))
    else:
        raise InputError(panel.name, "method", f"unknown layout method {method!r} (ilp, greedy, grid)")
    sel = centres[chosen]
    info = {"candidate_time_s": t_cand, "solver": msg, "source": method}
    if method == "ilp" and not optimal:
        # time limit: keep the best known cover (the ILP incumbent, greedy or the grid)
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
