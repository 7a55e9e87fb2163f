"""GraspMenu (list, sample, score, classify) and GraspSelector (reachable, ranked grasps)."""

import dataclasses
import json

import numpy as np
import pytest

from graspplan import quaternion as Q
from graspplan.cli import main
from graspplan.errors import InputError, ModelFileError
from graspplan.learn import from_mixture
from graspplan.menu import NONE, GraspMenu, poses_to_object, poses_to_world
from graspplan.model import AffordanceModel, girdle_free_axis
from graspplan.robot import load_robot
from graspplan.robot.ik import pregrasp_pose
from graspplan.selector import GraspSelector

NAMES = ["handle", "head-a", "head-b"]
TABLE_POSE = np.array([0.5, 0.0, 0.10, 1.0, 0.0, 0.0, 0.0])  # in front of the Panda


@pytest.fixture
def model(truth):
    # the hammer-like truth is sorted by weight: handle (girdle), then the two heads
    return from_mixture(truth, obj="hammer", names=NAMES)


@pytest.fixture
def menu(model):
    return GraspMenu(model)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_listing(menu):
    rows = menu.clusters()
    assert [r["name"] for r in rows] == NAMES
    assert rows[0]["type"] == "girdle" and rows[0]["free_axis"] is not None
    assert abs(abs(rows[0]["free_axis"][0]) - 1) < 1e-9  # the handle turns about x
    assert rows[1]["type"] == "watson" and rows[1]["mode"] is not None
    assert rows[0]["spread"][0] == pytest.approx(np.sqrt(1e-3))
    assert menu.objects == ["hammer"]


def test_samples_classify_to_their_cluster(menu, rng):
    for name in NAMES:
        X, names = menu.sample(2000, rng, clusters=name)
        assert set(names) == {name}
        cl = menu.classify(X)
        assert np.mean(cl.labels == name) >= 0.95
        np.testing.assert_allclose(cl.posterior[cl.labels != NONE].sum(axis=1), 1.0)
    X, names = menu.sample(3000, rng)  # all clusters, by weight
    counts = {n: np.mean(names == n) for n in NAMES}
    assert counts["handle"] == pytest.approx(0.4, abs=0.03)


def test_far_poses_are_none(menu, rng):
    X, _ = menu.sample(200, rng)
    far = X.copy()
    far[:, :3] += [0.0, 0.5, 0.0]  # half a metre off the hammer
    assert np.all(menu.classify(far).labels == NONE)
    # right place, wrong orientation: a head grasp turned upside down about its approach axis
    X, _ = menu.sample(200, rng, clusters="head-a")
    flip = Q.from_axis_angle([1.0, 0, 0], np.pi / 2)
    X[:, 3:] = Q.multiply(X[:, 3:], flip)
    assert np.mean(menu.classify(X).labels == NONE) > 0.95


def test_log_density_and_world_frame(menu, rng):
    X, _ = menu.sample(50, rng)
    ld = menu.log_density(X)
    cl = menu.cluster_log_density(X)
    w = menu.mixture().weights_
    np.testing.assert_allclose(ld, np.log(np.exp(cl) @ w), rtol=1e-10)
    obj = np.concatenate([[0.3, -0.2, 0.5], Q.random_uniform(rng)])
    back = poses_to_object(poses_to_world(X, obj), obj)
    np.testing.assert_allclose(back[:, :3], X[:, :3], atol=1e-12)
    assert np.all(Q.angle_between(back[:, 3:], X[:, 3:]) < 1e-6)


def test_load_folder_and_bad_files(model, tmp_path):
    model.save(tmp_path / "hammer.json")
    one = dataclasses.replace(model.clusters[0], weight=1.0)
    AffordanceModel(object="mug", clusters=(one,), selection=model.selection,
                    provenance={}).save(tmp_path / "mug.json")
    m = GraspMenu.load(tmp_path)
    assert m.objects == ["hammer", "mug"]
    with pytest.raises(InputError, match="name one of: hammer, mug"):
        m.clusters()
    assert len(m.clusters("mug")) == 1
    with pytest.raises(InputError, match="available: hammer, mug"):
        m.clusters("cup")
    (tmp_path / "bad.json").write_text('{"format": "graspplan/affordance-model"}')
    with pytest.raises(ModelFileError, match="bad.json: version"):
        GraspMenu.load(tmp_path)
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelFileError, match="no \\*.json"):
        GraspMenu.load(tmp_path / "empty")


def _on_girdle(menu, pose_o, k=0):
    """t = squared norm of the orientation's projection on the girdle's plane."""
    axes = menu.mixture().axes_[k]
    return float(np.sum((axes @ pose_o[3:]) ** 2))


def test_girdle_freedom_is_used(menu, panda):
    sel = GraspSelector(menu, panda)
    a = sel.select(TABLE_POSE, clusters="handle", n_candidates=8,
                   rng=np.random.default_rng(0)).best
    axis = girdle_free_axis(menu.mixture().axes_[0])[0]
    turned = np.concatenate([TABLE_POSE[:3], Q.from_axis_angle(axis, np.pi / 2)])
    b = sel.select(turned, clusters="handle", n_candidates=8, rng=np.random.default_rng(0)).best
    assert a is not None and b is not None
    for c, obj in ((a, TABLE_POSE), (b, turned)):
        # reachable: FK of q_goal is the candidate, within 1 mm / 1°
        fk = panda.fk(c.q_goal)
        assert np.linalg.norm(fk[:3] - c.grasp_pose[:3]) < 1e-3
        assert Q.angle_between(fk[3:], c.grasp_pose[3:]) < np.deg2rad(1.0)
        # still on the girdle, and the world pose is the object-frame pose in the world
        assert _on_girdle(menu, c.object_frame_pose) > 0.9
        np.testing.assert_allclose(poses_to_world(c.object_frame_pose, obj), c.grasp_pose,
                                   atol=1e-9)
        assert menu.classify(c.object_frame_pose).labels[0] == "handle"
    # ... at another angle about the free axis: the object turned, the hand did not follow it
    rel = Q.multiply(b.object_frame_pose[3:], Q.conjugate(a.object_frame_pose[3:]))
    assert Q.angle_between(rel, [1, 0, 0, 0]) > np.deg2rad(45)


def test_candidates_are_ranked_and_executable(menu, panda):
    res = GraspSelector(menu, panda).select(TABLE_POSE, n_candidates=12,
                                            rng=np.random.default_rng(1))
    assert res.candidates and sum(res.sampled.values()) == 12
    scores = [c.score for c in res.candidates]
    assert scores == sorted(scores, reverse=True)
    for c in res.candidates:
        assert np.all(c.q_goal >= panda.q_min) and np.all(c.q_goal <= panda.q_max)
        fk = panda.fk(c.q_goal)
        assert np.linalg.norm(fk[:3] - c.grasp_pose[:3]) < 1e-3
        pre = panda.fk(c.q_pregrasp)
        np.testing.assert_allclose(pre[:3], pregrasp_pose(c.grasp_pose, 0.10)[:3], atol=1e-3)
        assert set(c.score_parts) == {"limit_margin", "manipulability", "distance", "density"}
    json.dumps(res.to_dict())


def test_nothing_reachable_gives_reasons(menu, panda):
    far = np.array([3.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    res = GraspSelector(menu, panda).select(far, n_candidates=6, rng=np.random.default_rng(2))
    assert res.candidates == [] and res.best is None
    assert set(res.unreachable) == set(NAMES)
    assert all("reach" in why for why in res.unreachable.values())


def test_seeded_selection_is_reproducible(menu, panda):
    sel = GraspSelector(menu, panda)
    a = sel.select(TABLE_POSE, n_candidates=6, rng=np.random.default_rng(3))
    b = sel.select(TABLE_POSE, n_candidates=6, rng=np.random.default_rng(3))
    assert [c.score for c in a.candidates] == [c.score for c in b.candidates]


def test_select_cli(model, tmp_path, capsys):
    p = model.save(tmp_path / "hammer.json")
    pose = " ".join(map(str, TABLE_POSE))
    rc = main(["select", str(p), "--robot", "panda", "--object-pose", pose, "--cluster",
               "handle", "--candidates", "4", "-n", "2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["robot"] == "panda" and len(out["candidates"]) <= 2
    assert out["candidates"][0]["cluster"] == "handle"
    assert len(out["candidates"][0]["q_goal"]) == 7
    rc = main(["select", str(p), "--robot", "panda", "--object-pose", pose, "--candidates", "3"])
    assert rc == 0 and "feasible" in capsys.readouterr().out
    for args, match in [(["--object-pose", "1 2 3"], "7 numbers"),
                        (["--object-pose", "0 0 0 2 0 0 0"], "norm"),
                        (["--object-pose", pose, "--cluster", "blade"], "available: handle"),
                        (["--object-pose", pose, "--candidates", "0"], "--candidates")]:
        rc = main(["select", str(p), "--robot", "panda", *args])
        assert rc == 2 and match in capsys.readouterr().err
    (tmp_path / "broken.json").write_text("{")
    rc = main(["select", str(tmp_path / "broken.json"), "--robot", "panda", "--object-pose",
               pose])
    assert rc == 2 and "not valid JSON" in capsys.readouterr().err


def test_reach_with_a_model(model, tmp_path, capsys):
    p = model.save(tmp_path / "hammer.json")
    pose = " ".join(map(str, TABLE_POSE))
    rc = main(["reach", "--robot", "panda", "--model", str(p), "--object-pose", pose,
               "--cluster", "handle", "--candidates", "4", "--table", "0.08", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["converged"] and out["source"] == "model"
    assert out["selected"]["cluster"] == "handle"
    np.testing.assert_allclose(out["target"], out["selected"]["grasp_pose"])
    assert out["position_error"] < 1e-3
    # table kept clear: the chosen approach comes from above
    z_axis = Q.rotate(np.array(out["target"][3:]), [0, 0, 1.0])
    assert z_axis[2] < 0
    for args, match in [([], "--object-pose"),
                        (["--object-pose", pose, "--target", pose], "not both"),
                        (["--object-pose", pose, "--candidates", "0"], "--candidates")]:
        rc = main(["reach", "--robot", "panda", "--model", str(p), *args])
        assert rc == 2 and match in capsys.readouterr().err
    rc = main(["reach", "--robot", "panda", "--model", str(p), "--object-pose",
               "3 0 0 1 0 0 0", "--candidates", "3"])
    assert rc == 1 and "no feasible grasp" in capsys.readouterr().err


def test_a_none_pose_has_no_posterior(menu, rng):
    """The reported posterior is conditional on the outlier test: zero for a "none" pose
    (the example used to print "classified as 'none' (posterior [0. 0. 1.])")."""
    X, _ = menu.sample(50, rng)
    far = X + [0.0, 0.5, 0.0, 0, 0, 0, 0]
    cl = menu.classify(np.vstack([X, far]))
    none = cl.labels == NONE
    assert none[50:].all()
    np.testing.assert_array_equal(cl.posterior[none], 0.0)
    np.testing.assert_allclose(cl.posterior[~none].sum(axis=1), 1.0)
    assert np.all(cl.posterior[~cl.inside] == 0.0)
    np.testing.assert_allclose(cl.mixture_posterior.sum(axis=1), 1.0)
    # inside a single cluster: certain of it
    only = cl.inside.sum(axis=1) == 1
    np.testing.assert_allclose(cl.posterior[only][cl.inside[only]], 1.0)
