"""Every example runs (small settings) from an empty folder and prints what it promises."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

CASES = [
    ("01_learn_menu.py", ["model.json", "--quick"], "selected"),
    ("02_query_menu.py", [], "classified as 'none': outside every grasp"),
    ("03_select_grasp.py", [], "reachable; best score"),
    ("04_reach.py", [], "converged: True"),
    ("05_acronym_menu.py", ["--quick"], "successful grasps"),
    ("06_reachability_study.py", ["--quick"], "menu-weighted reachable fraction"),
    ("08_custom_limit.py", [], "cap held at every tick: True"),
]


def _run(script, args, cwd, env=None):
    cmd = [sys.executable, str(ROOT / "examples" / script), *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600, env=env)


@pytest.mark.parametrize("script, args, expect", CASES, ids=[c[0] for c in CASES])
def test_example_runs(script, args, expect, tmp_path, request):
    if script.startswith("05"):
        args = [str(request.getfixturevalue("acronym_sample")), *args]
    before = sorted(p.name for p in ROOT.iterdir())
    r = _run(script, args, tmp_path)  # an empty folder: nothing may depend on the cwd
    assert r.returncode == 0, r.stderr[-2000:]
    assert expect in r.stdout
    assert sorted(p.name for p in ROOT.iterdir()) == before, "wrote into the repository"
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == (["model.json"] if script.startswith("01") else []), written


def test_example_01_defaults_to_a_temporary_folder(tmp_path):
    r = _run("01_learn_menu.py", ["--quick"], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    out = Path(r.stdout.strip().splitlines()[-1].removeprefix("wrote "))
    assert out.is_file() and out.name == "hammer.json"
    assert ROOT not in out.parents and tmp_path not in out.parents
    out.unlink()
    out.parent.rmdir()


def test_example_05_without_data_says_how_to_get_it(tmp_path):
    import os

    env = {k: v for k, v in os.environ.items() if k != "GRASPPLAN_ACRONYM"}
    env["GRASPPLAN_ACRONYM"] = str(tmp_path)  # an empty folder: no sample
    r = _run("05_acronym_menu.py", ["--quick"], tmp_path, env)
    assert r.returncode == 2 and "GRASPPLAN_ACRONYM" in r.stderr and "Traceback" not in r.stderr
    del env["GRASPPLAN_ACRONYM"]
    r = _run("05_acronym_menu.py", [str(tmp_path / "missing.h5")], tmp_path, env)
    assert r.returncode == 2 and "missing.h5" in r.stderr and "Traceback" not in r.stderr


def test_examples_are_listed():
    readme = (ROOT / "examples" / "README.md").read_text()
    for script, _, _ in CASES:
        assert script in readme
