"""The MuJoCo hand (graspplan.sim): finger directions, the 30 mm box, the protocol's verdicts."""

import math

import numpy as np
import pytest

pytest.importorskip("mujoco")

from graspplan.errors import InputError, RobotConfigError  # noqa: E402
from graspplan.sim import (  # noqa: E402
    Physical,
    Protocol,
    build_world,
    hand_model,
    object_from_geometry,
    pad_positions,
    run_trial,
)

IDENTITY = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
ROBOTS = ["panda", "ur5", "kinova_jaco2", "z1"]


def _box(centre=(0.0, 0.0, 0.0), size=0.03, mass=0.2, friction=None):
    return object_from_geometry([{"shape": "box", "size": [size] * 3,
                                  "pose": [*centre, 1.0, 0.0, 0.0, 0.0]}],
                                Physical(mass=mass, friction=friction))


def _box_centre(hand, size=0.03):
    """At the grasp point, or against the fixed jaw of a one-jaw gripper (the Z1's)."""
    if hand.jaws[1].motion == "fixed":
        return (0.0, float(hand.jaws[1].pad_centre[1]) - size / 2 - 5e-4, 0.0)
    return (0.0, 0.0, 0.0)


@pytest.mark.parametrize("robot", ROBOTS)
def test_jaws_close_towards_each_other_along_y(robot):
    hand = hand_model(robot)
    far = object_from_geometry([{"shape": "sphere", "radius": 0.005,
                                 "pose": [0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0]}], Physical(mass=0.1))
    w = build_world(hand, far)
    r = run_trial(w, IDENTITY, protocol=Protocol())
    assert r.lost_phase == "close" and not r.holds
    assert "neither jaw touches" in r.reason
    closed = pad_positions(w)  # the state at the end of the close
    y_open = [hand.jaws[0].pad_centre[1], hand.jaws[1].pad_centre[1]]
    assert y_open[0] < y_open[1]  # jaw 0 on the −y side, jaw 1 on the +y side
    moving = [k for k in (0, 1) if hand.jaws[k].motion != "fixed"]
    assert moving
    if 0 in moving:
        assert closed[0, 1] > y_open[0] + 5e-3  # jaw 0 moved towards +y
    if 1 in moving:
        assert closed[1, 1] < y_open[1] - 5e-3  # jaw 1 moved towards −y
    assert closed[1, 1] - closed[0, 1] < y_open[1] - y_open[0] - 5e-3


# The closed width of a 30 mm box: MuJoCo's contacts are soft; at a finger's force (30–70 N)
# each pad sinks about 0.1–0.2 mm into the box (solref 4 ms, solimp 0.95–0.99 over 1 mm), so the
# width is 30 mm minus at most 0.6 mm, never more than 30 mm + 0.1 mm.
@pytest.mark.parametrize("robot", ["panda", "ur5", "z1"])
def test_a_30mm_box_is_held_at_30mm(robot):
    hand = hand_model(robot)
    w = build_world(hand, _box(_box_centre(hand)))
    r = run_trial(w, IDENTITY)
    assert r.in_hand, r.reason
    # the Z1's jaw turns: at 30 mm its face is not parallel to the fixed jaw, it presses on the
    # box's edge and tilts it a few degrees, so the width between the contacts is a little less
    low = 0.0285 if robot == "z1" else 0.0294
    assert low <= r.closed_width <= 0.0301, r.closed_width
    assert min(r.pad_forces) > 0.8 * hand.force
    if robot != "z1":  # the Z1's one mesh jaw touches a box at its corners
        assert r.holds and r.firm
        assert r.slip < 1e-3 and r.rotation < math.radians(1)
        assert min(r.pad_inside) > 5e-3  # well inside both pads
        assert abs(r.pad_offsets[0][0]) < 1e-3 and abs(r.pad_offsets[1][0]) < 1e-3


def test_jaco2_holds_a_30mm_box_between_its_fingers():
    # its curling fingers touch the box with their proximal links, away from the pads (the
    # fingertips' inner faces), so the pad rule does not pass: in hand, at 30 mm
    hand = hand_model("kinova_jaco2")
    r = run_trial(build_world(hand, _box()), IDENTITY)
    assert r.in_hand and r.lost_phase in (None, "close")
    assert 0.0294 <= r.closed_width <= 0.0301, r.closed_width


def test_panda_finger_force_and_stroke_come_from_the_robot_file():
    hand = hand_model("panda")
    assert hand.force == 70.0
    assert hand.open_width == pytest.approx(0.08, abs=1e-4)
    assert [j.motion for j in hand.jaws] == ["slide", "slide"]
    assert hand.jaws[0].axis[1] > 0.99 and hand.jaws[1].axis[1] < -0.99


def test_ur5_box_fingers_are_a_parallel_jaw():
    hand = hand_model("ur5")
    assert [j.motion for j in hand.jaws] == ["slide", "slide"]
    assert hand.open_width == pytest.approx(0.055, abs=1e-3)


def test_z1_has_one_moving_jaw_against_a_fixed_one():
    hand = hand_model("z1")
    assert sorted(j.motion for j in hand.jaws) == ["fixed", "hinge"]


def test_a_robot_without_a_gripper_is_refused():
    with pytest.raises(RobotConfigError, match=r"\[gripper\]"):
        hand_model("xarm7")


def test_an_object_wider_than_the_stroke_collides_at_the_start():
    w = build_world(hand_model("panda"), _box(size=0.09))
    r = run_trial(w, IDENTITY)
    assert r.lost_phase == "start" and "in collision" in r.reason and not r.holds


def test_a_heavy_slippery_object_falls_and_says_when():
    w = build_world(hand_model("panda"), _box(mass=20.0, friction=0.1))
    r = run_trial(w, IDENTITY)
    assert not r.holds and not r.firm
    assert r.lost_phase in ("settle", "lift", "shake", "swing", "hold")
    assert "during the" in r.reason


def test_a_grasp_on_the_pad_edge_does_not_hold():
    # the box reaches only 0.5 mm into the pads' rectangle (pads 18.4 mm tall in grasp z)
    hand = hand_model("panda")
    top = hand.jaws[0].pad_centre[2] + hand.jaws[0].pad_half[1]
    w = build_world(hand, _box(centre=(0.0, 0.0, top + 0.015 - 0.0005)))
    r = run_trial(w, IDENTITY)
    assert r.in_hand and not r.holds and "edge" in r.reason
    assert min(r.pad_inside) < 1e-3


def test_trials_are_deterministic():
    w = build_world(hand_model("panda"), _box(centre=(0.004, 0.0, 0.003)))
    a = run_trial(w, [0.0, 0.0, 0.0, 0.9238795, 0.3826834, 0.0, 0.0])
    b = run_trial(w, [0.0, 0.0, 0.0, 0.9238795, 0.3826834, 0.0, 0.0])
    assert a == b


def test_physical_properties_are_validated():
    with pytest.raises(InputError, match="mass"):
        Physical(mass=-1.0)
    with pytest.raises(InputError, match="friction"):
        Physical(friction=float("nan"))
    with pytest.raises(InputError, match="inertia"):
        Physical(inertia=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 5.0)))


def test_default_com_and_inertia_are_uniform_density():
    o = object_from_geometry([{"shape": "box", "size": [0.1, 0.02, 0.02]},
                              {"shape": "box", "size": [0.1, 0.02, 0.02],
                               "pose": [0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]}], Physical(mass=1.0))
    assert np.allclose(o.com, [0.05, 0.0, 0.0])
    # one 0.2 × 0.02 × 0.02 box of 1 kg: Ixx = m (b² + c²) / 12
    assert o.inertia[0, 0] == pytest.approx(1.0 * (0.02 ** 2 + 0.02 ** 2) / 12, rel=1e-9)
    assert o.inertia[1, 1] == pytest.approx(1.0 * (0.2 ** 2 + 0.02 ** 2) / 12, rel=1e-9)
