"""Local search for closed symmetric tours (numba): 2-opt and Or-opt (segments of 1-3, both
orientations) on K-nearest-neighbour lists with don't-look bits (an active-node queue), and the
iterated local search around it (a local double-bridge kick, local search from the touched
nodes, keep if shorter, else undo).

Every move is one to three 2-opt reversals of the shorter side, logged in a journal, so a
rejected kick is undone in the time it took and no step costs O(n). Costs come from a matrix D
or, when D is empty, from the Euclidean distance between the rows of X (no matrix at all)."""
from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, inline="always")
def _d(D, X, i, j):
    """Cost i -> j: the matrix entry, or the Euclidean distance when no matrix is given."""
    if D.shape[0] > 0:
        return D[i, j]
    dx = X[i, 0] - X[j, 0]
    dy = X[i, 1] - X[j, 1]
    return math.sqrt(dx * dx + dy * dy)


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
