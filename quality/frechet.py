"""Discrete Fréchet distance (paper Eqs. 13-17), exact and fast, plus a nearest-template search.

Why an anti-diagonal sweep: the textbook row loop F[i,j] = max(d, min(F[i-1,j], F[i,j-1],
F[i-1,j-1])) carries a min->max dependency from each cell to the next one in the row, so a CPU
cannot overlap iterations (~2.4 ns/cell). All cells on one anti-diagonal i+j = k depend only on
the two previous anti-diagonals, so that loop has no carried dependency and vectorises. The
slices are taken *before* the inner loop, so numba sees plain unit-stride arrays without
negative-index wraparound checks and LLVM emits SIMD code.

Exactness: every comparison is on squared Euclidean distances (monotone in the distance, so max
and min pick the same cells); one square root at the very end. Working memory: three
anti-diagonal buffers of min(m, n) + 1 floats (the shorter curve indexes the diagonals).

Bounded variant: ``frechet_distance_bounded(P, Q, ub)`` returns the exact distance when it is
<= ub and ``inf`` otherwise. Cells above ub are dropped, the live band of each anti-diagonal
shrinks to the cells still reachable, and the sweep stops once two consecutive anti-diagonals
are empty (a monotone path with diagonal steps can skip one anti-diagonal, never two).
"""
from __future__ import annotations

import math
import os
import warnings

import numpy as np

try:
    import numba as _numba
except ImportError:  # pragma: no cover - numba is a hard dependency, but degrade gracefully
    _numba = None


def _jit(fn):
    """njit with an on-disk cache when a writable cache location exists, else without one.

    numba raises at decoration time when no cache locator works (read-only install, no HOME);
    then we compile per process instead of failing the import.
    """
    if _numba is None:
        return fn
    if os.environ.get("SCREWCELL_NUMBA_NO_CACHE"):
        return _numba.njit(cache=False, nogil=True)(fn)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return _numba.njit(cache=True, nogil=True)(fn)
    except Exception:  # noqa: BLE001 - any cache-locator failure means "no cache"
        return _numba.njit(cache=False, nogil=True)(fn)


_INF = math.inf


@_jit
def _sweep_sq(px, py, qrx, qry):
    """Squared discrete Fréchet distance. px,py: shorter curve (m points); qrx,qry: the other
    curve (n points) stored *reversed*, so that along an anti-diagonal both index ranges run
    forwards. Buffers are indexed by position i+1; position 0 is a permanent +inf sentinel."""
    m = px.shape[0]
    n = qrx.shape[0]
    inf = np.inf
    d0 = np.full(m + 1, inf)  # anti-diagonal k-2
    d1 = np.full(m + 1, inf)  # anti-diagonal k-1
    d2 = np.full(m + 1, inf)  # anti-diagonal k
    dx = px[0] - qrx[n - 1]
    dy = py[0] - qry[n - 1]
    d1[1] = dx * dx + dy * dy  # k = 0
    for k in range(1, m + n - 1):
        lo = k - n + 1
        if lo < 0:
            lo = 0
        hi = k if k < m - 1 else m - 1
        cnt = hi - lo + 1
        qo = n - 1 - k + lo
        ax = px[lo:hi + 1]
        ay = py[lo:hi + 1]
        bx = qrx[qo:qo + cnt]
        by = qry[qo:qo + cnt]
        up = d1[lo:lo + cnt]          # (i-1, j)
        left = d1[lo + 1:lo + 1 + cnt]  # (i, j-1)
        diag = d0[lo:lo + cnt]        # (i-1, j-1)
        out = d2[lo + 1:lo + 1 + cnt]
        for t in range(np.uint64(cnt)):  # unsigned index: no wraparound check, so it vectorises
            ex = ax[t] - bx[t]
            ey = ay[t] - by[t]
            c = ex * ex + ey * ey
            a = up[t]
            b = left[t]
            a = a if a < b else b
            b = diag[t]
            a = a if a < b else b
            out[t] = c if c > a else a
        d0, d1, d2 = d1, d2, d0
    return d1[m]


@_jit
def _sweep_sq_bounded(px, py, qrx, qry, ub2):
    """Like _sweep_sq but cells > ub2 become +inf, the live band shrinks, and the sweep returns
    +inf as soon as two consecutive anti-diagonals hold no cell <= ub2."""
    m = px.shape[0]
    n = qrx.shape[0]
    inf = np.inf
    d0 = np.full(m + 1, inf)
    d1 = np.full(m + 1, inf)
    d2 = np.full(m + 1, inf)
    dx = px[0] - qrx[n - 1]
    dy = py[0] - qry[n - 1]
    c0 = dx * dx + dy * dy
    if c0 > ub2:
        return inf
    d1[1] = c0
    # finite ranges (first, last) of diagonals k-1 and k-2; empty = (1, 0)
    f1, l1 = 0, 0
    f0, l0 = 1, 0
    for k in range(1, m + n - 1):
        glo = k - n + 1
        if glo < 0:
            glo = 0
        ghi = k if k < m - 1 else m - 1
        lo = f1
        if f0 <= l0 and f0 + 1 < lo:
            lo = f0 + 1
        if f1 > l1:  # previous diagonal empty
            lo = f0 + 1
        hi = -1
        if f1 <= l1:
            hi = l1 + 1
        if f0 <= l0 and l0 + 1 > hi:
            hi = l0 + 1
        if lo < glo:
            lo = glo
        if hi > ghi:
            hi = ghi
        if hi < lo:
            if f1 > l1:
                return inf  # two empty diagonals in a row
            d2[:] = inf  # nothing written on this diagonal: no stale values may be read
            f0, l0 = f1, l1
            f1, l1 = 1, 0
            d0, d1, d2 = d1, d2, d0
            continue
        cnt = hi - lo + 1
        qo = n - 1 - k + lo
        ax = px[lo:hi + 1]
        ay = py[lo:hi + 1]
        bx = qrx[qo:qo + cnt]
        by = qry[qo:qo + cnt]
        up = d1[lo:lo + cnt]
        left = d1[lo + 1:lo + 1 + cnt]
        diag = d0[lo:lo + cnt]
        out = d2[lo + 1:lo + 1 + cnt]
        for t in range(np.uint64(cnt)):  # unsigned index: no wraparound check, so it vectorises
            ex = ax[t] - bx[t]
            ey = ay[t] - by[t]
            c = ex * ex + ey * ey
            a = up[t]
            b = left[t]
            a = a if a < b else b
            b = diag[t]
            a = a if a < b else b
            v = c if c > a else a
            out[t] = v if v <= ub2 else inf
        # guards: the cells just outside the written band must read as +inf later
        d2[lo] = inf
        if hi + 2 <= m:
            d2[hi + 2] = inf
        ff = 1
        ll = 0
        for t in range(cnt):
            if out[t] < inf:
                ff = lo + t
                break
        for t in range(cnt - 1, -1, -1):
            if out[t] < inf:
                ll = lo + t
                break
        if ff > ll and f1 > l1:
            return inf
        f0, l0 = f1, l1
        f1, l1 = ff, ll
        d0, d1, d2 = d1, d2, d0
    return d1[m]


@_jit
def _rows_bounded_sq(a, b, ub2):
    """Squared distance if <= ub2 else +inf, by rows over the band of cells still <= ub2.

    A threshold DP ("is F <= eps?") touches only cells that a coupling within eps can reach:
    row i starts at the first live cell of row i-1 and stops one past its last live cell once
    nothing feeds from the left. With a tight eps that band is a few cells wide, so a scalar row
    loop beats the vectorised sweep, whose per-anti-diagonal setup then dominates."""
    m = a.shape[0]
    n = b.shape[0]
    inf = np.inf
    prev = np.empty(n)
    cur = np.empty(n)
    ax = a[0, 0]
    ay = a[0, 1]
    hi_p = -1
    left = 0.0
    for j in range(n):
        ex = ax - b[j, 0]
        ey = ay - b[j, 1]
        c = ex * ex + ey * ey
        v = c if c > left else left
        if v > ub2:
            break
        prev[j] = v
        left = v
        hi_p = j
    if hi_p < 0:
        return inf
    lo_p = 0
    for i in range(1, m):
        ax = a[i, 0]
        ay = a[i, 1]
        lo = -1
        hi = -1
        left = inf
        for j in range(lo_p, n):
            best = left
            if j <= hi_p:
                u = prev[j]
                if u < best:
                    best = u
            if j - 1 >= lo_p and j - 1 <= hi_p:
                u = prev[j - 1]
                if u < best:
                    best = u
            elif best == inf:
                break  # past the live band of the previous row and nothing from the left
            ex = ax - b[j, 0]
            ey = ay - b[j, 1]
            c = ex * ex + ey * ey
            v = c if c > best else best
            if v > ub2:
                v = inf
            else:
                if lo < 0:
                    lo = j
                hi = j
            cur[j] = v
            left = v
        if lo < 0:
            return inf
        prev, cur = cur, prev
        lo_p = lo
        hi_p = hi
    if hi_p == n - 1:
        return prev[n - 1]
    return inf


@_jit
def _finite_points(a):
    s = 0.0
    for i in range(a.shape[0]):
        s += a[i, 0] * 0.0 + a[i, 1] * 0.0
    return s == 0.0


@_jit
def _rows_bounded_checked(a, b, ub2):
    if not (_finite_points(a) and _finite_points(b)):
        return -1.0
    return _rows_bounded_sq(a, b, ub2)


@_jit
def _split(a, b):
    """Shorter curve forwards, longer one reversed, as contiguous coordinate arrays; ok=False
    when any coordinate is not finite (checked here so the fast path needs no numpy calls)."""
    if a.shape[0] > b.shape[0]:
        a, b = b, a
    m = a.shape[0]
    n = b.shape[0]
    px = np.empty(m)
    py = np.empty(m)
    qrx = np.empty(n)
    qry = np.empty(n)
    s = 0.0
    for i in range(m):
        px[i] = a[i, 0]
        py[i] = a[i, 1]
        s += px[i] * 0.0 + py[i] * 0.0
    for j in range(n):
        qrx[j] = b[n - 1 - j, 0]
        qry[j] = b[n - 1 - j, 1]
        s += qrx[j] * 0.0 + qry[j] * 0.0
    return px, py, qrx, qry, s == 0.0  # x*0 is NaN for inf and NaN


@_jit
def _frechet_sq_points(a, b):
    px, py, qrx, qry, ok = _split(a, b)
    if not ok:
        return -1.0
    return _sweep_sq(px, py, qrx, qry)


@_jit
def _frechet_sq_points_bounded(a, b, ub2):
    px, py, qrx, qry, ok = _split(a, b)
    if not ok:
        return -1.0
    return _sweep_sq_bounded(px, py, qrx, qry, ub2)


def _fast(P):
    """P itself when it is already a float64 (n, 2) array with n >= 1, else None."""
    if type(P) is np.ndarray and P.dtype == np.float64 and P.ndim == 2 and P.shape[1] == 2 and P.shape[0] > 0:
        return P
    return None


def _as_points(P, name: str) -> np.ndarray:
    a = np.asarray(P, dtype=np.float64)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"{name}: expected a non-empty (n, d) array of points, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: points must be finite")
    if a.shape[1] == 1:
        a = np.hstack([a, np.zeros_like(a)])
    elif a.shape[1] != 2:
        raise ValueError(f"{name}: only planar curves (d = 1 or 2) are supported, got d = {a.shape[1]}")
    return a


def _prepare(P, Q):
    """Shorter curve forwards, longer one reversed, as contiguous coordinate arrays."""
    a = _as_points(P, "P")
    b = _as_points(Q, "Q")
    if a.shape[0] > b.shape[0]:
        a, b = b, a
    px = np.ascontiguousarray(a[:, 0])
    py = np.ascontiguousarray(a[:, 1])
    qrx = np.ascontiguousarray(b[::-1, 0])
    qry = np.ascontiguousarray(b[::-1, 1])
    return px, py, qrx, qry


def frechet_distance(P, Q) -> float:
    """Exact discrete Fréchet distance between two point sequences, (m, 2) and (n, 2) arrays
    (or (m,) for 1-D curves). Raises ValueError for empty or non-finite input."""
    a = _fast(P)
    b = _fast(Q)
    if a is None:
        a = _as_points(P, "P")
    if b is None:
        b = _as_points(Q, "Q")
    r = _frechet_sq_points(a, b)
    if r < 0.0:
        raise ValueError("frechet_distance: points must be finite")
    return math.sqrt(r)


def frechet_distance_bounded(P, Q, ub: float) -> float:
    """Exact distance if it is <= ub, else +inf (early abandoning, band-pruned)."""
    if not ub >= 0:
        return _INF
    a = _fast(P)
    b = _fast(Q)
    if a is None:
        a = _as_points(P, "P")
    if b is None:
        b = _as_points(Q, "Q")
    r = _rows_bounded_checked(a, b, float(ub) * float(ub))
    if r < 0.0:
        raise ValueError("frechet_distance: points must be finite")
    return math.sqrt(r) if r < _INF else _INF


def frechet_distance_reference(P, Q) -> float:
    """Full-matrix textbook recursion (Eq. 17) in pure Python: slow, obviously right; for tests."""
    a = _as_points(P, "P")
    b = _as_points(Q, "Q")
    m, n = len(a), len(b)
    F = [[0.0] * n for _ in range(m)]
    for i in range(m):
        for j in range(n):
            d = float(np.hypot(*(a[i] - b[j])))
            if i == 0 and j == 0:
                F[i][j] = d
            elif i == 0:
                F[i][j] = max(d, F[0][j - 1])
            elif j == 0:
                F[i][j] = max(d, F[i - 1][0])
            else:
                F[i][j] = max(d, min(F[i - 1][j - 1], F[i][j - 1], F[i - 1][j]))
    return F[m - 1][n - 1]


# the nearest-template search lives in quality/template_index.py; importable from here
from .template_index import TemplateIndex  # noqa: E402,F401
