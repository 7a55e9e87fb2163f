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

from graspplan.cli import main
from graspplan.errors import InputError, SceneError

REPO = Path(__file__).resolve().parents[1]
HAMMER = REPO / "models" / "hammer.json"
POSE = "0.5 0 0.1 1 0 0 0"


def run_cli(args, capsys) -> tuple[int, str, str]:
    """``graspplan ARGS`` in this process: (exit code, stdout, stderr), never a traceback."""
    try:
        rc = main([str(a) for a in args])
    except SystemExit as e:  # argparse
        rc = e.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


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


def test_a_model_object_mesh_with_a_nan_vertex_is_refused(tmp_path, capsys):
    nan_shell(tmp_path / "shell.stl")
    doc = json.loads(HAMMER.read_text())
    doc.pop("geometry", None)
    doc["object_mesh"] = {"file": "shell.stl", "scale": 1.0}
    model = tmp_path / "m.json"
    model.write_text(json.dumps(doc))
    rc, out, err = run_cli(["select", model, "--robot", "panda", "--object-pose", POSE], capsys)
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
