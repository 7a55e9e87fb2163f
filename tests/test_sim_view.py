"""``graspplan view --verify``: the physics trial animated; the trial's recording."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("meshcat")

from graspplan.cli import main  # noqa: E402
from graspplan.sim import Physical, build_world, hand_model, object_from_geometry, run_trial  # noqa: E402,E501


def test_a_trial_records_every_phase():
    obj = object_from_geometry([{"shape": "box", "size": [0.03] * 3}], Physical(mass=0.1))
    w = build_world(hand_model("panda"), obj)
    frames: list = []
    r = run_trial(w, [0, 0, 0, 1, 0, 0, 0], record=frames, record_every=20)
    assert r.firm
    assert {f[1] for f in frames} == {"close", "settle", "lift", "shake", "swing", "hold"}
    assert all(len(p) == 7 for f in frames for p in f[2:])
    assert frames[-1][2][2] == pytest.approx(0.10, abs=2e-3)  # the hand was lifted 10 cm
    again = run_trial(w, [0, 0, 0, 1, 0, 0, 0])
    assert again == r  # recording does not change the trial


def test_view_verify_writes_an_animated_page(tmp_path, capsys):
    out = tmp_path / "v.html"
    rc = main(["view", "hammer", "--robot", "panda", "--table", "0", "--verify", "--no-serve",
               "--html", str(out), "--json"])
    text, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(text)
    assert {"holds", "firm", "cluster", "lost_phase"} <= set(d["verified"])
    html = out.read_text()
    assert "physics" in html and "animation" in html.lower()


def test_view_verify_needs_a_robot(tmp_path, capsys):
    rc = main(["view", "hammer", "--verify", "--no-serve", "--html", str(tmp_path / "v.html")])
    _, err = capsys.readouterr()
    assert rc == 2 and "--robot" in err
