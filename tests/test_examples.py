"""Every example runs (small settings) and prints what it promises."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ACRONYM = ROOT.parent / "shared" / "data" / "acronym"

CASES = [
    ("01_learn_menu.py", ["--quick"], "selected"),
    ("02_query_menu.py", [], "classified as 'none'"),
    ("03_select_grasp.py", [], "reachable; best score"),
    ("04_reach.py", [], "converged: True"),
    ("05_acronym_menu.py", ["--quick"], "successful grasps"),
    ("06_reachability_study.py", ["--quick"], "menu-weighted reachable fraction"),
]


@pytest.mark.parametrize("script, args, expect", CASES, ids=[c[0] for c in CASES])
def test_example_runs(script, args, expect, tmp_path):
    if script.startswith("05") and not any(ACRONYM.glob("*.h5")):
        pytest.fail(f"the ACRONYM sample is missing from {ACRONYM}")
    env_cwd = tmp_path if script.startswith("01") else ROOT  # 01 writes a model file
    cmd = [sys.executable, str(ROOT / "examples" / script), *args]
    r = subprocess.run(cmd, cwd=env_cwd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert expect in r.stdout


def test_examples_are_listed():
    readme = (ROOT / "examples" / "README.md").read_text()
    for script, _, _ in CASES:
        assert script in readme
