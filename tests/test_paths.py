"""The one densifier of joint-space paths (graspplan.robot.paths)."""

import numpy as np
import pytest

from graspplan.robot.paths import densify, pieces


def test_pieces_bound_every_piece_by_the_resolution():
    L = np.array([0.0, 0.01, 0.0100001, 0.35])
    n = pieces(L, 0.01)
    np.testing.assert_array_equal(n, [1, 1, 2, 35])
    assert np.all(L / n <= 0.01 + 1e-15)


def test_densify_keeps_the_waypoints_and_spaces_the_pieces_evenly():
    rng = np.random.default_rng(0)
    path = rng.uniform(-2, 2, (5, 3))
    counts = np.array([1, 4, 2, 7])
    qs, seg = densify(path, counts)
    assert qs.shape == (1 + counts.sum(), 3) and seg.shape == (len(qs),)
    ends = np.concatenate([[0], np.cumsum(counts)])
    np.testing.assert_array_equal(qs[ends], path)  # every waypoint, bit for bit
    for i, m in enumerate(counts):
        block = qs[ends[i]:ends[i + 1] + 1]
        steps = np.diff(block, axis=0)
        np.testing.assert_allclose(steps, np.broadcast_to((path[i + 1] - path[i]) / m,
                                                          steps.shape), atol=1e-12)
        assert np.all(seg[ends[i] + 1:ends[i + 1] + 1] == i)


def test_densify_refuses_bad_counts():
    with pytest.raises(ValueError, match="counts"):
        densify(np.zeros((3, 2)), [1])
    with pytest.raises(ValueError, match="counts"):
        densify(np.zeros((3, 2)), [1, 0])
    qs, seg = densify(np.ones((1, 2)), [])
    assert qs.shape == (1, 2) and seg.tolist() == [0]
