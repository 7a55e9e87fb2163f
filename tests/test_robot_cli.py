"""``graspplan fk / ik / reach`` end to end, and their bad-input messages (exit code 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from cli_helpers import run as _run

from graspplan.robot import available_robots, load_robot

HOME = "0 -0.785398 0 -2.356194 0 1.570796 0.785398"


def test_fk_json_and_text(capsys):
    rc, out, _ = _run(capsys, "fk", "--robot", "panda", "--q", HOME, "--json")
    assert rc == 0
    d = json.loads(out)
    r = load_robot("panda")
    np.testing.assert_allclose(d["pose"], r.fk(np.array(HOME.split(), float)), atol=1e-12)
    assert d["quaternion_order"] == "wxyz" and d["within_limits"] is True
    rc, out, _ = _run(capsys, "fk", "--robot", "panda", "--q", HOME.replace(" ", ","))
    assert rc == 0 and "x y z qw qx qy qz" in out


def test_ik_then_fk_roundtrip(capsys):
    target = "0.45 0.1 0.35 0 1 0 0"
    rc, out, _ = _run(capsys, "ik", "--robot", "panda", "--target", target, "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["success"] is True and d["position_error"] <= 1e-3
    rc, out, _ = _run(capsys, "fk", "--robot", "panda", "--q", " ".join(map(str, d["q"])),
                      "--json")
    np.testing.assert_allclose(json.loads(out)["pose"][:3], [0.45, 0.1, 0.35], atol=1e-3)
    rc, out, _ = _run(capsys, "ik", "--robot", "panda", "--target", target)
    assert rc == 0 and "success" in out and "iterations" in out


def test_ik_failure_exit_1(capsys):
    rc, out, _ = _run(capsys, "ik", "--robot", "ur5", "--target", "3 0 0 1 0 0 0", "--json",
                      "--time-budget", "0.01")
    assert rc == 1
    assert json.loads(out)["success"] is False


def test_reach_json(capsys):
    rc, out, _ = _run(capsys, "reach", "--robot", "panda", "--target", "0.5 0.1 0.3 0 1 0 0",
                      "--json", "--trajectory")
    assert rc == 0
    d = json.loads(out)
    for key in ("converged", "reason", "position_error", "orientation_error", "duration",
                "peak_velocity_ratio", "min_limit_margin", "ticks", "tick_time_median_us",
                "tick_time_p99_us", "q_final", "qs", "ts"):
        assert key in d, key
    assert d["converged"] is True and len(d["q_final"]) == 7


def test_reach_text_and_unreachable(capsys):
    rc, out, _ = _run(capsys, "reach", "--robot", "ur5", "--target", "0.4 0.2 0.3 0 1 0 0",
                      "--rate", "250")
    assert rc == 0 and "converged" in out and "tick" in out
    rc, out, _ = _run(capsys, "reach", "--robot", "xarm7", "--target", "2 0 0 1 0 0 0",
                      "--json")
    assert rc == 1
    d = json.loads(out)
    assert d["converged"] is False and "unreachable" in d["reason"]


@pytest.mark.parametrize(
    "argv, match",
    [
        (["fk", "--robot", "kuka", "--q", "0"],
         "available robots: " + ", ".join(available_robots())),
        (["fk", "--robot", "panda", "--q", "0 1 2"], "panda has 7 joints"),
        (["fk", "--robot", "panda", "--q", "0 a 2"], "not a number"),
        (["ik", "--robot", "panda", "--target", "0.5 0.1 0.3 0 1 0"], "expected 7 numbers"),
        (["ik", "--robot", "panda", "--target", "0.5 0.1 0.3 0 1.1 0 0"], "norm 1.1"),
        (["ik", "--robot", "panda", "--target", "0.5 0.1 0.3 0 1 0 0", "--q0", "0 0 0 0 0 0 0"],
         "outside its limits"),
        (["reach", "--robot", "panda", "--target", "0.5 0.1 nan 0 1 0 0"], "NaN"),
        (["reach", "--robot", "panda", "--target", "0.5 0.1 0.3 0 1 0 0", "--q0",
          "0 0 0 0 0 0 0"], "panda_joint4"),
        (["reach", "--robot", "panda"], "needs a target"),
        (["reach", "--robot", "panda", "--target", "0.5 0.1 0.3 0 1 0 0", "--rate", "0"],
         "--rate"),
    ],
)
def test_bad_input_exit_2(capsys, argv, match):
    rc, out, err = _run(capsys, *argv)
    assert rc == 2
    assert match in err
    assert out == ""


def test_console_script_entry_point():
    """The installed module entry point, in a fresh interpreter."""
    p = subprocess.run([sys.executable, "-m", "graspplan", "fk", "--robot", "nope", "--q", "0"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "available robots" in p.stderr
