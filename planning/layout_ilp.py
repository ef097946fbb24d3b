"""Exact set cover of one independent group of holes: HiGHS ILP (``scipy.optimize.milp``) on a
branch-and-bound node budget, after dropping redundant cover rows; the greedy cover as the
fallback and the comparison."""
from __future__ import annotations

import math
import warnings

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp


def essential_rows(A) -> np.ndarray:
    """Holes worth a cover constraint: hole j can be dropped when some hole i is covered only
    by candidates that also cover j (covering i then covers j)."""
    At = A.T.tocsr().astype(np.int32)
    deg = np.diff(At.indptr)
    inter = (At @ At.T).tocoo()
    i, j, v = inter.row, inter.col, inter.data
    # C_i subset of C_j  <=>  |C_i & C_j| == |C_i|; drop j (ties: keep the lower index)
    red = (i != j) & (v == deg[i]) & ((deg[j] > deg[i]) | ((deg[j] == deg[i]) & (i < j)))
    keep = np.ones(A.shape[1], dtype=bool)
    keep[j[red]] = False
    return np.flatnonzero(keep)


DEFAULT_NODE_LIMIT = 2000    # branch-and-bound nodes per independent group of holes
NODES_PER_SECOND = 1000      # deprecated time_limit_s -> node_limit, a fixed rate (never measured at run time)


def node_budget(node_limit=None, time_limit_s=None) -> int:
    """Branch-and-bound nodes per group: ``node_limit`` if given, else the deprecated
    ``time_limit_s`` at ``NODES_PER_SECOND``, else ``DEFAULT_NODE_LIMIT``."""
    if node_limit is not None:
        return max(1, int(node_limit))
    if time_limit_s is not None:
        warnings.warn("time_limit_s is deprecated: the photo ILP runs on a node budget (node_limit=); "
                      "it is mapped to nodes at a fixed rate", DeprecationWarning, stacklevel=3)
        return max(1, int(round(NODES_PER_SECOND * float(time_limit_s))))
    return DEFAULT_NODE_LIMIT


def greedy_cover(A) -> np.ndarray:
    """Classic greedy set cover (ln N approximation): the candidate covering most uncovered holes."""
    A = A.tocsr()
    m, n = A.shape
    uncovered = np.ones(n, dtype=bool)
    chosen = []
    AT = A.astype(np.int32)
    while uncovered.any():
        gains = AT @ uncovered.astype(np.int32)
        k = int(np.argmax(gains))
        if gains[k] == 0:
            raise RuntimeError("candidate set does not cover every hole")
        chosen.append(k)
        uncovered[A.indices[A.indptr[k]:A.indptr[k + 1]]] = False
    return np.array(chosen, dtype=int)


def _ilp_group(A, node_limit, rel_gap=0.0):
    """Minimum cover of one group: (chosen rows of A, integer lower bound, optimal?, status)."""
    m, n = A.shape
    if m == 1:
        return np.zeros(1, int), 1, True, 0
    rows = essential_rows(A)
    cons = LinearConstraint(A.T.tocsr()[rows].astype(float), lb=np.ones(len(rows)), ub=np.full(len(rows), np.inf))
    res = milp(np.ones(m), constraints=cons, integrality=np.ones(m), bounds=Bounds(0, 1),
               options={"node_limit": int(node_limit), "disp": False, "mip_rel_gap": float(rel_gap)})
    greedy = greedy_cover(A)
    chosen = np.flatnonzero(res.x > 0.5) if res.x is not None else greedy
    if len(greedy) < len(chosen):
        chosen = greedy
    bound = getattr(res, "mip_dual_bound", None)
    lb = int(math.ceil(bound - 1e-6)) if bound is not None and np.isfinite(bound) else 1
    lb = max(1, min(lb, len(chosen)))
    return chosen, lb, bool(res.status == 0 or lb >= len(chosen)), res.status
