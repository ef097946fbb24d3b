"""Large-group layout path: the dense-tile guard bounds every HiGHS model it builds, the tile-size
portfolio never does worse than its first tiling, and both keep a valid cover above the bound."""
import numpy as np

from planning import layout_large as LL
from planning.panel_generators import clustered_panel, radar_panel
from planning.subarea_layout import candidate_sets, half_widths

FOV = (64.1, 48.1)


def _instance(panel):
    xy = panel.xy()
    a, b = half_widths([h.countersink_mm for h in panel.holes], FOV, 1.0)
    cen, A = candidate_sets(xy, a, b)
    return xy, cen, A.tocsr()


def _covers_all(A, chosen):
    return bool(np.all(np.asarray(A[chosen].sum(axis=0)).ravel() > 0))


def test_dense_tiles_are_halved_below_the_nonzero_cap(monkeypatch):
    xy, cen, A = _instance(clustered_panel(260, 200, 140, seed=3, n_clusters=8))
    seen = []
    orig = LL._ilp_group

    def spy(S, nodes, gap=0.0):
        seen.append(S.nnz)
        return orig(S, nodes, gap)

    cap = max(200, A.nnz // 12)             # far below one tile of the whole group
    monkeypatch.setattr(LL, "_ilp_group", spy)
    monkeypatch.setattr(LL, "TILE_MAX_NONZEROS", cap)
    monkeypatch.setattr(LL, "SUPPORT_MAX_NONZEROS", cap)      # the cap of tiles restricted to the LP's support
    chosen, lb = LL._large_group_cover(A, cen, xy, 200, 50, tile_sizes=())
    assert seen and max(seen) <= cap         # every ILP handed to HiGHS is within the cap ...
    assert _covers_all(A, chosen)            # ... and the halves still cover every hole
    assert 1 <= lb <= len(chosen)
    assert lb == LL.lp_bound(A)              # the bound is the certified LP bound, untouched


def test_portfolio_is_never_worse_than_its_first_tiling():
    xy, cen, A = _instance(radar_panel(700, seed=4))
    one, lb1 = LL._large_group_cover(A, cen, xy, 300, 50, tile_sizes=())
    many, lb2 = LL._large_group_cover(A, cen, xy, 300, 50, tile_sizes=(150, 500), target_gap=0.0)
    assert lb1 == lb2 <= len(many) <= len(one)
    assert _covers_all(A, one) and _covers_all(A, many)


def test_lp_support_covers_every_hole_and_the_restricted_cover_is_valid():
    xy, cen, A = _instance(radar_panel(700, seed=5))
    lb, x = LL._lp(A)
    rows = LL.lp_support(A, x)
    assert _covers_all(A, rows) and len(rows) < A.shape[0]       # a subset, still a cover
    # a hole whose candidates the LP left at 0 (an inexact solve) gets all its candidates back
    j = 0
    cand_j = A.tocsc()[:, j].nonzero()[0]
    x2 = x.copy()
    x2[cand_j] = 0.0
    rows2 = LL.lp_support(A, x2)
    assert set(cand_j) <= set(rows2) and _covers_all(A, rows2)
    chosen, lb2 = LL._large_group_cover(A, cen, xy, 300, 50)
    assert lb2 == lb <= len(chosen) and _covers_all(A, chosen)
    assert set(chosen) <= set(rows)                                # chosen among the LP's candidates


def test_photo_neighbourhoods_reach_the_exact_optimum_from_a_greedy_cover():
    """With the neighbourhood as large as the cover, one step is the whole ILP: from the greedy
    cover it must reach the exact optimum of a small group (expectation: HiGHS solved to
    optimality on the whole), keep a valid cover, never add photos, and be deterministic."""
    from planning.layout_ilp import _ilp_group, greedy_cover

    xy, cen, A = _instance(clustered_panel(120, 160, 110, seed=5, n_clusters=6))
    opt, lb_opt, optimal, _ = _ilp_group(A, 10_000)
    assert optimal
    greedy = greedy_cover(A)
    assert len(greedy) > len(opt)                       # the instance has something to gain
    out = LL.neighbourhood_reoptimise(A, cen, greedy, 1, 0.0, k=len(greedy), stride=1, sweeps=2)
    assert _covers_all(A, out) and len(out) == len(opt)
    again = LL.neighbourhood_reoptimise(A, cen, greedy, 1, 0.0, k=len(greedy), stride=1, sweeps=2)
    assert np.array_equal(out, again)
    # small neighbourhoods: a valid cover, never more photos than the input
    small = LL.neighbourhood_reoptimise(A, cen, greedy, 1, 0.0, k=3, stride=1, sweeps=3)
    assert _covers_all(A, small) and len(small) <= len(greedy)
    # it stops at the target gap: with the bound already within it, nothing is touched
    assert np.array_equal(np.sort(LL.neighbourhood_reoptimise(A, cen, greedy, len(greedy), 0.0)), np.sort(greedy))
