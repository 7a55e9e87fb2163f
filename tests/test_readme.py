"""The README's Python snippet runs as written, saved as a script in an empty folder."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _snippet() -> str:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1, "the README should hold one python snippet"
    return blocks[0]


def test_snippet_imports_from_graspplan_only():
    imports = re.findall(r"^\s*(?:from|import)\s+([\w.]+)", _snippet(), re.M)
    assert set(imports) <= {"numpy", "graspplan"}, imports


@pytest.mark.slow
def test_snippet_runs_as_a_script(tmp_path):
    """No __main__ guard, run from a folder holding only the demonstrations it reads."""
    r = subprocess.run([sys.executable, "-m", "graspplan", "demos", "simulate", "hammer",
                        "-o", "hammer_demos.csv"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    script = tmp_path / "snippet.py"
    script.write_text(_snippet(), encoding="utf-8")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.strip().splitlines()
    converged, clearance = lines[-1].split()
    assert converged == "True" and float(clearance) > 0  # the reach converged, nothing touched
    assert "'handle'" in lines[-2] and "'none'" in lines[-2]  # the two observed poses
    assert (tmp_path / "hammer.json").is_file()
