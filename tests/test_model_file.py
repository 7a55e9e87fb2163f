"""The affordance-model file: round trip, the spec's example, validation naming the key."""

import copy
import json

import numpy as np
import pytest

from graspplan.errors import ModelFileError
from graspplan.learn import from_mixture, to_mixture
from graspplan.model import load_model, model_from_dict, parse_model

DESIGN_EXAMPLE = {
    "format": "graspplan/affordance-model", "version": 1, "object": "hammer",
    "quaternion_order": "wxyz", "units": "m",
    "clusters": [
        {"name": "handle", "weight": 0.41,
         "position": {"mean": [0.0, 0.0, 0.0],
                      "covariance": [[1e-3, 0, 0], [0, 1e-5, 0], [0, 0, 1e-5]]},
         "orientation": {"type": "girdle", "axes": [[1, 0, 0, 0], [0, 1, 0, 0]],
                         "concentration": 40.0}},
        {"name": "head-a", "weight": 0.59,
         "position": {"mean": [0.14, 0, 0],
                      "covariance": [[2e-5, 0, 0], [0, 2e-5, 0], [0, 0, 2e-5]]},
         "orientation": {"type": "watson", "mode": [0.7071, 0, -0.7071, 0],
                         "concentration": 150.0}}],
    "selection": {"max_clusters": 10, "restarts": 80, "weight_ratio": 5.0, "criterion": "ICL",
                  "seed": 0},
    "provenance": {"samples": {"train": 1000, "val1": 250, "val2": 250}, "sha256": "…",
                   "graspplan": "0.1.0"},
    "geometry": [{"shape": "box", "size": [0.3, 0.02, 0.02]}],
}


def test_design_example_loads_and_round_trips(tmp_path):
    m = model_from_dict(DESIGN_EXAMPLE)
    assert m.names == ["handle", "head-a"] and m.extra["geometry"][0]["shape"] == "box"
    p = m.save(tmp_path / "m.json")
    m2 = load_model(p)
    assert m2.to_json() == m.to_json()
    assert json.loads(m.to_json())["clusters"][1]["orientation"]["mode"][0] == pytest.approx(
        0.7071 / np.linalg.norm([0.7071, 0.7071]))


def test_from_mixture_names_the_object_obj_as_the_api_does(truth):
    m = from_mixture(truth, obj="hammer", names=["a", "b", "c"])
    assert m.object == "hammer"
    with pytest.warns(DeprecationWarning, match="obj="):
        old = from_mixture(truth, object="hammer", names=["a", "b", "c"])
    assert old.to_json() == m.to_json()
    with pytest.raises(ValueError, match="obj"):
        from_mixture(truth, names=["a", "b", "c"])


def test_mixture_round_trip(truth, hammer_data, tmp_path):
    m = from_mixture(truth, obj="hammer", names=["a", "b", "c"])
    p = m.save(tmp_path / "m.json")
    mix = to_mixture(load_model(p))
    X = hammer_data[0][:100]
    order = np.argsort(-truth.weights_, kind="stable")
    np.testing.assert_allclose(mix.score_samples(X), truth.score_samples(X), atol=1e-9)
    np.testing.assert_allclose(mix.weights_, truth.weights_[order])


def _broken(path, value):
    doc = copy.deepcopy(DESIGN_EXAMPLE)
    obj = doc
    for k in path[:-1]:
        obj = obj[k]
    if value is KeyError:
        del obj[path[-1]]
    else:
        obj[path[-1]] = value
    return json.dumps(doc)


@pytest.mark.parametrize("path, value, match", [
    (["format"], "other", "format"),
    (["version"], 2, "version"),
    (["quaternion_order"], "xyzw", "quaternion_order"),
    (["units"], "mm", "units"),
    (["clusters"], [], "clusters"),
    (["selection"], KeyError, "selection: required key"),
    (["selection", "seed"], KeyError, "selection.seed"),
    (["clusters", 0, "weight"], -1, r"clusters\[0\].weight"),
    (["clusters", 0, "weight"], "heavy", r"clusters\[0\].weight.*number"),
    (["clusters", 1, "name"], "handle", "duplicate cluster name"),
    (["clusters", 0, "position", "mean"], [0, 0], r"clusters\[0\].position.mean.*shape"),
    (["clusters", 0, "position", "covariance"], [[1, 0, 0], [0, -1, 0], [0, 0, 1]],
     "positive definite"),
    (["clusters", 1, "orientation", "mode"], [2, 0, 0, 0], r"clusters\[1\].orientation.mode"),
    (["clusters", 0, "orientation", "axes"], [[1, 0, 0, 0], [1, 0, 0, 0]], "orthogonal"),
    (["clusters", 0, "orientation", "type"], "bingham", "watson' or 'girdle"),
    (["clusters", 0, "orientation", "concentration"], -3, "concentration"),
    (["clusters", 1, "orientation"], KeyError, r"clusters\[1\].orientation: required"),
])
def test_bad_files_name_the_key(path, value, match):
    with pytest.raises(ModelFileError, match=match):
        parse_model(_broken(path, value), source="bad.json")


def test_unreadable_and_not_json(tmp_path):
    with pytest.raises(ModelFileError, match="no such file"):
        load_model(tmp_path / "nope.json")
    (tmp_path / "t.json").write_text("{not json")
    with pytest.raises(ModelFileError, match="not valid JSON.*line 1"):
        load_model(tmp_path / "t.json")
    (tmp_path / "w.json").write_text(json.dumps(
        {**DESIGN_EXAMPLE, "clusters": [{**DESIGN_EXAMPLE["clusters"][0], "weight": 0.5}]}))
    with pytest.raises(ModelFileError, match="weights sum to 0.5"):
        load_model(tmp_path / "w.json")


def test_unknown_cluster_lists_names():
    m = model_from_dict(DESIGN_EXAMPLE)
    with pytest.raises(ModelFileError, match="available: handle, head-a"):
        m.cluster("blade")


def test_girdle_free_axis():
    from graspplan.model import girdle_free_axis

    # axes 1 and i: q(φ) = cos φ + sin φ i, a rotation about x
    b, a = girdle_free_axis([[1, 0, 0, 0], [0, 1, 0, 0]])
    np.testing.assert_allclose(np.abs(b), [1, 0, 0]) and np.testing.assert_allclose(
        np.abs(a), [1, 0, 0])


def test_model_module_is_pure_data():
    """model.py imports no learning code (the dependency runs learn → model only)."""
    import subprocess
    import sys

    code = ("import sys, graspplan.model; "
            "print(sorted(m for m in sys.modules if m.startswith('graspplan.learn')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    import graspplan.model as gm

    assert not hasattr(gm.AffordanceModel, "to_mixture")
    assert not hasattr(gm.AffordanceModel, "from_mixture")


def test_shipped_models_by_name_from_any_folder(tmp_path, monkeypatch, capsys):
    from graspplan.cli import main
    from graspplan.menu import GraspMenu
    from graspplan.model import MODELS_DIR, resolve_model_path, shipped_models

    monkeypatch.chdir(tmp_path)
    assert set(shipped_models()) >= {"cylinder", "hammer", "heat_gun", "spray_bottle"}
    assert GraspMenu.load().objects == sorted(shipped_models())
    assert GraspMenu.load("hammer").objects == ["hammer"]
    assert resolve_model_path("hammer.json") == MODELS_DIR / "hammer.json"
    assert main(["menu", "hammer", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["object"] == "hammer"
    # a path still wins over a shipped name
    own = tmp_path / "hammer"
    own.mkdir()
    (own / "mine.json").write_text((MODELS_DIR / "cylinder.json").read_text())
    assert GraspMenu.load("hammer").objects == ["cylinder"]
    with pytest.raises(ModelFileError, match="not a shipped model .shipped: cylinder, hammer"):
        resolve_model_path("hamer")
    assert main(["menu", "hamer"]) == 2


def test_the_format_spec_in_the_repository_is_valid():
    """docs/model-format.md specifies the format inside the repository; its example loads."""
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "model-format.md").read_text()
    block = re.search(r"```json\n(.*?)```", doc, re.S).group(1)
    m = model_from_dict(json.loads(block))
    assert m.object == "hammer" and [c.orientation.type for c in m.clusters] == ["girdle",
                                                                                  "watson"]
    for key in ("format", "version", "object", "quaternion_order", "units", "clusters",
                "selection", "provenance", "position.mean", "position.covariance",
                "orientation.mode", "orientation.axes", "orientation.concentration"):
        assert f"`{key}`" in doc, key
