"""Groups too large for one ILP: a certified LP bound, a cover tile by tile, and re-optimisation
sweeps of the photos of one tile at a time, then of the nearest photos of one photo at a time
(large-neighbourhood search). Deterministic work only; no optimality is claimed beyond the bound."""
from __future__ import annotations

import math

import numpy as np

from .layout_ilp import _ilp_group


WINDOW_HOLES = 400           # groups up to this size are one ILP; larger ones go tile by tile
TILE_HOLES = 800             # holes per tile of a large group (re-optimisation tiles: twice that)
LNS_PASSES = 2               # re-optimisation sweeps over a large group (two tile offsets each)
TILE_NODE_LIMIT = 100        # nodes per tile ILP (no optimality is claimed for a large group)
TILE_REL_GAP = 0.01          # a tile ILP stops within 1 % of its own bound
TILE_MAX_NONZEROS = 40_000   # a tile ILP above this many matrix entries is halved (radar tiles: <= 25,047)
SUPPORT_MAX_NONZEROS = 8_000  # ... the same for tiles restricted to the LP support, which are harder per entry:
                             # the smallest cap that lost no photo on radar seeds 0-2 (4,000 / 6,000 lost 2 / 1;
                             # on the clustered 2,000-hole panel 40,000 took 39 CPU s, 8,000 44 s, 4,000 2.7 s)
TILE_PORTFOLIO = ()          # further tile sizes tried while the gap is above TARGET_GAP (the last release: (1000,);
                             # the photo neighbourhoods below gain more for the CPU, measured in docs/planning.md)
TARGET_GAP = 0.01            # stop trying tile sizes at this gap (photos - bound) / photos
RESTRICT_TO_LP_SUPPORT = True   # tiles choose among the candidates the LP relaxation uses
SUPPORT_X = 1e-6             # ... those with x above this
NEIGHBOUR_REOPTIMISE = True  # step 4 of _large_group_cover (off: the last release's path, the bench's baseline)
NEIGHBOUR_PHOTOS = 70        # photo-neighbourhood re-optimisation: this many nearest chosen photos at a time ...
NEIGHBOUR_STRIDE = 6         # ... about every this-many-th chosen photo in turn (row by row) ...
NEIGHBOUR_SWEEPS = 3         # ... in at most this many sweeps (each starts one photo further on)
NEIGHBOUR_NODE_LIMIT = 100   # ... each an ILP over the candidates of the holes only they cover, this many nodes
NEIGHBOUR_MAX_NONZEROS = TILE_MAX_NONZEROS   # ... a neighbourhood above this many matrix entries is narrowed
NEIGHBOUR_SOLVES = 60        # ... and at most this many neighbourhood ILPs a call (radar seeds 0-14 needed <= 53)
# The neighbourhood (70 / 6 / 3, every candidate, no second tiling, 60 ILPs) was chosen on radar seeds 0-14
# (35, 50 and 70 photos; strides 4, 6, 8; the LP's candidates only; with and without the portfolio:
# docs/planning.md); seeds 15-29 were looked at once with the portfolio on; reported on 30-44, never seen.
# TILE_HOLES 800 and the portfolio's order were chosen on radar seeds 0-2 with the LP-support
# restriction (each size alone, gap %: 800 0.91/0.00/0.29, 1000 1.21/0.27/0.00, 1500 2.10/0.27/0.00,
# 1200 2.10/1.34/0.00: ordered by the mean); its length on the clustered and uniform 2,000-hole
# panels, whose weak LP bound is never within 1 %, so every size runs: four sizes cost 231 / 387
# CPU s there (two: see docs/planning.md), and 1500-hole tiles 42 s on one radar plate. Reported
# on radar seeds 3-14 in docs/planning.md. Before: (1500,) without the restriction.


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


def lp_support(Ar, x):
    """Rows (candidates) the LP relaxation uses (x > 0), plus every candidate of a hole no used
    one covers (none, with an exact LP: every hole has sum x >= 1)."""
    keep = x > SUPPORT_X
    Ac = Ar.tocsc()
    covered = np.zeros(Ar.shape[1], dtype=bool)
    covered[Ar[np.flatnonzero(keep)].indices] = True
    for j in np.flatnonzero(~covered):
        keep[Ac.indices[Ac.indptr[j]:Ac.indptr[j + 1]]] = True
    return np.flatnonzero(keep)


def _large_group_cover(A, centres, xy, window, nodes, tile_sizes=None, target_gap=None):
    """Cover a group too large for one ILP; returns (chosen rows of A, certified LP bound).

    1. LP relaxation: its certified bound, and every candidate at x = 1 is taken.
    2. The remaining holes tile by tile (about ``window`` = ``TILE_HOLES`` holes each): an exact ILP over every
       candidate that covers one of the tile's still uncovered holes.
    3. ``LNS_PASSES`` re-optimisation sweeps over tiles at two offsets: the photos centred in a
       tile, and the holes only they cover, are re-solved exactly; kept only if fewer.
    4. While the gap is above the target: ``neighbourhood_reoptimise``, the nearest photos of one
       photo at a time re-solved exactly over every candidate (tile borders do not limit it).
    Steps 2-4 run for each tile size of the portfolio ``(window,) + TILE_PORTFOLIO`` in turn (the
    best cover is kept) until the gap to the bound is at most ``target_gap`` (``TARGET_GAP``):
    where tile borders fall changes the cover by a few per cent (the default portfolio is empty
    now: step 4 gains more for the CPU). The stop reads the gap, never the clock. All steps are deterministic work;
    no optimality claim beyond the bound.

    With ``RESTRICT_TO_LP_SUPPORT``, steps 2-3 choose only among the candidates
    the LP uses (``lp_support``): on the radar plates the LP is nearly integral (seed 1: the whole
    ILP's optimum equals the LP bound), and its support is a third to a half of the candidates, so
    each tile ILP is smaller and steered where the optimum lies (measured in docs/planning.md)."""
    m, n = A.shape
    Ar = A.tocsr()
    lb, x = _lp(Ar)
    rows = lp_support(Ar, x) if RESTRICT_TO_LP_SUPPORT else np.arange(m)
    Ar_s = Ar[rows].tocsr()
    Ac_s = Ar_s.tocsc()
    cen_s = np.asarray(centres, float)[rows]
    sizes = [int(window)] + [int(t) for t in (TILE_PORTFOLIO if tile_sizes is None else tile_sizes) if int(t) != int(window)]
    target = TARGET_GAP if target_gap is None else float(target_gap)
    best = None
    for size in sizes:
        out = rows[_tile_and_reoptimise(Ar_s, Ac_s, cen_s, xy, x[rows], size, nodes,
                                        SUPPORT_MAX_NONZEROS if len(rows) < m else TILE_MAX_NONZEROS)]
        if NEIGHBOUR_REOPTIMISE and (len(out) - lb) > target * len(out):
            out = neighbourhood_reoptimise(Ar, np.asarray(centres, float), out, lb, target)
        if best is None or len(out) < len(best):
            best = out
        if (len(best) - lb) <= target * len(best):
            break
    return best, min(lb, len(best))


def hole_counts(Ar, rows, n: int) -> np.ndarray:
    """How many of the candidates ``rows`` (rows of the CSR matrix ``Ar``) cover each of its ``n`` holes."""
    rows = np.asarray(rows, dtype=np.int64)
    return np.bincount(Ar[rows].indices, minlength=n).astype(np.int64) if len(rows) else np.zeros(n, np.int64)


def neighbourhood_reoptimise(Ar, centres, rows, lb, target, k=None, stride=None, sweeps=None, solves=None):
    """Large-neighbourhood search on the photos themselves, where the tiles' borders cannot reach:
    the ``k`` chosen photos nearest one of them are taken out and the holes only they cover are
    covered again exactly (an ILP over *every* candidate of those holes, not only the LP's), kept
    only if fewer. About every ``stride``-th photo, row by row, is such a centre, each sweep
    starting one photo further on; it stops at the target gap, after a sweep without a gain, or
    after ``sweeps`` sweeps. Deterministic work: the same panel gives the same photos."""
    from scipy.spatial import cKDTree

    k = NEIGHBOUR_PHOTOS if k is None else int(k)
    stride = NEIGHBOUR_STRIDE if stride is None else max(1, int(stride))
    sweeps = NEIGHBOUR_SWEEPS if sweeps is None else int(sweeps)
    solves = NEIGHBOUR_SOLVES if solves is None else int(solves)
    m, n = Ar.shape
    n_solved = 0
    Ac = Ar.tocsc()
    chosen = np.zeros(m, dtype=bool)
    chosen[rows] = True
    count = hole_counts(Ar, np.flatnonzero(chosen), n)
    done = lambda: (chosen.sum() - lb) <= target * chosen.sum()
    for sweep in range(sweeps):
        gain = 0
        order = np.flatnonzero(chosen)
        order = order[np.lexsort((centres[order, 0], centres[order, 1]))]
        for s in order[sweep % stride::stride]:
            if done():
                return np.flatnonzero(chosen)
            if not chosen[s]:
                continue
            ch = np.flatnonzero(chosen)
            _, idx = cKDTree(centres[ch]).query(centres[s], k=min(k, len(ch)))
            idx = np.atleast_1d(idx)
            while True:              # bounded work: a neighbourhood too dense for HiGHS is narrowed
                P = ch[idx]
                own = hole_counts(Ar, P, n)
                excl = np.flatnonzero((own > 0) & (own == count))
                sub = Ac[:, excl].tocsr()
                cand = np.flatnonzero(np.diff(sub.indptr) > 0)
                if len(idx) < 4 or sub[cand].nnz <= NEIGHBOUR_MAX_NONZEROS:
                    break
                idx = idx[:len(idx) // 2]
            if len(excl):
                if solves is not None and n_solved >= solves:
                    return np.flatnonzero(chosen)
                n_solved += 1
                got, _, _, _ = _ilp_group(sub[cand], NEIGHBOUR_NODE_LIMIT, 0.0)
                new = cand[got]
            else:
                new = np.zeros(0, dtype=int)
            if len(new) < len(P):
                chosen[P] = False
                count -= own
                chosen[new] = True
                count += hole_counts(Ar, new, n)
                gain += len(P) - len(new)
        if gain == 0:
            break
    return np.flatnonzero(chosen)


def _tile_and_reoptimise(Ar, Ac, centres, xy, x, window, nodes, max_nonzeros=None):
    """Steps 2-3 of ``_large_group_cover`` for one tile size, from the LP's x = 1 candidates."""
    m, n = Ar.shape
    count = np.zeros(n, dtype=np.int64)
    chosen = np.zeros(m, dtype=bool)

    def take(rows, sign=1):
        chosen[np.asarray(rows, dtype=np.int64)] = sign > 0
        count[:] += sign * hole_counts(Ar, rows, n)

    def solve(holes):
        sub = Ac[:, holes].tocsr()
        cand = np.flatnonzero(np.diff(sub.indptr) > 0)
        if sub.nnz > (TILE_MAX_NONZEROS if max_nonzeros is None else max_nonzeros) and len(holes) > 1:
            # bounded work: HiGHS's root (LP, cuts, heuristics) is not bounded by the node budget
            # nor by its simplex iteration limit, so a tile too dense for it is halved in space
            # (the longer side at its median hole) and the halves are solved one after the other
            P = xy[holes]
            ax = int(np.ptp(P[:, 1]) > np.ptp(P[:, 0]))
            first = np.argsort(P[:, ax], kind="stable")[:len(holes) // 2]
            mask = np.zeros(len(holes), dtype=bool)
            mask[first] = True
            got = solve(holes[mask])
            cov = np.zeros(n, dtype=bool)
            for k in got:
                cov[Ar.indices[Ar.indptr[k]:Ar.indptr[k + 1]]] = True
            rest = holes[~mask][~cov[holes[~mask]]]
            return np.union1d(got, solve(rest)) if len(rest) else got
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
    return np.flatnonzero(chosen)


def lp_bound(A) -> int:
    """ceil of the LP relaxation, certified from the dual (``_lp``): a proven lower bound."""
    return _lp(A)[0] if A.shape[1] else 0
