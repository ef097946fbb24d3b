"""Least-squares Legendre fits of torque over the normalised phase angle (paper Eqs. 11-12): the
degree by leave-curves-out validation, rising phases optionally shape-constrained (torque
non-decreasing) as a QP solved with OSQP. Split from quality/templates.py (re-exported there).
"""
from __future__ import annotations

import numpy as np

MAX_DEGREE = 10


def _vander(u: np.ndarray, deg: int) -> np.ndarray:
    return np.polynomial.legendre.legvander(2.0 * u - 1.0, deg)


def _fit_free(u, y, deg):
    V = _vander(u, deg)
    c, *_ = np.linalg.lstsq(V, y, rcond=None)
    return c


def _fit_monotone(u, y, deg, grid: int = 64):
    """min ||V c - y||^2 s.t. d/du poly(u) >= 0 on a grid: a QP solved with OSQP."""
    import osqp
    from scipy import sparse

    V = _vander(u, deg)
    c_free = _fit_free(u, y, deg)
    g = np.linspace(0.0, 1.0, grid)
    # derivative of Legendre series in x = 2u - 1, times dx/du = 2
    D = np.zeros((grid, deg + 1))
    for k in range(deg + 1):
        e = np.zeros(deg + 1)
        e[k] = 1.0
        D[:, k] = 2.0 * np.polynomial.legendre.legval(2.0 * g - 1.0, np.polynomial.legendre.legder(e))
    if np.all(D @ c_free >= 0.0):
        return c_free  # the unconstrained optimum is feasible, hence the QP's optimum: no solve
    scale = max(1.0, float(np.sqrt(len(y))))
    P = sparse.csc_matrix(V.T @ V / scale**2 + 1e-10 * np.eye(deg + 1))
    q = -(V.T @ y) / scale**2
    solver = osqp.OSQP()
    solver.setup(P, q, sparse.csc_matrix(D), np.zeros(grid), np.full(grid, np.inf),
                 verbose=False, eps_abs=1e-9, eps_rel=1e-9, max_iter=20000, polishing=False)
    res = solver.solve(raise_error=False)

    c = np.asarray(res.x, dtype=float)
    if c.shape != (deg + 1,) or not np.all(np.isfinite(c)):
        return _fit_free(u, y, deg)
    return c


def _fit(u, y, deg, monotone):
    return _fit_monotone(u, y, deg) if monotone else _fit_free(u, y, deg)


def choose_degree(groups: list[tuple[np.ndarray, np.ndarray]], monotone: bool, max_degree: int = MAX_DEGREE,
                  folds: int = 5) -> int:
    """Degree with the lowest held-out SSE (Eq. 12) when whole reference curves are left out.
    With a single curve, alternate samples are held out instead."""
    if len(groups) >= 2:
        k = min(folds, len(groups))
        splits = [([g for i, g in enumerate(groups) if i % k != f], [g for i, g in enumerate(groups) if i % k == f])
                  for f in range(k)]
    else:
        u, y = groups[0]
        splits = [([(u[0::2], y[0::2])], [(u[1::2], y[1::2])]), ([(u[1::2], y[1::2])], [(u[0::2], y[0::2])])]
    npts = min(sum(g[0].size for g in tr) for tr, _ in splits)
    best, best_deg = np.inf, 1
    for deg in range(1, max_degree + 1):
        if deg + 1 > npts:
            break
        sse = 0.0
        for tr, te in splits:
            u = np.concatenate([g[0] for g in tr])
            y = np.concatenate([g[1] for g in tr])
            c = _fit(u, y, deg, monotone)
            for uu, yy in te:
                sse += float(np.sum((_vander(uu, deg) @ c - yy) ** 2))
        if sse < best * (1 - 1e-9):
            best, best_deg = sse, deg
    return best_deg
