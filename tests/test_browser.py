"""`graspplan demo` end to end, and its page opened in a real (headless) Chromium.

Needs Debian's chromium and Python playwright (a test dependency). Without chromium the page
test is skipped with a message saying how to install it (``sudo apt-get install chromium``, or
``make browser`` as root); with ``GRASPPLAN_REQUIRE_DATA=1`` (``.ci/run``, which installs it
first when root) a missing chromium is a failure. ``GRASPPLAN_UPDATE_SCREENSHOT=1`` copies its
screenshot to ``docs/demo.png`` (the README's picture).
"""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import REQUIRE_DATA_ENV, chromium_or_skip

from graspplan.cli import main

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
         "--disable-background-networking"]


@pytest.fixture(scope="module")
def demo_page(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    html = out / "demo.html"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["demo", "--no-serve", "--html", str(html), "--json"])
    report = json.loads(buf.getvalue())
    return rc, report, html


def test_demo_reaches_the_handle(demo_page):
    rc, rep, html = demo_page
    assert rc == 0, rep
    assert rep["cluster"] == "handle" and rep["converged"]
    assert rep["position_error_mm"] < 1.0 and rep["orientation_error_deg"] < 1.0
    assert rep["girdle_angle_deg"] is not None
    assert html.exists()


#: The largest static demo page [bytes] (it was 15 MB with the robot's meshes sent whole).
MAX_PAGE_BYTES = 3_000_000
#: URLs a page may contain without loading them: XML namespace names (three.js's createElementNS).
NAMESPACES = ("http://www.w3.org/",)


def test_the_demo_page_is_small_and_loads_nothing_from_the_network(demo_page):
    import re

    _, _, html = demo_page
    size = html.stat().st_size
    assert 300_000 < size <= MAX_PAGE_BYTES, size  # meshcat's viewer (0.85 MB) and the scene
    text = html.read_text()
    urls = set(re.findall(r"""https?://[^\s"'<>()]+""", text))
    assert all(u.startswith(NAMESPACES) for u in urls), sorted(urls)
    # the robot is drawn: each of its 11 visual meshes once, as light triangle meshes
    robot = [c for c in page_commands(text) if c["type"] == "set_object"
             and c["path"].startswith("/meshcat/robot/")]
    assert len(robot) == len({c["path"] for c in robot}) == 11


def test_page_in_chromium(demo_page, tmp_path):
    from playwright.sync_api import sync_playwright

    chromium = chromium_or_skip(os.environ)
    _, rep, html = demo_page
    from graspplan.model import load_model

    n_clusters = len(load_model(rep["model"]).clusters)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1000, "height": 700})
            fetched: list[str] = []  # offline: every request is the file itself or a data: URL
            page.on("request", lambda r: fetched.append(r.url))
            page.route("http*://**/*", lambda route: route.abort())
            page.goto(html.as_uri())
            page.wait_for_function(
                "() => typeof viewer !== 'undefined' && viewer.scene.getObjectByName('robot')",
                timeout=120_000)
            page.wait_for_timeout(3000)  # the reach animation plays out
            info = page.evaluate("""() => {
                const names = []; let meshes = 0;
                viewer.scene.traverse(o => { if (o.isMesh) meshes++; names.push(o.name); });
                const clusters = viewer.scene.getObjectByName('clusters');
                const box = obj => {  // world bounds of an object's meshes (no THREE global)
                    obj.updateMatrixWorld(true);
                    const mn = [Infinity, Infinity, Infinity], mx = [-Infinity, -Infinity,
                                                                    -Infinity];
                    obj.traverse(o => { if (!o.isMesh) return;
                        o.geometry.computeBoundingBox();
                        const b = o.geometry.boundingBox.clone().applyMatrix4(o.matrixWorld);
                        const lo = b.min.toArray(), hi = b.max.toArray();
                        for (let i = 0; i < 3; i++) { mn[i] = Math.min(mn[i], lo[i]);
                                                      mx[i] = Math.max(mx[i], hi[i]); } });
                    return {min: mn, max: mx}; };
                const table = viewer.scene.getObjectByName('table');
                const base = viewer.scene.getObjectByName('panda_link0_0');
                const grid = viewer.scene.getObjectByName('Grid');
                return {names, meshes, clusters: clusters ? clusters.children.map(c => ({
                    name: c.name, parts: c.children.map(p => p.name)})) : [],
                    table: table ? box(table) : null, base: base ? box(base) : null,
                    grid_visible: grid ? grid.visible : null};
            }""")
            shot = tmp_path / "demo.png"
            page.screenshot(path=str(shot))
        finally:
            browser.close()
    assert [u for u in fetched if not u.startswith(("data:", "file:", "blob:"))] == []
    names = set(info["names"])
    links = {n for n in names if n.startswith("panda_link")}
    assert len(links) >= 8 and "panda_hand_0" in names and "panda_leftfinger_0" in names
    assert info["meshes"] >= 10
    assert len(info["clusters"]) == n_clusters
    for c in info["clusters"]:
        assert "ellipsoid" in c["parts"] and "orientation" in c["parts"]
    assert {"object", "target", "trajectory", "candidates", "obstacles", "block"} <= names
    assert rep["planner"] == "RRTConnect" and rep["obstacles"] == ["block"]
    assert rep["min_clearance_mm"] > 0
    # the robot stands on the table: the table's top is the base's bottom, under all of it
    # (three.js is y-up: meshcat's world z is the page's y, its x and y the page's x and -z)
    table, base = info["table"], info["base"]
    assert table is not None and base is not None, "no table or robot base in the page"
    assert abs(table["max"][1] - 0.0) < 1e-3 and abs(base["min"][1] - table["max"][1]) < 0.01
    for i in (0, 2):
        assert table["min"][i] < base["min"][i] and base["max"][i] < table["max"][i]
    assert info["grid_visible"] is False  # no grid floating above or below the table
    # the screenshot is not blank: many distinct colours and real contrast
    from PIL import Image

    img = np.asarray(Image.open(shot).convert("RGB")).astype(float)
    assert img.std() > 20 and len(np.unique(img.reshape(-1, 3), axis=0)) > 500
    if os.environ.get("GRASPPLAN_UPDATE_SCREENSHOT"):  # refresh the README's screenshot
        shutil.copy(shot, Path(__file__).resolve().parents[1] / "docs" / "demo.png")


def test_a_missing_chromium_skips_saying_how_to_install_it_and_fails_under_ci(tmp_path):
    nowhere = [str(tmp_path / "chromium")]
    with pytest.raises(pytest.skip.Exception, match="sudo apt-get install chromium"):
        chromium_or_skip({}, nowhere, which=lambda name: None)
    with pytest.raises(pytest.fail.Exception, match=f"{REQUIRE_DATA_ENV}=1 requires it"):
        chromium_or_skip({REQUIRE_DATA_ENV: "1"}, nowhere, which=lambda name: None)
    exe = tmp_path / "chromium"
    exe.write_text("#!/bin/sh\n")
    exe.chmod(0o755)
    assert chromium_or_skip({REQUIRE_DATA_ENV: "1"}, [str(exe)]) == str(exe)
    elsewhere = [str(tmp_path / "no" / "chromium")]
    assert chromium_or_skip({}, elsewhere, which=lambda name: "/opt/x/" + name) == "/opt/x/chromium"


# ------------------------------------------------------------------ the light meshes of the page
def _visual_files(robot_name: str) -> list[str]:
    import pinocchio as pin

    from graspplan.robot import load_robot

    r = load_robot(robot_name)
    _, visual = pin.buildModelsFromUrdf(str(r.urdf_path), package_dirs=r.package_dirs,
                                        geometry_types=pin.GeometryType.VISUAL)
    return [g.meshPath for g in visual.geometryObjects if g.meshPath]


ROBOT_DAES = sorted({f for r in ("panda", "ur5", "z1", "kinova_jaco2") for f in _visual_files(r)
                     if f.lower().endswith(".dae")})


def test_the_collada_reader_reads_what_assimp_reads():
    """Every robot's Collada file: the triangles and bounds coal (assimp) reads."""
    from graspplan.sim.mesh import read_mesh
    from graspplan.viz.meshes import read_visual_mesh

    assert len(ROBOT_DAES) > 30
    for f in ROBOT_DAES:
        m = read_visual_mesh(f)
        v, t = read_mesh(f)
        assert abs(m.n_faces - len(t)) <= max(5, len(t) // 1000), (f, m.n_faces, len(t))
        np.testing.assert_allclose(m.vertices.min(axis=0), v.min(axis=0), atol=1e-6, err_msg=f)
        np.testing.assert_allclose(m.vertices.max(axis=0), v.max(axis=0), atol=1e-6, err_msg=f)


DAE = """<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
 <asset><unit meter="0.5"/><up_axis>Z_UP</up_axis></asset>
 <library_effects>
  <effect id="red-fx"><profile_COMMON><technique sid="t"><phong>
   <diffuse><color>1 0 0 1</color></diffuse></phong></technique></profile_COMMON></effect>
  <effect id="blue-fx"><profile_COMMON><technique sid="t"><phong>
   <diffuse><color>0 0 1 1</color></diffuse></phong></technique></profile_COMMON></effect>
 </library_effects>
 <library_materials>
  <material id="red"><instance_effect url="#red-fx"/></material>
  <material id="blue"><instance_effect url="#blue-fx"/></material>
 </library_materials>
 <library_geometries><geometry id="g"><mesh>
  <source id="pos"><float_array count="15">0 0 0 1 0 0 1 1 0 0 1 0 2 0 0</float_array>
   <technique_common><accessor source="#pos-a" count="5" stride="3"/></technique_common></source>
  <vertices id="v"><input semantic="POSITION" source="#pos"/></vertices>
  <triangles material="m1" count="1"><input semantic="VERTEX" source="#v" offset="0"/>
   <p>1 4 2</p></triangles>
  <polylist material="m2" count="1"><input semantic="VERTEX" source="#v" offset="0"/>
   <vcount>4</vcount><p>0 1 2 3</p></polylist>
 </mesh></geometry></library_geometries>
 <library_visual_scenes><visual_scene id="s">
  <node id="n"><translate>0 0 2</translate>
   <instance_geometry url="#g"><bind_material><technique_common>
    <instance_material symbol="m1" target="#red"/><instance_material symbol="m2" target="#blue"/>
   </technique_common></bind_material></instance_geometry></node>
 </visual_scene></library_visual_scenes>
</COLLADA>
"""


def test_collada_parts_get_their_node_transform_unit_and_material_colour(tmp_path):
    from graspplan.viz.meshes import read_collada

    f = tmp_path / "m.dae"
    f.write_text(DAE)
    (v1, f1, c1), (v2, f2, c2) = read_collada(f)
    assert c1 == (1.0, 0.0, 0.0) and c2 == (0.0, 0.0, 1.0)
    # the triangle 1 4 2 (its own vertices), lifted by the node's z 2, in metres (x 0.5)
    np.testing.assert_allclose(v1[f1[0]], 0.5 * np.array([[1, 0, 2], [2, 0, 2], [1, 1, 2]]))
    assert len(f2) == 2  # the quad as a fan of two triangles
    np.testing.assert_allclose(v2[:, 2], 1.0)
    np.testing.assert_allclose(sorted(map(tuple, v2)), 0.5 * np.array(
        [[0, 0, 2], [0, 1, 2], [1, 0, 2], [1, 1, 2]]))


def test_vertex_clustering_merges_within_a_cell_and_never_across_materials():
    from graspplan.viz.meshes import cluster_vertices

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1.01, 0.0, 0], [0.0, 1.01, 0], [1, 1, 0.0]])
    f = np.array([[0, 1, 2], [3, 5, 4]])
    same = np.zeros(6, int)
    out_v, out_f, inv = cluster_vertices(v, f, same, cell=0.5)
    assert inv[1] == inv[3] and inv[2] == inv[4] and len(out_v) == 4
    np.testing.assert_allclose(out_v[inv[1]], [1.005, 0, 0])  # the mean of the two
    assert out_f.tolist() == [[inv[0], inv[1], inv[2]], [inv[1], inv[5], inv[2]]]
    apart = np.array([0, 0, 0, 1, 1, 1])  # two materials: nothing merges
    out_v, out_f, _ = cluster_vertices(v, f, apart, cell=0.5)
    assert len(out_v) == 6 and len(out_f) == 2
    out_v, out_f, _ = cluster_vertices(v, f, same, cell=10.0)  # one cell: every face collapses
    assert len(out_v) == 1 and len(out_f) == 0


def test_decimated_links_keep_their_shape_and_colours():
    from graspplan.viz.meshes import MAX_FACES, decimate, read_visual_mesh

    for f in _visual_files("panda"):
        full = read_visual_mesh(f)
        light = decimate(full)
        assert light.n_faces <= MAX_FACES and light.n_faces >= min(full.n_faces, MAX_FACES // 2)
        assert light.faces.max() < len(light.vertices) == len(light.colors)
        np.testing.assert_allclose(light.vertices.min(axis=0), full.vertices.min(axis=0),
                                   atol=2e-3, err_msg=f)  # within 2 mm of the link's bounds
        np.testing.assert_allclose(light.vertices.max(axis=0), full.vertices.max(axis=0),
                                   atol=2e-3, err_msg=f)
        colours = {tuple(c) for c in full.colors}
        assert {tuple(c) for c in light.colors} == colours, f  # no colour lost or blended


def test_each_mesh_file_is_read_once_however_many_robots_are_drawn(monkeypatch):
    import graspplan.viz.meshes as meshes
    from graspplan.robot import load_robot
    from graspplan.viz.meshcat import Scene

    meshes.light_visual_mesh.cache_clear()
    reads: list[str] = []
    real = meshes.read_visual_mesh

    def counted(path, *args, **kwargs):
        reads.append(str(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(meshes, "read_visual_mesh", counted)
    robot = load_robot("panda")
    files = _visual_files("panda")
    for _ in range(2):
        with Scene() as scene:
            scene.add_robot(robot)
            page = scene.static_html()
    assert sorted(reads) == sorted(set(files)) and len(files) == 11  # 2 fingers, 1 file
    robot_objects = [c["object"] for c in page_commands(page) if c["type"] == "set_object"
                     and c["path"].startswith("/meshcat/robot/")]
    assert len(robot_objects) == 11 and len(page) < 2_500_000
    for o in robot_objects:  # triangles with vertex colours, no Collada text sent whole
        assert o["object"]["type"] == "Mesh" and o["materials"][0]["vertexColors"]
        assert [g["type"] for g in o["geometries"]] == ["BufferGeometry"]


def page_commands(html: str) -> list[dict]:
    """The meshcat commands a static page replays (its base64 msgpack data URLs), decoded."""
    import base64
    import re

    import umsgpack  # meshcat's own dependency

    return [umsgpack.unpackb(base64.b64decode(b)) for b in
            re.findall(r'fetch\("data:application/octet-binary;base64,([^"]*)"\)', html)]


@pytest.mark.parametrize("text, match", [
    ("<COLLADA><library_geometries>", "cannot read it as Collada"),
    (DAE.replace("<p>1 4 2</p>", "<p>1 4</p>").replace("<p>0 1 2 3</p>", "<p>0 1 2</p>"),
     "does not understand"),
    (DAE.replace('<instance_geometry url="#g">', '<instance_geometry url="#none">'),
     "no triangles"),
])
def test_a_bad_collada_file_is_an_error_naming_it(text, match, tmp_path):
    from graspplan.errors import InputError
    from graspplan.viz.meshes import read_collada

    f = tmp_path / "bad.dae"
    f.write_text(text)
    with pytest.raises(InputError, match=match) as e:
        read_collada(f)
    assert str(f) in str(e.value)
