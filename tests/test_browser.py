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
    # the robot is drawn: its links' meshes are in the page, decimated, each link once
    assert text.count("fetch(\"data:") >= 11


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
