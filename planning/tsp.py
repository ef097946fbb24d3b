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
* ``solve_path(C)``: open path from node 0 to node n-1 on an asymmetric matrix (the holes of
  one photo: entered at the camera stop, left at the driver stop). Exact Held-Karp dynamic
  programming for <= 12 free stops, else 2-opt (reversal costs by prefix sums) and Or-opt
  with the same iterated local search.

Reproducible: every search runs on an iteration budget (kicks), never on the wall clock, so the
same input and seed give the same tour on any machine under any load. ``time_limit_s`` is still
accepted (deprecated) and mapped to kicks at ``KICKS_PER_SECOND``, a fixed constant.
"""
from __future__ import annotations

import math
import warnings

import numba as nb
import numpy as np
from scipy.spatial import cKDTree

EXACT_MAX_STOPS = 12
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


def neighbour_lists(D, k=10) -> np.ndarray:
    n = D.shape[0]
    k = min(k, n - 1)
    M = D + np.diag(np.full(n, np.inf))
    idx = np.argpartition(M, k - 1, axis=1)[:, :k] if k < n - 1 else np.argsort(M, axis=1)[:, :k]
    rows = np.arange(n)[:, None]
    order = np.argsort(M[rows, idx], axis=1)
    return np.ascontiguousarray(idx[rows, order]).astype(np.int64)


def neighbour_lists_xy(P, k=10) -> np.ndarray:
    """K nearest other points of every point (KD-tree, O(n k) memory)."""
    P = np.asarray(P, float)
    n = len(P)
    k = min(k, n - 1)
    _, idx = cKDTree(P).query(P, k=k + 1)
    out = np.empty((n, k), np.int64)
    for i in range(n):                      # drop the point itself (wherever ties put it)
        row = idx[i][idx[i] != i][:k]
        out[i] = row if len(row) == k else np.r_[row, idx[i][:k - len(row)]]
    return out


@nb.njit(cache=True, inline="always")
def _d(D, X, i, j):
    """Cost i -> j: the matrix entry, or the Euclidean distance when no matrix is given."""
    if D.shape[0] > 0:
        return D[i, j]
    dx = X[i, 0] - X[j, 0]
    dy = X[i, 1] - X[j, 1]
    return math.sqrt(dx * dx + dy * dy)


@nb.njit(cache=True)
def _nearest_neighbour(D, start):
    n = D.shape[0]
    tour = np.empty(n, np.int64)
    used = np.zeros(n, np.bool_)
    cur = start
    for k in range(n):
        tour[k] = cur
        used[cur] = True
        best, bj = np.inf, -1
        for j in range(n):
            if not used[j] and D[cur, j] < best:
                best, bj = D[cur, j], j
        cur = bj
    return tour


@nb.njit(cache=True)
def _grid_nearest_neighbour(X, start):
    """Nearest-neighbour tour on points X through a uniform grid (about one point per cell):
    rings of cells are searched outward until no closer point can remain."""
    n = X.shape[0]
    x0, y0 = X[:, 0].min(), X[:, 1].min()
    w = max(X[:, 0].max() - x0, 1e-9)
    h = max(X[:, 1].max() - y0, 1e-9)
    cs = max(math.sqrt(w * h / n), 1e-9)
    gx = int(w / cs) + 1
    gy = int(h / cs) + 1
    cell = np.empty(n, np.int64)
    cnt = np.zeros(gx * gy, np.int64)
    for i in range(n):
        c = min(int((X[i, 0] - x0) / cs), gx - 1) * gy + min(int((X[i, 1] - y0) / cs), gy - 1)
        cell[i] = c
        cnt[c] += 1
    first = np.zeros(gx * gy + 1, np.int64)
    for c in range(gx * gy):
        first[c + 1] = first[c] + cnt[c]
    fill = first[:-1].copy()
    items = np.empty(n, np.int64)
    where = np.empty(n, np.int64)
    for i in range(n):
        items[fill[cell[i]]] = i
        where[i] = fill[cell[i]]
        fill[cell[i]] += 1
    tour = np.empty(n, np.int64)
    cur = start
    for step in range(n):
        tour[step] = cur
        c = cell[cur]                       # remove cur: swap with the cell's last live item
        last = first[c] + cnt[c] - 1
        j = items[last]
        items[where[cur]] = j
        where[j] = where[cur]
        items[last] = cur
        where[cur] = last
        cnt[c] -= 1
        if step == n - 1:
            break
        cx, cy = c // gy, c % gy
        best, bj = np.inf, -1
        r = 0
        while True:
            for ix in range(cx - r, cx + r + 1):
                if ix < 0 or ix >= gx:
                    continue
                edge = ix == cx - r or ix == cx + r
                iy = cy - r
                while iy <= cy + r:
                    if 0 <= iy < gy:
                        cc = ix * gy + iy
                        for q in range(first[cc], first[cc] + cnt[cc]):
                            k = items[q]
                            dx = X[k, 0] - X[cur, 0]
                            dy = X[k, 1] - X[cur, 1]
                            dd = dx * dx + dy * dy
                            if dd < best or (dd == best and k < bj):
                                best, bj = dd, k
                    iy = iy + 1 if edge else (iy + 2 * r if iy == cy - r and r > 0 else cy + r + 1)
            if bj >= 0 and math.sqrt(best) <= r * cs:
                break
            r += 1
            if r > gx + gy:
                break
        cur = bj
    return tour


@nb.njit(cache=True)
def _reverse(tour, pos, i, j):
    """Reverse the cyclic segment from position i forward to position j (or its complement)."""
    n = tour.shape[0]
    L = (j - i) % n + 1
    if 2 * L > n:
        i, j = (j + 1) % n, (i - 1) % n
        L = n - L
    for _ in range(L // 2):
        a, b = tour[i], tour[j]
        tour[i], tour[j] = b, a
        pos[b], pos[a] = i, j
        i = (i + 1) % n
        j = (j - 1) % n


@nb.njit(cache=True, inline="always")
def _succ(tour, pos, a):
    p = pos[a] + 1
    return tour[p if p < tour.shape[0] else 0]


@nb.njit(cache=True, inline="always")
def _pred(tour, pos, a):
    p = pos[a] - 1
    return tour[p if p >= 0 else tour.shape[0] - 1]


@nb.njit(cache=True)
def _move2(tour, pos, a, b, c, d):
    """2-opt: edges (a, b), (c, d), with b and d on the same side of a and c, become (a, c), (b, d)."""
    if _succ(tour, pos, a) == b:             # ... a b ... c d ...
        _reverse(tour, pos, pos[b], pos[c])
    else:                                    # ... d c ... b a ...
        _reverse(tour, pos, pos[c], pos[b])


@nb.njit(cache=True)
def _apply2(tour, pos, a, b, c, d, jr, jn):
    """A 2-opt move, logged in the journal jr while jn[2] is set (jn[0] entries, jn[1] overflow)."""
    _move2(tour, pos, a, b, c, d)
    if jn[2]:
        k = jn[0]
        if k < jr.shape[0]:
            jr[k, 0], jr[k, 1], jr[k, 2], jr[k, 3] = a, b, c, d
            jn[0] = k + 1
        else:
            jn[1] = 1


@nb.njit(cache=True)
def _undo(tour, pos, jr, jn):
    for k in range(jn[0] - 1, -1, -1):       # (a, c), (b, d) back to (a, b), (c, d)
        _move2(tour, pos, jr[k, 0], jr[k, 2], jr[k, 1], jr[k, 3])
    jn[0] = 0


@nb.njit(cache=True)
def _or_move(tour, pos, p, s1, s2, nx, u, v, rev, jr, jn):
    """Move the segment p [s1 .. s2] nx between u and v (u -> v a tour edge outside it):
    p nx ... u [s1 .. s2] v, or [s2 .. s1] if rev. Two or three 2-opt moves."""
    _apply2(tour, pos, p, s1, u, v, jr, jn)          # p u ... nx s2 .. s1 v
    if u != nx:
        _apply2(tour, pos, p, u, nx, s2, jr, jn)     # p nx ... u s2 .. s1 v
    if not rev and s1 != s2:
        _apply2(tour, pos, u, s2, s1, v, jr, jn)     # u s1 .. s2 v


@nb.njit(cache=True)
def _push(queue, inq, head_tail, a):
    if not inq[a]:
        n = queue.shape[0]
        queue[head_tail[1] % n] = a
        head_tail[1] += 1
        inq[a] = True


@nb.njit(cache=True)
def _local_search(D, X, neigh, tour, pos, queue, inq, head_tail, jr, jn):
    """2-opt + Or-opt from the active-node queue; returns the total change of the tour cost."""
    n = tour.shape[0]
    total = 0.0
    eps = 1e-10
    while head_tail[0] < head_tail[1]:
        a = queue[head_tail[0] % n]
        head_tail[0] += 1
        inq[a] = False
        improved = True
        while improved:
            improved = False
            # ---- 2-opt, both tour directions at a
            for direction in range(2):
                if improved:
                    break
                b = _succ(tour, pos, a) if direction == 0 else _pred(tour, pos, a)
                dab = _d(D, X, a, b)
                for kk in range(neigh.shape[1]):
                    c = neigh[a, kk]
                    dac = _d(D, X, a, c)
                    if dab - dac <= eps:
                        break
                    if c == a or c == b:
                        continue
                    d = _succ(tour, pos, c) if direction == 0 else _pred(tour, pos, c)
                    if d == a:
                        continue
                    delta = dac + _d(D, X, b, d) - dab - _d(D, X, c, d)
                    if delta < -eps:
                        _apply2(tour, pos, a, b, c, d, jr, jn)
                        total += delta
                        _push(queue, inq, head_tail, a)
                        _push(queue, inq, head_tail, b)
                        _push(queue, inq, head_tail, c)
                        _push(queue, inq, head_tail, d)
                        improved = True
                        break
            if improved:
                continue
            # ---- Or-opt: segments of 1..3 nodes starting or ending at a
            for L in range(1, 4):
                if improved or L + 3 >= n:
                    break
                for side in range(2):
                    if improved:
                        break
                    s_start = pos[a] if side == 0 else (pos[a] - L + 1) % n
                    s1 = tour[s_start]
                    s2 = tour[(s_start + L - 1) % n]
                    p = tour[(s_start - 1) % n]
                    nx = tour[(s_start + L) % n]
                    gain = _d(D, X, p, s1) + _d(D, X, s2, nx) - _d(D, X, p, nx)
                    if gain <= eps:
                        continue
                    for end in range(2):
                        if improved:
                            break
                        e = s1 if end == 0 else s2
                        for kk in range(neigh.shape[1]):
                            c = neigh[e, kk]
                            if _d(D, X, e, c) >= gain:
                                break
                            if (pos[c] - s_start) % n < L:
                                continue
                            for w in range(2):
                                u = c if w == 0 else _pred(tour, pos, c)
                                v = _succ(tour, pos, u)
                                if (pos[u] - s_start) % n < L or (pos[v] - s_start) % n < L:
                                    continue
                                if u == p or v == p:
                                    continue
                                duv = _d(D, X, u, v)
                                fwd = _d(D, X, u, s1) + _d(D, X, s2, v) - duv
                                rev = _d(D, X, u, s2) + _d(D, X, s1, v) - duv
                                best = fwd if fwd <= rev else rev
                                if best - gain < -eps:
                                    _or_move(tour, pos, p, s1, s2, nx, u, v, rev < fwd, jr, jn)
                                    total += best - gain
                                    for q in (p, nx, u, v, s1, s2):
                                        _push(queue, inq, head_tail, q)
                                    improved = True
                                    break
                            if improved:
                                break
            if improved:
                _push(queue, inq, head_tail, a)
                break
    return total


@nb.njit(cache=True)
def _ils(D, X, neigh, tour, cost, iters, seed, max_seg):
    """Local search, then ``iters`` kicks: a local double bridge (segment swap), local search,
    keep if shorter, else undo by the journal."""
    np.random.seed(seed)
    n = tour.shape[0]
    pos = np.empty(n, np.int64)
    for k in range(n):
        pos[tour[k]] = k
    queue = np.empty(n, np.int64)
    inq = np.zeros(n, np.bool_)
    ht = np.zeros(2, np.int64)
    jr = np.empty((1 << 14, 4), np.int64)
    jn = np.zeros(3, np.int64)
    for k in range(n):
        _push(queue, inq, ht, tour[k])
    cost += _local_search(D, X, neigh, tour, pos, queue, inq, ht, jr, jn)
    if n < 8:
        return cost
    seg = min(max_seg, (n - 2) // 3)
    jn[2] = 1
    for it in range(iters):
        jn[0] = 0
        jn[1] = 0
        # kick: p | B | C | q -> p | C | B | q on two short consecutive segments
        i0 = np.random.randint(n)
        l1 = np.random.randint(1, seg + 1)
        l2 = np.random.randint(1, seg + 1)
        p = tour[i0]
        b1 = tour[(i0 + 1) % n]
        b2 = tour[(i0 + l1) % n]
        c1 = tour[(i0 + l1 + 1) % n]
        c2 = tour[(i0 + l1 + l2) % n]
        q = tour[(i0 + l1 + l2 + 1) % n]
        delta = (_d(D, X, p, c1) + _d(D, X, c2, b1) + _d(D, X, b2, q)
                 - _d(D, X, p, b1) - _d(D, X, b2, c1) - _d(D, X, c2, q))
        _or_move(tour, pos, p, b1, b2, c1, c2, q, False, jr, jn)
        for v in (p, b1, b2, c1, c2, q):
            _push(queue, inq, ht, v)
        delta += _local_search(D, X, neigh, tour, pos, queue, inq, ht, jr, jn)
        if delta < -1e-10 or jn[1]:
            cost += delta            # shorter (or, journal overflow, kept: never seen in practice)
        else:
            _undo(tour, pos, jr, jn)
    return cost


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


# ----------------------------------------------------------------------- exact (Held-Karp)

@nb.njit(cache=True)
def _held_karp(C, s, t, free):
    """Cheapest path s -> (all of free, any order) -> t on the matrix C."""
    m = free.shape[0]
    full = 1 << m
    INF = np.inf
    dp = np.full((full, m), INF)
    parent = np.full((full, m), -1, np.int64)
    for j in range(m):
        dp[1 << j, j] = C[s, free[j]]
    for mask in range(1, full):
        for j in range(m):
            if not (mask >> j) & 1:
                continue
            v = dp[mask, j]
            if v == INF:
                continue
            for k in range(m):
                if (mask >> k) & 1:
                    continue
                nm = mask | (1 << k)
                w = v + C[free[j], free[k]]
                if w < dp[nm, k]:
                    dp[nm, k] = w
                    parent[nm, k] = j
    best, bj = INF, -1
    for j in range(m):
        w = dp[full - 1, j] + C[free[j], t]
        if w < best:
            best, bj = w, j
    order = np.empty(m, np.int64)
    mask = full - 1
    j = bj
    for k in range(m - 1, -1, -1):
        order[k] = free[j]
        pj = parent[mask, j]
        mask ^= 1 << j
        j = pj
    return order, best


def _held_karp_closed(D, start=0):
    n = D.shape[0]
    free = np.array([i for i in range(n) if i != start], dtype=np.int64)
    order, c = _held_karp(np.ascontiguousarray(D, dtype=np.float64), start, start, free)
    return np.r_[start, order].astype(np.int64), float(c)


# ----------------------------------------------------------------------- asymmetric open path

@nb.njit(cache=True)
def _path_cost(C, t):
    c = 0.0
    for k in range(t.shape[0] - 1):
        c += C[t[k], t[k + 1]]
    return c


@nb.njit(cache=True)
def _path_local_search(C, t):
    """First-improvement 2-opt (asymmetric, prefix-sum reversal cost) and Or-opt (1-3 nodes,
    both orientations) on a path whose first and last nodes stay fixed."""
    n = t.shape[0]
    eps = 1e-9
    pf = np.zeros(n)
    pb = np.zeros(n)
    improved = True
    passes = 0
    while improved and passes < 100000:
        improved = False
        passes += 1
        # prefix sums over the interior edges only (from position 1): the fixed end edges may
        # carry large sentinel costs whose rounding would fake improvements
        for k in range(1, n - 1):
            pf[k + 1] = pf[k] + C[t[k], t[k + 1]]
            pb[k + 1] = pb[k] + C[t[k + 1], t[k]]
        for i in range(1, n - 1):
            if improved:
                break
            for j in range(i + 1, n - 1):
                inner = (pb[j] - pb[i]) - (pf[j] - pf[i])
                delta = C[t[i - 1], t[j]] + C[t[i], t[j + 1]] - C[t[i - 1], t[i]] - C[t[j], t[j + 1]] + inner
                if delta < -eps:
                    t[i:j + 1] = t[i:j + 1][::-1].copy()
                    improved = True
                    break
        if improved:
            continue
        for L in range(1, 4):
            if improved:
                break
            for i in range(1, n - L):
                if improved:
                    break
                s1, s2 = t[i], t[i + L - 1]
                p, nx = t[i - 1], t[i + L]
                seg_f = 0.0
                seg_r = 0.0
                for k in range(i, i + L - 1):
                    seg_f += C[t[k], t[k + 1]]
                    seg_r += C[t[k + 1], t[k]]
                gain = C[p, s1] + C[s2, nx] - C[p, nx]
                for j in range(0, n - 1):
                    if i - 1 <= j <= i + L - 1:
                        continue
                    u, v = t[j], t[j + 1]
                    fwd = C[u, s1] + C[s2, v] - C[u, v]
                    rev = C[u, s2] + C[s1, v] - C[u, v] + seg_r - seg_f
                    best = min(fwd, rev)
                    if best - gain < -eps:
                        seg = t[i:i + L].copy()
                        if rev < fwd:
                            seg = seg[::-1].copy()
                        rest = np.concatenate((t[:i], t[i + L:]))
                        jj = j if j < i else j - L
                        t[:] = np.concatenate((rest[:jj + 1], seg, rest[jj + 1:]))
                        improved = True
                        break
    return t


@nb.njit(cache=True)
def _path_ils(C, t, iters, seed):
    np.random.seed(seed)
    n = t.shape[0]
    t = _path_local_search(C, t)
    best = t.copy()
    bc = _path_cost(C, t)
    if n < 6:
        return best
    for it in range(iters):
        cand = best.copy()
        # swap two random consecutive blocks of the free interior
        i = np.random.randint(1, n - 2)
        j = np.random.randint(i + 1, n - 1)
        k = np.random.randint(j, n - 1) + 1
        cand[i:k] = np.concatenate((best[j:k], best[i:j]))
        cand = _path_local_search(C, cand)
        c = _path_cost(C, cand)
        if c < bc - 1e-10:
            best, bc = cand, c
    return best


def solve_path(C, iters=None, seed=0):
    """Open path 0 -> ... -> n-1 through every node of the (asymmetric) matrix C.
    Returns (node order, cost)."""
    C = np.ascontiguousarray(C, dtype=np.float64)
    n = C.shape[0]
    if n <= 2:
        t = np.arange(n)
        return t, _path_cost(C, t) if n else 0.0
    if n - 2 <= EXACT_MAX_STOPS:
        order, c = _held_karp(C, 0, n - 1, np.arange(1, n - 1, dtype=np.int64))
        return np.r_[0, order, n - 1].astype(np.int64), float(c)
    # start from nearest neighbour with the end fixed
    t = _nearest_neighbour(C[:n - 1, :n - 1].copy(), 0)
    t = np.r_[t, n - 1].astype(np.int64)
    if iters is None:
        iters = int(np.clip(20000 // n, 20, 200))
    t = _path_ils(C, t, iters, seed)
    return t, _path_cost(C, t)


def solve_closed_asymmetric(C, start=0, iters=None, seed=0):
    """Closed tour on an asymmetric matrix, as a path start -> ... -> copy of start."""
    C = np.asarray(C, dtype=np.float64)
    n = C.shape[0]
    idx = np.r_[start, [i for i in range(n) if i != start], start]
    Cp = C[np.ix_(idx, idx)]
    t, c = solve_path(Cp, iters, seed)
    return idx[t[:-1]], c
