"""Nearest of k templates under the discrete Fréchet distance, exact (``TemplateIndex``).

Split from quality/frechet.py (re-exported there): lower bounds first (squared endpoint
distance, chunked bounding boxes), templates in bound order, a row-banded threshold sweep whose
bound grows geometrically, capped by the proportional-index coupling (an upper bound); later
templates run at the best distance so far and abandon early. See docs/quality.md for when it
pays off.
"""
from __future__ import annotations

import math

import numpy as np

from .frechet import _INF, _as_points, _fast, _jit, _rows_bounded_sq, frechet_distance  # noqa: F401


@_jit
def _chunk_boxes(x, y, chunk):
    n = x.shape[0]
    nc = (n + chunk - 1) // chunk
    box = np.empty((nc, 4))
    for c in range(nc):
        s = c * chunk
        e = min(n, s + chunk)
        box[c, 0] = x[s:e].min()
        box[c, 1] = x[s:e].max()
        box[c, 2] = y[s:e].min()
        box[c, 3] = y[s:e].max()
    return box


@_jit
def _box_lower_bound_sq(A, B):
    """Every point of curve B is coupled to some point of curve A, so
    F^2 >= max over B-chunks of min over A-chunks of squared box-to-box distance; symmetric too."""
    best = 0.0
    for sweep in range(2):
        X = A if sweep == 0 else B
        Y = B if sweep == 0 else A
        for j in range(Y.shape[0]):
            mn = np.inf
            for i in range(X.shape[0]):
                gx = X[i, 0] - Y[j, 1]
                if Y[j, 0] - X[i, 1] > gx:
                    gx = Y[j, 0] - X[i, 1]
                if gx < 0.0:
                    gx = 0.0
                gy = X[i, 2] - Y[j, 3]
                if Y[j, 2] - X[i, 3] > gy:
                    gy = Y[j, 2] - X[i, 3]
                if gy < 0.0:
                    gy = 0.0
                v = gx * gx + gy * gy
                if v < mn:
                    mn = v
            if mn > best:
                best = mn
    return best


@_jit
def _diagonal_coupling_sq(a, b):
    """Squared cost of the proportional-index coupling (index j of the longer curve with
    floor(j (m-1)/(n-1)) of the shorter): a valid monotone coupling, so an upper bound."""
    if a.shape[0] > b.shape[0]:
        a, b = b, a
    m = a.shape[0]
    n = b.shape[0]
    best = 0.0
    for j in range(n):
        i = (j * (m - 1)) // (n - 1) if n > 1 else 0
        ex = a[i, 0] - b[j, 0]
        ey = a[i, 1] - b[j, 1]
        c = ex * ex + ey * ey
        if c > best:
            best = c
    return best


@_jit
def _search(q, qbox, pts, poff, boxes, boff, lb2):
    """Exact nearest template. lb2[k] <- squared lower bound of template k (endpoints, chunked
    boxes). Templates in increasing bound order; the first gets a threshold DP whose eps starts
    at 1.25 x its bound and grows x1.6 up to the proportional-coupling upper bound (a pass there
    cannot fail); each later one runs at the best distance so far and abandons early."""
    K = poff.shape[0] - 1
    m = q.shape[0]
    for k in range(K):
        T = pts[poff[k]:poff[k + 1]]
        e0 = (q[0, 0] - T[0, 0]) ** 2 + (q[0, 1] - T[0, 1]) ** 2
        nt = T.shape[0]
        e1 = (q[m - 1, 0] - T[nt - 1, 0]) ** 2 + (q[m - 1, 1] - T[nt - 1, 1]) ** 2
        v = e0 if e0 > e1 else e1
        bb = _box_lower_bound_sq(qbox, boxes[boff[k]:boff[k + 1]])
        lb2[k] = v if v > bb else bb
    order = np.argsort(lb2, kind="mergesort")
    best_k = -1
    best = np.inf
    for r in range(K):
        k = order[r]
        if lb2[k] > best:
            break
        T = pts[poff[k]:poff[k + 1]]
        if best_k < 0:
            ub = _diagonal_coupling_sq(q, T)
            eps = lb2[k] * 1.5625 + 1e-24  # (1.25 x bound)^2
            if eps < ub * 0.390625:
                eps = ub * 0.390625  # start no lower than the upper bound / 1.6: fewer failing passes
            while True:
                if eps >= ub:
                    d = _rows_bounded_sq(q, T, ub)
                    break
                d = _rows_bounded_sq(q, T, eps)
                if d < np.inf:
                    break
                eps *= 2.56  # eps x 1.6
        else:
            d = _rows_bounded_sq(q, T, best)
        if d < best or (d == best and k < best_k):
            best_k = k
            best = d
    return best_k, best


class TemplateIndex:
    """Exact nearest-template search over a fixed set of planar template curves.

    Cheap lower bounds first (endpoint distances and a chunked bounding-box bound), templates
    visited in increasing bound order, then a pruned threshold DP per candidate whose threshold
    is raised geometrically from the bound (capped by the proportional-index coupling, an upper
    bound) until it passes; later candidates run with the best distance so far as threshold and
    abandon early. The whole search is one compiled call.
    """

    def __init__(self, templates, chunk: int = 32):
        self.chunk = int(chunk)
        self._pts = []
        self._boxes = []
        for k, T in enumerate(templates):
            a = np.ascontiguousarray(_as_points(T, f"template[{k}]"))
            self._pts.append(a)
            self._boxes.append(_chunk_boxes(np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]), self.chunk))
        if not self._pts:
            raise ValueError("TemplateIndex needs at least one template")
        self._cat = np.ascontiguousarray(np.concatenate(self._pts))
        self._off = np.concatenate([[0], np.cumsum([len(p) for p in self._pts])]).astype(np.int64)
        self._bcat = np.ascontiguousarray(np.concatenate(self._boxes))
        self._boff = np.concatenate([[0], np.cumsum([len(b) for b in self._boxes])]).astype(np.int64)

    def __len__(self):
        return len(self._pts)

    def _query(self, P):
        a = _fast(P)
        if a is None or not a.flags.c_contiguous or not np.all(np.isfinite(a)):
            a = np.ascontiguousarray(_as_points(P, "P"))
        return a, _chunk_boxes(np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]), self.chunk)

    def lower_bounds(self, P) -> np.ndarray:
        a, box = self._query(P)
        out = np.empty(len(self._pts))
        for k, (T, B) in enumerate(zip(self._pts, self._boxes)):
            e0 = float(np.sum((a[0] - T[0]) ** 2))
            e1 = float(np.sum((a[-1] - T[-1]) ** 2))
            out[k] = math.sqrt(max(e0, e1, _box_lower_bound_sq(box, B)))
        return out

    def nearest(self, P, want=()):
        """(index, distance, distances) with distances = {k: exact d} for the nearest template
        and for every index in ``want`` (all exact)."""
        a, box = self._query(P)
        lb2 = np.empty(len(self._pts))
        best_k, best2 = _search(a, box, self._cat, self._off, self._bcat, self._boff, lb2)
        best_k, best = int(best_k), math.sqrt(best2)
        dist = {best_k: best}
        for k in want:
            k = int(k)
            if k not in dist:
                dist[k] = frechet_distance(a, self._pts[k])
        return best_k, best, dist
