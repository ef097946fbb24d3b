"""Fréchet kernels against the full-matrix textbook recursion (Eq. 17) on tiny inputs."""
import math

import numpy as np
import pytest

from quality import TemplateIndex, frechet_distance, frechet_distance_bounded, frechet_distance_reference


def _cases(seed=3, n=400):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        m, k = rng.integers(1, 8, size=2)
        # integer grid coordinates make ties (equal distances) common
        yield rng.integers(0, 3, (m, 2)).astype(float), rng.integers(0, 3, (k, 2)).astype(float)


def test_matches_reference_with_ties_unequal_lengths_and_single_points():
    for P, Q in _cases():
        r = frechet_distance_reference(P, Q)
        assert frechet_distance(P, Q) == pytest.approx(r, abs=1e-12)
        assert frechet_distance(Q, P) == pytest.approx(r, abs=1e-12)


def test_hand_calculated_values():
    assert frechet_distance([[0, 0]], [[3, 4]]) == 5.0
    # one point against a segment: the farthest endpoint
    assert frechet_distance([[0, 0]], [[1, 0], [0, 2]]) == 2.0
    # parallel lines 1 apart
    P = np.column_stack([np.arange(5.0), np.zeros(5)])
    assert frechet_distance(P, P + [0, 1]) == 1.0
    # 1-D input is a curve on the x axis
    assert frechet_distance([0, 1, 2], [0, 2]) == 1.0


def test_exact_square_root_once():
    # sqrt(2) appears exactly once: the result must equal math.sqrt of the squared distance
    assert frechet_distance([[0, 0], [1, 1]], [[1, 1], [2, 2]]) == math.sqrt(2.0)


def test_bounded_is_exact_below_the_bound_and_inf_above():
    rng = np.random.default_rng(5)
    for P, Q in _cases(seed=7, n=300):
        r = frechet_distance_reference(P, Q)
        ub = float(rng.uniform(0, 4))
        b = frechet_distance_bounded(P, Q, ub)
        if r <= ub:
            assert b == pytest.approx(r, abs=1e-12)
        else:
            assert b == math.inf


def test_random_walks_agree_with_peer_library_free_reference():
    rng = np.random.default_rng(11)
    for _ in range(20):
        P = np.cumsum(rng.normal(size=(rng.integers(5, 40), 2)), axis=0)
        Q = np.cumsum(rng.normal(size=(rng.integers(5, 40), 2)), axis=0)
        assert frechet_distance(P, Q) == pytest.approx(frechet_distance_reference(P, Q), rel=1e-12)


def test_nonfinite_and_empty_rejected():
    with pytest.raises(ValueError):
        frechet_distance([[0, np.nan]], [[0, 0]])
    with pytest.raises(ValueError):
        frechet_distance(np.zeros((0, 2)), [[0, 0]])


def test_nearest_template_is_exact():
    rng = np.random.default_rng(2)
    T = [np.cumsum(rng.normal(size=(60, 2)), axis=0) for _ in range(8)]
    idx = TemplateIndex(T, chunk=8)
    for q in range(10):
        P = T[q % 8] + rng.normal(scale=0.3 + 0.5 * q, size=T[0].shape)
        brute = [frechet_distance(P, t) for t in T]
        k, d, dist = idx.nearest(P, want=range(8))
        assert d == pytest.approx(min(brute), abs=1e-12)
        assert brute[k] == pytest.approx(min(brute), abs=1e-12)
        for j in range(8):
            assert dist[j] == pytest.approx(brute[j], abs=1e-12)
        lb = idx.lower_bounds(P)
        assert np.all(lb <= np.array(brute) + 1e-12)
