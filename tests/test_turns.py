"""The one rule for whole turns of continuous joints (graspplan.robot.turns)."""

import numpy as np
import pytest

from graspplan.robot.turns import nearest_equivalent, short_way, wrap_difference


def test_wrap_difference_lands_in_the_half_open_turn_and_keeps_the_angle():
    d = np.random.default_rng(0).uniform(-40, 40, 1000)
    w = wrap_difference(d)
    assert np.all((w > -np.pi) & (w <= np.pi))
    k = (d - w) / (2 * np.pi)
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)  # moved by whole turns only


@pytest.mark.parametrize("d", [np.pi, -np.pi, 3 * np.pi, -3 * np.pi])
def test_a_half_turn_is_taken_as_plus_pi(d):
    assert wrap_difference(d) == pytest.approx(np.pi)


def test_nearest_equivalent_is_the_nearest_of_all_whole_turn_shifts():
    rng = np.random.default_rng(1)
    q = rng.uniform(-20, 20, (200, 3))
    ref = rng.uniform(-20, 20, (200, 3))
    cont = np.array([True, False, True])
    out = nearest_equivalent(q, ref, cont)
    np.testing.assert_array_equal(out[:, 1], q[:, 1])  # not continuous: untouched
    shifts = q[:, :, None] + 2 * np.pi * np.arange(-6, 7)
    best = np.abs(shifts - ref[:, :, None]).min(axis=2)
    np.testing.assert_allclose(np.abs(out - ref)[:, cont], best[:, cont], atol=1e-9)


def test_short_way_keeps_each_step_within_half_a_turn_and_the_poses():
    rng = np.random.default_rng(2)
    path = rng.uniform(-10, 10, (50, 2))
    out = short_way(path, [True, False])
    np.testing.assert_array_equal(out[0], path[0])
    np.testing.assert_array_equal(out[:, 1], path[:, 1])
    step = np.diff(out[:, 0])
    assert np.all((step > -np.pi) & (step <= np.pi + 1e-12))
    np.testing.assert_allclose(np.cos(out[:, 0]), np.cos(path[:, 0]), atol=1e-9)
    np.testing.assert_allclose(np.sin(out[:, 0]), np.sin(path[:, 0]), atol=1e-9)
