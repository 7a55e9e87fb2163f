"""`graspplan serve`: every endpoint, its errors, the token, concurrency and a clean shutdown.

The server runs as a subprocess (`python -m graspplan serve`) on a free loopback port; answers
are checked against graspplan itself (the menu, the CLI's `select --json`, forward kinematics).
No timing assertions: waits are bounded only.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from graspplan.client import Client, ServiceError, ServiceInputError
from graspplan.errors import InputError
from graspplan.menu import GraspMenu, poses_to_world

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
POSE = "0.45 0.05 0.015 0.9659 0 0 0.2588"
TOKEN = "test-token-0123456789"


def _descendants(pid: int) -> set[int]:
    """Every process below ``pid`` (from /proc's children lists)."""
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(x) for x in (task / "children").read_text().split()]
            except OSError:
                continue
            for k in kids:
                if k not in out:
                    out.add(k)
                    todo.append(k)
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


class Server:
    """A ``graspplan serve`` subprocess on 127.0.0.1, port chosen by the OS."""

    def __init__(self, *args: str, env: dict | None = None, timeout: float = 180.0):
        cmd = [sys.executable, "-m", "graspplan", "serve", "--host", "127.0.0.1", "--port", "0",
               *args]
        e = {k: v for k, v in os.environ.items() if k != "GRASPPLAN_TOKEN"}
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env={**e, **(env or {})})
        line: list[str] = []
        t = threading.Thread(target=lambda: line.append(self.proc.stdout.readline()),
                             daemon=True)
        t.start()
        t.join(timeout)
        self.ready: dict | None = None  # the --json line
        if line and "--json" in args and line[0].startswith("{"):
            self.ready = json.loads(line[0])
            self.url = self.ready["url"]
        elif line and "listening on http://127.0.0.1:" in line[0]:
            self.url = line[0].split("listening on ", 1)[1].split()[0]
        else:
            self.proc.kill()
            err = self.proc.communicate(timeout=30)[1]
            raise AssertionError(f"server did not start: {line} {err[-3000:]}")
        self.stderr: list[str] = []
        threading.Thread(target=lambda: self.stderr.extend(self.proc.stderr), daemon=True).start()

    def stop(self, timeout: float = 60.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(30)
            raise


def raw(url: str, method: str, path: str, body=None, *, data: bytes | None = None,
        token: str | None = TOKEN, headers: dict | None = None):
    """(status, JSON answer, headers) of one request, errors included."""
    if data is None and body is not None:
        data = json.dumps(body).encode()
    req = urllib.request.Request(url + path, data=data, method=method)
    req.add_header("Content-Type", "application/json")
    if token:
        req.add_header("Authorization", f"Bearer {token}")
    for k, v in (headers or {}).items():
        req.add_header(k, v)
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, json.loads(r.read()), r.headers
    except urllib.error.HTTPError as e:
        text = e.read()
        return e.code, (json.loads(text) if text else None), e.headers


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("scene")
    (d / "meshes").mkdir()
    obj = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"
    (d / "meshes" / "wedge.obj").write_text(obj)
    (d / "secret.obj").write_text(obj)  # outside the mesh folder: never reachable by name
    (d / "scene.toml").write_text(
        'table = 0.0\n\n[[box]]\nname = "shelf"\nsize = [0.4, 0.2, 0.02]\n'
        'pose = [0.5, -0.3, 0.4, 1, 0, 0, 0]\n\n[[mesh]]\nfile = "meshes/wedge.obj"\nscale = 1.0\n'
        'pose = [0.3, 0.4, 0.0, 1, 0, 0, 0]\n')
    return d


@pytest.fixture(scope="module")
def server(scene_dir):
    s = Server("--robot", "panda", "--workers", "2", "--token", TOKEN,
               "--scene", str(scene_dir / "scene.toml"), "--mesh-dir", str(scene_dir / "meshes"))
    yield s
    s.stop()


@pytest.fixture
def client(server):
    return Client(server.url, token=TOKEN)


@pytest.fixture(scope="module")
def menu():
    return GraspMenu.load(MODELS)


# ------------------------------------------------------------------------------ endpoints
def test_health_objects_and_clusters(server, client, menu):
    st, h, _ = raw(server.url, "GET", "/health", token=None)  # open without the token
    assert st == 200 and h["status"] == "ok" and h["robots"] == ["panda"]
    assert h["workers"] == 2 and h["concurrency"] == "processes"
    assert client.objects() == menu.objects == h["objects"]
    assert client.clusters("hammer") == menu.clusters("hammer")
    st, doc, _ = raw(server.url, "GET", "/objects/hammer/clusters")
    assert doc["object"] == "hammer" and doc["file"] == "hammer.json"


def test_openapi_lists_every_endpoint(server):
    st, doc, _ = raw(server.url, "GET", "/openapi.json")
    assert st == 200
    for path in ("/health", "/objects", "/objects/{name}/clusters", "/sample", "/classify",
                 "/select", "/reach", "/scene"):
        assert path in doc["paths"], path
    assert "SelectRequest" in doc["components"]["schemas"]


def test_sample_is_the_menus_sample(client, menu):
    poses, names = client.sample(7, obj="hammer", clusters=["handle", "head-a"], seed=3)
    ref, ref_names = menu.sample(7, np.random.default_rng(3), clusters=["handle", "head-a"],
                                 obj="hammer")
    np.testing.assert_allclose(poses, ref, atol=1e-12)
    assert list(names) == list(ref_names)
    obj_pose = np.array([0.4, 0.1, 0.02, 0.9659258, 0, 0, 0.2588190])
    obj_pose[3:] /= np.linalg.norm(obj_pose[3:])  # the server renormalises, as the CLI does
    world, _ = client.sample(7, obj="hammer", clusters=["handle", "head-a"], seed=3,
                             object_pose=obj_pose)
    np.testing.assert_allclose(world, poses_to_world(ref, obj_pose), atol=1e-9)


def test_classify_is_the_menus_classify(client, menu):
    X, names = menu.sample(20, np.random.default_rng(5), obj="hammer")
    X = np.vstack([X, [[2.0, 2.0, 2.0, 1.0, 0.0, 0.0, 0.0]]])  # far from every cluster
    doc = client.classify(X, "hammer")
    ref = menu.classify(X, "hammer")
    assert doc["labels"] == list(ref.labels) and doc["labels"][-1] == "none"
    np.testing.assert_allclose(doc["posterior"], ref.posterior, atol=1e-12)
    assert doc["names"] == list(ref.names)
    # the same poses in the world, with the object pose: the same labels
    obj_pose = [0.3, -0.2, 0.1, 0.7071068, 0, 0, 0.7071068]
    world = poses_to_world(X, obj_pose)
    assert client.classify(world, "hammer", object_pose=obj_pose)["labels"] == doc["labels"]


def test_select_is_the_clis_select(server, client):
    cli = subprocess.run([sys.executable, "-m", "graspplan", "select", "models/hammer.json",
                          "--robot", "panda", "--object-pose", POSE, "--table", "0", "-n", "3",
                          "--json"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert cli.returncode == 0, cli.stderr
    ref = json.loads(cli.stdout)
    doc = client.select(POSE, obj="hammer", robot="panda", table=0.0, n=3, scene=False)
    for key in ("object", "robot", "object_pose", "base", "scene", "sampled", "reachable",
                "unreachable", "rejected"):
        assert doc[key] == ref[key], key
    assert len(doc["candidates"]) == len(ref["candidates"]) == 3
    for a, b in zip(doc["candidates"], ref["candidates"]):
        assert a["cluster"] == b["cluster"] and a["rank"] == b["rank"]
        np.testing.assert_allclose(a["grasp_pose"], b["grasp_pose"], atol=1e-9)
        np.testing.assert_allclose(a["q_goal"], b["q_goal"], atol=1e-9)
        assert a["penetration"] == b["penetration"] and a["clearance"] == b["clearance"]
    # independent: forward kinematics of q_goal is the grasp pose
    from graspplan.robot import load_robot

    panda = load_robot("panda")
    for c in doc["candidates"]:
        fk = panda.fk(c["q_goal"])
        assert np.linalg.norm(fk[:3] - c["grasp_pose"][:3]) < 1.5e-3
        assert abs(abs(np.dot(fk[3:], c["grasp_pose"][3:])) - 1) < 1e-3
    from graspplan.serve.schemas import SelectResponse

    SelectResponse.model_validate(doc)
    fast = client.select(POSE, obj="hammer", robot="panda", table=0.0, n=3, scene=False,
                         clearance=False)  # the same grasps, without their clearance
    assert [c["grasp_pose"] for c in fast["candidates"]] == \
           [c["grasp_pose"] for c in doc["candidates"]]
    assert all(c["clearance"] is None for c in fast["candidates"])
    assert all(c["clearance"] is not None and c["clearance"] > 0 for c in doc["candidates"])


def test_select_in_the_servers_scene_is_collision_free(client, scene_dir):
    from graspplan.robot import load_robot
    from graspplan.robot.collision import CollisionChecker
    from graspplan.scene import Scene

    base = [0.1, -0.05, 0.0, 1, 0, 0, 0]
    doc = client.select(POSE, obj="hammer", base=base, n=3)  # the scene of scene.toml
    assert doc["base"] == base and doc["scene"]["table"] == 0.0
    assert [o["name"] for o in doc["scene"]["obstacles"]] == ["shelf", "mesh[0]"]
    assert doc["candidates"] and doc["scene_version"] == client.scene()["version"]
    panda = load_robot("panda").at_base(base)
    env = CollisionChecker(panda, Scene.load(scene_dir / "scene.toml"))  # coal, no object
    for c in doc["candidates"]:  # reached in the world with the base moved, and clear
        assert np.linalg.norm(panda.fk(c["q_goal"])[:3] - c["grasp_pose"][:3]) < 1.5e-3
        assert env.is_free(c["q_goal"]) and env.is_free(c["q_pregrasp"])
        assert c["penetration"] <= 1e-3


def test_an_obstacle_over_the_object_leaves_no_grasp(client):
    before = client.scene()
    x, y, z = (float(v) for v in POSE.split()[:3])
    try:
        client.set_scene([{"kind": "box", "name": "crate", "size": [0.6, 0.6, 0.4],
                           "pose": [x, y, z + 0.05, 1, 0, 0, 0]}], table=0.0)
        doc = client.select(POSE, obj="hammer", n=3, candidates=8)
        assert doc["candidates"] == [] and set(doc["unreachable"]) == set(doc["sampled"])
        free = client.select(POSE, obj="hammer", n=3, candidates=8, scene=False, table=0.0)
        assert free["candidates"]  # the same request without the scene has grasps
        assert doc["scene_version"] == before["version"] + 1
    finally:
        client.set_scene(before["obstacles"] and [_as_request(o) for o in before["obstacles"]],
                         table=before["table"])


def _as_request(o: dict) -> dict:
    """A ``GET /scene`` obstacle as a ``POST /scene`` one (meshes by file name)."""
    keep = ("kind", "name", "pose", "size", "radius", "length", "file", "scale")
    out = {k: o[k] for k in keep if k in o}
    if out["kind"] != "mesh":
        out.pop("scale", None)
    return out


def test_reach_a_target_and_a_model_grasp(client):
    best = client.select(POSE, obj="hammer", table=0.0, n=1)["candidates"][0]
    rep = client.reach(best["grasp_pose"], trajectory=True)
    assert rep["source"] == "target" and rep["converged"], rep["reason"]
    from graspplan.robot import load_robot

    fk = load_robot("panda").fk(rep["q_final"])
    assert np.linalg.norm(fk[:3] - np.array(best["grasp_pose"][:3])) < 1e-3
    assert len(rep["ts"]) == len(rep["qs"]) > 10 and rep["qs"][-1] == rep["q_final"]
    from graspplan.serve.schemas import ReachResponse

    ReachResponse.model_validate(rep)
    rep2 = client.reach(obj="hammer", object_pose=POSE, table=0.0)
    assert rep2["source"] == "model" and rep2["converged"] and "ts" not in rep2
    np.testing.assert_allclose(rep2["target"], best["grasp_pose"], atol=1e-9)
    fk2 = load_robot("panda").fk(rep2["q_final"])  # the 7th DoF may settle elsewhere
    assert np.linalg.norm(fk2[:3] - np.array(rep2["target"][:3])) < 1e-3


def test_scene_from_the_file_and_replaced(server, client, scene_dir):
    sc = client.scene()
    names = [o["name"] for o in sc["obstacles"]]
    assert sc["table"] == 0.0 and names == ["shelf", "mesh[0]"]
    assert sc["obstacles"][1]["file"] == "wedge.obj"  # a name, never the server's path
    new = client.set_scene([{"kind": "box", "pose": [0.6, 0, 0.2, 1, 0, 0, 0],
                             "size": [0.1, 0.1, 0.4], "name": "post"},
                            {"kind": "mesh", "pose": "0.3 0.3 0 1 0 0 0", "file": "wedge.obj"},
                            {"kind": "sphere", "pose": [0, 0.5, 0.3, 1, 0, 0, 0], "radius": 0.05}],
                           table=0.01)
    assert new["version"] == sc["version"] + 1 and len(new["obstacles"]) == 3
    assert client.scene() == new
    assert client.select(POSE, obj="hammer", n=1)["scene"]["table"] == 0.01
    for bad, field in ((["../secret.obj"], "obstacles[0].file"),
                       ([str(scene_dir / "secret.obj")], "obstacles[0].file"),
                       (["nothere.obj"], "obstacles[0].file")):
        with pytest.raises(ServiceInputError) as e:
            client.set_scene([{"kind": "mesh", "pose": [0, 0, 0, 1, 0, 0, 0], "file": bad[0]}])
        assert e.value.field == field and field in str(e.value)
    with pytest.raises(ServiceInputError) as e:
        client.set_scene([{"kind": "box", "pose": [0, 0, 0, 1, 0, 0, 0], "size": [1, -1, 1]}])
    assert e.value.field == "obstacles[0].size"
    assert client.scene() == new  # a rejected scene leaves the old one
    client.set_scene([_as_request(o) for o in sc["obstacles"]], table=sc["table"])
    assert client.scene()["obstacles"] == sc["obstacles"]


# ------------------------------------------------------------------------------ errors
SELECT = {"object": "hammer", "object_pose": POSE}


@pytest.mark.parametrize("path, body, field", [
    ("/select", {**SELECT, "object_pose": [0.4, 0, 0, 1, 0, 0]}, "object_pose"),
    ("/select", {**SELECT, "object_pose": [0.4, 0, 0, 2, 0, 0, 0]}, "object_pose"),
    ("/select", {**SELECT, "object_pose": "0.4 0 zero 1 0 0 0"}, "object_pose"),
    ("/select", {"object": "hammer"}, "object_pose"),
    ("/select", {**SELECT, "object": "mug"}, "object"),
    ("/select", {**SELECT, "robot": "robots/panda.toml"}, "robot"),
    ("/select", {**SELECT, "clusters": ["blade"]}, "clusters"),
    ("/select", {**SELECT, "n": 0}, "n"),
    ("/select", {**SELECT, "candidates": 100000}, "candidates"),
    ("/select", {**SELECT, "floor": 0.0}, "floor"),
    ("/select", {**SELECT, "table": "low"}, "table"),
    ("/select", {**SELECT, "seed": -1}, "seed"),
    ("/select", {**SELECT, "seed": 2**64}, "seed"),
    ("/select", {**SELECT, "q0": [0.0, 0.1]}, "q0"),
    ("/select", {**SELECT, "q0": [9.0] * 7}, "q0"),
    ("/select", {**SELECT, "q_current": [9.0] * 7}, "q_current"),  # the 0.1 name
    ("/select", {**SELECT, "base": [0, 0, 0, 0, 0, 0, 0]}, "base"),
    ("/sample", {"object": "hammer", "n": 0}, "n"),
    ("/sample", {"n": 3}, "object"),
    ("/classify", {"object": "hammer", "poses": [[0, 0, 0, 1, 0, 0]]}, "poses"),
    ("/classify", {"object": "hammer", "poses": [[0, 0, 0, 0, 0, 0, 0]]}, "poses"),
    ("/reach", {}, "target"),
    ("/reach", {"target": [0.5, 0, 0.3, 1, 0, 0, 0], "rate": 1e9}, "rate"),
    ("/reach", {"target": [0.5, 0, 0.3, 1, 0, 0, 0], "q0": [0.0] * 3}, "q0"),
    ("/scene", {"obstacles": [{"kind": "teapot", "pose": [0, 0, 0, 1, 0, 0, 0]}]},
     "obstacles[0].kind"),
    ("/scene", {"obstacles": [{"kind": "cylinder", "pose": [0, 0, 0, 1, 0, 0, 0],
                               "radius": 0.1}]}, "obstacles[0].length"),
])
def test_bad_input_is_422_naming_the_field(server, path, body, field):
    st, doc, headers = raw(server.url, "POST", path, body)
    assert st == 422, doc
    assert doc["field"] == field and field in doc["error"], doc
    assert doc["request_id"] == headers["X-Request-ID"]


def test_bad_json_wrong_type_path_and_method_are_4xx(server):
    assert raw(server.url, "POST", "/select", data=b'{"object": ')[0] == 422
    assert raw(server.url, "POST", "/select", data=b"[]")[0] == 422
    assert raw(server.url, "POST", "/select", data=b'{"object_pose": [NaN, 0, 0, 1, 0, 0, 0]}'
               )[0] == 422
    assert raw(server.url, "POST", "/sample", data=b"n=3",
               headers={"Content-Type": "application/x-www-form-urlencoded"})[0] == 422
    assert raw(server.url, "GET", "/nope")[0] == 404
    assert raw(server.url, "GET", "/select")[0] == 405
    assert raw(server.url, "GET", "/objects/mug/clusters")[0] == 422


def test_a_body_over_the_limit_is_413(server):
    big = b'{"object": "hammer", "poses": [' + b"[0,0,0,1,0,0,0]," * 80_000 + b"[0,0,0,1,0,0,0]]}"
    assert len(big) > 1 << 20
    st, doc, _ = raw(server.url, "POST", "/classify", data=big)
    assert st == 413 and "limit" in doc["error"]
    with pytest.raises(ServiceInputError):
        Client(server.url, token=TOKEN).classify(np.tile([0, 0, 0, 1, 0, 0, 0.0], (40_000, 1)),
                                                 "hammer")
    assert raw(server.url, "GET", "/health")[0] == 200


def test_the_token_is_required(server):
    for token in (None, "wrong-token", TOKEN + "x"):
        st, doc, headers = raw(server.url, "GET", "/objects", token=token)
        assert st == 401 and headers["WWW-Authenticate"] == "Bearer", token
        st, _, _ = raw(server.url, "POST", "/select", SELECT, token=token)
        assert st == 401
    with pytest.raises(ServiceError) as e:
        Client(server.url, token="wrong").objects()
    assert e.value.status == 401 and not isinstance(e.value, InputError)
    assert raw(server.url, "GET", "/objects")[0] == 200


def test_malformed_requests_leave_the_server_up(server):
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        from serve import Conn, malformed_corpus
    finally:
        sys.path.pop(0)
    host, port = server.url.removeprefix("http://").rsplit(":", 1)
    c = Conn(host, int(port))
    codes = [c.call(m, p, raw=r, headers={"Authorization": f"Bearer {TOKEN}", **(h or {})})[0]
             for m, p, r, h in malformed_corpus(120, np.random.default_rng(7))]
    assert all(400 <= s < 500 for s in codes), sorted(set(codes))
    assert raw(server.url, "GET", "/health")[0] == 200 and server.proc.poll() is None


def test_internal_failures_become_500_with_a_request_id(caplog):
    from graspplan.serve.app import _answer
    from graspplan.serve.workers import call

    class Broken:
        def select(self, req, scene):
            raise ZeroDivisionError("boom")

    out = call(Broken(), "select", {}, None)
    assert out[0] == "error" and "ZeroDivisionError" in out[1]
    with caplog.at_level("ERROR", logger="graspplan.serve"):
        resp = _answer(out, "abc123")
    assert resp.status_code == 500
    assert "abc123" in caplog.text and "ZeroDivisionError: boom" in caplog.text  # logged
    body = json.loads(resp.body)
    assert body["request_id"] == "abc123" and "boom" not in body["error"]


def test_concurrent_clients_get_the_sequential_answers(client):
    seeds = list(range(8))
    ref = {s: client.select(POSE, obj="hammer", table=0.0, n=2, seed=s, candidates=8)
           for s in seeds}
    got: dict = {}

    def one(s):
        c = Client(client.url, token=TOKEN)
        got[s] = [c.select(POSE, obj="hammer", table=0.0, n=2, seed=s, candidates=8)
                  for _ in range(2)]

    threads = [threading.Thread(target=one, args=(s,)) for s in seeds]
    for t in threads:
        t.start()
    for t in threads:
        t.join(300)
    for s in seeds:
        assert len(got[s]) == 2
        for doc in got[s]:
            assert doc["candidates"] == ref[s]["candidates"], s
    assert sum(len(r["candidates"]) for r in ref.values()) > 0  # not all empty


# ------------------------------------------------------------------------------ the command
def _workers(pid: int) -> list[int]:
    """The pool's worker processes below ``pid`` (not multiprocessing's resource tracker)."""
    out = []
    for k in _descendants(pid):
        try:
            cmd = Path(f"/proc/{k}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmd and b"resource_tracker" not in cmd:
            out.append(k)
    return sorted(out)


def test_a_dead_worker_and_sigterm_leave_nothing_behind():
    s = Server("--robot", "panda", "--workers", "2")
    try:
        workers = _workers(s.proc.pid)
        assert len(workers) == 2
        c = Client(s.url)
        assert "candidates" in c.select(POSE, obj="hammer", table=0.0, n=1, candidates=2)
        os.kill(workers[0], signal.SIGKILL)  # a crash in native code, say
        statuses = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            st, doc, _ = raw(s.url, "POST", "/select", {**SELECT, "candidates": 2}, token=None)
            statuses.append(st)
            if st == 200:
                break
            assert st == 500 and doc["request_id"], doc
        assert statuses[-1] == 200 and s.proc.poll() is None  # answered again, still up
        new = _workers(s.proc.pid)
        assert workers[0] not in new
    except BaseException:
        s.stop()
        raise
    kids = _descendants(s.proc.pid)
    assert len(kids) >= 2  # the (new) workers and multiprocessing's helper
    assert Client(s.url).health()["workers"] == 2
    assert s.stop() == 0  # SIGTERM: a graceful stop, exit code 0
    deadline = time.monotonic() + 30
    while any(_alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [k for k in kids if _alive(k)]
    with pytest.raises(ServiceError):
        Client(s.url, timeout=5).health()


def test_json_prints_one_line_a_script_can_use():
    s = Server("--robot", "panda", "--workers", "0", "--json")
    try:
        r = s.ready
        assert r is not None and r["status"] == "listening"
        assert r["pid"] == s.proc.pid and r["host"] == "127.0.0.1" and 0 < r["port"] < 65536
        assert r["url"] == f"http://127.0.0.1:{r['port']}" and r["docs"] == r["url"] + "/docs"
        assert r["workers"] == 0 and r["concurrency"] == "threads"
        assert Client(r["url"]).health()["status"] == "ok"  # the address it printed answers
        assert raw(r["url"], "GET", "/openapi.json", token=None)[0] == 200
    finally:
        assert s.stop() == 0
    assert s.proc.stdout.read() == ""  # that one line, nothing else on stdout


def test_threads_mode_answers_too():
    s = Server("--robot", "panda", "--workers", "0", env={"GRASPPLAN_TOKEN": TOKEN})
    try:
        c = Client(s.url, token=TOKEN)
        assert c.health()["workers"] >= 1 and c.health()["concurrency"] == "threads"
        assert c.select(POSE, obj="hammer", table=0.0, n=1, candidates=4)["candidates"]
        assert raw(s.url, "GET", "/objects", token=None)[0] == 401  # the token from the env
    finally:
        assert s.stop() == 0


def _cli(*args, env=None):
    e = {k: v for k, v in os.environ.items() if k != "GRASPPLAN_TOKEN"}
    return subprocess.run([sys.executable, "-m", "graspplan", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, env={**e, **(env or {})})


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _nothing_listens(port: int) -> bool:
    import socket

    with socket.socket() as s:
        s.settimeout(5)
        return s.connect_ex(("127.0.0.1", port)) != 0


def test_another_host_needs_a_token():
    port = _free_port()
    r = _cli("serve", "--host", "0.0.0.0", "--port", str(port))  # refused before binding
    assert r.returncode == 2 and r.stdout == ""
    assert "WARNING: binding 0.0.0.0" in r.stderr, r.stderr
    assert "--host 0.0.0.0 is not a loopback address" in r.stderr
    assert "--token TOKEN or $GRASPPLAN_TOKEN" in r.stderr
    assert _nothing_listens(port)


def test_a_missing_extra_says_how_to_install_it():
    port = _free_port()
    code = ("import sys; sys.modules['fastapi'] = None\n"
            f"from graspplan.cli import main\nraise SystemExit(main(['serve', '--port', "
            f"'{port}']))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr
    assert "needs FastAPI and uvicorn (fastapi is missing)" in r.stderr, r.stderr
    assert "pip install 'graspplan[serve]'" in r.stderr
    assert _nothing_listens(port)  # refused before binding the port


def test_the_command_line_does_not_import_fastapi():
    code = ("import sys, json\nfrom graspplan.cli import build_parser\n"
            "p = build_parser()\n"
            "print(json.dumps({'serve': 'serve' in p.format_help(), 'loaded': sorted(m for m in "
            "('fastapi', 'uvicorn', 'pydantic', 'starlette') if m in sys.modules)}))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    # the parser has the serve command, yet none of the service's libraries is loaded
    assert json.loads(r.stdout) == {"serve": True, "loaded": []}


def test_the_client_example_runs():
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "07_client.py")], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "best grasp" in r.stdout and "converged: True" in r.stdout


def test_the_guard_answers_500_when_the_app_itself_fails(caplog):
    """The last resort: an exception escaping the app becomes a logged 500, not a crash."""
    import asyncio

    from graspplan.serve.app import _Guard

    async def broken_app(scope, receive, send):
        await receive()
        raise RuntimeError("app bug")

    sent = []

    async def receive():
        return {"type": "http.request", "body": b"{}", "more_body": False}

    async def send(msg):
        sent.append(msg)

    scope = {"type": "http", "method": "POST", "path": "/select", "headers": []}
    with caplog.at_level("ERROR", logger="graspplan.serve"):
        asyncio.run(_Guard(broken_app, token=None, max_body=1024)(scope, receive, send))
    start = next(m for m in sent if m["type"] == "http.response.start")
    body = json.loads(b"".join(m.get("body", b"") for m in sent if m["type"] ==
                               "http.response.body"))
    rid = scope["state"]["request_id"]
    assert start["status"] == 500 and body["request_id"] == rid
    assert (b"x-request-id", rid.encode()) in start["headers"]
    assert rid in caplog.text and "RuntimeError: app bug" in caplog.text


def test_a_bad_scene_file_is_refused_naming_the_key(tmp_path):
    bad = tmp_path / "scene.toml"
    bad.write_text('[[box]]\npose = [0.5, 0, 0.2, 1, 0, 0, 0]\nsize = [0.1, 0.1]\n')
    r = _cli("serve", "--port", "0", "--robot", "panda", "--scene", str(bad))
    assert r.returncode == 2 and str(bad) in r.stderr and "box[0].size" in r.stderr, r.stderr
    bad.write_text('tabel = 0.0\n')
    r = _cli("serve", "--port", "0", "--robot", "panda", "--scene", str(bad))
    assert r.returncode == 2 and "tabel" in r.stderr, r.stderr
