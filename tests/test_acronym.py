"""ACRONYM import on a small fixture of the same HDF5 layout."""

from __future__ import annotations

import numpy as np
import pytest

from graspplan import quaternion as quat
from graspplan.cli import main
from graspplan.errors import DemonstrationError
from graspplan.learn.acronym import PANDA_GRASP_DEPTH, read_acronym
from graspplan.learn.demos import read_demonstrations

h5py = pytest.importorskip("h5py")


def _write_fixture(path, rng, n=12, *, drop=None, bad_rotation=False):
    q = quat.random_uniform(rng, n)
    t = np.zeros((n, 4, 4))
    t[:, :3, :3] = quat.to_matrix(q)
    t[:, :3, 3] = rng.uniform(-0.1, 0.1, (n, 3))
    t[:, 3, 3] = 1
    if bad_rotation:
        t[3, :3, :3] *= 1.5
    success = (np.arange(n) % 3 != 0).astype(np.int64)
    with h5py.File(path, "w") as f:
        if drop != "grasps/transforms":
            f["grasps/transforms"] = t
        if drop != "grasps/qualities/flex/object_in_gripper":
            f["grasps/qualities/flex/object_in_gripper"] = success
        f["object/file"] = "meshes/Mug/x.obj"
        f["object/scale"] = 0.01
    return t, success.astype(bool)


def test_read_acronym_maps_the_gripper_frame(tmp_path, rng):
    t, success = _write_fixture(tmp_path / "g.h5", rng)
    g = read_acronym(tmp_path / "g.h5")
    assert g.poses.shape == (12, 7) and np.array_equal(g.success, success)
    assert g.object_file == "meshes/Mug/x.obj" and g.scale == 0.01
    # origin between the fingertips: 0.1034 m along the gripper's approach (+z)
    tip = t[:, :3, 3] + PANDA_GRASP_DEPTH * t[:, :3, 2]
    assert np.allclose(g.poses[:, :3], tip)
    r = quat.to_matrix(g.poses[:, 3:])
    assert np.allclose(r[:, :, 2], t[:, :3, 2])  # same approach direction
    assert np.allclose(np.abs(np.einsum("ni,ni->n", r[:, :, 1], t[:, :3, 0])), 1.0)  # y = ±x
    assert np.all(g.poses[:, 3] >= 0)


def test_cli_import_acronym(tmp_path, capsys):
    rng = np.random.default_rng(1)
    _write_fixture(tmp_path / "g.h5", rng, n=30)
    out = tmp_path / "d.csv"
    assert main(["demos", "import-acronym", str(tmp_path / "g.h5"), "-o", str(out)]) == 0
    d = read_demonstrations(out)
    assert len(d) == 30 and set(d.label) == {"success", "failure"}
    assert main(["demos", "import-acronym", str(tmp_path / "g.h5"), "--successful-only",
                 "-o", str(out)]) == 0
    d = read_demonstrations(out)
    assert len(d) == 20 and set(d.label) == {"success"}


@pytest.mark.parametrize("kw, match", [
    ({"drop": "grasps/transforms"}, "grasps/transforms' is missing"),
    ({"drop": "grasps/qualities/flex/object_in_gripper"}, "object_in_gripper' is missing"),
    ({"bad_rotation": True}, r"grasps/transforms\[3\] is not a rigid transform"),
])
def test_bad_files(tmp_path, rng, capsys, kw, match):
    _write_fixture(tmp_path / "g.h5", rng, **kw)
    with pytest.raises(DemonstrationError, match=match):
        read_acronym(tmp_path / "g.h5")
    out = tmp_path / "d.csv"
    assert main(["demos", "import-acronym", str(tmp_path / "g.h5"), "-o", str(out)]) == 2
    assert "g.h5" in capsys.readouterr().err
    assert not out.exists()


def test_not_hdf5(tmp_path):
    p = tmp_path / "x.h5"
    p.write_text("hello")
    with pytest.raises(DemonstrationError, match="not an HDF5 file"):
        read_acronym(p)


CUBE_OBJ = "".join(f"v {x} {y} {z}\n" for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)) + (
    "f 1 2 4 3\nf 5 7 8 6\nf 1 5 6 2\nf 3 4 8 7\nf 1 3 7 5\nf 2 6 8 4\n")


def test_the_mesh_path_goes_from_the_import_to_the_collision_scene(tmp_path, capsys):
    """import-acronym reports the object's mesh; learn --object-mesh keeps it in the model; the
    selector puts that mesh in the collision scene."""
    import json

    from graspplan.menu import GraspMenu
    from graspplan.model import load_model, object_mesh_path
    from graspplan.robot import load_robot
    from graspplan.selector import GraspSelector

    rng = np.random.default_rng(3)
    _write_fixture(tmp_path / "g.h5", rng, n=300)
    (tmp_path / "meshes" / "Mug").mkdir(parents=True)
    (tmp_path / "meshes" / "Mug" / "x.obj").write_text(CUBE_OBJ)
    demos = tmp_path / "d.csv"
    assert main(["demos", "import-acronym", str(tmp_path / "g.h5"), "-o", str(demos),
                 "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    mesh = tmp_path / "meshes" / "Mug" / "x.obj"
    assert rep["object_mesh"] == str(mesh) and rep["mesh_scale"] == 0.01
    out = tmp_path / "models" / "mug.json"
    out.parent.mkdir()
    assert main(["learn", str(demos), "-o", str(out), "--max-clusters", "2", "--restarts", "2",
                 "--object-mesh", rep["object_mesh"], "--mesh-scale", "0.01", "--json"]) == 0
    capsys.readouterr()
    doc = json.loads(out.read_text())
    assert doc["object_mesh"] == {"file": "../meshes/Mug/x.obj", "scale": 0.01}
    model = load_model(out)
    assert object_mesh_path(model) == (mesh.resolve(), 0.01)
    sel = GraspSelector(GraspMenu(model), load_robot("panda"), table=0.0)
    scene = sel.scene_at([0.5, 0.0, 0.05, 1, 0, 0, 0])
    assert [(s.kind, s.file, s.scale) for s in scene.object] == [("mesh", mesh.resolve(), 0.01)]
    # a bad entry is refused on load, naming the key
    doc["object_mesh"] = {"file": "", "scale": 1}
    out.write_text(json.dumps(doc))
    assert main(["menu", str(out)]) == 2
    assert "object_mesh.file" in capsys.readouterr().err
    # without the mesh on this machine the import says nothing about it
    mesh.unlink()
    assert main(["demos", "import-acronym", str(tmp_path / "g.h5"), "-o", str(demos),
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["object_mesh"] is None
