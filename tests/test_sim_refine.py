"""``graspplan refine`` end to end, the experience section, and ``select``'s experience ranking."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from cli_helpers import run as _run  # noqa: E402

from graspplan.model import load_model  # noqa: E402
from graspplan.sim.trials import _fit_logistic, firm_probability, wilson  # noqa: E402


def test_wilson_interval():
    lo, hi = wilson(9, 10)
    assert 0.55 < lo < 0.6 and 0.98 < hi <= 1.0
    assert wilson(0, 0) == (0.0, 1.0)


def test_success_model_follows_the_data_and_stays_near_the_rate_when_few():
    rng = np.random.default_rng(0)
    s = rng.uniform(-2, 2, 200)
    y = (s < 0).astype(float)  # firm on one side of the cluster's axis only
    X = np.column_stack([np.ones_like(s), s, s * s])
    w = _fit_logistic(X, y)
    assert w[1] < -1.0
    # no firm trial in 3: the probability stays near the posterior rate 1/5, not 0
    w0 = _fit_logistic(np.ones((3, 1)), np.zeros(3))
    p = 1 / (1 + np.exp(-w0[0]))
    assert 0.05 < p < 0.25
    entry = {"trials": 3, "firm": 0}
    assert firm_probability(entry, np.zeros(7), None) == pytest.approx(0.2)


def test_refine_then_select_ranks_by_experience(capsys, tmp_path):
    out = tmp_path / "hammer.json"
    rc, text, err = _run(capsys, "refine", "hammer", "--robot", "panda", "--trials", "4",
                         "--placements", "2", "--seed", "1", "-o", out, "--workers", "1",
                         "--json")
    assert rc == 0, err
    d = json.loads(text)
    exp = d["experience"]
    assert exp["robot"] == "panda" and set(exp["clusters"]) == {"head-a", "head-b", "handle"}
    h = exp["clusters"]["handle"]
    assert h["trials"] >= 1 and h["executable"] is True and "success_model" in h
    assert 0 <= h["firm"] <= h["holds"] <= h["trials"]
    for e in exp["clusters"].values():
        if not e["executable"]:
            assert e["reason"]
    model = load_model(out)  # the refined file loads (the experience section validates)
    assert model.extra["experience"]["clusters"]["handle"]["trials"] == h["trials"]
    rc, text, err = _run(capsys, "select", out, "--robot", "panda", "--object-pose",
                         "0.45 0.05 0.015 1 0 0 0", "--table", "0", "-n", "3", "--json")
    assert rc == 0, err
    cands = json.loads(text)["candidates"]
    skipped = {n for n, e in exp["clusters"].items() if not e["executable"]}
    assert cands and not {c["cluster"] for c in cands} & skipped
    scores = [c["experience"]["rank_score"] for c in cands]
    assert scores == sorted(scores, reverse=True)
    for c in cands:
        assert 0 <= c["experience"]["p_firm"] <= 1 and c["experience"]["density"] > 0


def test_refine_needs_an_output(capsys):
    rc, _, err = _run(capsys, "refine", "hammer", "--robot", "panda")
    assert rc == 2 and "-o" in err
