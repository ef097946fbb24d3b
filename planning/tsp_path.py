"""Exact and heuristic open paths: Held-Karp dynamic programming for up to ``EXACT_MAX_STOPS``
free stops, and the asymmetric open path through the holes of one photo (entered at the camera
stop, left at the driver stop): 2-opt with prefix-sum reversal costs, Or-opt (1-3 nodes, both
orientations) and block-swap kicks on a fixed iteration count."""
from __future__ import annotations

import numba as nb
import numpy as np

from .tsp_construct import _nearest_neighbour

EXACT_MAX_STOPS = 12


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
