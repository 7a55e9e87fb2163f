"""``graspplan verify`` and ``select --verify`` end to end, and their bad-input messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("coacd")

from cli_helpers import run as _run  # noqa: E402

GRASPS = "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,0.03,1,0,0,0\n0,0,0,0.7071068,0,0,0.7071068\n"


def _box_obj(path, h=0.015):
    v = [(x, y, z) for x in (-h, h) for y in (-h, h) for z in (-h, h)]
    f = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    path.write_text("".join(f"v {a} {b} {c}\n" for a, b, c in v)
                    + "".join("f " + " ".join(map(str, q)) + "\n" for q in f))
    return path


@pytest.fixture
def files(tmp_path, monkeypatch):
    monkeypatch.setenv("GRASPPLAN_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "g.csv").write_text(GRASPS)
    return tmp_path / "g.csv", _box_obj(tmp_path / "box.obj")


def test_verify_csv_json_in_input_order(capsys, files):
    csv, mesh = files
    rc, out, err = _run(capsys, "verify", csv, "--robot", "panda", "--object-mesh", mesh,
                        "--mass", "0.1", "--friction", "0.6", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert [g["index"] for g in d["grasps"]] == [0, 1, 2]
    for g in d["grasps"]:
        for k in ("holds", "firm", "slip_mm", "rotation_deg", "closed_width_mm", "pads",
                  "lost_phase", "reason"):
            assert k in g
        assert isinstance(g["holds"], bool) and isinstance(g["firm"], bool)
    a, b, c = d["grasps"]
    assert a["holds"] and a["firm"] and abs(a["closed_width_mm"] - 30) < 0.6
    assert not b["holds"] and b["lost_phase"] == "start" and "collision" in b["reason"]
    assert c["holds"]  # the same box turned 90° about the approach axis
    assert d["object"]["source"] == str(mesh)  # the mesh is echoed
    assert d["object"]["mass_kg"] == 0.1 and d["object"]["friction"] == 0.6
    assert d["summary"] == {"n": 3, "holds": 2, "firm": 2}
    rc, text, _ = _run(capsys, "verify", csv, "--robot", "panda", "--object-mesh", mesh)
    assert rc == 0 and "2 of 3 grasps hold" in text


@pytest.mark.slow
def test_verify_same_bytes_whatever_the_workers(capsys, files, tmp_path):
    csv, mesh = files
    rows = "".join(f"{0.002 * (i % 5)},0,{0.001 * (i % 7)},1,0,0,0\n" for i in range(20))
    many = tmp_path / "many.csv"
    many.write_text("x,y,z,qw,qx,qy,qz\n" + rows)
    outs = []
    for extra in (["--executor", "serial"], ["--workers", "1"], ["--workers", "2"]):
        rc, out, err = _run(capsys, "verify", many, "--robot", "panda", "--object-mesh", mesh,
                            "--json", *extra)
        assert rc == 0, err
        outs.append(out)
    assert outs[0] == outs[1] == outs[2]


def test_verify_com_override_moves_the_centre_of_mass(capsys, files):
    csv, mesh = files
    rc, out, _ = _run(capsys, "verify", csv, "--robot", "panda", "--object-mesh", mesh,
                      "--com", "0", "0", "0.005", "--json")
    assert rc == 0
    assert json.loads(out)["object"]["com"] == [0.0, 0.0, 0.005]


def test_verify_model_form(capsys):
    rc, out, err = _run(capsys, "verify", "models/cylinder.json", "--robot", "panda",
                        "--object-pose", "0.5 0 0.1 1 0 0 0", "-n", "2", "--candidates", "16",
                        "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert 1 <= len(d["grasps"]) <= 2
    assert [g["rank"] for g in d["grasps"]] == list(range(1, len(d["grasps"]) + 1))
    assert all("holds" in g and "firm" in g and "cluster" in g for g in d["grasps"])
    assert d["physics_object"]["source"].endswith("geometry")


def test_select_verify_keeps_grasps_that_hold(capsys):
    args = ["select", "models/cylinder.json", "--robot", "panda", "--object-pose",
            "0.5 0 0.1 1 0 0 0", "-n", "3", "--candidates", "16", "--json"]
    rc, out, err = _run(capsys, *args, "--verify", "--friction", "0.8")
    assert rc in (0, 1), err
    d = json.loads(out)
    for c in d["candidates"]:
        assert c["physics"]["holds"] is True
    firm = [c["physics"]["firm"] for c in d["candidates"]]
    assert firm == sorted(firm, reverse=True)  # firm ones first


@pytest.mark.parametrize("argv, needle", [
    (["--object-mesh", "{tmp}/missing.obj"], "missing.obj"),
    (["--object-mesh", "{mesh}", "--mass", "-1"], "--mass"),
    (["--object-mesh", "{mesh}", "--friction", "nan"], "--friction"),
    (["--object-mesh", "{mesh}", "--com", "0", "x", "0"], "--com"),
    ([], "--object-mesh"),
])
def test_verify_bad_input_exit_2(capsys, files, tmp_path, argv, needle):
    csv, mesh = files
    argv = [a.format(tmp=tmp_path, mesh=mesh) for a in argv]
    rc, _, err = _run(capsys, "verify", csv, "--robot", "panda", *argv)
    assert rc == 2 and needle in err


def test_verify_bad_csv_names_the_row(capsys, files, tmp_path):
    _, mesh = files
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,zero,1,0,0,0\n")
    rc, _, err = _run(capsys, "verify", bad, "--robot", "panda", "--object-mesh", mesh)
    assert rc == 2 and "bad.csv" in err and "line 3" in err


def test_verify_robot_without_gripper_exit_2(capsys, files):
    csv, mesh = files
    rc, _, err = _run(capsys, "verify", csv, "--robot", "xarm7", "--object-mesh", mesh)
    assert rc == 2 and "[gripper]" in err


def test_mesh_cache_is_reused_and_keyed_by_content(files, tmp_path):
    from graspplan.sim.mesh import cache_dir, convex_parts, read_mesh

    _, mesh = files
    v, t = read_mesh(mesh)
    a = convex_parts(v, t)
    entries = list(cache_dir().glob("*.npz"))
    assert len(entries) == 1
    copy = tmp_path / "copy.obj"
    copy.write_text(mesh.read_text())
    b = convex_parts(*read_mesh(copy))  # same content, another name: the same entry
    assert len(list(cache_dir().glob("*.npz"))) == 1
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    v2, t2 = read_mesh(_box_obj(tmp_path / "big.obj", h=0.02))
    convex_parts(v2, t2)
    assert len(list(cache_dir().glob("*.npz"))) == 2
