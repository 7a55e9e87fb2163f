"""Issue 22: the newer surfaces hardened — one section per cause of the issue, in its order.

Each test failed before its fix. Memory limits (the MemoryError paths) are set with
``resource.setrlimit`` in a child process, never in the test process; every wait is bounded.
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import run_cli

from graspplan.cli import main
from graspplan.errors import InputError, SceneError

REPO = Path(__file__).resolve().parents[1]
HAMMER = REPO / "models" / "hammer.json"
POSE = "0.5 0 0.1 1 0 0 0"


def run_child(code: str, *, memory_mb: int | None = None, timeout: float = 120,
              cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``python -c CODE`` in a child, optionally under an address-space limit [MiB]."""
    pre = ""
    if memory_mb is not None:
        pre = ("import resource\n"
               f"resource.setrlimit(resource.RLIMIT_AS, ({memory_mb << 20}, {memory_mb << 20}))\n")
    return subprocess.run([sys.executable, "-c", pre + code], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


# ============================================================================ meshes
def cube_triangles(half: float = 0.1) -> np.ndarray:
    """The 12 triangles (12, 3, 3) of a closed cube shell of half-size ``half`` [m]."""
    c = half * np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    return c[np.array(faces)]


def write_stl(path: Path, tris: np.ndarray) -> Path:
    """A binary STL of ``tris`` (n, 3, 3)."""
    rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = tris
    path.write_bytes(b"\0" * 80 + struct.pack("<I", len(tris)) + rec.tobytes())
    return path


def nan_shell(path: Path, bad=math.nan) -> Path:
    """A closed cube shell with one extra triangle holding a non-finite vertex."""
    tris = cube_triangles()
    extra = np.array([[[0.0, 0.0, 0.0], [bad, 0.0, 0.0], [0.0, 0.01, 0.0]]])
    return write_stl(path, np.concatenate([tris, extra]))


# ============================================================================ 1. non-finite meshes
def _scene_with_mesh(tmp_path: Path, mesh: Path) -> Path:
    p = tmp_path / "scene.toml"
    p.write_text(f"[[mesh]]\nfile = {mesh.name!r}\npose = [0.5, 0, 0.1, 1, 0, 0, 0]\n")
    return p


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_shell_with_one_non_finite_triangle_is_refused_in_a_scene(bad, tmp_path):
    from graspplan.scene import Scene

    mesh = nan_shell(tmp_path / "shell.stl", bad)
    with pytest.raises(SceneError) as e:
        Scene.load(_scene_with_mesh(tmp_path, mesh))
    msg = str(e.value)
    assert "scene.toml: mesh[0].file" in msg and "shell.stl" in msg
    assert "triangle 13" in msg and "non-finite" in msg, msg


def test_the_shell_without_the_bad_triangle_loads(tmp_path):
    from graspplan.scene import Scene

    mesh = write_stl(tmp_path / "shell.stl", cube_triangles())
    assert Scene.load(_scene_with_mesh(tmp_path, mesh)).obstacles[0].file == mesh.resolve()


@pytest.mark.parametrize("name, text, match", [
    ("a.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
              "vertex nan 1 0\nendloop\nendfacet\nendsolid s\n", "line 6: a non-finite vertex"),
    ("a.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
              "vertex x 1 0\nendloop\nendfacet\nendsolid s\n", "line 6: not a vertex"),
    ("a.stl", "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
              "vertex 2 0 0\nendloop\nendfacet\nendsolid s\n", "degenerate"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n", "line 3: a non-finite vertex"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4: face vertex '4'"),
    ("a.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "line 4: a face needs 3"),
    ("a.obj", "v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n", "degenerate"),
])
def test_ascii_stl_and_obj_vertices_and_faces_are_checked(name, text, match, tmp_path):
    from graspplan.scene import Scene

    (tmp_path / name).write_text(text)
    with pytest.raises(SceneError, match=match):
        Scene.load(_scene_with_mesh(tmp_path, tmp_path / name))


def test_a_degenerate_binary_stl_is_refused(tmp_path):
    from graspplan.scene import Scene

    flat = np.zeros((4, 3, 3))
    flat[:, 1, 0] = 1.0  # every triangle a segment
    mesh = write_stl(tmp_path / "flat.stl", flat)
    with pytest.raises(SceneError, match="all 4 triangles are degenerate"):
        Scene.load(_scene_with_mesh(tmp_path, mesh))


def test_object_mesh_with_a_nan_vertex_is_refused(tmp_path, capsys):
    from graspplan.scene import Scene

    mesh = nan_shell(tmp_path / "shell.stl")
    with pytest.raises(SceneError, match="object mesh.*shell.stl.*triangle 13"):
        Scene().with_object_mesh(mesh, [0.5, 0, 0.1, 1, 0, 0, 0])
    rc, out, err = run_cli(["select", HAMMER, "--robot", "panda", "--object-pose", POSE,
                            "--object-mesh", mesh], capsys)
    assert rc == 2 and "shell.stl" in err and "non-finite" in err and out == ""


def _select_with_object_mesh(tmp_path, name: str, capsys) -> tuple[int, str, str]:
    """``select`` on the hammer model with its geometry replaced by the mesh ``name`` (beside
    the model file, in ``tmp_path``)."""
    doc = json.loads(HAMMER.read_text())
    doc.pop("geometry", None)
    doc["object_mesh"] = {"file": name, "scale": 1.0}
    model = tmp_path / "m.json"
    model.write_text(json.dumps(doc))
    return run_cli(["select", model, "--robot", "panda", "--object-pose", POSE], capsys)


def test_a_model_object_mesh_with_a_nan_vertex_is_refused(tmp_path, capsys):
    nan_shell(tmp_path / "shell.stl")
    rc, out, err = _select_with_object_mesh(tmp_path, "shell.stl", capsys)
    assert rc == 2 and "shell.stl" in err and "non-finite" in err and out == ""


def test_post_scene_with_a_nan_mesh_is_a_field_error(tmp_path):
    from graspplan.serve.engine import FieldError, scene_from_request

    nan_shell(tmp_path / "shell.stl")
    body = {"table": None, "obstacles": [{"kind": "mesh", "file": "shell.stl",
                                          "pose": [0.5, 0, 0.1, 1, 0, 0, 0]}]}
    with pytest.raises(FieldError) as e:  # the app answers every InputError with a 422
        scene_from_request(body, mesh_dir=tmp_path, version=1)
    assert e.value.field == "obstacles[0].file" and "triangle 13" in str(e.value)


# ============================================================================ 2. serve --workers
def _serve_args(*argv: str):
    from graspplan.cli import build_parser

    return build_parser().parse_args(["serve", *argv])


@pytest.mark.parametrize("n", ["65", "1000", "100000"])
def test_serve_workers_are_bounded_before_anything_starts(n):
    from graspplan.cli.serve import _check
    from graspplan.serve.workers import MAX_SERVE_WORKERS

    with pytest.raises(InputError, match=f"--workers must be between 0 and "
                                         f"{MAX_SERVE_WORKERS}, got {n}"):
        _check(_serve_args("--workers", n))


def test_serve_workers_bound_holds_for_the_api_and_is_in_the_help(capsys):
    from graspplan.serve.workers import MAX_SERVE_WORKERS, make_dispatcher

    with pytest.raises(InputError, match="workers"):
        make_dispatcher(MAX_SERVE_WORKERS + 1, HAMMER, [], ["panda"])
    assert _check_default_fits()
    assert main(["serve", "--help"]) == 0
    assert f"at most {MAX_SERVE_WORKERS}" in " ".join(capsys.readouterr().out.split())


def _check_default_fits() -> bool:
    from graspplan.cli.serve import _check

    return 1 <= _check(_serve_args())[1] <= 64


# ============================================================================ 3. service mesh names
def _post_scene(mesh_dir: Path, name: str):
    from graspplan.serve.engine import scene_from_request

    body = {"table": None, "obstacles": [{"kind": "mesh", "file": name,
                                          "pose": [0.5, 0, 0.1, 1, 0, 0, 0]}]}
    return scene_from_request(body, mesh_dir=mesh_dir, version=1)


@pytest.mark.parametrize("name, match", [("loop.stl", "symlink loop"),
                                         ("a\0.stl", "NUL byte"),
                                         ("fifo.stl", "not a regular file")])
def test_bad_mesh_names_in_post_scene_are_field_errors(name, match, tmp_path):
    from graspplan.serve.engine import FieldError

    (tmp_path / "loop.stl").symlink_to(tmp_path / "loop.stl")
    os.mkfifo(tmp_path / "fifo.stl")
    with pytest.raises(FieldError, match=match) as e:  # a 422, never a 500
        _post_scene(tmp_path, name)
    assert e.value.field == "obstacles[0].file"


# ============================================================================ 4. regular files
_LOAD = {
    "scene": "from graspplan.scene import Scene; Scene.load({p!r})",
    "model": "from graspplan.model import load_model; load_model({p!r})",
    "menu": "from graspplan.menu import GraspMenu; GraspMenu.load({p!r})",
    "demos": "from graspplan.learn.demos import read_demonstrations; read_demonstrations({p!r})",
    "robot": "from graspplan.robot import load_robot; load_robot({p!r})",
}
_CHILD = """
import sys
from graspplan.errors import InputError
try:
    {load}
except InputError as e:
    print('refused:', e)
    sys.exit(2)
"""


@pytest.mark.parametrize("what", sorted(_LOAD))
def test_a_fifo_input_is_refused_not_waited_on(what, tmp_path):
    fifo = tmp_path / ("in.toml" if what in ("scene", "robot") else
                       "in.csv" if what == "demos" else "in.json")
    os.mkfifo(fifo)
    code = _CHILD.format(load=_LOAD[what].format(p=str(fifo)))
    try:
        r = run_child(code, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what}: reading a FIFO hangs")
    assert r.returncode == 2, r.stderr[-2000:]
    assert "FIFO" in r.stdout and "not a regular file" in r.stdout and str(fifo) in r.stdout


@pytest.mark.parametrize("what", ["scene", "model", "demos"])
def test_dev_zero_is_refused_under_a_memory_limit(what):
    code = _CHILD.format(load=_LOAD[what].format(p="/dev/zero"))
    r = run_child(code, memory_mb=1024, timeout=60)
    assert r.returncode == 2 and "character device" in r.stdout, r.stderr[-2000:]


def run_cli_child(args, *, memory_mb: int = 2048, timeout: float = 120):
    """``graspplan ARGS`` in a child under an address-space limit: (exit code, stdout, stderr)."""
    code = ("import sys\nfrom graspplan.cli import main\n"
            f"sys.exit(main({[str(a) for a in args]!r}))\n")
    r = run_child(code, memory_mb=memory_mb, timeout=timeout, cwd=REPO)
    return r.returncode, r.stdout, r.stderr


@pytest.mark.parametrize("cmd", [
    ["select", HAMMER, "--robot", "panda", "--object-pose", POSE, "--scene", "/dev/zero"],
    ["view", HAMMER, "--no-serve", "--html", "OUT", "--scene", "/dev/zero"],
    ["reachability", HAMMER, "--robot", "panda", "--no-plot", "--grid", 1, 1, "--yaws", 1,
     "--samples", 1, "--executor", "serial", "--scene", "/dev/zero"],
])
def test_commands_refuse_a_device_as_the_scene(cmd, tmp_path):
    cmd = [str(tmp_path / "v.html") if a == "OUT" else a for a in cmd]
    rc, out, err = run_cli_child(cmd)
    assert rc == 2 and "/dev/zero" in err and "character device" in err, err[-2000:]
    assert "Traceback" not in err


def test_a_huge_scene_file_is_refused_before_it_is_read(tmp_path):
    from graspplan.scene import MAX_SCENE_BYTES, Scene

    p = tmp_path / "big.toml"
    with open(p, "wb") as f:
        f.truncate(MAX_SCENE_BYTES + 1)  # sparse: no disk used
    with pytest.raises(SceneError, match="larger than the 4 MiB"):
        Scene.load(p)


def test_a_missing_urdf_and_a_fifo_urdf_are_named(tmp_path):
    from graspplan.errors import RobotConfigError
    from graspplan.robot import load_robot

    fifo = tmp_path / "arm.urdf"
    os.mkfifo(fifo)
    robot = tmp_path / "r.toml"
    robot.write_text((REPO / "robots" / "panda.toml").read_text().replace(
        'urdf = "panda_description/urdf/panda.urdf"', f"urdf = {str(fifo)!r}"))
    assert str(fifo) in robot.read_text()
    with pytest.raises(RobotConfigError, match="FIFO"):
        load_robot(robot)


# ============================================================================ 5. scene size
def _boxes(n: int, name=lambda i: f"b{i}") -> str:
    return "".join(f"[[box]]\nname = {name(i)!r}\nsize = [0.01, 0.01, 0.01]\n"
                   f"pose = [{2 + i * 0.02:.3f}, 0, 0.5, 1, 0, 0, 0]\n" for i in range(n))


def test_a_scene_file_over_the_shape_bound_is_refused_naming_it(tmp_path):
    from graspplan.scene import MAX_SHAPES, Scene

    p = tmp_path / "many.toml"
    p.write_text(_boxes(MAX_SHAPES + 1))
    with pytest.raises(SceneError, match=f"{MAX_SHAPES + 1} shapes; a scene holds at most "
                                         f"{MAX_SHAPES}"):
        Scene.load(p)
    with pytest.raises(SceneError, match=f"at most {MAX_SHAPES} \\(obstacles\\)"):
        Scene(obstacles=Scene.load(_write(tmp_path, _boxes(MAX_SHAPES))).obstacles * 2)


def _write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_scene_of_the_bound_loads_and_names_a_late_duplicate(tmp_path):
    from graspplan.scene import MAX_SHAPES, Scene

    s = Scene.load(_write(tmp_path, _boxes(MAX_SHAPES)))
    assert len(s.obstacles) == MAX_SHAPES
    dup = _boxes(MAX_SHAPES, name=lambda i: "b7" if i == MAX_SHAPES - 1 else f"b{i}")
    with pytest.raises(SceneError, match="'b7' is used by more than one shape "
                                         rf"\(box\[7\] and box\[{MAX_SHAPES - 1}\]\)"):
        Scene.load(_write(tmp_path, dup))


def test_the_service_and_the_files_share_the_bound():
    from graspplan.scene import MAX_SHAPES
    from graspplan.serve.schemas import MAX_OBSTACLES

    assert MAX_OBSTACLES == MAX_SHAPES


# ============================================================================ 6. clusters
def many_clusters(k: int) -> dict:
    """The hammer model with its clusters copied to ``k`` (renamed, equal weights)."""
    doc = json.loads(HAMMER.read_text())
    base = doc["clusters"]
    doc["clusters"] = [{**base[i % len(base)], "name": f"c{i}", "weight": 1.0 / k}
                       for i in range(k)]
    return doc


def test_a_model_over_the_cluster_bound_is_refused_naming_it(tmp_path, capsys):
    from graspplan.errors import ModelFileError
    from graspplan.model import MAX_CLUSTERS, parse_model

    with pytest.raises(ModelFileError, match=f"clusters: {MAX_CLUSTERS + 1} clusters; a model "
                                             f"holds at most {MAX_CLUSTERS}"):
        parse_model(json.dumps(many_clusters(MAX_CLUSTERS + 1)), source="m.json")
    p = tmp_path / "m.json"
    p.write_text(json.dumps(many_clusters(MAX_CLUSTERS + 1)))
    rc, out, err = run_cli(["menu", p], capsys)
    assert rc == 2 and f"at most {MAX_CLUSTERS}" in err and str(p) in err


def test_a_model_of_the_bound_loads_and_its_centre_densities_are_each_clusters_own():
    from graspplan.menu import GraspMenu
    from graspplan.model import MAX_CLUSTERS, parse_model
    from graspplan.robot import load_robot
    from graspplan.selector import GraspSelector

    model = parse_model(json.dumps(many_clusters(MAX_CLUSTERS)), source="m.json")
    sel = GraspSelector(GraspMenu(model), load_robot("panda"))
    mix = sel._mix
    for k in (0, 1, 2, 500, MAX_CLUSTERS - 1):  # the per-cluster loop it replaced
        x = np.concatenate([mix.means_[k], mix.axes_[k, 0]])[None]
        assert sel._centre_logp[k] == pytest.approx(mix.component_log_density(x)[0, k],
                                                    rel=1e-12, abs=1e-9)
    assert sel._centre_logp.shape == (MAX_CLUSTERS,)


# ============================================================================ 7. reachability
def test_the_reachability_product_is_bounded_before_allocating():
    from graspplan.menu import GraspMenu
    from graspplan.reachability import MAX_REACHABILITY_CHECKS, PlacementGrid, compute_reachability

    assert MAX_REACHABILITY_CHECKS == 10**8
    from graspplan.robot import load_robot

    grid = PlacementGrid(nx=1000, ny=1000, yaws=360)
    with pytest.raises(InputError, match=r"3 clusters × 360000000 placements × 10000 samples = "
                                         r"1\.08e\+13 grasp checks; at most 1e\+08"):
        compute_reachability(GraspMenu.load(HAMMER), load_robot("panda"), placements=grid,
                             samples=10_000, executor="serial")


def test_the_reachability_cli_refuses_the_product_under_a_memory_limit():
    rc, out, err = run_cli_child(["reachability", HAMMER, "--robot", "panda", "--grid", 1000,
                                  1000, "--yaws", 360, "--samples", 10_000, "--no-plot",
                                  "--executor", "serial"], memory_mb=2048)
    assert rc == 2 and "grasp checks; at most" in err and "--grid" in err, err[-2000:]
    assert "Traceback" not in err and out == ""


# ============================================================================ 8. demonstrations CSV
@pytest.fixture(scope="module")
def million_rows(tmp_path_factory) -> Path:
    """A demonstrations CSV of 10⁶ rows (~66 MB)."""
    rng = np.random.default_rng(8)
    n = 1_000_000
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = tmp_path_factory.mktemp("csv") / "million.csv"
    with open(p, "w") as f:
        f.write("x,y,z,qw,qx,qy,qz\n")
        np.savetxt(f, np.hstack([rng.normal(scale=0.05, size=(n, 3)), q]), fmt="%.6f",
                   delimiter=",")
    return p


def test_a_million_row_csv_reads_under_a_512_mb_address_space_limit(million_rows):
    code = ("from graspplan.learn.demos import read_demonstrations\n"
            f"d = read_demonstrations({str(million_rows)!r})\n"
            "print(len(d), d.poses.shape, d.poses[-1, 3:].dot(d.poses[-1, 3:]))\n")
    r = run_child(code, memory_mb=512, timeout=300)  # the per-row lists took > 800 MB
    assert r.returncode == 0, r.stderr[-2000:]
    n, *_ = r.stdout.split()
    assert int(n) == 1_000_000


def test_ten_million_rows_are_refused_by_the_row_bound_under_a_1_gb_limit(tmp_path):
    p = tmp_path / "ten.csv"
    with open(p, "wb") as f:
        f.write(b"x,y,z,qw,qx,qy,qz\n")
        for _ in range(10):
            f.write(b"0,0,0,1,0,0,0\n" * 1_000_000)
    rc, out, err = run_cli_child(["learn", p, "-o", tmp_path / "m.json"], memory_mb=1024)
    assert rc == 2 and "10000000 lines after the header" in err and "at most 2000000 rows" in err
    assert "Traceback" not in err


def test_the_row_bound_is_named_before_parsing(tmp_path, monkeypatch):
    from graspplan.errors import DemonstrationError
    from graspplan.learn import demos

    monkeypatch.setattr(demos, "MAX_ROWS", 10)
    p = tmp_path / "d.csv"
    p.write_text("x,y,z,qw,qx,qy,qz\n" + "0,0,0,1,0,0,0\n" * 11)
    with pytest.raises(DemonstrationError, match="11 lines after the header; a demonstrations "
                                                 "file holds at most 10 rows"):
        demos.read_demonstrations(p)
    with pytest.raises(DemonstrationError, match="at most 10 rows"):
        demos.parse_demonstrations(p.read_text(), source=str(p))
    p.write_text("x,y,z,qw,qx,qy,qz\n" + "0,0,0,1,0,0,0\n" * 10)
    assert len(demos.read_demonstrations(p)) == 10


def test_a_csv_over_the_byte_bound_is_refused_naming_the_row_bound(tmp_path, capsys):
    from graspplan.learn.demos import MAX_CSV_BYTES, MAX_ROWS

    p = tmp_path / "huge.csv"
    with open(p, "wb") as f:
        f.truncate(MAX_CSV_BYTES + 1)  # sparse
    rc, out, err = run_cli(["learn", p, "-o", tmp_path / "m.json"], capsys)
    assert rc == 2 and str(p) in err and f"at most {MAX_ROWS} rows" in err and "MiB" in err


def test_block_parsing_keeps_every_row_and_the_row_by_row_messages(tmp_path):
    from graspplan.errors import DemonstrationError
    from graspplan.learn import demos

    rng = np.random.default_rng(3)
    n = 3 * demos._BLOCK + 17  # several blocks and a partial one
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[5] *= 1.0005  # renormalised (within the tolerance)
    X = np.hstack([rng.normal(size=(n, 3)), q])
    split = np.array(["train", "val1", "val2"])[rng.integers(0, 3, n)]
    label = np.array(["a", "", "b"])[rng.integers(0, 3, n)]
    p = demos.write_demonstrations(tmp_path / "d.csv", X, split, label)
    d = demos.read_demonstrations(p)
    expect = X.copy()
    expect[5, 3:] /= np.sqrt(sum(v * v for v in X[5, 3:].tolist()))
    assert np.array_equal(d.poses, expect)  # bit-exact, as the row-by-row reader
    assert d.split.tolist() == split.tolist() and d.label.tolist() == label.tolist()
    text = p.read_text().splitlines()
    for line, col, cell, match in [
        (2 * demos._BLOCK + 9, 4, "1_0", None),  # float() reads it: so does the reader
        (2 * demos._BLOCK + 9, 4, "abc", "column qx: not a number: 'abc'"),
        (demos._BLOCK + 3, 4, "nan", "column qx: nan .NaN and inf are not allowed."),
        (40, 0, "2000", "column x: 2000 m is beyond"),
        (41, 7, "test", "column split: 'test' is not one of"),
    ]:
        bad = list(text)
        cells = bad[line - 1].split(",")
        cells[col] = cell
        bad[line - 1] = ",".join(cells)
        p.write_text("\n".join(bad) + "\n")
        if match is None:
            with pytest.raises(DemonstrationError, match=f"line {line}: quaternion"):
                demos.read_demonstrations(p)
        else:
            with pytest.raises(DemonstrationError, match=f"line {line}, {match}"):
                demos.read_demonstrations(p)


# ============================================================================ also: model geometry
@pytest.mark.parametrize("shape", [[], {}, ["box"]])
def test_a_model_geometry_shape_that_is_not_a_string_is_refused(shape):
    from graspplan.errors import ModelFileError
    from graspplan.model import model_from_dict

    doc = json.loads(HAMMER.read_text())  # found by tests/test_fuzz.py: a TypeError
    doc["geometry"][0]["shape"] = shape
    with pytest.raises(ModelFileError, match=r"geometry\[0\]\.shape: must be one of"):
        model_from_dict(doc, source="m.json")


# ============================================================================ robots (9, 10, 11)
def chain_urdf(n: int, *, collision: str = '<box size="0.04 0.04 0.2"/>',
               axis: str = "0 0 1") -> str:
    """A serial arm of ``n`` revolute joints, links 0.2 m long along z."""
    links = "".join(
        f'<link name="l{i}"><collision><origin xyz="0 0 0.1"/><geometry>{collision}'
        f'</geometry></collision><inertial><mass value="1"/>'
        f'<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        for i in range(n + 1))
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 0 {0.0 if i == 0 else 0.2}" rpy="{1.5708 if i else 0} 0 0"/>'
        f'<axis xyz="{axis}"/><limit lower="-2.5" upper="2.5" velocity="2" effort="10"/></joint>'
        for i in range(n))
    return f'<?xml version="1.0"?><robot name="chain">{links}{joints}</robot>'


def chain_robot(tmp_path: Path, n: int, **kw) -> Path:
    """A robot file for :func:`chain_urdf` (tool frame: the last link)."""
    urdf = tmp_path / f"chain{n}.urdf"
    urdf.write_text(chain_urdf(n, **kw))
    toml = tmp_path / f"chain{n}.toml"
    toml.write_text(f'name = "chain{n}"\nurdf = {str(urdf)!r}\ntool_frame = "l{n}"\n'
                    f"home = {[0.3] * n}\n[tool_to_grasp]\nposition = [0.0, 0.0, 0.2]\n"
                    "[limits]\nacceleration = 8.0\njerk = 400.0\n")
    return toml


@pytest.mark.parametrize("n", [2000, 65])
def test_a_robot_over_the_joint_bound_is_refused_at_load(n, tmp_path):
    from graspplan.errors import RobotConfigError
    from graspplan.robot import load_robot
    from graspplan.robot.description import MAX_JOINTS, MAX_URDF_JOINTS

    assert MAX_JOINTS == 64 and MAX_URDF_JOINTS == 256
    with pytest.raises(RobotConfigError, match=rf"{n} (movable )?joints.*at most "
                                               rf"({MAX_JOINTS}|{MAX_URDF_JOINTS})"):
        load_robot(chain_robot(tmp_path, n))


def test_a_robot_at_the_joint_bound_loads_and_answers_fk_under_a_memory_limit(tmp_path):
    from graspplan.robot.description import MAX_JOINTS

    p = chain_robot(tmp_path, MAX_JOINTS)
    code = ("import numpy as np\nfrom graspplan.robot import load_robot\n"
            f"r = load_robot({str(p)!r})\nprint(r.nq, np.isfinite(r.fk(r.q_home)).all())\n")
    r = run_child(code, memory_mb=2048)
    assert r.returncode == 0 and r.stdout.split() == [str(MAX_JOINTS), "True"], r.stderr[-2000:]


def test_a_missing_collision_mesh_is_refused_at_load(tmp_path, capsys):
    from graspplan.errors import RobotConfigError
    from graspplan.robot import load_robot

    p = chain_robot(tmp_path, 3, collision='<mesh filename="meshes/nowhere.stl"/>')
    with pytest.raises(RobotConfigError, match=r"link l0: collision mesh 'meshes/nowhere.stl' "
                                               r"not found"):
        load_robot(p)
    rc, out, err = run_cli(["fk", "--robot", p, "--q", "0 0 0"], capsys)
    assert rc == 2 and "nowhere.stl" in err and str(p) in err


def test_a_robot_collision_mesh_with_a_nan_vertex_is_refused_at_load(tmp_path):
    from graspplan.errors import RobotConfigError
    from graspplan.robot import load_robot

    nan_shell(tmp_path / "link.stl")
    p = chain_robot(tmp_path, 3, collision=f'<mesh filename="{tmp_path / "link.stl"}"/>')
    with pytest.raises(RobotConfigError, match="link l0: collision mesh .*link.stl.* "
                                               "triangle 13 has a non-finite vertex"):
        load_robot(p)


def test_a_robot_with_good_collision_meshes_loads(tmp_path):
    from graspplan.robot import load_robot

    write_stl(tmp_path / "link.stl", cube_triangles(0.02))
    p = chain_robot(tmp_path, 3, collision='<mesh filename="link.stl"/>')  # beside the URDF
    assert load_robot(p).nq == 3


@pytest.mark.parametrize("axis", ["0 0 1", "0 1 0"])
def test_a_one_joint_robot_gets_a_correct_ik_answer(axis, tmp_path, capsys):
    from graspplan.robot import load_robot
    from graspplan.robot.ik import IKSettings, solve_ik, solve_ik_batch

    s = IKSettings()
    robot = load_robot(chain_robot(tmp_path, 1, axis=axis))
    assert robot.nq == 1
    for q_true in (0.7, -1.9):
        target = robot.fk([q_true])
        res = solve_ik(robot, target, q0=[0.0], rng=np.random.default_rng(0))
        assert res.success, res
        assert res.q.shape == (1,)
        _reaches(robot, res.q, target, s)  # checked against forward kinematics
        assert res.q[0] == pytest.approx(q_true, abs=0.01)  # the one joint's only answer
        batch = solve_ik_batch(robot, np.stack([target, target]))
        assert batch.success.all() and batch.q.shape == (2, 1)
        for q in batch.q:
            _reaches(robot, q, target, s)
    rc, out, err = run_cli(["ik", "--robot", robot.source, "--target",
                            " ".join(map(str, robot.fk([0.7]))), "--json"], capsys)
    assert rc == 0, err
    _reaches(robot, json.loads(out)["q"], robot.fk([0.7]), s)


def test_a_one_joint_robot_reaches_a_target(tmp_path):
    """The reach (its joint reference's Jacobian, the collision limit's point Jacobians) on a
    one-joint robot: Pinocchio returns a one-column Jacobian as a vector."""
    from graspplan.robot import load_robot
    from graspplan.robot.collision import CollisionChecker
    from graspplan.robot.reach import reach

    robot = load_robot(chain_robot(tmp_path, 1, axis="0 0 1"))
    target = robot.fk([0.7])
    rep = reach(robot, target, checker=CollisionChecker(robot), rng=np.random.default_rng(0))
    assert rep.converged and rep.collision_free, rep.reason
    assert rep.q_final[0] == pytest.approx(0.7, abs=0.01)


def _reaches(robot, q, target, s) -> None:
    """FK of ``q`` is ``target`` within the IK's tolerances."""
    from graspplan.quaternion import angle_between

    pose = robot.fk(q)
    assert np.linalg.norm(pose[:3] - target[:3]) <= s.pos_tol
    assert angle_between(pose[3:], target[3:]) <= s.rot_tol


# ============================================================================ 12. symlink loops
def test_a_mesh_symlink_loop_is_a_clean_error_everywhere(tmp_path, capsys):
    from graspplan.errors import RobotConfigError
    from graspplan.robot import load_robot
    from graspplan.scene import Scene

    loop = tmp_path / "loop.stl"
    loop.symlink_to(loop)
    with pytest.raises(SceneError, match="loop.stl.*symlink loop"):
        Scene.load(_scene_with_mesh(tmp_path, loop))
    rc, out, err = run_cli(["select", HAMMER, "--robot", "panda", "--object-pose", POSE,
                            "--object-mesh", loop], capsys)
    assert rc == 2 and "loop.stl" in err and "symlink loop" in err
    rc, out, err = run_cli(["select", HAMMER, "--robot", "panda", "--object-pose", POSE,
                            "--scene", _scene_with_mesh(tmp_path, loop)], capsys)
    assert rc == 2 and "mesh[0].file" in err and "symlink loop" in err
    p = chain_robot(tmp_path, 2, collision='<mesh filename="loop.stl"/>')
    with pytest.raises(RobotConfigError, match="link l0: collision mesh 'loop.stl'.*symbolic "
                                               "links"):
        load_robot(p)


# ============================================================================ 13. Ray
def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address", ["127.0.0.1:{port}", "ray://127.0.0.1:{port}", "auto"])
def test_a_ray_address_without_a_cluster_is_a_clean_error_naming_it(address, tmp_path):
    pytest.importorskip("ray")
    address = address.format(port=_free_port())
    code = ("import os, sys\nfrom graspplan.errors import InputError\n"
            "from graspplan.parallel import make_executor\n"
            f"os.environ['RAY_ADDRESS'] = {address!r}\n"
            "try:\n    with make_executor('ray', 1):\n        pass\n"
            "except InputError as e:\n    print('refused:', e)\n    sys.exit(2)\n")
    try:
        r = run_child(code, timeout=90)  # ray.init waited ~5 minutes for 127.0.0.1:PORT
    except subprocess.TimeoutExpired:
        pytest.fail(f"RAY_ADDRESS={address}: still waiting after 90 s")
    assert r.returncode == 2, r.stderr[-2000:]
    assert f"RAY_ADDRESS={address}" in r.stdout and "Traceback" not in r.stderr


# ================================================================= the last line of defence
def _broken(exc):
    def run(args):
        raise exc
    return run


def test_an_unexpected_exception_is_one_line_and_exit_70(monkeypatch, capsys, tmp_path):
    import tempfile

    import graspplan.cli.menu as menu_cli

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(menu_cli, "run", _broken(ValueError("boom\nsecond line")))
    rc, out, err = run_cli(["menu", HAMMER], capsys)
    assert rc == 70
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("graspplan: internal error: ValueError: boom second line")
    assert "--debug" in lines[0]
    log = Path(lines[0].split("traceback in ", 1)[1].split(";", 1)[0])
    assert log.parent == tmp_path and "Traceback" in log.read_text() and "boom" in log.read_text()


def test_debug_shows_the_traceback(monkeypatch, capsys):
    import graspplan.cli.menu as menu_cli

    monkeypatch.setattr(menu_cli, "run", _broken(RuntimeError("boom")))
    with pytest.raises(RuntimeError, match="boom"):
        main(["--debug", "menu", str(HAMMER)])


def test_a_memory_error_is_a_size_problem_naming_the_bounds(monkeypatch, capsys):
    import graspplan.cli.learn as learn_cli

    monkeypatch.setattr(learn_cli, "run", _broken(MemoryError()))
    rc, out, err = run_cli(["learn", HAMMER, "-o", "x.json"], capsys)
    assert rc == 2
    assert err.startswith("graspplan learn: error: out of memory") and "rows" in err, err


def test_a_real_memory_error_under_a_limit_is_exit_2(tmp_path):
    code = ("import sys, numpy as np\nimport graspplan.cli.menu as m\n"
            "m.run = lambda args: np.zeros(1 << 40)\n"  # 8 TiB
            "from graspplan.cli import main\n"
            f"sys.exit(main(['menu', {str(HAMMER)!r}]))\n")
    r = run_child(code, memory_mb=1024)
    assert r.returncode == 2 and "out of memory" in r.stderr and "Traceback" not in r.stderr


# ============================================================================ also seen
@pytest.mark.parametrize("host", ["127.1", "127.0.1", "0x7f.1", "2130706433", "127.255.255.254",
                                  "::ffff:127.0.0.1", "localhost", "::1"])
def test_every_loopback_form_is_loopback(host):
    from graspplan.cli.serve import is_loopback

    assert is_loopback(host)


@pytest.mark.parametrize("host", ["128.0.0.1", "0.0.0.0", "10.1", "example.org", "::", ""])
def test_other_hosts_are_not_loopback(host):
    from graspplan.cli.serve import is_loopback

    assert not is_loopback(host)


def test_serve_on_127_1_needs_no_token_and_prints_no_warning(capsys):
    from graspplan.cli.serve import _check

    assert _check(_serve_args("--host", "127.1", "--workers", "0")) == (None, 0)
    assert "WARNING" not in capsys.readouterr().err


@pytest.mark.parametrize("cmd", [
    ["select", HAMMER, "--robot", "panda", "--object-pose", POSE],
    ["reach", "--robot", "panda", "--target", POSE],
    ["reachability", HAMMER, "--robot", "panda", "--no-plot", "--grid", 1, 1, "--yaws", 1,
     "--samples", 1, "--executor", "serial"],
])
@pytest.mark.parametrize("offset", ["1e308", "1.5"])
def test_the_cli_pregrasp_offset_has_the_services_bound(cmd, offset, capsys):
    from graspplan.cli import MAX_PREGRASP_OFFSET

    assert MAX_PREGRASP_OFFSET == 1.0
    rc, out, err = run_cli([*cmd, "--pregrasp-offset", offset], capsys)
    assert rc == 2 and "--pregrasp-offset must be in [0, 1] m" in err


def test_a_mesh_over_the_size_bound_is_refused_before_it_is_read(tmp_path):
    from graspplan.scene import MAX_MESH_BYTES, Scene

    big = tmp_path / "big.stl"
    with open(big, "wb") as f:
        f.truncate(MAX_MESH_BYTES + 1)  # sparse: nothing is written
    with pytest.raises(SceneError, match="big.stl.*larger than the 64 MiB"):
        Scene.load(_scene_with_mesh(tmp_path, big))


def test_a_mesh_shape_built_in_code_is_checked_too(tmp_path):
    from graspplan.scene import Shape

    mesh = nan_shell(tmp_path / "shell.stl")
    with pytest.raises(SceneError, match="shell.stl.*triangle 13 has a non-finite vertex"):
        Shape("mesh", [0.5, 0, 0.1, 1, 0, 0, 0], "shell", file=mesh)


@pytest.mark.parametrize("kind", ["loop", "nan"])
def test_learn_object_mesh_is_checked_before_the_model_names_it(kind, tmp_path, demos_csv,
                                                                capsys):
    mesh = tmp_path / "m.stl"
    if kind == "loop":
        mesh.symlink_to(mesh)
    else:
        nan_shell(mesh)
    rc, out, err = run_cli(["learn", demos_csv, "-o", tmp_path / "m.json", "--max-clusters", 1,
                            "--restarts", 1, "--object-mesh", mesh], capsys)
    assert rc == 2 and "m.stl" in err and not (tmp_path / "m.json").exists()


def test_a_model_object_mesh_that_is_a_symlink_loop_is_exit_2(tmp_path, capsys):
    (tmp_path / "loop.stl").symlink_to(tmp_path / "loop.stl")
    rc, out, err = _select_with_object_mesh(tmp_path, "loop.stl", capsys)
    assert rc == 2 and "loop.stl" in err and "symlink loop" in err
