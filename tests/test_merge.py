"""merge_points: the threshold, order independence, the component-mean rule, validation."""

from __future__ import annotations

import numpy as np
import pytest

from vfix.errors import InvalidInputError
from vfix.fixtures import merge_points

R = 0.01  # merge radius [m]


def _marks(seed: int = 0) -> np.ndarray:
    """About 60 marks at 4 key positions, as in the paper's Figure 3(b)."""
    rng = np.random.default_rng(seed)
    centres = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.03, 0.03, 0.08]])
    return np.vstack([c + rng.normal(scale=0.001, size=(15, 3)) for c in centres])


def test_points_at_09r_merge_and_at_11r_do_not():
    direction = np.array([1.0, 2.0, -2.0]) / 3.0
    p0 = np.array([0.1, 0.2, 0.3])
    near = merge_points([p0, p0 + 0.9 * R * direction], R)
    assert near.shape == (1, 3)
    assert np.allclose(near[0], p0 + 0.45 * R * direction, atol=1e-17)
    far = merge_points([p0, p0 + 1.1 * R * direction], R)
    assert far.shape == (2, 3)
    exactly = merge_points([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]], 0.5)  # "closer than" is strict
    assert exactly.shape == (2, 3)


def test_paper_example_gives_four_key_points_at_cluster_means():
    marks = _marks()
    keys = merge_points(marks, R)
    assert keys.shape == (4, 3)
    means = np.array([marks[i : i + 15].mean(axis=0) for i in range(0, 60, 15)])
    means = means[np.lexsort((means[:, 2], means[:, 1], means[:, 0]))]
    assert np.allclose(keys, means, atol=1e-15)


def test_result_is_bit_identical_for_any_input_order():
    marks = _marks(3)
    reference = merge_points(marks, R)
    rng = np.random.default_rng(11)
    for _ in range(20):
        shuffled = marks[rng.permutation(len(marks))]
        assert np.array_equal(merge_points(shuffled, R), reference)


def test_output_is_sorted_and_chains_merge():
    rng = np.random.default_rng(5)
    keys = merge_points(rng.uniform(size=(50, 3)), 1e-6)
    assert keys.shape == (50, 3)
    assert np.array_equal(keys, keys[np.lexsort((keys[:, 2], keys[:, 1], keys[:, 0]))])
    chain = np.outer(np.arange(10) * 0.9 * R, [1.0, 0.0, 0.0])  # spans 8.1 R, each link 0.9 R
    assert merge_points(chain, R).shape == (1, 3)


def test_a_position_sampled_many_times_costs_one_point():
    # A stylus held still on 8 key positions, 25 000 samples each: the graph of all the
    # points had 2.5e9 pairs (memory exhausted); the distinct points have none.
    positions = np.random.default_rng(2).normal(size=(8, 3)) * 0.05
    keys = merge_points(np.repeat(positions, 25_000, axis=0), 0.004)
    # (the mean of 25 000 equal numbers rounds to within an ulp of them)
    np.testing.assert_allclose(keys, merge_points(positions, 0.004), rtol=0, atol=1e-15)


def test_duplicates_and_empty_input():
    assert merge_points(np.ones((5, 3)), R).tolist() == [[1.0, 1.0, 1.0]]
    assert merge_points(np.zeros((0, 3)), R).shape == (0, 3)


@pytest.mark.parametrize("radius", [0.0, -0.01, np.nan, np.inf, "a", None])
def test_bad_radius_raises(radius):
    with pytest.raises(InvalidInputError):
        merge_points(_marks(), radius)


@pytest.mark.parametrize(
    "points", [np.ones((4, 2)), np.ones(3), [[0.0, np.nan, 0.0]], [[np.inf, 0.0, 0.0]], [["x"] * 3]]
)
def test_bad_points_raise(points):
    with pytest.raises(InvalidInputError):
        merge_points(points, R)
