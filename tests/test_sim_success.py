"""The success model's two factors (graspplan.sim.success): the pads factor's features checked
against independent computations, the two-factor fit, and older single-factor models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graspplan.quaternion import from_axis_angle, multiply, to_matrix
from graspplan.sim.protocol import TrialResult
from graspplan.sim.success import (
    firm_probability,
    girdle_turns,
    grasp_frame_offsets,
    levers,
    mode_tilts,
    pads_inside,
    success_model,
)

#: 180° about object x: grasp x = object x, closing (grasp y) = −y, approach (grasp z) = −z
DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def test_grasp_frame_offsets_are_the_offsets_along_the_grasp_s_own_axes():
    # 90° about object z: grasp x = object +y, grasp y = object −x, grasp z = object +z
    q = from_axis_angle(np.array([0.0, 0.0, 1.0]), math.pi / 2)
    mean = np.array([0.1, 0.2, 0.3])
    g = np.concatenate([mean + [0.01, 0.02, 0.03], q])[None]
    cov = np.diag([1e-4, 4e-4, 9e-4])  # spreads 1, 2, 3 cm along object x, y, z
    off, spread = grasp_frame_offsets(g, mean, cov)
    # by hand: along grasp x (object +y) 0.02, grasp y (object −x) −0.01, grasp z 0.03
    assert off[0] == pytest.approx([0.02, -0.01, 0.03], abs=1e-12)
    assert spread[0] == pytest.approx([0.02, 0.01, 0.03], abs=1e-12)
    # the approach from above: depth along grasp z = object −z
    g2 = np.concatenate([mean + [0.0, 0.0, 0.004], DOWN])[None]
    off2, spread2 = grasp_frame_offsets(g2, mean, cov)
    assert off2[0] == pytest.approx([0.0, 0.0, -0.004], abs=1e-12)
    assert spread2[0, 2] == pytest.approx(0.03)


def test_girdle_turns_recover_the_turn_about_the_free_axis_from_the_pose():
    # a girdle about object x through the approach from above: u1 = DOWN, u2 = its 180° turn
    axis = np.array([1.0, 0.0, 0.0])
    u1 = DOWN
    u2 = multiply(from_axis_angle(axis, math.pi), u1)  # q(π/2) = exp(π/2 b) ⊗ u1
    assert abs(float(u1 @ u2)) < 1e-12
    angles = np.array([-2.5, -1.0, 0.0, 0.3, 1.2, 3.0])
    q = np.array([multiply(from_axis_angle(axis, a), u1) for a in angles])
    g = np.column_stack([np.zeros((len(q), 3)), q])
    th = girdle_turns(g, [u1, u2])
    assert np.allclose(np.angle(np.exp(1j * (th - angles))), 0, atol=1e-9)
    # either sign of the quaternion is the same hand pose
    g[:, 3:] *= -1
    assert np.allclose(np.angle(np.exp(1j * (girdle_turns(g, [u1, u2]) - angles))), 0,
                       atol=1e-9)
    # the turn is where the approach axis points: θ = π/2 turns grasp z from −z to +y
    quarter = multiply(from_axis_angle(axis, math.pi / 2), u1)
    assert to_matrix(quarter)[:, 2] == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)
    assert girdle_turns(np.concatenate([np.zeros(3), quarter])[None], [u1, u2])[0] == (
        pytest.approx(math.pi / 2))


def test_mode_tilts_are_the_rotation_from_the_mode_in_the_grasp_frame():
    mode = DOWN
    for axis, k in (([1.0, 0, 0], 0), ([0, 1.0, 0], 1), ([0, 0, 1.0], 2)):
        a = math.radians(4.0)
        # a rotation about the grasp's own axis: right-multiplied
        q = multiply(mode, from_axis_angle(np.array(axis), a))
        t = mode_tilts(np.concatenate([np.zeros(3), q])[None], mode)[0]
        want = np.zeros(3)
        want[k] = a
        assert t == pytest.approx(want, abs=1e-12)
        # the closing axis (grasp y) tipped by 4° about grasp x moves towards the approach
        if k == 0:
            y = to_matrix(q)[:, 1]
            y0 = to_matrix(mode)[:, 1]
            assert math.degrees(math.acos(float(y @ y0))) == pytest.approx(4.0)
    # −q is the same rotation
    assert mode_tilts(np.concatenate([np.zeros(3), -q])[None], mode)[0] == pytest.approx(
        [0, 0, math.radians(4.0)], abs=1e-12)


def _result(inside):
    return TrialResult(True, True, True, 0.0, 0.0, 0.03, ((0.0, 0.0), (0.0, 0.0)),
                       tuple(inside), (70.0, 70.0), None, None, 10)


def test_pads_inside_uses_the_protocol_s_margin_and_says_none_when_not_measured():
    assert pads_inside(_result((0.005, 0.004))) is True
    assert pads_inside(_result((0.005, 0.001))) is False  # 1 mm < the 1.25 mm margin
    assert pads_inside(_result((0.005, 0.001)), margin=0.0005) is True
    assert pads_inside(_result((math.nan, 0.004))) is None


def _handle_trials(rng, n, com_x=0.035):
    """Synthetic hammer-handle trials: grasps along object x from above, with a depth.

    Firm needs the lever (distance to the c.o.m. along the handle) below 8 cm *and* the
    handle's axis less than 4 mm towards the finger tips (else the contact is on a pad's edge).
    """
    x = rng.normal(-0.075, 0.03, n)
    z = rng.normal(0.0, 0.004, n)  # the grasp point above the handle's axis
    pos = np.column_stack([x, rng.normal(0, 0.002, n), z])
    g = np.column_stack([pos, np.tile(DOWN, (n, 1))])
    # approach −z: the axis (z = 0) is z mm deeper than the grasp point
    pads = z < 0.004
    firm = pads & (np.abs(x - com_x) < 0.08)
    return g, pads, firm


def test_two_factors_fail_an_edge_contact_that_a_short_lever_cannot_save():
    rng = np.random.default_rng(11)
    com = np.array([0.035, 0.0, 0.0])
    g, pads, firm = _handle_trials(rng, 400)
    cov = np.diag([0.03 ** 2, 0.002 ** 2, 0.004 ** 2])
    sm = success_model([-0.075, 0, 0], cov, False, com, g, [None] * len(g), firm,
                       pads=list(pads), orientation=[DOWN])
    assert sm["kind"] == "logistic-product"
    assert [f["target"] for f in sm["factors"]] == ["pads", "firm"]
    assert "depth" in sm["factors"][0]["features"]
    entry = {"trials": len(g), "firm": int(firm.sum()), "success_model": sm}

    def p(x, z):
        return firm_probability(entry, [x, 0, z, *DOWN], None)

    assert p(-0.01, -0.002) > 0.85  # near the c.o.m., the axis at the pads' centre
    assert p(-0.01, 0.008) < 0.15  # as near, the axis 8 mm towards the tips: an edge
    assert p(-0.14, -0.002) < 0.15  # centred, but far from the c.o.m.
    # without the pads' outcomes: the single logistic of older versions
    single = success_model([-0.075, 0, 0], cov, False, com, g, [None] * len(g), firm)
    assert single["kind"] == "logistic" and "factors" not in single
    # it classifies fresh trials
    g2, _, firm2 = _handle_trials(np.random.default_rng(12), 300)
    pr = np.array([firm_probability(entry, x, None) for x in g2])
    assert np.mean((pr > 0.5) == firm2) > 0.9


def test_a_girdle_s_factors_use_the_turn_measured_from_the_pose():
    rng = np.random.default_rng(2)
    axis = np.array([1.0, 0.0, 0.0])
    u1 = DOWN
    u2 = multiply(from_axis_angle(axis, math.pi), u1)
    n = 300
    turn = rng.uniform(-math.pi, math.pi, n)  # the hand's turn about the handle
    q = np.array([multiply(from_axis_angle(axis, a), u1) for a in turn])
    g = np.column_stack([rng.normal(0, 0.003, (n, 3)), q])
    firm = np.cos(turn) > 0  # firm from above only
    # the selector's turn of a sample anywhere on the girdle says nothing: random here
    selector_turns = list(rng.uniform(0, 2 * math.pi, n))
    sm = success_model([0, 0, 0], np.eye(3) * 0.003 ** 2, True, [0, 0, 0], g, selector_turns,
                       firm, pads=[True] * n, orientation=[u1, u2])
    assert "cos(theta)" in sm["factors"][1]["features"]
    entry = {"trials": n, "firm": int(firm.sum()), "success_model": sm}
    above = firm_probability(entry, [0, 0, 0, *u1], 2.0)
    below = firm_probability(entry, [0, 0, 0, *u2], 2.0)
    assert above > 0.8 and below < 0.2


def test_every_contact_on_an_edge_leaves_the_hold_factor_at_one_half():
    g = np.tile(np.concatenate([np.zeros(3), DOWN]), (5, 1))
    sm = success_model([0, 0, 0], np.eye(3) * 1e-6, False, [0, 0, 0], g, [None] * 5,
                       np.zeros(5), pads=[False] * 5, orientation=[DOWN])
    assert sm["factors"][1] == {"target": "firm", "features": ["1"], "weights": [0.0]}
    p = firm_probability({"trials": 5, "firm": 0, "success_model": sm}, g[0], None)
    assert p < 0.5 * 0.2  # the pads factor is near its posterior rate 1/7


def test_a_stored_single_factor_model_still_evaluates_with_its_own_features():
    # written before the pads factor: one logistic with the selector's girdle turn φ
    sm = {"kind": "logistic",
          "features": ["1", "s1", "s1^2", "s2", "s3", "lever", "cos(phi)", "sin(phi)"],
          "weights": [-2.9, 1.6, -0.3, 0.1, -0.2, -1.1, 0.4, -0.5],
          "mean": [-0.075, 0.0, 0.004], "axes": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
          "scales": [0.025, 0.004, 0.003], "com": [0.034, 0.0, 0.0], "lever_scale": 0.1,
          "ridge": 1.0}
    entry = {"trials": 48, "firm": 7, "success_model": sm}
    grasp = np.array([-0.05, 0.002, 0.001, *DOWN])
    phi = 0.7
    # by hand: s = (0.025 / 0.025, 0.002 / 0.004, −0.003 / 0.003), the closing axis is −y, so
    # the lever is the c.o.m.'s distance in x and z: hypot(0.084, 0.001)
    s1, s2, s3 = 1.0, 0.5, -1.0
    lever = math.hypot(0.084, 0.001) / 0.1
    f = [1, s1, s1 ** 2, s2, s3, lever, math.cos(phi), math.sin(phi)]
    z = float(np.dot(f, sm["weights"]))
    assert firm_probability(entry, grasp, phi) == pytest.approx(1 / (1 + math.exp(-z)))
    assert levers(grasp[None], sm["com"])[0] == pytest.approx(lever * 0.1)
    # a file older still, without the lever
    old = dict(sm, features=sm["features"][:5], weights=sm["weights"][:5])
    del old["com"]
    z5 = float(np.dot(f[:5], old["weights"]))
    assert firm_probability({"trials": 48, "firm": 7, "success_model": old}, grasp,
                            phi) == pytest.approx(1 / (1 + math.exp(-z5)))


def test_an_unknown_feature_is_refused_by_name():
    from graspplan.errors import InputError

    sm = {"kind": "logistic", "features": ["1", "depth^3"], "weights": [0.0, 1.0],
          "mean": [0, 0, 0], "axes": np.eye(3).tolist(), "scales": [0.01] * 3}
    with pytest.raises(InputError, match="'depth\\^3' is unknown"):
        firm_probability({"trials": 1, "firm": 0, "success_model": sm}, [0, 0, 0, *DOWN], None)
    # a pads feature needs the model's orientation: without it, refused too
    sm2 = dict(sm, kind="logistic-product", factors=[
        {"target": "pads", "features": ["1", "tilt_x"], "weights": [0.0, 1.0]}])
    with pytest.raises(InputError, match="'tilt_x' is unknown or has no value"):
        firm_probability({"trials": 1, "firm": 0, "success_model": sm2}, [0, 0, 0, *DOWN], None)
