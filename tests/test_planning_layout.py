"""Sub-area layout: coverage rule, ILP optimum vs brute force, grid and greedy, ambiguity."""
import itertools

import numpy as np
import pytest

from models.errors import InputError
from models.panel import Hole, Panel
from planning.panel_generators import clustered_panel, edge_heavy_panel, grid_panel, uniform_panel
from planning.subarea_layout import (candidate_sets, constellation_ambiguity, covers, greedy_cover, half_widths,
                                     subarea_layout)

FOV = (64.1, 48.1)


def _check_cover(panel, layout):
    """Every hole in exactly one photo, and that photo covers it under the issue's rule."""
    D = {h.id: h.countersink_mm for h in panel.holes}
    seen = []
    for ph in layout.photos:
        for hid in ph.hole_ids:
            h = panel.hole(hid)
            a = FOV[0] / 2 - D[hid] / 2 - layout.margin_mm
            b = FOV[1] / 2 - D[hid] / 2 - layout.margin_mm
            assert abs(h.x_mm - ph.center_mm[0]) <= a + 1e-6
            assert abs(h.y_mm - ph.center_mm[1]) <= b + 1e-6
            seen.append(hid)
    assert sorted(seen) == sorted(panel.hole_ids)


@pytest.mark.parametrize("gen", [uniform_panel, clustered_panel, edge_heavy_panel])
@pytest.mark.parametrize("method", ["ilp", "greedy", "grid"])
def test_every_photo_covers_its_holes(gen, method):
    panel = gen(120, seed=3)
    layout = subarea_layout(panel, FOV, 1.0, method)
    _check_cover(panel, layout)


def _brute_force_min_cover(xy, a, b):
    """Smallest number of photos by exhaustive search over every distinct coverable set.
    The coverable sets are found from the arrangement of the holes' centre boxes: one sample
    centre at every edge coordinate and every midpoint between consecutive edges, in x and y."""
    def samples(lo, hi):
        e = np.unique(np.r_[lo, hi])
        return np.r_[e, 0.5 * (e[1:] + e[:-1])]

    xs = samples(xy[:, 0] - a, xy[:, 0] + a)
    ys = samples(xy[:, 1] - b, xy[:, 1] + b)
    sets = set()
    for cx in xs:
        inx = np.abs(xy[:, 0] - cx) <= a + 1e-9
        for cy in ys:
            m = inx & (np.abs(xy[:, 1] - cy) <= b + 1e-9)
            if m.any():
                sets.add(sum(1 << int(i) for i in np.flatnonzero(m)))
    sets = list(sets)
    full = (1 << len(xy)) - 1
    for k in range(1, len(xy) + 1):
        for combo in itertools.combinations(sets, k):
            acc = 0
            for s in combo:
                acc |= s
            if acc == full:
                return k
    return len(xy)


@pytest.mark.parametrize("seed", range(6))
def test_ilp_matches_brute_force_on_small_panels(seed):
    # 9 holes on a small plate with a small footprint: several photos needed
    panel = uniform_panel(9, width_mm=70, height_mm=50, seed=seed, sizes=("M2", "M3", "M4"))
    fov = (30.0, 24.0)
    D = np.array([h.countersink_mm for h in panel.holes])
    a, b = half_widths(D, fov, 0.5)
    expected = _brute_force_min_cover(panel.xy(), a, b)
    layout = subarea_layout(panel, fov, 0.5, "ilp")
    assert layout.optimal and layout.n_photos == expected == layout.lower_bound
    assert subarea_layout(panel, fov, 0.5, "greedy").n_photos >= expected
    assert subarea_layout(panel, fov, 0.5, "grid").n_photos >= expected


def test_candidate_sets_are_realisable_and_maximal():
    panel = clustered_panel(60, seed=1)
    D = np.array([h.countersink_mm for h in panel.holes])
    a, b = half_widths(D, FOV, 1.0)
    centres, A = candidate_sets(panel.xy(), a, b)
    A = A.toarray()
    for c, row in zip(centres, A):
        # the centre really covers exactly the holes of its set
        np.testing.assert_array_equal(covers(c, panel.xy(), a, b), row)
    # no set is a subset of another
    inter = A.astype(int) @ A.T.astype(int)
    sizes = A.sum(1)
    np.fill_diagonal(inter, -1)
    assert not np.any(inter == sizes[:, None])


def test_ilp_never_worse_than_grid_or_greedy():
    for gen in (uniform_panel, clustered_panel, edge_heavy_panel):
        p = gen(200, seed=5)
        ilp = subarea_layout(p, FOV, 1.0, "ilp")
        assert ilp.optimal
        assert ilp.n_photos <= subarea_layout(p, FOV, 1.0, "greedy").n_photos
        assert ilp.n_photos <= subarea_layout(p, FOV, 1.0, "grid").n_photos


def test_node_limited_ilp_reports_a_valid_bound():
    """A small node budget on a panel that needs branching: the cover stays valid, the bound
    stays below it and above the certified LP bound (the hand-proved optimum is checked in
    test_planning_budgets.py)."""
    from planning.subarea_layout import lp_bound

    p = uniform_panel(200, seed=7)
    lay = subarea_layout(p, FOV, 1.0, "ilp", node_limit=1)
    _check_cover(p, lay)
    D = np.array([h.countersink_mm for h in p.holes])
    _, A = candidate_sets(p.xy(), *half_widths(D, FOV, 1.0))
    full = subarea_layout(p, FOV, 1.0, "ilp")
    assert full.optimal
    assert lp_bound(A) <= lay.lower_bound <= full.n_photos <= lay.n_photos
    assert lay.optimal == (lay.lower_bound == lay.n_photos)


def test_grid_matches_hand_count():
    """One M3 hole type on a 200 x 100 plate: each grid photo covers a box of centres
    2*(32.05 - 3.15 - 1) = 55.8 mm wide, 2*(24.05 - 3.15 - 1) = 39.8 mm tall, over the hole
    range [3.65, 196.35] x [3.65, 96.35]: ceil(192.7/55.8) = 4 columns, ceil(92.7/39.8) = 3 rows."""
    holes = [Hole(f"h{i}{j}", 10 + 45 * i, 10 + 40 * j, "M3", 6.3) for i in range(5) for j in range(3)]
    p = Panel("g", 200, 100, 5, tuple(holes))
    lay = subarea_layout(p, FOV, 1.0, "grid")
    assert lay.info["grid_photos_including_empty"] == 12


def test_nearest_centre_assignment():
    """assign_nearest gives each hole the covering centre at the smallest distance (brute force)."""
    from planning.subarea_layout import assign_nearest

    p = uniform_panel(150, seed=11)
    D = np.array([h.countersink_mm for h in p.holes])
    a, b = half_widths(D, FOV, 1.0)
    centres = np.array([ph.center_mm for ph in subarea_layout(p, FOV, 1.0, "grid").photos])
    owner = assign_nearest(p.xy(), a, b, centres)
    for i, (x, y) in enumerate(p.xy()):
        best, bk = np.inf, -1
        for k, (cx, cy) in enumerate(centres):
            if abs(x - cx) <= a[i] and abs(y - cy) <= b[i] and np.hypot(x - cx, y - cy) < best:
                best, bk = np.hypot(x - cx, y - cy), k
        assert owner[i] == bk


def test_ambiguity_regular_grid_vs_random():
    """A regular pitch-p grid: a shift by p maps most of the constellation onto holes
    (ambiguity near 1, shift = pitch); the landing tolerance is p/2. Random holes score low."""
    g = grid_panel(12, 8, pitch_mm=10.0)
    lay = subarea_layout(g, FOV, 1.0, "ilp")
    for ph in lay.photos:
        # half the pitch, or less where a hole sits near the image edge (>= 32.05 - 27.9 mm)
        assert 4.0 <= ph.landing_tolerance_mm <= 5.0 + 1e-9
        assert ph.ambiguity >= 0.6
        assert ph.ambiguity_shift_mm == pytest.approx(10.0, abs=0.5)
    r = uniform_panel(40, seed=2)
    lay_r = subarea_layout(r, FOV, 1.0, "ilp")
    assert max(ph.ambiguity for ph in lay_r.photos) <= 0.5


def test_ambiguity_hand_example():
    """Three holes in a row at 0, 8, 16 mm (same size): a shift of +8 maps 2 of 3 onto holes.
    The middle hole's nearest neighbour is 8 mm away, so the landing tolerance is 4 mm."""
    xy = np.array([[100.0, 100.0], [108.0, 100.0], [116.0, 100.0]])
    land, amb, shift = constellation_ambiguity(xy, np.array(["M3"] * 3), [0, 1, 2], FOV, (108.0, 100.0))
    assert land == pytest.approx(4.0)
    assert amb == pytest.approx(2 / 3)
    assert shift == pytest.approx(8.0)
    # different sizes break the symmetry
    _, amb2, _ = constellation_ambiguity(xy, np.array(["M3", "M4", "M5"]), [0, 1, 2], FOV, (108.0, 100.0))
    assert amb2 == 0.0


def test_fov_too_small_is_input_error():
    p = uniform_panel(5, seed=0, sizes=("M5",))
    with pytest.raises(InputError):
        subarea_layout(p, (10.0, 10.0), 1.0)


def test_greedy_cover_covers():
    p = uniform_panel(80, seed=4)
    D = np.array([h.countersink_mm for h in p.holes])
    a, b = half_widths(D, FOV, 1.0)
    centres, A = candidate_sets(p.xy(), a, b)
    chosen = greedy_cover(A)
    assert A[chosen].toarray().any(axis=0).all()
