"""The meshcat viewer: loopback-only server, scene contents, static export."""

import os
from pathlib import Path

import numpy as np
import pytest

from graspplan.learn import from_mixture
from graspplan.viz.meshcat import Scene


def _listening_addresses(pid: int) -> list[str]:
    """Local addresses of the TCP sockets process ``pid`` listens on (from /proc)."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not os.path.exists(table):
            continue
        with open(table) as f:
            next(f)
            for line in f:
                parts = line.split()
                local, state, inode = parts[1], parts[3], parts[9]
                if state == "0A" and inode in inodes:  # LISTEN
                    hexaddr = local.split(":")[0]
                    if len(hexaddr) == 8:
                        b = bytes.fromhex(hexaddr)[::-1]
                        out.append(".".join(str(x) for x in b))
                    else:
                        out.append("ipv6:" + hexaddr)
    return out


@pytest.fixture(scope="module")
def scene():
    with Scene() as s:
        yield s


def test_server_listens_on_loopback_only(scene):
    addrs = _listening_addresses(scene._proc.pid)
    assert len(addrs) >= 2, addrs  # the web server and the ZeroMQ socket
    assert all(a == "127.0.0.1" for a in addrs), addrs
    assert scene.url.startswith("http://127.0.0.1:")


def test_static_export_holds_the_scene(scene, truth):
    from graspplan.robot import load_robot

    model = from_mixture(truth, obj="hammer", names=["a", "b", "c"])
    pose = [0.5, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0]
    scene.add_robot(load_robot("panda"))
    scene.add_object([{"shape": "box", "size": [0.1, 0.02, 0.02]},
                      {"shape": "cylinder", "radius": 0.01, "length": 0.2},
                      {"shape": "sphere", "radius": 0.02, "color": "#ff0000"}], pose)
    colors = scene.add_clusters(model, pose)
    assert len(set(colors.values())) == 3
    scene.add_grasps(np.array([[0.5, 0, 0.2, 0, 1, 0, 0]]), ["#00ff00"])
    scene.add_path(np.array([[0.3, 0, 0.5], [0.5, 0, 0.2]]))
    html = scene.static_html()
    assert html.lstrip().startswith("<") and "MeshCat.Viewer" in html
    assert len(html) > 1_000_000  # the robot's meshes are embedded: the page works offline


def test_bad_geometry(scene):
    from graspplan.errors import InputError

    with pytest.raises(InputError, match="unknown shape 'cone'"):
        scene.add_object([{"shape": "cone"}], [0, 0, 0, 1, 0, 0, 0])
    with pytest.raises(InputError, match="#rrggbb"):
        scene.add_object([{"shape": "sphere", "radius": 1, "color": "red"}], [0, 0, 0, 1, 0, 0, 0])


def test_view_cli(tmp_path, capsys, truth, rng):
    import json

    from graspplan.cli import main
    from graspplan.learn.demos import write_demonstrations

    m = from_mixture(truth, obj="hammer", names=["a", "b", "c"])
    p = m.save(tmp_path / "m.json")
    demos = write_demonstrations(tmp_path / "d.csv", truth.sample(100, rng)[0])
    out = tmp_path / "view.html"
    rc = main(["view", str(p), "--demos", str(demos), "--html", str(out), "--no-serve",
               "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0 and rep["demonstrations"] == 100 and rep["clusters"] == 3
    assert out.stat().st_size > 10_000 and "MeshCat" in out.read_text()
    assert main(["view", str(p), "--no-serve"]) == 2
    assert "nothing to do" in capsys.readouterr().err
    assert main(["view", str(p), "--html", str(tmp_path / "no" / "x.html"), "--no-serve"]) == 2


def test_view_cli_draws_the_scene(tmp_path, capsys):
    import json

    from graspplan.cli import main

    root = Path(__file__).resolve().parents[1]
    scene = tmp_path / "s.toml"
    scene.write_text('[[box]]\nname = "crate"\nsize = [0.2, 0.2, 0.2]\n'
                     'pose = [0.6, 0.2, 0.1, 1, 0, 0, 0]\n')
    out = tmp_path / "view.html"
    rc = main(["view", str(root / "models" / "hammer.json"), "--table", "0", "--scene",
               str(scene), "--html", str(out), "--no-serve", "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0 and rep["scene"]["table"] == 0.0
    assert [o["name"] for o in rep["scene"]["obstacles"]] == ["crate"]
    import base64
    import re

    # the page embeds meshcat's commands base64-encoded: the crate and the table are drawn
    page = b"".join(base64.b64decode(c)
                    for c in re.findall(r"base64,([A-Za-z0-9+/=]+)", out.read_text()))
    assert b"obstacles/crate" in page and b"/meshcat/table" in page
    scene.write_text('[[box]]\nsize = [0.2, -1, 0.2]\npose = [0, 0, 0, 1, 0, 0, 0]\n')
    assert main(["view", str(root / "models" / "hammer.json"), "--scene", str(scene),
                 "--html", str(out), "--no-serve"]) == 2
    assert "size" in capsys.readouterr().err
