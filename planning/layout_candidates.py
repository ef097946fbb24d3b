"""Candidate photo centres for the sub-area layout: geometric set cover by boxes.

A photo centred at (cx, cy) covers hole i when ``|x_i - cx| <= a_i`` and ``|y_i - cy| <= b_i``
(``half_widths``). Any centre can slide in +x until it meets the smallest right bound x_i + a_i
of the holes it covers, then in +y likewise, so the centres cx in {x_i + a_i}, cy in
{y_j + b_j} contain an optimal cover; only maximal sets are kept (``candidate_sets``)."""
from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp

from models.errors import InputError

_EPS = 1e-9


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
