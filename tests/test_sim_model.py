"""The model file's ``physical`` and ``experience`` sections: validated, naming the key."""

from __future__ import annotations

import json

import pytest

from graspplan.errors import ModelFileError
from graspplan.model import load_model, model_from_dict, physical_properties, shipped_models


def _doc():
    return json.loads(load_model(shipped_models()["hammer"]).to_json())


def test_physical_round_trip():
    d = _doc()
    d["physical"] = {"mass": 0.45, "com": [0.09, 0, 0], "friction": 0.6,
                     "inertia": [[2e-4, 0, 0], [0, 3.1e-3, 0], [0, 0, 3.1e-3]]}
    m = model_from_dict(d)
    assert physical_properties(m)["mass"] == 0.45
    assert json.loads(m.to_json())["physical"] == d["physical"]


@pytest.mark.parametrize("physical, key", [
    ({"mass": 0}, "physical.mass"),
    ({"mass": "heavy"}, "physical.mass"),
    ({"com": [0, 0]}, "physical.com"),
    ({"friction": -0.1}, "physical.friction"),
    ({"inertia": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]}, "physical.inertia"),
    ({"inertia": [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]}, "physical.inertia"),
    ({"inertia": [[1, 0, 0], [0, 1, 0], [0, 0, 5]]}, "physical.inertia"),
    ({"density": 3}, "physical"),
    ([1, 2], "physical"),
])
def test_physical_errors_name_the_key(physical, key):
    d = _doc()
    d["physical"] = physical
    with pytest.raises(ModelFileError, match=key.replace(".", r"\.")):
        model_from_dict(d, source="m.json")


def test_experience_is_validated():
    d = _doc()
    d["experience"] = {"robot": "panda", "clusters": {"handle": {
        "trials": 10, "holds": 9, "firm": 7, "hold_rate": 0.9, "hold_ci": [0.6, 0.98],
        "reasons": {"edge": 1}, "executable": True}}}
    model_from_dict(d)
    for bad, key in [({"nope": {"trials": 1}}, "experience.clusters.nope"),
                     ({"handle": {"trials": 2, "holds": 3}}, "experience.clusters.handle.holds"),
                     ({"handle": {"trials": -1}}, "experience.clusters.handle.trials"),
                     ({"handle": {"trials": 2, "hold_ci": [0.9, 0.1]}}, "hold_ci"),
                     ({"handle": {"trials": 2, "executable": "yes"}}, "executable")]:
        d["experience"] = {"clusters": bad}
        with pytest.raises(ModelFileError, match=key):
            model_from_dict(d, source="m.json")
