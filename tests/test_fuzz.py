"""Fuzzing the readers: whatever the input, the result is "parsed, or InputError" — never
another exception, never a hang.

Property-based (Hypothesis) generation for the demonstrations CSV and raw-stream readers, the
model JSON reader, the robot TOML reader and the command-line pose / number parsers, and a table
of hand-written cases (the probes of issue 13); issue 22 adds meshes with non-finite vertices,
scene sizes and URDF shapes. Seeded (``derandomize=True``, no example
database) and bounded (``max_examples``); the whole module runs in a few tens of seconds.
"""

from __future__ import annotations

import argparse
import json
import math
import string
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from graspplan.cli import bounded_float, bounded_int, seed_int  # noqa: E402
from graspplan.cli.reachability import parse_count, parse_region  # noqa: E402
from graspplan.errors import InputError  # noqa: E402
from graspplan.learn.demos import parse_demonstrations  # noqa: E402
from graspplan.learn.streams import RAW_COLUMNS, parse_raw_stream  # noqa: E402
from graspplan.model import model_from_dict, parse_model  # noqa: E402
from graspplan.quaternion import parse_pose  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
HAMMER = json.loads((REPO / "models" / "hammer.json").read_text())
PANDA_TOML = (REPO / "robots" / "panda.toml").read_text()


def fuzz(n: int):
    """Hypothesis settings: ``n`` examples, reproducible, no deadline, no database."""
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


def parsed_or_input_error(fn, *args, **kwargs):
    """Call ``fn``: a result or an InputError; anything else fails the test."""
    try:
        return fn(*args, **kwargs)
    except InputError:
        return None


# ---------------------------------------------------------------------------- strategies
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-10**30, max_value=10**30).map(str),
    st.sampled_from(["nan", "inf", "-inf", "1e308", "1e309", "-1e400", "1e50", "0x10", "1_0",
                     "", " ", "1e", ".", "-", "+1", "١", "1,5", "True", "None", "0" * 5000,
                     "9" * 400]),
    st.text(max_size=8),
)
UNIT_Q = st.sampled_from(["1,0,0,0", "0,1,0,0", "0.7071068,0.7071068,0,0", "0.5,0.5,0.5,0.5",
                          "-1,0,0,0"])


@st.composite
def demos_csv(draw):
    """Mostly well-formed demonstrations CSV with some cells, rows or the header broken."""
    cols = ["x", "y", "z", "qw", "qx", "qy", "qz"]
    extra = draw(st.lists(st.sampled_from(["split", "label", "x", "junk", ""]), max_size=2))
    header = cols + extra if draw(st.booleans()) else draw(st.permutations(cols + extra))
    if draw(st.integers(0, 9)) == 0:
        header = draw(st.lists(st.text(max_size=4), max_size=9))
    lines = [",".join(header)]
    for _ in range(draw(st.integers(0, 12))):
        if draw(st.integers(0, 3)):
            pos = [draw(st.floats(-2, 2).map(repr)) for _ in range(3)]
            cells = pos + draw(UNIT_Q).split(",")
        else:
            cells = [draw(NUMBER_TEXT) for _ in range(draw(st.integers(0, 8)))]
        if "split" in header:
            cells.append(draw(st.sampled_from(["train", "val1", "val2", "test", ""])))
        if "label" in header:
            cells.append(draw(st.text(string.printable, max_size=5)))
        lines.append(",".join(cells))
    text = "\n".join(lines)
    if draw(st.integers(0, 5)) == 0:  # stray quotes, NULs, carriage returns, a BOM
        i = draw(st.integers(0, len(text)))
        text = text[:i] + draw(st.sampled_from(['"', '\x00', '\r', '\ufeff', '""', '\n\n'])) \
            + text[i:]
    return text


@st.composite
def raw_stream_csv(draw):
    header = list(RAW_COLUMNS) + draw(st.sampled_from([[], ["label"], ["bogus"]]))
    lines = [",".join(header)]
    t = 0.0
    for _ in range(draw(st.integers(0, 10))):
        t += draw(st.sampled_from([0.0, 1 / 15, 1e-300, -1.0, 1e300]))
        pos = lambda: [draw(st.sampled_from(["0", "0.3", "1e3", "1e200", "nan", "x"]))  # noqa
                       for _ in range(3)]
        cells = [repr(t)] + pos() + draw(UNIT_Q).split(",") + pos() + draw(UNIT_Q).split(",")
        if draw(st.integers(0, 4)) == 0:
            cells[draw(st.integers(0, len(cells) - 1))] = draw(NUMBER_TEXT)
        if len(header) > len(RAW_COLUMNS):
            cells.append("a")
        lines.append(",".join(cells))
    return "\n".join(lines)


JSON_LEAF = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**400, max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=6),
    st.sampled_from([1e300, 1e6, 1e7, -1.0, 0.0, 1e-300, "big", "cylinder", "#ff0000"]))
JSON_VALUE = st.recursive(JSON_LEAF, lambda c: st.one_of(
    st.lists(c, max_size=4), st.dictionaries(st.text(max_size=5), c, max_size=3)),
    max_leaves=12)


def _paths(doc, prefix=()):
    """Every path into a JSON document (keys and indices)."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


HAMMER_PATHS = [p for p in _paths(HAMMER) if p]


def _mutate(draw, doc, paths, *, truncate_lists: bool):
    """``doc`` with one to three of its ``paths`` removed or replaced by a JSON value (or, with
    ``truncate_lists``, a list cut short)."""
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(paths))
        parent = doc
        try:
            for k in path[:-1]:
                parent = parent[k]
            action = draw(st.integers(0, 4))
            if action == 0 and isinstance(parent, dict):
                parent.pop(path[-1], None)
            elif truncate_lists and action == 1 and isinstance(parent[path[-1]], list):
                parent[path[-1]] = parent[path[-1]][:draw(st.integers(0, 3))]
            else:
                parent[path[-1]] = draw(JSON_VALUE)
        except (KeyError, IndexError, TypeError):  # an earlier mutation removed the path
            pass
    return doc


@st.composite
def mutated_model(draw):
    """The hammer model with one to three values replaced, removed, or extra keys added."""
    return _mutate(draw, json.loads(json.dumps(HAMMER)), HAMMER_PATHS, truncate_lists=True)


# ---------------------------------------------------------------------------- CSV readers
@fuzz(400)
@given(demos_csv())
def test_fuzz_demonstrations_csv(text):
    d = parsed_or_input_error(parse_demonstrations, text)
    if d is not None:
        assert d.poses.shape[1] == 7 and np.all(np.isfinite(d.poses))
        assert np.all(np.abs(d.poses[:, :3]) <= 1e3)
        assert np.allclose(np.linalg.norm(d.poses[:, 3:], axis=1), 1)


@fuzz(150)
@given(st.text(max_size=300))
def test_fuzz_demonstrations_csv_any_text(text):
    parsed_or_input_error(parse_demonstrations, text)


@fuzz(200)
@given(raw_stream_csv())
def test_fuzz_raw_stream_and_conversion(text):
    from graspplan.learn.streams import convert_stream

    s = parsed_or_input_error(parse_raw_stream, text)
    if s is not None:
        assert np.all(np.diff(s.t) > 0)
        parsed_or_input_error(convert_stream, s, n_samples=None, max_speed=None)


# ---------------------------------------------------------------------------- model JSON
@fuzz(500)
@given(mutated_model())
def test_fuzz_model_dict(doc):
    m = parsed_or_input_error(model_from_dict, doc, source="fuzz.json")
    if m is not None:  # what loaded is usable: every cluster's numbers are in bounds
        for c in m.clusters:
            assert 0 <= c.orientation.concentration <= 1e6
            assert np.all(np.linalg.eigvalsh(c.covariance) > 0)
        m.to_json()


@fuzz(150)
@given(JSON_VALUE)
def test_fuzz_model_any_json(doc):
    parsed_or_input_error(model_from_dict, doc)
    try:
        text = json.dumps(doc)
    except ValueError:
        return
    parsed_or_input_error(parse_model, text)


@fuzz(100)
@given(st.text(max_size=200))
def test_fuzz_model_any_text(text):
    parsed_or_input_error(parse_model, text)


@fuzz(60)
@given(mutated_model())
def test_fuzz_model_then_menu_and_sampling(doc):
    """A model that loads can be sampled and summarised (select / reach use these)."""
    from graspplan.menu import GraspMenu
    from graspplan.model import summarize_cluster

    m = parsed_or_input_error(model_from_dict, doc)
    if m is None:
        return
    for c in m.clusters:
        summarize_cluster(c)
    menu = GraspMenu([m])
    for name in menu.cluster_names(m.object):
        poses, _ = menu.sample(4, np.random.default_rng(0), clusters=name, obj=m.object)
        assert np.all(np.isfinite(poses))


# ---------------------------------------------------------------------------- robot TOML
TOML_VALUES = st.sampled_from([
    '"x"', "''", "1", "0", "-1", "1e400", "nan", "inf", "true", "[]", "[1, 2]", '["a"]',
    "[nan, 0, 0, 0, 0, 0, 0]", "[true, 0, 0, 0, 0, 0, 0]", "{ a = 1 }", "[[1]]",
    "1979-05-27", '"panda_hand"', "[0.0, 0.0, 0.0]", "[1.0, 0.0, 0.0, 0.0]",
    '["panda_finger_joint1", "nope"]', "0.04", "[0.04]", "[1e300, 1e300]"])


@st.composite
def mutated_robot(draw):
    lines = PANDA_TOML.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        line = lines[i]
        action = draw(st.integers(0, 5))
        if "=" in line and action <= 3:
            key = line.split("=")[0]
            lines[i] = f"{key}= {draw(TOML_VALUES)}"
        elif action == 4:
            lines.insert(i, draw(st.sampled_from(["[extra]", "srdfx = 1", "bogus = 2",
                                                  "[limits.x]", "[[gripper]]", "a.b.c = 1"])))
        else:
            del lines[i]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def robot_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("robots")


_count = {"n": 0}


@fuzz(120)
@given(text=mutated_robot())
def test_fuzz_robot_toml(text, robot_dir):
    from graspplan.robot import load_robot

    _count["n"] += 1
    path = robot_dir / f"r{_count['n']}.toml"  # a new path: no cached build
    path.write_text(text)
    robot = parsed_or_input_error(load_robot, path)
    if robot is not None:  # what loaded is usable
        assert np.all(np.isfinite(robot.q_home))
        robot.fk(robot.q_home)


@fuzz(60)
@given(data=st.binary(max_size=200))
def test_fuzz_robot_file_bytes(data, robot_dir):
    from graspplan.robot import load_robot

    _count["n"] += 1
    path = robot_dir / f"b{_count['n']}.toml"
    path.write_bytes(data)
    parsed_or_input_error(load_robot, path)


# ---------------------------------------------------------------------------- scene TOML
SHELF = REPO / "examples" / "scenes" / "shelf.toml"


def _scene_doc():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: the tomli backport (a dependency there)
        import tomli as tomllib

    return tomllib.loads(SHELF.read_text())


@st.composite
def mutated_scene(draw):
    """The example shelf scene (as parsed TOML) with one to three values replaced."""
    doc = _scene_doc()
    doc = _mutate(draw, doc, [p for p in _paths(doc) if p], truncate_lists=False)
    if draw(st.integers(0, 5)) == 0:
        doc[draw(st.sampled_from(["mesh", "capsule", "bogus", "table"]))] = draw(JSON_VALUE)
    return doc


def _scene():
    return pytest.importorskip("graspplan.scene")


@fuzz(300)
@given(doc=mutated_scene())
def test_fuzz_scene_from_dict(doc, tmp_path_factory):
    scene = _scene()
    sc = parsed_or_input_error(scene.Scene.from_dict, doc, source="fuzz.toml",
                               base_dir=REPO / "examples" / "scenes")
    if sc is not None:
        json.dumps(sc.to_dict(), allow_nan=False)  # what loaded is JSON-safe
        for sh in sc.obstacles:
            assert np.all(np.isfinite(sh.pose))


@fuzz(120)
@given(geo=JSON_VALUE)
def test_fuzz_scene_with_object_geometry(geo):
    scene = _scene()
    base = scene.Scene()
    parsed_or_input_error(base.with_object, geo if isinstance(geo, list) else [geo],
                          [0.5, 0, 0, 1, 0, 0, 0])
    geometry = json.loads(json.dumps(HAMMER["geometry"]))
    geometry[0]["radius"] = geo
    parsed_or_input_error(base.with_object, geometry, [0.5, 0, 0, 1, 0, 0, 0])


@fuzz(150)
@given(cut=st.integers(0, 2000), junk=st.sampled_from([
    "", "[", "]]", "= 1", "\x00", "nan", "\n[[box]]\nsize = 1\n", "\n[box]\n", "\ntable = inf\n",
    "\n[[mesh]]\nfile = '/etc/passwd'\npose = [0, 0, 0, 1, 0, 0, 0]\n", "\ntable = 1e400\n"]))
def test_fuzz_scene_file_text(cut, junk, tmp_path_factory):
    scene = _scene()
    _count["n"] += 1
    path = tmp_path_factory.getbasetemp() / f"s{_count['n']}.toml"
    base = SHELF.read_text()
    path.write_text(base[:cut] + junk + base[cut:])
    parsed_or_input_error(scene.Scene.load, path)


@fuzz(60)
@given(data=st.one_of(st.binary(max_size=200), st.just(SHELF.read_text().encode("utf-16"))))
def test_fuzz_scene_file_bytes(data, tmp_path_factory):
    scene = _scene()
    _count["n"] += 1
    path = tmp_path_factory.getbasetemp() / f"sb{_count['n']}.toml"
    path.write_bytes(data)
    parsed_or_input_error(scene.Scene.load, path)


# ---------------------------------------------------------------------------- meshes (issue 22)
COORD = st.one_of(st.floats(-1.0, 1.0), st.sampled_from([math.nan, math.inf, -math.inf, 0.0]),
                  st.floats(allow_nan=True, allow_infinity=True, width=32))


@st.composite
def stl_bytes(draw):
    """A binary STL: some triangles, some with non-finite or degenerate vertices; sometimes a
    lying header.
    """
    n = draw(st.integers(0, 12))
    tris = np.array([[[draw(COORD) for _ in range(3)] for _ in range(3)] for _ in range(n)],
                    dtype=np.float32).reshape(n, 3, 3)
    rec = np.zeros(n, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tris
    count = n if draw(st.integers(0, 5)) else draw(st.integers(0, 2**32 - 1))
    return b"\0" * 80 + int(count).to_bytes(4, "little") + rec.tobytes(), tris, count


@st.composite
def obj_text(draw):
    """An OBJ file: vertices (some non-finite or not numbers), faces (some out of range)."""
    nv = draw(st.integers(0, 8))
    lines = [" ".join(["v", *(draw(st.one_of(COORD.map(repr), NUMBER_TEXT))
                              for _ in range(draw(st.integers(2, 4))))]) for _ in range(nv)]
    for _ in range(draw(st.integers(0, 6))):
        k = draw(st.integers(1, 5))
        idx = [str(draw(st.integers(-nv - 2, nv + 2))) for _ in range(k)]
        lines.insert(draw(st.integers(0, len(lines))), "f " + " ".join(idx))
    return "\n".join(lines) + "\n"


@fuzz(300)
@given(mesh=stl_bytes())
def test_fuzz_binary_stl_non_finite_vertices_are_never_accepted(mesh):
    from graspplan.scene import mesh_problem

    data, tris, count = mesh
    problem = mesh_problem(data, ".stl")
    read = tris[:count]  # the triangles the header announces (coal reads those)
    if problem is None:  # accepted: every vertex read is finite, some triangle not degenerate
        assert 0 < count <= len(tris) and np.isfinite(read).all()
    elif 0 < count <= len(tris) and not np.isfinite(read).all():
        assert "non-finite" in problem


@fuzz(300)
@given(text=obj_text())
def test_fuzz_obj_non_finite_vertices_and_bad_faces_are_never_accepted(text):
    from graspplan.scene import mesh_problem

    problem = mesh_problem(text.encode(), ".obj")
    if problem is None:
        verts = [line.split()[1:4] for line in text.splitlines() if line.startswith("v ")]
        vals = np.array(verts, dtype=float)
        assert vals.size and np.isfinite(vals).all()
        n = len(verts)
        for line in text.splitlines():
            if line.startswith("f "):
                for t in line.split()[1:]:
                    assert -n <= int(t) <= n and int(t) != 0


@fuzz(40)
@given(mesh=stl_bytes(), scale=st.one_of(st.floats(1e-3, 10), st.just(math.nan)))
def test_fuzz_scene_meshes_load_or_are_refused(mesh, scale, tmp_path_factory):
    scene = _scene()
    _count["n"] += 1
    d = tmp_path_factory.getbasetemp()
    (d / f"m{_count['n']}.stl").write_bytes(mesh[0])
    path = d / f"sm{_count['n']}.toml"
    path.write_text(f"[[mesh]]\nfile = 'm{_count['n']}.stl'\nscale = {scale!r}\n"
                    "pose = [0.5, 0, 0, 1, 0, 0, 0]\n")  # nan: TOML has it
    sc = parsed_or_input_error(scene.Scene.load, path)
    if sc is not None:
        assert np.isfinite(mesh[1][:mesh[2]]).all()


# ---------------------------------------------------------------------------- scene sizes
@fuzz(25)
@given(n=st.one_of(st.integers(0, 30), st.sampled_from([999, 1000, 1001, 20_000])),
       dup=st.one_of(st.none(), st.integers(0, 20_000)), kinds=st.lists(
           st.sampled_from(["box", "sphere", "capsule"]), min_size=1, max_size=3))
def test_fuzz_scene_sizes_are_bounded(n, dup, kinds):
    scene = _scene()
    doc: dict = {k: [] for k in kinds}
    for i in range(n):
        k = kinds[i % len(kinds)]
        item = {"name": f"o{i}" if dup is None or i != dup % max(n, 1) or i == 0 else "o0",
                "pose": [3.0 + 0.01 * i, 0, 0, 1, 0, 0, 0]}
        item.update({"size": [0.1, 0.1, 0.1]} if k == "box" else
                    {"radius": 0.05} if k == "sphere" else {"radius": 0.05, "length": 0.1})
        doc[k].append(item)
    sc = parsed_or_input_error(scene.Scene.from_dict, doc, source="fuzz.toml")
    if sc is not None:
        assert len(sc.obstacles) == n <= scene.MAX_SHAPES
        assert len({s.name for s in sc.obstacles}) == n  # names are unique
    else:
        dup_at = None if dup is None else dup % max(n, 1)
        assert n > scene.MAX_SHAPES or (dup_at not in (None, 0) and dup_at < n)


# ---------------------------------------------------------------------------- URDF shapes
@st.composite
def urdf_chain(draw):
    """A serial URDF: joint count (some near the bounds), types, axes, limits, geometry."""
    n = draw(st.one_of(st.integers(0, 6), st.sampled_from([63, 64, 65, 257])))
    num = st.one_of(st.floats(-3, 3), st.sampled_from([math.nan, math.inf, 0.0, 1e308]))
    geoms = ['<box size="0.04 0.04 0.2"/>', '<sphere radius="0.03"/>',
             '<cylinder radius="0.02" length="0.2"/>', '<mesh filename="missing.stl"/>',
             '<box size="nan 0.1 0.1"/>', ""]
    links = []
    for i in range(n + 1):
        g = draw(st.sampled_from(geoms)) if i < 8 else geoms[0]
        col = f"<collision><geometry>{g}</geometry></collision>" if g else ""
        links.append(f'<link name="l{i}">{col}</link>')
    joints = []
    for i in range(n):
        small = i < 8
        kind = draw(st.sampled_from(["revolute", "continuous", "prismatic", "fixed",
                                     "floating", "planar"])) if small else "revolute"
        axis = (" ".join(repr(draw(num)) for _ in range(3)) if small and draw(st.booleans())
                else "0 0 1")
        lo, hi = (draw(num), draw(num)) if small and draw(st.booleans()) else (-2.0, 2.0)
        joints.append(f'<joint name="j{i}" type="{kind}"><parent link="l{i}"/>'
                      f'<child link="l{i + 1}"/><origin xyz="0 0 0.1"/><axis xyz="{axis}"/>'
                      f'<limit lower="{lo!r}" upper="{hi!r}" velocity="2" effort="1"/></joint>')
    return n, f'<?xml version="1.0"?><robot name="r">{"".join(links)}{"".join(joints)}</robot>'


@fuzz(60)
@given(urdf=urdf_chain())
def test_fuzz_urdf_shapes_load_or_are_refused(urdf, robot_dir):
    from graspplan.robot import load_robot

    n, text = urdf
    _count["n"] += 1
    u = robot_dir / f"u{_count['n']}.urdf"
    u.write_text(text)
    toml = robot_dir / f"u{_count['n']}.toml"
    toml.write_text(f'name = "u"\nurdf = {str(u)!r}\ntool_frame = "l{n}"\nhome = {[0.0] * n}\n'
                    "[limits]\nacceleration = 8.0\njerk = 400.0\n")
    robot = parsed_or_input_error(load_robot, toml)
    if robot is not None:  # what loaded is usable
        from graspplan.robot.description import MAX_JOINTS

        assert robot.nq <= MAX_JOINTS
        pose = robot.fk(robot.q_home)
        assert pose.shape == (7,)


# ---------------------------------------------------------------------------- CLI parsers
WORDS = st.lists(NUMBER_TEXT, max_size=9).map(lambda xs: " ".join(xs))
SEPARATED = st.lists(NUMBER_TEXT, max_size=9).map(lambda xs: ",".join(xs))


@fuzz(300)
@given(st.one_of(WORDS, SEPARATED, st.text(max_size=40)))
def test_fuzz_pose_and_region_parsers(text):
    p = parsed_or_input_error(parse_pose, text, what="--target")
    if p is not None:
        assert p.shape == (7,) and np.all(np.isfinite(p))
        assert math.isclose(np.linalg.norm(p[3:]), 1, rel_tol=1e-9)
    r = parsed_or_input_error(parse_region, text)
    if r is not None:
        assert len(r) == 5 and all(math.isfinite(v) for v in r)


@fuzz(300)
@given(NUMBER_TEXT)
def test_fuzz_number_parsers(text):
    """The argparse types refuse with ArgumentTypeError (argparse: exit 2), nothing else."""
    for parse, lo, hi in ((bounded_int(1, 20), 1, 20), (seed_int, 0, 2**63 - 1),
                          (bounded_float(0, 3600, lo_open=True), 0, 3600)):
        try:
            v = parse(text)
        except argparse.ArgumentTypeError:
            continue
        assert lo <= v <= hi and math.isfinite(v)
    v = parsed_or_input_error(parse_count, text, what="--yaws", hi=360)
    assert v is None or 1 <= v <= 360


# ---------------------------------------------------------------------------- hand-written
HAND = [  # (reader, input, what the message names) — the probes of issue 13
    ("csv", "x,y,z,qw,qx,qy,qz\n1e50,0,0,1,0,0,0\n", "line 2, column x"),
    ("csv", "x,y,z,qw,qx,qy,qz\n0,1e308,0,1,0,0,0\n", "line 2, column y"),
    ("csv", "x,y,z,qw,qx,qy,qz\n0,0,1e10,1,0,0,0\n", "column z"),
    ("csv", "x,y,z,qw,qx,qy,qz\n0,0,nan,1,0,0,0\n", "column z"),
    ("csv", "x,y,z,qw,qx,qy,qz\n0,0,0,0,0,0,0\n", "quaternion"),
    ("csv", "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0\n", "fields"),
    ("csv", "x,y,z,qw,qx,qy,qz\n\"0,0,0,1,0,0,0\n", "line"),
    ("csv", "\x00\x01", "line 1: contains a NUL"),
    ("csv", "x,y,z,qw,qx,qy,qz\n0,0,0,1\x00,0,0,0\n", "line 2: contains a NUL"),
    ("raw", "t\x00", "line 1: contains a NUL"),
    ("csv", "0,0,0,1,0,0,0\n", "header"),
    ("raw", ",".join(RAW_COLUMNS) + "\n0,1e200,0,0,1,0,0,0,0,0,0,1,0,0,0\n", "wrist_x"),
    ("raw", ",".join(RAW_COLUMNS) + "\n1e300,0,0,0,1,0,0,0,0,0,0,1,0,0,0\n", "column t"),
    ("model", '{"version": true}', "format"),
    ("model", "[" * 100_000 + "]" * 100_000, "nested"),
    ("model", '{"a": ' + "9" * 5000 + "}", "JSON"),
    ("model", "NaN", "top level"),
    ("pose", "1 2 3", "expected 7"),
    ("pose", "0 0 0 0 0 0 0", "--target"),
    ("pose", "nan 0 0 1 0 0 0", "NaN"),
    ("pose", "1e400 0 0 1 0 0 0", "NaN or inf"),
    ("pose", "0 0 0 1 0 0 x", "not a number"),
    ("region", "0 1 0 1", "5 numbers"),
    ("region", "0 1 0 1 inf", "NaN or inf"),
    ("count", "1e9", "integer"),
    ("count", "-1", "between"),
]


def _reader(kind):
    return {"csv": parse_demonstrations, "raw": parse_raw_stream,
            "model": lambda t: parse_model(t, source="m.json"),
            "pose": lambda t: parse_pose(t, what="--target"), "region": parse_region,
            "count": lambda t: parse_count(t, what="--yaws", hi=360)}[kind]


@pytest.mark.parametrize("kind, text, match", HAND, ids=[f"{k}:{t[:24]!r}" for k, t, _ in HAND])
def test_hand_written_cases(kind, text, match):
    with pytest.raises(InputError, match=match):
        _reader(kind)(text)


@pytest.mark.parametrize("text, ok", [
    ("20", True), ("21", False), ("0", False), ("1e9", False), ("-1", False), ("", False),
    (" 5 ", True), ("5.0", False), ("nan", False)])
def test_hand_written_bounded_int(text, ok):
    parse = bounded_int(1, 20)
    if ok:
        assert parse(text) == int(text)
    else:
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)


@pytest.mark.parametrize("text, ok", [
    ("inf", False), ("nan", False), ("-inf", False), ("0", False), ("1e-300", True),
    ("3600", True), ("3600.0001", False), ("1e309", False)])
def test_hand_written_bounded_float(text, ok):
    parse = bounded_float(0, 3600, lo_open=True)
    if ok:
        assert parse(text) == float(text)
    else:
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)
