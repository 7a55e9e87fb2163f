"""Every model in ``models/`` loads, names its grasps, carries geometry, scores perfectly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from graspplan.learn.evaluation import score_model
from graspplan.model import girdle_free_axis, load_model
from graspplan.synthetic import OBJECTS, reference_model

MODELS = Path(__file__).resolve().parents[1] / "models"
EXPECTED = ["cylinder", "hammer", "heat_gun", "spray_bottle"]


def test_registry_lists_the_four_objects_sorted():
    names = sorted(p.stem for p in MODELS.glob("*.json"))
    assert names == EXPECTED == sorted(EXPECTED)
    assert list(OBJECTS) == EXPECTED
    assert (MODELS / "README.md").exists()


@pytest.mark.parametrize("name", EXPECTED)
def test_model_loads_and_matches_its_reference(name):
    m = load_model(MODELS / f"{name}.json")
    assert m.object == name
    ref = reference_model(name)
    assert sorted(m.names) == sorted(ref.names)  # clusters named after their grasps
    s = score_model(m, ref)
    assert (s.tp, s.fp, s.fn) == (len(ref.clusters), 0, 0)
    for c in m.clusters:  # the name belongs to the matching reference grasp
        assert c.orientation.type == ref.cluster(c.name).orientation.type
    assert m.selection["restarts"] == 80 and m.selection["max_clusters"] == 10
    assert m.selection["weight_ratio"] == 5.0
    geo = m.extra["geometry"]
    assert geo and all(g["shape"] in ("box", "cylinder", "sphere") for g in geo)
    for g in geo:
        assert len(g["pose"]) == 7
        assert abs(np.linalg.norm(g["pose"][3:]) - 1) < 1e-9
        if "color" in g:
            assert g["color"].startswith("#") and len(g["color"]) == 7
    assert m.extra["teacher"]["commands"][1].startswith("graspplan learn")


def test_hammer_handle_is_a_girdle_about_x():
    m = load_model(MODELS / "hammer.json")
    h = m.cluster("handle")
    assert h.orientation.type == "girdle"
    axis, _ = girdle_free_axis(h.orientation.axes)
    assert abs(axis[0]) > 0.99
