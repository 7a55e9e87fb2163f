"""Offline reachability: placements × clusters, executors, fast path vs the plain IK, CLI."""

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import hammer_like_mixture

from graspplan import quaternion as quat
from graspplan.cli import main
from graspplan.errors import InputError
from graspplan.learn import from_mixture
from graspplan.parallel import make_executor
from graspplan.reachability import (
    PlacementGrid,
    ReachabilityReport,
    compute_reachability,
    heatmap_paths,
    plot_heatmaps,
)
from graspplan.robot import load_robot
from graspplan.robot.kinematics import KinematicChain

NAMES = ["handle", "head-a", "head-b"]
#: a small grid from well inside the Panda's reach (x 0.4 m) to far outside (x 1.6 m)
SMALL = PlacementGrid(region=(0.4, 1.6, -0.2, 0.2, 0.10), nx=4, ny=2, yaws=2)


@pytest.fixture(scope="module")
def model():
    return from_mixture(hammer_like_mixture(), obj="hammer", names=NAMES)


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def small_serial(model, panda):
    return compute_reachability(model, panda, placements=SMALL, samples=4, executor="serial")


@pytest.fixture(scope="module")
def ray_executor():
    pytest.importorskip("ray")
    with make_executor("ray", 2) as ex:
        yield ex


def one(x, y, z=0.10):
    return PlacementGrid(region=(x, x, y, y, z), nx=1, ny=1, yaws=1)


def test_inside_gives_one_outside_gives_zero(model, panda):
    inside = compute_reachability(model, panda, placements=one(0.5, 0.0), samples=8,
                                  executor="serial")
    assert inside.fraction.shape == (3, 1, 1, 1)
    assert inside.fraction[NAMES.index("handle")].item() == 1.0  # from above, any turn
    outside = compute_reachability(model, panda, placements=one(2.0, 0.0), samples=8,
                                   executor="serial")
    assert np.all(outside.fraction == 0.0)
    assert outside.stats["prefiltered"] == outside.stats["candidates"]  # no IK at all
    assert outside.overall.item() == 0.0


def test_process_pool_gives_the_serial_results(model, panda, small_serial):
    ref = small_serial.reachable
    assert ref.shape == (3, 2, 2, 4, 4)
    assert ref[:, :, :, 0].any() and not ref[:, :, :, -1].any()  # inside and outside
    # 20 rows: three work units of ROWS_PER_UNIT (8) rows, spread over the workers
    grid = PlacementGrid(region=(0.3, 0.9, -0.4, 0.4, 0.10), nx=3, ny=10, yaws=2)
    serial = compute_reachability(model, panda, placements=grid, samples=2, executor="serial")
    assert serial.reachable.any() and not serial.reachable.all()
    for workers in (1, 2):
        r = compute_reachability(model, panda, placements=grid, samples=2, executor="process",
                                 workers=workers)
        np.testing.assert_array_equal(r.reachable, serial.reachable, err_msg=f"x{workers}")
        assert r.executor == "process" and r.workers == workers


def test_ray_gives_the_serial_results(model, panda, small_serial, ray_executor):
    r = compute_reachability(model, panda, placements=SMALL, samples=4, executor=ray_executor)
    np.testing.assert_array_equal(r.reachable, small_serial.reachable, err_msg="ray")


def test_seeded_per_placement(model, panda, small_serial):
    # another seed draws other grasps; the same seed the same (and a sub-grid the same rows)
    again = compute_reachability(model, panda, placements=SMALL, samples=4, executor="serial")
    np.testing.assert_array_equal(again.reachable, small_serial.reachable)
    assert small_serial.to_dict()["seed"] == 0


def test_fast_path_finds_what_the_plain_check_finds(model, panda):
    grid = PlacementGrid(region=(0.3, 0.9, 0.0, 0.3, 0.10), nx=3, ny=1, yaws=2)
    fast = compute_reachability(model, panda, placements=grid, samples=3, executor="serial")
    plain = compute_reachability(model, panda, placements=grid, samples=3, executor="serial",
                                 method="plain")
    lost = plain.reachable & ~fast.reachable
    assert lost.sum() <= 1, np.argwhere(lost)  # a marginal random-restart success at most
    assert fast.reachable.sum() >= plain.reachable.sum() - 1


@pytest.mark.parametrize("name", ["panda", "ur5", "xarm7"])
def test_workspace_prefilter_is_conservative_and_cuts(name):
    """The reach bound holds at every configuration, and removes poses beyond the arm."""
    robot = load_robot(name)
    chain = KinematicChain(robot)
    qs = robot.random_configuration(np.random.default_rng(4), 3000)
    R, p = chain.fk(qs)
    dist = np.linalg.norm(chain.parent_origin(R, p) - chain.centre, axis=1)
    assert np.all(dist <= chain.radius)
    # not vacuous: a bound within 30 % of the farthest sampled origin, and 3 m out is cut
    assert chain.radius <= 1.3 * dist.max()
    far = p + np.array([3.0, 0.0, 0.0])
    far_dist = np.linalg.norm(chain.parent_origin(R, far) - chain.centre, axis=1)
    assert np.all(far_dist > chain.radius)


def test_girdle_sweep_turns_about_the_axis_through_the_grasp_point():
    rng = np.random.default_rng(12)
    poses = np.concatenate([rng.normal(size=(4, 3)), quat.random_uniform(rng, 4)], axis=1)
    axis = np.array([1.0, 0.0, 0.0])
    angles = np.array([0.0, 0.5, 2.5])
    out = quat.turn_about_axis(poses, axis, angles)
    assert out.shape == (4, 3, 7)
    np.testing.assert_allclose(out[:, :, :3], np.repeat(poses[:, None, :3], 3, axis=1))
    np.testing.assert_allclose(out[:, 0], poses)
    for i in range(4):
        for j, th in enumerate(angles):
            # R_out = Rot(axis, θ) R: the relative rotation is θ about the axis (object frame)
            rel = quat.to_matrix(out[i, j, 3:]) @ quat.to_matrix(poses[i, 3:]).T
            w = pin.log3(rel)
            assert np.linalg.norm(w) == pytest.approx(th, abs=1e-9)
            if th > 0:
                np.testing.assert_allclose(w / np.linalg.norm(w), axis, atol=1e-9)


def test_public_names_stay_importable_and_the_benchmark_stands_alone():
    import graspplan.reachability as R
    from graspplan.reachability.grid import PlacementGrid as G
    from graspplan.reachability.report import ReachabilityReport as Rep

    assert R.PlacementGrid is G and R.ReachabilityReport is Rep
    for name in R.__all__:
        assert hasattr(R, name)
    bench = (Path(__file__).resolve().parents[1] / "benchmarks" / "reachability.py").read_text()
    assert "conftest" not in bench and "tests" not in bench.replace("tests/", "")


def test_report_dict_and_heatmaps(small_serial, tmp_path):
    r = small_serial
    assert isinstance(r, ReachabilityReport)
    d = json.loads(json.dumps(r.to_dict(), allow_nan=False))
    assert d["format"] == "graspplan/reachability-report" and d["quaternion_order"] == "wxyz"
    assert [c["name"] for c in d["clusters"]] == NAMES
    assert np.array(d["clusters"][0]["fraction"]).shape == (2, 2, 4)  # yaw, y, x
    assert d["queries"] == 3 * 2 * 2 * 4 * 4
    np.testing.assert_allclose(np.array(d["overall"]["fraction"]), r.overall, atol=1e-6)
    np.testing.assert_allclose(r.weights.sum(), 1.0)
    pngs = plot_heatmaps(r)
    assert set(pngs) == {*NAMES, "overall"}
    assert all(v.startswith(b"\x89PNG") for v in pngs.values())
    paths = heatmap_paths(r, tmp_path / "map.png")
    assert paths["head-a"].name == "map-head-a.png"


def test_bad_api_input(model, panda):
    with pytest.raises(InputError, match="region"):
        PlacementGrid(region=(0.8, 0.2, 0, 1, 0))
    with pytest.raises(InputError, match="nx"):
        PlacementGrid(nx=0)
    with pytest.raises(InputError, match="samples"):
        compute_reachability(model, panda, samples=0, executor="serial")
    with pytest.raises(InputError, match="executor"):
        compute_reachability(model, panda, executor="dask")


# ------------------------------------------------------------------------------------ CLI
def test_cli_end_to_end(model, tmp_path, capsys):
    p = model.save(tmp_path / "hammer.json")
    out = tmp_path / "report.json"
    rc = main(["reachability", str(p), "--robot", "panda", "--region", "0.4 1.6 -0.2 0.2 0.1",
               "--grid", "4", "2", "--yaws", "2", "--samples", "4", "--executor", "serial",
               "-o", str(out), "--plot", str(tmp_path / "map.png")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "handle" in text and "overall" in text and "y \\ x" in text
    rep = json.loads(out.read_text())
    assert rep["format"] == "graspplan/reachability-report"
    for name in [*NAMES, "overall"]:
        assert (tmp_path / f"map-{name}.png").read_bytes().startswith(b"\x89PNG")
    rc = main(["reachability", str(p), "--robot", "panda", "--region", "0.5 0.5 0 0 0.1",
               "--grid", "1", "1", "--yaws", "1", "--samples", "2", "--executor", "serial",
               "--no-plot", "--json"])
    assert rc == 0
    obj = json.loads(capsys.readouterr().out)
    assert obj["heatmaps"] == [] and obj["placements"]["grid"] == [1, 1]


@pytest.mark.parametrize("args, needle", [
    (["--robot", "nosuchbot"], "available robots"),
    (["--region", "0 1 2"], "--region"),
    (["--region", "0 1 a 1 0"], "--region"),
    (["--region", "0.8 0.2 -0.5 0.5 0"], "xmin"),
    (["--grid", "0", "3"], "--grid NX"),
    (["--grid", "3", "x"], "--grid NY"),
    (["--yaws", "two"], "--yaws"),
    (["--yaws", "0"], "--yaws"),
    (["--samples", "-1"], "--samples"),
    (["--workers", "0"], "--workers"),
    (["--base", "0 0 0 1 1 0 0"], "--base"),
    (["-o", "no/such/folder/report.json"], "-o/--output"),
    (["--plot", "no/such/folder/map.png"], "--plot"),
])
def test_cli_bad_input(model, tmp_path, capsys, monkeypatch, args, needle):
    p = model.save(tmp_path / "hammer.json")
    monkeypatch.chdir(tmp_path)
    base = ["reachability", str(p), "--robot", "panda", "--grid", "2", "1", "--yaws", "1",
            "--samples", "2", "--executor", "serial"]
    rc = main(base + args)
    assert rc == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert sorted(f.name for f in tmp_path.iterdir()) == ["hammer.json"]  # nothing written


def test_robot_base_moves_the_reachable_region(model):
    # the same placements relative to the robot give the same verdicts
    near = load_robot("panda")
    moved = load_robot("panda").at_base([1.0, 0.5, 0.2, 1.0, 0.0, 0.0, 0.0])
    a = compute_reachability(model, near, placements=PlacementGrid(
        region=(0.3, 0.9, -0.3, 0.3, 0.10), nx=3, ny=2, yaws=1), samples=3, executor="serial")
    b = compute_reachability(model, moved, placements=PlacementGrid(
        region=(1.3, 1.9, 0.2, 0.8, 0.30), nx=3, ny=2, yaws=1), samples=3, executor="serial")
    np.testing.assert_array_equal(a.reachable, b.reachable)
    assert a.reachable.any()


def test_cli_help_states_every_default(capsys):
    assert main(["reachability", "--help"]) == 0  # argparse's exit code, returned
    text = " ".join(capsys.readouterr().out.split())
    assert "['" not in text  # was "(default ['8', '8'])"
    assert "(default 8 8)" in text and "(default 0.1 m)" in text
    opts = text[text.index("options:"):]
    for flag in ("--object", "--base", "--region", "--grid", "--yaws", "--samples", "--seed",
                 "--pregrasp-offset", "--workers", "--executor", "--method", "--output",
                 "--plot", "--no-plot"):
        seg = opts[opts.index(flag):]
        assert "default" in seg[:seg.index(" --", 3) if " --" in seg[3:] else None], flag


# ------------------------------------------------------------------------------ collisions
ON_TABLE = PlacementGrid(region=(0.35, 0.65, -0.15, 0.15, 0.015), nx=3, ny=2, yaws=2)


@pytest.fixture(scope="module")
def hammer():
    from graspplan.menu import GraspMenu

    return GraspMenu.load(Path(__file__).resolve().parents[1] / "models" / "hammer.json")


@pytest.fixture(scope="module")
def on_table(hammer, panda):
    ik = compute_reachability(hammer, panda, placements=ON_TABLE, samples=4, executor="serial")
    col = compute_reachability(hammer, panda, placements=ON_TABLE, samples=4, executor="serial",
                               table=0.0)
    return ik, col


def test_collisions_only_remove_queries(on_table):
    ik, col = on_table
    assert col.scene is not None and col.object_in_scene and col.approach_waypoints == 19
    assert ik.scene is None and ik.to_dict()["collisions"] is None
    assert not np.any(col.reachable & ~ik.reachable)  # same samples: a subset
    assert col.reachable.sum() < ik.reachable.sum()  # a hammer lying on a table: fewer grasps
    assert col.reachable[col.clusters.index("handle")].any()  # the handle from above
    assert col.stats["collision_rejected"] > 0 and col.stats["collision_checks"] > 0
    d = json.loads(json.dumps(col.to_dict(), allow_nan=False))
    assert d["collisions"]["scene"]["table"] == 0.0


def test_an_object_under_the_table_is_never_reachable(hammer, panda):
    grid = PlacementGrid(region=(0.45, 0.45, 0.0, 0.0, -0.10), nx=1, ny=1, yaws=1)
    ik = compute_reachability(hammer, panda, placements=grid, samples=8, executor="serial")
    col = compute_reachability(hammer, panda, placements=grid, samples=8, executor="serial",
                               table=0.0)
    assert ik.reachable.any() and not col.reachable.any()


def test_an_obstacle_blocks_its_placement(hammer, panda):
    from graspplan.scene import Scene

    grid = PlacementGrid(region=(0.45, 0.45, 0.0, 0.0, 0.10), nx=1, ny=1, yaws=1)
    wall = Scene.from_dict({"box": [{"name": "crate", "size": [0.5, 0.5, 0.5],
                                     "pose": [0.45, 0.0, 0.10, 1, 0, 0, 0]}]})
    free = compute_reachability(hammer, panda, placements=grid, samples=6, executor="serial",
                                scene=Scene())
    boxed = compute_reachability(hammer, panda, placements=grid, samples=6, executor="serial",
                                 scene=wall)
    assert free.reachable.any() and not boxed.reachable.any()
    with pytest.raises(InputError, match="scene"):
        compute_reachability(hammer, panda, placements=grid, executor="serial", scene="x.toml")


def test_collision_fast_path_finds_what_the_plain_check_finds(hammer, panda, on_table):
    grid = PlacementGrid(region=(0.4, 0.6, 0.0, 0.0, 0.015), nx=2, ny=1, yaws=1)
    fast = compute_reachability(hammer, panda, placements=grid, samples=3, executor="serial",
                                table=0.0)
    plain = compute_reachability(hammer, panda, placements=grid, samples=3, executor="serial",
                                 table=0.0, method="plain")
    assert plain.reachable.any()
    assert (plain.reachable & ~fast.reachable).sum() <= 1


def test_collision_results_do_not_depend_on_the_executor(hammer, panda, on_table):
    _, col = on_table
    r = compute_reachability(hammer, panda, placements=ON_TABLE, samples=4, executor="process",
                             workers=2, table=0.0)
    np.testing.assert_array_equal(r.reachable, col.reachable)


def test_cli_table_and_scene(tmp_path, capsys):
    model = Path(__file__).resolve().parents[1] / "models" / "hammer.json"
    base = ["reachability", str(model), "--robot", "panda", "--grid", "1", "1", "--yaws", "1",
            "--samples", "2", "--region", "0.45 0.45 0 0 0.015", "--executor", "serial",
            "--no-plot"]
    assert main(base + ["--table", "0", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["collisions"]["scene"]["table"] == 0.0 and d["collisions"]["object_in_scene"]
    bad = tmp_path / "scene.toml"
    bad.write_text('[[box]]\nsize = [0.1, -1, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]\n')
    assert main(base + ["--scene", str(bad)]) == 2
    assert "size" in capsys.readouterr().err
