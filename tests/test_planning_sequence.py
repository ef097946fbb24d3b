"""Screw sequence: exact for small instances (brute force), local-search quality, baselines,
the cycle-time model and the ``plan --order-only`` CLI."""
import itertools
import json

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from planning.sequence import (CycleTimes, Feeder, JobStops, baseline_sequence, order_holes, path_time,
                               photo_hole_order, row_by_row, sequence_job)
from planning.tsp import solve_path, solve_tour, tour_cost


def _brute_closed(D):
    n = len(D)
    best = np.inf
    for perm in itertools.permutations(range(1, n)):
        t = (0,) + perm
        best = min(best, tour_cost(D, t))
    return best


def _brute_path(C):
    n = len(C)
    best = np.inf
    for perm in itertools.permutations(range(1, n - 1)):
        t = (0,) + perm + (n - 1,)
        best = min(best, sum(C[a, b] for a, b in zip(t[:-1], t[1:])))
    return best


@pytest.mark.parametrize("seed", range(3))
def test_closed_tour_optimal_for_small_n(seed):
    rng = np.random.default_rng(seed)
    P = rng.uniform(0, 100, (9, 2))
    D = cdist(P, P)
    tour, c = solve_tour(D)
    assert sorted(tour) == list(range(9))
    assert c == pytest.approx(_brute_closed(D), rel=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_asymmetric_path_optimal_for_small_n(seed):
    rng = np.random.default_rng(seed)
    C = rng.uniform(1, 10, (10, 10))     # 8 free stops, fully asymmetric
    path, c = solve_path(C)
    assert path[0] == 0 and path[-1] == 9 and sorted(path) == list(range(10))
    assert c == pytest.approx(_brute_path(C), rel=1e-12)


def test_exact_limit_is_twelve_stops():
    """12 free stops still go through the exact DP (checked against a 12-stop brute force on a
    structured instance whose optimum is known: points on a circle, optimum = the polygon)."""
    k = 14
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    P = np.column_stack([np.cos(ang), np.sin(ang)])
    rng = np.random.default_rng(1)
    perm = rng.permutation(k)
    D = cdist(P[perm], P[perm])
    # closed tour on 13 nodes = 12 free stops
    D13 = D[:13, :13]
    _, c = solve_tour(D13)
    assert c == pytest.approx(_brute_closed_fast(D13))


def _brute_closed_fast(D):
    # Held-Karp written independently (dict based)
    n = len(D)
    dp = {(1 << j, j): D[0, j] for j in range(1, n)}
    for size in range(2, n):
        for subset in itertools.combinations(range(1, n), size):
            mask = sum(1 << j for j in subset)
            for j in subset:
                prev = mask ^ (1 << j)
                dp[(mask, j)] = min(dp[(prev, k)] + D[k, j] for k in subset if k != j)
    full = sum(1 << j for j in range(1, n))
    return min(dp[(full, j)] + D[j, 0] for j in range(1, n))


def test_local_search_on_circle_finds_polygon():
    """Points on a circle: the optimal tour is the convex polygon (known optimum)."""
    n = 200
    ang = np.random.default_rng(3).permutation(np.linspace(0, 2 * np.pi, n, endpoint=False))
    P = np.column_stack([np.cos(ang), np.sin(ang)]) * 100
    D = cdist(P, P)
    tour, c = solve_tour(D, time_limit_s=0.3)
    assert c == pytest.approx(n * 2 * 100 * np.sin(np.pi / n), rel=1e-9)


def test_grid_tour_is_optimal():
    """A 10 x 10 unit grid (even side): an optimal tour has length 100 (Hamiltonian cycle of unit steps)."""
    xs, ys = np.meshgrid(np.arange(10), np.arange(10))
    P = np.column_stack([xs.ravel(), ys.ravel()]).astype(float)
    P = P[np.random.default_rng(0).permutation(len(P))]
    _, c = solve_tour(cdist(P, P), time_limit_s=0.4)
    assert c == pytest.approx(100.0)


def test_row_by_row_serpentine():
    P = np.array([[0, 0], [10, 0], [20, 0], [0, 10], [10, 10], [20, 10]], float)
    np.testing.assert_array_equal(row_by_row(P, 5.0), [0, 1, 2, 5, 4, 3])
    np.testing.assert_array_equal(row_by_row(P, 5.0, serpentine=False), [0, 1, 2, 3, 4, 5])


def test_order_holes_beats_row_by_row_and_is_a_permutation():
    rng = np.random.default_rng(4)
    P = rng.uniform(0, 300, (150, 2))
    res = order_holes(P, "euclidean", time_limit_s=0.2)
    assert sorted(res.order) == list(range(150))
    assert res.tour_length_mm == pytest.approx(tour_cost(cdist(P, P), res.order))
    assert res.cost < res.baseline_cost


def _stops(n_holes=8, seed=0):
    rng = np.random.default_rng(seed)
    cam = rng.normal(0, 0.3, (n_holes, 6))
    drv = cam + 0.05
    return JobStops(home=np.zeros(6), photo=rng.normal(0, 0.3, (2, 6)), camera=cam, driver=drv,
                    sizes=[("M2", "M3")[i % 2] for i in range(n_holes)], feeder={"M2": np.full(6, 0.6), "M3": np.full(6, -0.6)})


@pytest.mark.parametrize("kind", ["blow", "presenter"])
def test_photo_hole_order_is_optimal_by_brute_force(kind):
    stops = _stops(7)
    feeder = Feeder(kind, {"M2": (0, 0), "M3": (0, 0)} if kind == "presenter" else {})
    times = CycleTimes()
    holes = list(range(7))
    order, c = photo_hole_order(stops, 0, stops.photo[1], holes, feeder, times)
    best = min(path_time(stops, 0, stops.photo[1], list(p), feeder, times) for p in itertools.permutations(holes))
    assert c == pytest.approx(best, rel=1e-9)
    assert path_time(stops, 0, stops.photo[1], order, feeder, times) == pytest.approx(c, rel=1e-9)


def test_presenter_trips_cost_more_and_sequence_is_complete():
    stops = _stops(8, seed=2)
    members = [[0, 1, 2, 3], [4, 5, 6, 7]]
    t = CycleTimes()
    blow = sequence_job(stops, members, Feeder("blow"), t)
    pres = sequence_job(stops, members, Feeder("presenter", {"M2": (0, 0), "M3": (0, 0)}), t)
    assert sorted(blow.holes) == list(range(8)) and sorted(pres.holes) == list(range(8))
    assert pres.move_time_s > blow.move_time_s
    base = baseline_sequence(stops, [(0, 0), (50, 0)], members, np.random.default_rng(0).uniform(0, 50, (8, 2)),
                             Feeder("blow"), t)
    assert blow.cycle_time_s <= base.cycle_time_s + 1e-9


def test_cli_order_only_json(tmp_path, capsys):
    from cell.cli import main

    p = tmp_path / "p.yaml"
    holes = "\n".join(f"    - {{id: h{i}, x_mm: {10 + 20 * (i % 5)}, y_mm: {10 + 25 * (i // 5)}, size: M3}}" for i in range(10))
    p.write_text(f"panel:\n  name: t\n  width_mm: 120\n  height_mm: 70\n  thickness_mm: 5\n  holes:\n{holes}\n")
    out = tmp_path / "o.json"
    rc = main(["plan", str(p), "--order-only", "--cost", "euclidean", "--json", "-o", str(out)])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    assert set(["sequence", "tour_length_mm", "cost"]) <= set(data)
    assert sorted(data["sequence"]) == sorted(f"h{i}" for i in range(10))
    # 5 x 2 grid with pitches 20 and 25: optimal closed tour = 2*80 + 2*25 = 210 mm
    assert data["tour_length_mm"] == pytest.approx(210.0)
    assert json.loads(out.read_text()) == data


def test_cli_bad_input_is_one_line(tmp_path, capsys):
    from cell.cli import main

    p = tmp_path / "bad.yaml"
    p.write_text("panel:\n  width_mm: 10\n")
    assert main(["plan", str(p), "--order-only"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("screwcell: error:") and len(err.strip().splitlines()) == 1
    assert main(["plan", str(tmp_path / "none.yaml")]) == 2
