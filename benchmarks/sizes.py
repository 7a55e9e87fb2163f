"""Set-up time at the size bounds of issue 22: a scene of N boxes, a model of K clusters.

Each figure is one wall-clock measurement of the command-line's own path (``select --json``,
in this process): loading the scene file, building the collision checker over the Panda's
links and the boxes, and answering one ``select -n 1``; likewise for a model of K clusters
(copies of the hammer's, renamed, with their weights renormalised). The boxes stand 2 m away
from the robot (they never touch it), so the time is the set-up's, not the search's.

Run: ``.venv/bin/python benchmarks/sizes.py [--boxes 1000] [--clusters 1000]``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
POSE = "0.5 0 0.1 1 0 0 0"


def boxes(n: int) -> str:
    """A scene TOML of ``n`` small boxes in a row 2 m beyond the robot."""
    return "".join(f"[[box]]\nsize = [0.01, 0.01, 0.01]\n"
                   f"pose = [{2 + 0.02 * (i % 100):.3f}, {0.02 * (i // 100):.3f}, 0.5, "
                   "1, 0, 0, 0]\n" for i in range(n))


def many_clusters(k: int) -> dict:
    """The hammer model with its clusters copied to ``k`` clusters (the first ones keep their
    names).
    """
    doc = json.loads((REPO / "models" / "hammer.json").read_text())
    base = doc["clusters"]
    cl = []
    for i in range(k):
        c = json.loads(json.dumps(base[i % len(base)]))
        c["name"] = c["name"] if i < len(base) else f"c{i}"
        c["weight"] = 1.0 / k
        cl.append(c)
    doc["clusters"] = cl
    doc["selection"]["max_clusters"] = max(k, doc["selection"]["max_clusters"])
    return doc


def timed_select(args: list[str]) -> tuple[float, int]:
    from graspplan.cli import main

    out, err = io.StringIO(), io.StringIO()
    t = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(args)
    if rc:
        print(err.getvalue().strip())
    return time.perf_counter() - t, rc


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--boxes", type=int, default=1000)
    ap.add_argument("--clusters", type=int, default=1000)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        warm, _ = timed_select(["select", str(REPO / "models" / "hammer.json"), "--robot",
                                "panda", "--object-pose", POSE, "-n", "1", "--json"])
        scene = d / "scene.toml"
        scene.write_text(boxes(a.boxes))
        from graspplan.scene import Scene

        t = time.perf_counter()
        Scene.load(scene)
        load = time.perf_counter() - t
        t_scene, rc1 = timed_select(["select", str(REPO / "models" / "hammer.json"), "--robot",
                                     "panda", "--object-pose", POSE, "-n", "1", "--json",
                                     "--scene", str(scene)])
        model = d / "many.json"
        model.write_text(json.dumps(many_clusters(a.clusters)))
        t_model, rc2 = timed_select(["select", str(model), "--robot", "panda",
                                     "--object-pose", POSE, "-n", "1", "--json",
                                     "--cluster", "handle"])
        base, _ = timed_select(["select", str(REPO / "models" / "hammer.json"), "--robot",
                                "panda", "--object-pose", POSE, "-n", "1", "--json",
                                "--cluster", "handle"])
    print(f"select -n 1, no scene (warm):              {base:7.2f} s (first call {warm:.2f} s)")
    print(f"{a.boxes} boxes: Scene.load                  {load:7.2f} s")
    print(f"{a.boxes} boxes: select -n 1 (exit {rc1})          {t_scene:7.2f} s")
    print(f"{a.clusters} clusters: select -n 1 (exit {rc2})       {t_model:7.2f} s")


if __name__ == "__main__":
    main()
