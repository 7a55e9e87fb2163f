"""The scene file (graspplan.scene): every shape, every bad input named by file and key."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from graspplan import quaternion as quat
from graspplan.errors import InputError, SceneError
from graspplan.scene import SHAPE_KINDS, Scene, Shape

REPO = Path(__file__).resolve().parents[1]

CUBE_OBJ = """v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
f 1 2 3
f 1 3 4
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
"""


def _write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture
def full_scene(tmp_path):
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "cube.obj").write_text(CUBE_OBJ)
    return _write(tmp_path, """
table = 0.02
[[box]]
name = "shelf"
size = [0.4, 0.6, 0.02]
pose = [0.5, 0.0, 0.35, 1, 0, 0, 0]
[[box]]
size = [0.1, 0.1, 0.1]
pose = [0.5, 0.3, 0.05, 0.7071068, 0, 0, 0.7071068]
[[cylinder]]
radius = 0.03
length = 0.5
pose = [0.3, -0.4, 0.25, 1, 0, 0, 0]
[[sphere]]
name = "ball"
radius = 0.05
pose = [0.6, 0.0, 0.6, 1, 0, 0, 0]
[[capsule]]
radius = 0.02
length = 0.3
pose = [0.0, 0.5, 0.2, 1, 0, 0, 0]
[[mesh]]
file = "meshes/cube.obj"
scale = 0.1
pose = [0.7, 0.2, 0.0, 1, 0, 0, 0]
""")


def test_every_shape_kind_is_read_with_its_values(full_scene):
    s = Scene.load(full_scene)
    assert s.table == pytest.approx(0.02)
    kinds = [sh.kind for sh in s.obstacles]
    assert sorted(set(kinds)) == sorted(SHAPE_KINDS)
    by_name = {sh.name: sh for sh in s.obstacles}
    # names: the file's, else kind[i] (index inside that kind's array)
    assert set(by_name) == {"shelf", "box[1]", "cylinder[0]", "ball", "capsule[0]", "mesh[0]"}
    np.testing.assert_allclose(by_name["shelf"].size, [0.4, 0.6, 0.02])
    np.testing.assert_allclose(by_name["shelf"].pose, [0.5, 0, 0.35, 1, 0, 0, 0])
    assert by_name["cylinder[0]"].radius == 0.03 and by_name["cylinder[0]"].length == 0.5
    assert by_name["ball"].radius == 0.05 and by_name["ball"].length is None
    assert by_name["capsule[0]"].length == 0.3
    mesh = by_name["mesh[0]"]
    assert mesh.file == (full_scene.parent / "meshes" / "cube.obj").resolve()  # relative to file
    assert mesh.scale == 0.1
    # the near-unit quaternion was renormalised
    assert np.linalg.norm(by_name["box[1]"].pose[3:]) == pytest.approx(1.0, abs=1e-12)
    # arrays are read-only
    with pytest.raises(ValueError):
        by_name["shelf"].pose[0] = 1.0


def test_a_support_shape(tmp_path):
    p = _write(tmp_path, "[[box]]\nname = 'pedestal'\nsize = [0.3, 0.3, 0.5]\n"
                         "pose = [0, 0, 0.25, 1, 0, 0, 0]\nsupport = true\n")
    (shape,) = Scene.load(p).obstacles
    assert shape.support is True and shape.to_dict()["support"] is True
    assert Scene.load(full_scene_text_free(tmp_path)).obstacles[0].support is False


def full_scene_text_free(tmp_path):
    return _write(tmp_path, "[[sphere]]\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0, 0]\n",
                  "plain.toml")


def test_to_dict_is_json_and_keeps_the_values(full_scene):
    s = Scene.load(full_scene)
    d = json.loads(json.dumps(s.to_dict()))
    assert d["table"] == pytest.approx(0.02)
    shelf = next(o for o in d["obstacles"] if o["name"] == "shelf")
    assert shelf["kind"] == "box" and shelf["size"] == pytest.approx([0.4, 0.6, 0.02])
    mesh = next(o for o in d["obstacles"] if o["kind"] == "mesh")
    assert mesh["scale"] == 0.1 and mesh["file"].endswith("cube.obj")


def test_an_empty_scene_and_the_edits():
    s = Scene.from_dict({})
    assert s.table is None and s.obstacles == () and s.object == ()
    s2 = s.with_table(0.1)
    assert s2.table == 0.1 and s.table is None  # frozen: a new scene
    assert s2.with_table(None).table is None
    ball = Shape("sphere", [0, 0, 1, 1, 0, 0, 0], "ball", radius=0.1)
    assert s2.with_obstacles([ball]).obstacles == (ball,)


@pytest.mark.parametrize("text, message", [
    ("tabel = 0.0", "scene.toml: tabel: unknown key"),
    ("[[cone]]\nradius = 1", "scene.toml: cone: unknown key"),
    ("[[box]]\nsize = [0.1, 0.1, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]\ncolour = 'red'",
     "scene.toml: box[0].colour: unknown key for a box"),
    ("[[box]]\npose = [0, 0, 0, 1, 0, 0, 0]", "scene.toml: box[0].size: missing"),
    ("[[box]]\nsize = [0.1, 0.1, 0.1]", "scene.toml: box[0].pose: missing"),
    ("[[sphere]]\npose = [0, 0, 0, 1, 0, 0, 0]", "scene.toml: sphere[0].radius: missing"),
    ("[[cylinder]]\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: cylinder[0].length: missing"),
    ("[[mesh]]\npose = [0, 0, 0, 1, 0, 0, 0]", "scene.toml: mesh[0].file: missing"),
    ("[[box]]\nsize = [0.1, 0.1, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]\n"
     "[[box]]\nsize = [0.4, 0, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: box[1].size: must be 3 positive numbers [m], got [0.4, 0, 0.1]"),
    ("[[box]]\nsize = [0.1, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: box[0].size: must be 3 positive numbers"),
    ("[[box]]\nsize = [0.1, -0.1, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: box[0].size: must be 3 positive numbers"),
    ("[[box]]\nsize = [0.1, 'a', 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: box[0].size: must be 3 positive numbers"),
    ("[[box]]\nsize = [0.1, true, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: box[0].size: must be 3 positive numbers"),
    ("[[box]]\nsize = [0.1, inf, 0.1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: box[0].size: must be 3 positive numbers"),
    ("[[sphere]]\nradius = 0\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: sphere[0].radius: must be a positive number [m], got 0"),
    ("[[sphere]]\nradius = true\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: sphere[0].radius: must be a positive number [m], got true"),
    ("[[capsule]]\nradius = 0.1\nlength = -1\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: capsule[0].length: must be a positive number"),
    ("[[sphere]]\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0]",
     "scene.toml: sphere[0].pose: must be 7 finite numbers"),
    ("[[sphere]]\nradius = 0.1\npose = [0, 0, nan, 1, 0, 0, 0]",
     "scene.toml: sphere[0].pose: must be 7 finite numbers"),
    ("[[sphere]]\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0, false]",
     "scene.toml: sphere[0].pose: must be 7 finite numbers"),
    ("[[sphere]]\nradius = 0.1\npose = '0 0 0 1 0 0 0'",
     "scene.toml: sphere[0].pose: must be 7 finite numbers"),
    ("[[sphere]]\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0.1, 0]",
     "scene.toml: sphere[0].pose: the quaternion"),
    ("[[sphere]]\nradius = 0.1\npose = [0, 0, 0, 0, 0, 0, 0]",
     "scene.toml: sphere[0].pose: the quaternion"),
    ("[[sphere]]\nname = 3\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: sphere[0].name: must be a non-empty string"),
    ("[[sphere]]\nname = 'a'\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0, 0]\n"
     "[[box]]\nname = 'a'\nsize = [1, 1, 1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: name: 'a' is used by more than one shape"),
    ("[[sphere]]\nname = 'table'\nradius = 0.1\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: name: 'table' is reserved"),
    ("table = true", "scene.toml: table: must be a height [m], got true"),
    ("table = '0.0'", "scene.toml: table: must be a height [m]"),
    ("[box]\nsize = [1, 1, 1]\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: box: must be an array of tables ([[box]]), got a single table"),
    ("box = 3", "scene.toml: box: must be an array of tables"),
    ("table = ", "scene.toml: not valid TOML"),
    ("[[mesh]]\nfile = 'nowhere.obj'\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: mesh[0].file: mesh 'nowhere.obj' not found"),
    ("[[mesh]]\nfile = 'x.ply'\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: mesh[0].file: 'x.ply' is not an OBJ or STL file"),
    ("[[mesh]]\nfile = 3\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: mesh[0].file: must be a file name"),
    ("[[mesh]]\nfile = 'garbage.stl'\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: mesh[0].file: mesh 'garbage.stl' is unreadable"),
    ("[[mesh]]\nfile = 'empty.obj'\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: mesh[0].file: mesh 'empty.obj' is unreadable"),
    ("[[mesh]]\nfile = 'cube.obj'\nscale = 0\npose = [0, 0, 0, 1, 0, 0, 0]",
     "scene.toml: mesh[0].scale: must be a positive number, got 0"),
    ("[[box]]\nsize = [1, 1, 1]\npose = [0, 0, 0, 1, 0, 0, 0]\nsupport = 1",
     "scene.toml: box[0].support: must be true or false, got 1"),
])
def test_bad_input_names_the_file_and_the_key(tmp_path, text, message):
    (tmp_path / "garbage.stl").write_bytes(b"\x00" * 80 + struct.pack("<I", 12) + b"\x00" * 10)
    (tmp_path / "empty.obj").write_text("# nothing\n")
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    p = _write(tmp_path, text)
    with pytest.raises(SceneError) as e:
        Scene.load(p)
    assert str(e.value).startswith(str(p)), str(e.value)
    assert message.replace("scene.toml", str(p)) in str(e.value), str(e.value)
    assert isinstance(e.value, InputError) and isinstance(e.value, ValueError)  # exit 2


def test_a_missing_or_unreadable_scene_file(tmp_path):
    with pytest.raises(SceneError, match="nope.toml: scene file not found"):
        Scene.load(tmp_path / "nope.toml")
    with pytest.raises(SceneError, match="cannot read"):
        Scene.load(tmp_path)  # a folder


def test_binary_and_ascii_stl_meshes_are_accepted(tmp_path):
    tri = struct.pack("<12fH", 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0)
    (tmp_path / "b.stl").write_bytes(b"\x00" * 80 + struct.pack("<I", 1) + tri)
    (tmp_path / "a.stl").write_text("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                                    "vertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n")
    p = _write(tmp_path, "[[mesh]]\nfile = 'b.stl'\npose = [0, 0, 0, 1, 0, 0, 0]\n"
                         "[[mesh]]\nfile = 'a.stl'\npose = [0, 0, 0, 1, 0, 0, 0]\n")
    s = Scene.load(p)
    assert [sh.file.name for sh in s.obstacles] == ["b.stl", "a.stl"]
    assert all(sh.scale == 1.0 for sh in s.obstacles)


def test_with_object_puts_the_model_geometry_at_the_object_pose():
    geometry = json.loads((REPO / "models" / "hammer.json").read_text())["geometry"]
    pose = np.array([0.45, 0.05, 0.015, 0.9659, 0, 0, 0.2588])
    s = Scene(table=0.0).with_object(geometry, pose)
    assert [sh.name for sh in s.object] == ["object[0]", "object[1]"]
    handle, head = s.object
    assert handle.kind == "cylinder" and head.kind == "box"
    # composed independently: world = object pose ∘ local pose (matrices)
    T_wo = quat.pose_to_matrix(np.r_[pose[:3], pose[3:] / np.linalg.norm(pose[3:])])
    for sh, prim in zip(s.object, geometry):
        T = T_wo @ quat.pose_to_matrix(np.asarray(prim["pose"], float))
        np.testing.assert_allclose(quat.pose_to_matrix(sh.pose), T, atol=1e-9)
    # the handle's cylinder axis (local z, as the viewer draws it) lies along the object's x
    R_handle = quat.to_matrix(handle.pose[3:])
    np.testing.assert_allclose(np.abs(R_handle[:, 2] @ T_wo[:3, 0]), 1.0, atol=1e-6)
    assert s.table == 0.0 and s.with_object([], pose).object == ()


@pytest.mark.parametrize("geometry, message", [
    ([{"shape": "cone", "radius": 1}], "geometry[0].shape: unknown shape 'cone'"),
    ([{"shape": "box", "size": [0.1, 0, 0.1]}], "geometry[0].size: must be 3 positive numbers"),
    ([{"shape": "sphere"}], "geometry[0].radius: missing"),
    ([{"shape": "box", "size": [1, 1, 1]}, {"shape": "cylinder", "radius": 0.1, "length": 0.1,
      "pose": [0, 0, 0, 2, 0, 0, 0]}], "geometry[1].pose: the quaternion"),
    ([{"shape": "box", "size": [1, 1, 1], "mass": 2}], "geometry[0].mass: unknown key"),
    ([3], "geometry[0]: must be a table of keys"),
    ({"shape": "box"}, "geometry: must be a list of shapes"),
])
def test_with_object_validates_the_geometry(geometry, message):
    with pytest.raises(SceneError) as e:
        Scene().with_object(geometry, [0, 0, 0, 1, 0, 0, 0])
    assert message in str(e.value)


def test_with_object_mesh_and_a_bad_object_pose(tmp_path):
    (tmp_path / "cube.obj").write_text(CUBE_OBJ)
    s = Scene().with_object_mesh(tmp_path / "cube.obj", [0, 0, 0.1, 1, 0, 0, 0], scale=0.05)
    (obj,) = s.object
    assert obj.kind == "mesh" and obj.scale == 0.05 and obj.file.is_absolute()
    with pytest.raises(SceneError, match="object_pose: must be 7 finite numbers"):
        Scene().with_object([], [0, 0, 0, 1, 0, 0])
    with pytest.raises(SceneError, match="not found"):
        Scene().with_object_mesh(tmp_path / "none.stl", [0, 0, 0, 1, 0, 0, 0])


def test_shapes_built_in_code_are_validated_too():
    with pytest.raises(SceneError, match="unknown shape kind 'cone'"):
        Shape("cone", [0, 0, 0, 1, 0, 0, 0], "c")
    with pytest.raises(SceneError, match="b.size: must be 3 positive numbers"):
        Shape("box", [0, 0, 0, 1, 0, 0, 0], "b", size=np.array([1.0, 0.0, 1.0]))
    with pytest.raises(SceneError, match="s.radius"):
        Shape("sphere", [0, 0, 0, 1, 0, 0, 0], "s")
    with pytest.raises(SceneError, match="table: must be a height"):
        Scene(table=math.nan)


def test_the_example_scene_loads():
    scenes = sorted((REPO / "examples" / "scenes").glob("*.toml"))
    assert scenes, "examples/scenes/ holds an example scene"
    for p in scenes:
        s = Scene.load(p)
        assert s.obstacles and s.source == str(p)


def test_scenes_compare_by_value(full_scene):
    a, b = Scene.load(full_scene), Scene.load(full_scene)
    assert a == b and hash(a) == hash(b)
    assert a != a.with_table(0.5) and a.obstacles[0] == b.obstacles[0]
    assert a.obstacles[0] != a.obstacles[1]
