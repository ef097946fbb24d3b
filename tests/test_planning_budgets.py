"""Planning on deterministic work budgets: the same plan under CPU load, the photo ILP's proven
bound against a lattice whose optimum is proved by hand, independent groups, and the
coordinate-form tour (linear memory) against known optima."""
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from models.panel import Panel
from planning.panel_generators import clustered_panel, grid_panel, radar_panel, uniform_panel
from planning.subarea_layout import (candidate_sets, cover_groups, half_widths, ilp_cover, lp_bound, node_budget,
                                     subarea_layout)
from planning.tsp import (_grid_nearest_neighbour, _nearest_neighbour, kick_budget, neighbour_lists_xy, solve_tour,
                          solve_tour_xy, tour_length_xy)

FOV = (64.1, 48.1)


def _lattice(nx, ny, x0=10.0, y0=10.0, width=None):
    """An nx x ny lattice of M3 holes at a 10 mm pitch.

    Hand proof of its cover number with FOV 64.1 x 48.1 mm and a 1 mm margin: a photo covers a
    hole when |dx| <= a = 32.05 - 3.15 - 1 = 27.9 and |dy| <= b = 24.05 - 3.15 - 1 = 19.9 mm, so
    one photo spans at most 6 columns (50 <= 55.8 < 60 mm) and 4 rows (30 <= 39.8 < 40 mm).
    Upper bound: blocks of 6 x 4 holes, ceil(nx/6) * ceil(ny/4) photos. Lower bound: the holes
    in columns 0, 6, 12, ... and rows 0, 4, 8, ... are pairwise >= 60 mm apart in x or >= 40 mm
    in y, so no photo holds two of them: that many photos at least. Both are
    ceil(nx/6) * ceil(ny/4)."""
    g = grid_panel(nx, ny, pitch_mm=10.0, margin_mm=10.0)
    return g, int(np.ceil(nx / 6) * np.ceil(ny / 4))


def _matrix(panel):
    D = np.array([h.countersink_mm for h in panel.holes])
    a, b = half_widths(D, FOV, 1.0)
    return candidate_sets(panel.xy(), a, b)


def test_ilp_bound_equals_the_hand_proved_optimum():
    panel, opt = _lattice(25, 10)            # 5 x 3 = 15 photos
    assert opt == 15
    full = subarea_layout(panel, FOV, 1.0, "ilp")
    assert full.optimal and full.n_photos == full.lower_bound == opt
    # a one-node budget: the root bound is already the optimum (the LP dual holds the packing),
    # and the cover can only be worse, never below the optimum
    one = subarea_layout(panel, FOV, 1.0, "ilp", node_limit=1)
    assert one.lower_bound == opt <= one.n_photos
    # the tile path for large groups (forced here): its certified LP bound is the optimum too
    centres, A = _matrix(panel)
    chosen, lb, optimal, _ = ilp_cover(A, node_limit=50, window_holes=40, xy=panel.xy(), centres=centres)
    assert lb == opt <= len(chosen)
    assert A[chosen].toarray().any(axis=0).all()
    assert lp_bound(A) == opt


def test_deprecated_time_limit_still_accepted_and_bounds_stay_valid():
    panel, opt = _lattice(19, 9)             # 4 x 3 = 12
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        lay = subarea_layout(panel, FOV, 1.0, "ilp", time_limit_s=0.05)
    assert any(issubclass(x.category, DeprecationWarning) for x in w)
    assert node_budget(time_limit_s=0.05) == node_budget(node_limit=50)
    assert lay.lower_bound <= opt <= lay.n_photos
    assert lay.lower_bound == opt            # the root bound alone reaches it on this lattice


def test_independent_groups_add_up():
    """Two lattices 200 mm apart share no photo: two groups, optimum = sum of the two."""
    a, opt_a = _lattice(13, 5)               # 3 x 2 = 6
    holes = list(a.holes) + [type(h)(f"b{h.id}", h.x_mm + 330.0, h.y_mm, h.size, h.countersink_mm) for h in a.holes]
    p = Panel("two", 500.0, a.height_mm, 5.0, tuple(holes))
    centres, A = _matrix(p)
    groups = cover_groups(A)
    assert len(groups) == 2 and sorted(len(g[1]) for g in groups) == [65, 65]
    lay = subarea_layout(p, FOV, 1.0, "ilp")
    assert lay.optimal and lay.n_photos == lay.lower_bound == 2 * opt_a


def test_lp_bound_never_exceeds_the_optimum_on_random_panels():
    for seed in range(3):
        p = clustered_panel(150, seed=seed)
        _, A = _matrix(p)
        lay = subarea_layout(p, FOV, 1.0, "ilp")
        assert lay.optimal
        assert lp_bound(A) <= lay.n_photos


def _hog(n=2):
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def test_same_plan_with_a_cpu_hog_competing():
    """Budgets, not clocks: the same panel gives the identical layout and tour with two
    busy-looping processes on the machine."""
    panel = radar_panel(900, seed=4)
    P = uniform_panel(2500, 1000, 600, seed=5).xy()

    def plan():
        lay = subarea_layout(panel, FOV, 1.0, "ilp", node_limit=200)
        tour, L = solve_tour_xy(P, iterations=20000, seed=3)
        return ([(ph.center_mm, ph.hole_ids) for ph in lay.photos], lay.lower_bound, tuple(tour), L)

    quiet = plan()
    hogs = _hog()
    try:
        loaded = plan()
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    assert loaded == quiet


def test_tour_xy_known_optima_and_matrix_agreement():
    n = 300
    ang = np.random.default_rng(3).permutation(np.linspace(0, 2 * np.pi, n, endpoint=False))
    P = np.column_stack([np.cos(ang), np.sin(ang)]) * 100
    tour, L = solve_tour_xy(P, iterations=2000)
    assert sorted(tour) == list(range(n))
    assert L == pytest.approx(n * 2 * 100 * np.sin(np.pi / n), rel=1e-9)
    xs, ys = np.meshgrid(np.arange(12), np.arange(12))
    G = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)[np.random.default_rng(0).permutation(144)]
    _, Lg = solve_tour_xy(G, iterations=5000)
    assert Lg == pytest.approx(144.0)
    # small instances go to the exact DP, like the matrix form
    Q = np.random.default_rng(1).uniform(0, 100, (10, 2))
    assert solve_tour_xy(Q)[1] == pytest.approx(solve_tour(cdist(Q, Q))[1], rel=1e-12)


def test_grid_nearest_neighbour_matches_brute_force():
    X = np.random.default_rng(7).uniform(0, 500, (700, 2))
    np.testing.assert_array_equal(_grid_nearest_neighbour(X, 5), _nearest_neighbour(cdist(X, X), 5))


def test_neighbour_lists_xy_exclude_self_and_are_nearest():
    X = np.random.default_rng(8).uniform(0, 100, (200, 2))
    nb = neighbour_lists_xy(X, 6)
    D = cdist(X, X)
    np.fill_diagonal(D, np.inf)
    np.testing.assert_array_equal(nb, np.argsort(D, axis=1)[:, :6])


def test_kick_budget_and_tour_quality_against_row_order():
    assert kick_budget(1000, iterations=7) == 7
    with pytest.warns(DeprecationWarning):
        assert kick_budget(1000, time_limit_s=0.5) > 0
    P = uniform_panel(800, seed=2).xy()
    from planning.sequence import row_by_row

    _, L = solve_tour_xy(P, iterations=5000)
    assert L < 0.6 * tour_length_xy(P, row_by_row(P, 5.0))
    # the iterated local search only ever shortens: more kicks, never longer
    _, L2 = solve_tour_xy(P, iterations=20000)
    assert L2 <= L + 1e-9
