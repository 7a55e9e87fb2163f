import numpy as np
import pytest

from graspplan import quaternion as Q
from graspplan.errors import InputError


def test_multiply_matches_matrices(rng):
    p, q = Q.random_uniform(rng, 50), Q.random_uniform(rng, 50)
    np.testing.assert_allclose(Q.to_matrix(Q.multiply(p, q)), Q.to_matrix(p) @ Q.to_matrix(q),
                               atol=1e-12)


def test_rotate_and_matrix_roundtrip(rng):
    q = Q.random_uniform(rng, 20)
    v = rng.standard_normal((20, 3))
    np.testing.assert_allclose(Q.rotate(q, v), np.einsum("nij,nj->ni", Q.to_matrix(q), v),
                               atol=1e-12)
    back = Q.from_matrix(Q.to_matrix(q))
    np.testing.assert_allclose(Q.angle_between(back, q), 0, atol=1e-7)
    assert np.all(back[:, 0] >= 0)


def test_pose_algebra(rng):
    a = np.concatenate([rng.standard_normal(3), Q.random_uniform(rng)])
    b = np.concatenate([rng.standard_normal(3), Q.random_uniform(rng)])
    np.testing.assert_allclose(Q.pose_to_matrix(Q.compose_poses(a, b)),
                               Q.pose_to_matrix(a) @ Q.pose_to_matrix(b), atol=1e-12)
    ident = Q.compose_poses(a, Q.invert_pose(a))
    np.testing.assert_allclose(ident[:3], 0, atol=1e-12)
    assert Q.angle_between(ident[3:], [1, 0, 0, 0]) < 1e-7


def test_xyzw_boundary():
    q = np.array([0.1, 0.2, 0.3, 0.9])
    np.testing.assert_array_equal(Q.from_xyzw(Q.to_xyzw(q)), q)
    np.testing.assert_array_equal(Q.to_xyzw(q), [0.2, 0.3, 0.9, 0.1])


def test_slerp_endpoints(rng):
    p, q = Q.random_uniform(rng, 2)
    assert Q.angle_between(Q.slerp(p, q, 0.0), p) < 1e-7
    assert Q.angle_between(Q.slerp(p, q, 1.0), q) < 1e-7
    mid = Q.slerp(p, q, 0.5)
    assert abs(Q.angle_between(mid, p) - Q.angle_between(mid, q)) < 1e-7


def test_parse_pose():
    p = Q.parse_pose("0.1 0.2 0.3 1 0 0 0.0005")
    assert p.shape == (7,) and abs(np.linalg.norm(p[3:]) - 1) < 1e-12
    with pytest.raises(InputError, match="7 numbers"):
        Q.parse_pose("1 2 3")
    with pytest.raises(InputError, match="not a number"):
        Q.parse_pose("a b c 1 0 0 0")
    with pytest.raises(InputError, match="norm 2"):
        Q.parse_pose("0 0 0 2 0 0 0")
    with pytest.raises(InputError, match="NaN"):
        Q.parse_pose("nan 0 0 1 0 0 0")


def test_check_unit_names_row():
    q = np.array([[1, 0, 0, 0], [1.0005, 0, 0, 0], [0.5, 0, 0, 0]])
    with pytest.raises(InputError, match="row 2"):
        Q.check_unit(q)
    ok = Q.check_unit(q[:2])
    np.testing.assert_allclose(np.linalg.norm(ok, axis=1), 1)
