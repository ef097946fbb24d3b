"""Travelling-salesman heuristics for the screw sequence (numba).

* ``solve_tour(D)``: closed tour on a symmetric cost matrix. Nearest neighbour, then 2-opt and
  Or-opt (segments of 1-3, both orientations) on K-nearest neighbour lists with don't-look
  bits, then iterated local search with local double-bridge kicks until the time budget.
* ``solve_path(C)``: open path from node 0 to node n-1 on an asymmetric matrix (the holes of
  one photo: entered at the camera stop, left at the driver stop). Exact Held-Karp dynamic
  programming for <= 12 free stops, else 2-opt (reversal costs by prefix sums) and Or-opt
  with the same iterated local search.
"""
from __future__ import annotations

import time

import numba as nb
import numpy as np

EXACT_MAX_STOPS = 12


def tour_cost(D, tour, closed=True) -> float:
    t = np.asarray(tour)
    c = float(D[t[:-1], t[1:]].sum())
    return c + float(D[t[-1], t[0]]) if closed else c


def neighbour_lists(D, k=10) -> np.ndarray:
    n = D.shape[0]
    k = min(k, n - 1)
    M = D + np.diag(np.full(n, np.inf))
    idx = np.argpartition(M, k - 1, axis=1)[:, :k] if k < n - 1 else np.argsort(M, axis=1)[:, :k]
    rows = np.arange(n)[:, None]
    order = np.argsort(M[rows, idx], axis=1)
    return np.ascontiguousarray(idx[rows, order]).astype(np.int64)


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


@nb.njit(cache=True)
def _move_segment(tour, pos, s_start, L, u, rev):
    """Move the L nodes starting at position s_start to just after node u (reversed if rev)."""
    n = tour.shape[0]
    seg = np.empty(L, np.int64)
    for k in range(L):
        seg[k] = tour[(s_start + k) % n]
    if rev:
        seg = seg[::-1].copy()
    rest = np.empty(n - L, np.int64)
    m = 0
    for k in range(n - L):
        rest[m] = tour[(s_start + L + k) % n]
        m += 1
    out = 0
    for k in range(n - L):
        tour[out] = rest[k]
        pos[rest[k]] = out
        out += 1
        if rest[k] == u:
            for q in range(L):
                tour[out] = seg[q]
                pos[seg[q]] = out
                out += 1


@nb.njit(cache=True)
def _push(queue, inq, head_tail, a):
    if not inq[a]:
        n = queue.shape[0]
        queue[head_tail[1] % n] = a
        head_tail[1] += 1
        inq[a] = True


@nb.njit(cache=True)
def _local_search(D, neigh, tour, pos, queue, inq, head_tail):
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
                pa = pos[a]
                b = tour[(pa + 1) % n] if direction == 0 else tour[(pa - 1) % n]
                dab = D[a, b]
                for kk in range(neigh.shape[1]):
                    c = neigh[a, kk]
                    g1 = dab - D[a, c]
                    if g1 <= eps:
                        break
                    pc = pos[c]
                    d = tour[(pc + 1) % n] if direction == 0 else tour[(pc - 1) % n]
                    if c == b or d == a:
                        continue
                    delta = D[a, c] + D[b, d] - dab - D[c, d]
                    if delta < -eps:
                        if direction == 0:
                            _reverse(tour, pos, pos[b], pos[c])
                        else:
                            _reverse(tour, pos, pos[a], pos[d])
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
                if improved or L + 2 >= n:
                    break
                for side in range(2):
                    if improved:
                        break
                    s_start = pos[a] if side == 0 else (pos[a] - L + 1) % n
                    s1 = tour[s_start]
                    s2 = tour[(s_start + L - 1) % n]
                    p = tour[(s_start - 1) % n]
                    nx = tour[(s_start + L) % n]
                    gain = D[p, s1] + D[s2, nx] - D[p, nx]
                    if gain <= eps:
                        continue
                    for end in range(2):
                        if improved:
                            break
                        e = s1 if end == 0 else s2
                        for kk in range(neigh.shape[1]):
                            c = neigh[e, kk]
                            if D[e, c] >= gain:
                                break
                            # c must lie outside the segment
                            off = (pos[c] - s_start) % n
                            if off < L:
                                continue
                            for w in range(2):
                                u = c if w == 0 else tour[(pos[c] - 1) % n]
                                v = tour[(pos[u] + 1) % n]
                                if (pos[u] - s_start) % n < L or (pos[v] - s_start) % n < L:
                                    continue
                                if u == p:
                                    continue
                                duv = D[u, v]
                                fwd = D[u, s1] + D[s2, v] - duv
                                rev = D[u, s2] + D[s1, v] - duv
                                best = fwd if fwd <= rev else rev
                                if best - gain < -eps:
                                    _move_segment(tour, pos, s_start, L, u, rev < fwd)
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
def _ils(D, neigh, tour, cost, iters, seed, max_seg):
    """Iterated local search: local double-bridge kick, local search, keep if better."""
    np.random.seed(seed)
    n = tour.shape[0]
    pos = np.empty(n, np.int64)
    for k in range(n):
        pos[tour[k]] = k
    queue = np.empty(n, np.int64)
    inq = np.zeros(n, np.bool_)
    ht = np.zeros(2, np.int64)
    for k in range(n):
        _push(queue, inq, ht, tour[k])
    cost += _local_search(D, neigh, tour, pos, queue, inq, ht)
    if n < 8:
        return cost
    best_tour = tour.copy()
    seg = min(max_seg, (n - 2) // 3)
    for it in range(iters):
        # kick: ... A | B | C | ... -> ... A | C | B | ...  on three short consecutive segments
        i0 = np.random.randint(n)
        l1 = np.random.randint(1, seg + 1)
        l2 = np.random.randint(1, seg + 1)
        idx = np.empty(l1 + l2, np.int64)
        for k in range(l1 + l2):
            idx[k] = tour[(i0 + 1 + k) % n]
        p = tour[i0]
        b1, b2 = idx[0], idx[l1 - 1]
        c1, c2 = idx[l1], idx[l1 + l2 - 1]
        q = tour[(i0 + l1 + l2 + 1) % n]
        delta = (D[p, c1] + D[c2, b1] + D[b2, q]) - (D[p, b1] + D[b2, c1] + D[c2, q])
        m = 0
        for k in range(l2):
            tour[(i0 + 1 + m) % n] = idx[l1 + k]
            m += 1
        for k in range(l1):
            tour[(i0 + 1 + m) % n] = idx[k]
            m += 1
        for k in range(l1 + l2):
            pos[tour[(i0 + 1 + k) % n]] = (i0 + 1 + k) % n
        for v in (p, b1, b2, c1, c2, q):
            _push(queue, inq, ht, v)
        delta += _local_search(D, neigh, tour, pos, queue, inq, ht)
        if delta < -1e-10:
            cost += delta
            best_tour[:] = tour
        else:
            tour[:] = best_tour
            for k in range(n):
                pos[tour[k]] = k
    tour[:] = best_tour
    return cost


def solve_tour(D, time_limit_s=0.8, seed=0, k=10, start=0):
    """Closed tour on the symmetric matrix D; returns (tour starting at ``start``, cost)."""
    D = np.ascontiguousarray(D, dtype=np.float64)
    n = D.shape[0]
    if n <= 3:
        t = np.arange(n)
        return t, tour_cost(D, t) if n else 0.0
    if n - 1 <= EXACT_MAX_STOPS:
        path, c = _held_karp_closed(D, start)
        return path, c
    t0 = time.perf_counter()
    neigh = neighbour_lists(D, k)
    tour = _nearest_neighbour(D, start)
    cost = tour_cost(D, tour)
    rng = np.random.default_rng(seed)
    chunk = 100
    while True:
        tc = time.perf_counter()
        cost = _ils(D, neigh, tour, cost, chunk, int(rng.integers(2**31 - 1)), 50)
        now = time.perf_counter()
        remaining = time_limit_s - (now - t0)
        rate = max(now - tc, 1e-6) / chunk          # seconds per kick
        if remaining <= 2 * rate * 10:
            break
        chunk = int(min(50000, max(10, 0.8 * remaining / rate)))
    i = int(np.flatnonzero(tour == start)[0])
    tour = np.roll(tour, -i)
    return tour, tour_cost(D, tour)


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
