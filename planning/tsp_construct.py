"""Tour construction for the screw sequence: K-nearest-neighbour candidate lists (from a matrix,
or from coordinates by a KD-tree, O(n k) memory) and nearest-neighbour starting tours (a plain
O(n^2) scan on a matrix; a uniform grid on coordinates, so 10,000 holes need no matrix)."""
from __future__ import annotations

import math

import numba as nb
import numpy as np
from scipy.spatial import cKDTree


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
