"""The synthetic teacher: deterministic by seed, physically plausible, streams that convert."""

from __future__ import annotations

import numpy as np
import pytest

from graspplan import quaternion as quat
from graspplan.errors import InputError
from graspplan.learn.distributions import fit_girdle
from graspplan.learn.evaluation import girdle_distance
from graspplan.learn.streams import stream_to_object_frame
from graspplan.model import girdle_free_axis, parse_model
from graspplan.synthetic import (
    OBJECTS,
    get_object,
    reference_model,
    simulate,
    simulate_stream,
)

SEED_GRASPS = {"cylinder": (4, 4, 0), "spray_bottle": (7, 0, 7), "hammer": (3, 1, 2),
               "heat_gun": (3, 2, 1)}  # grasps, girdle, Watson (seed §4)


def test_registry_is_sorted_and_matches_the_seed():
    assert list(OBJECTS) == sorted(OBJECTS)
    for name, (m, g, w) in SEED_GRASPS.items():
        o = get_object(name)
        types = [x.type for x in o.grasps]
        assert (len(types), types.count("girdle"), types.count("watson")) == (m, g, w)
        assert len(set(o.names)) == m
    with pytest.raises(InputError, match="available: cylinder"):
        get_object("teapot")


def test_same_seed_same_stream_other_seed_other_stream():
    a = simulate_stream("spray_bottle", seed=5)
    b = simulate_stream("spray_bottle", seed=5)
    c = simulate_stream("spray_bottle", seed=6)
    assert np.array_equal(a.wrist, b.wrist) and np.array_equal(a.object, b.object)
    assert list(a.label) == list(b.label)
    assert not np.allclose(a.wrist, c.wrist)
    d1, d2 = simulate("hammer", seed=2), simulate("hammer", seed=2)
    assert np.array_equal(d1.poses, d2.poses) and list(d1.split) == list(d2.split)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_stream_shape_dwells_transitions_and_object_motion(name):
    s = simulate_stream(name, seed=1)
    assert len(s) == 4500 and s.rate == pytest.approx(15.0)  # 5 min at 15 Hz
    lab = np.asarray(s.label, dtype=str)
    trans = np.mean(lab == "")
    assert 0.01 < trans < 0.10  # a few percent of transition frames
    names, counts = np.unique(lab[lab != ""], return_counts=True)
    assert set(names) == set(get_object(name).names)
    assert counts.max() / counts.min() < 2.5  # every grasp gets a similar share
    # the object is carried and turned in the world
    assert np.ptp(s.object[:, :3], axis=0).max() > 0.2
    assert quat.angle_between(s.object[0, 3:], s.object[:, 3:]).max() > np.radians(90)


def _inside(p, prim, margin=0.0):
    pose = np.asarray(prim["pose"], float)
    local = quat.rotate(quat.conjugate(pose[3:]), p - pose[:3])
    if prim["shape"] == "box":
        return bool(np.all(np.abs(local) <= np.asarray(prim["size"]) / 2 + margin))
    if prim["shape"] == "cylinder":
        return bool(np.hypot(local[0], local[1]) <= prim["radius"] + margin
                    and abs(local[2]) <= prim["length"] / 2 + margin)
    return bool(np.linalg.norm(local) <= prim["radius"] + margin)


@pytest.mark.parametrize("name", list(OBJECTS))
def test_grasp_frames_agree_with_the_geometry(name):
    o = get_object(name)
    for g in o.grasps:
        c = np.asarray(g.center, float)
        assert any(_inside(c, p, 0.01) for p in o.geometry), f"{g.name}: grasp point off the object"
        z = quat.rotate(np.asarray(g.base), [0, 0, 1.0])  # approach, palm → object
        palm = c - 0.07 * z
        assert not any(_inside(palm, p) for p in o.geometry), f"{g.name}: palm inside the object"
        if g.type == "girdle":  # the hand turns about the free axis, through the grasp point
            for phi in np.linspace(0, 2 * np.pi, 7):
                r = quat.from_axis_angle(np.asarray(g.free_axis, float), phi)
                zr = quat.rotate(r, z)
                if g.full_circle:
                    assert not any(_inside(c - 0.07 * zr, p) for p in o.geometry)


def test_hammer_handle_is_a_girdle_about_x_and_the_hammer_is_30cm():
    ref = reference_model("hammer")
    h = ref.cluster("handle")
    assert h.orientation.type == "girdle"
    b, _ = girdle_free_axis(h.orientation.axes)
    assert abs(b[0]) > 0.999
    xs = []
    for p in ref.extra["geometry"]:
        if p["shape"] == "cylinder":
            xs += [p["pose"][0] - p["length"] / 2, p["pose"][0] + p["length"] / 2]
        if p["shape"] == "box":
            xs += [p["pose"][0] - p["size"][0] / 2, p["pose"][0] + p["size"][0] / 2]
    assert 0.27 < max(xs) - min(xs) < 0.33


@pytest.mark.parametrize("name", list(OBJECTS))
def test_dwell_frames_lie_in_their_reference_cluster(name):
    s = simulate_stream(name, seed=3)
    P = stream_to_object_frame(s.wrist, s.object)
    ref = reference_model(name)
    lab = np.asarray(s.label, dtype=str)
    for c in ref.clusters:
        X = P[lab == c.name]
        d = X[:, :3] - c.mean
        md = np.sqrt(np.einsum("ni,ij,nj->n", d, np.linalg.inv(c.covariance), d))
        assert np.mean(md < 3.5) > 0.95, c.name
        if c.orientation.type == "watson":
            ang = quat.angle_between(X[:, 3:], c.orientation.mode)
        else:
            U = c.orientation.axes
            ang = 2 * np.arccos(np.clip(np.sqrt(((X[:, 3:] @ U.T) ** 2).sum(1)), 0, 1))
            # the frames sweep the reference girdle's circle, not some other one
            assert girdle_distance(fit_girdle(X[:, 3:])[0], U) < np.radians(10), c.name
        assert np.percentile(ang, 95) < np.radians(15), c.name


def test_reference_model_is_a_valid_model_file():
    for name in OBJECTS:
        ref = reference_model(name)
        back = parse_model(ref.to_json())
        assert back.names == get_object(name).names
        assert back.extra["geometry"] == ref.extra["geometry"]


def test_simulate_wrist_transform_is_configurable():
    t_sg = np.array([0.0, 0.0, 0.12, 1.0, 0, 0, 0])
    s = simulate_stream("cylinder", seed=0, duration=20, wrist_to_grasp=t_sg)
    assert len(s) == 300
    P = stream_to_object_frame(s.wrist, s.object, t_sg)
    lab = np.asarray(s.label, dtype=str)
    c = reference_model("cylinder").cluster(lab[0])
    assert np.linalg.norm(P[0, :3] - c.mean) < 0.08
