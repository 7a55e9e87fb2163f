"""``graspplan refine`` end to end, the experience section, and ``select``'s experience ranking."""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("mujoco")

from cli_helpers import run as _run  # noqa: E402

from graspplan.model import load_model, shipped_models  # noqa: E402
from graspplan.sim.hand import hand_model  # noqa: E402
from graspplan.sim.protocol import TrialResult  # noqa: E402
from graspplan.sim.ranking import executable_clusters, rank_by_experience  # noqa: E402
from graspplan.sim.success import (  # noqa: E402
    fit_logistic,
    levers,
    success_model,
)
from graspplan.sim.trials import (  # noqa: E402
    Trial,
    closing_width,
    experience,
    firm_probability,
    stroke_clearance,
    wilson,
)


def test_wilson_interval():
    lo, hi = wilson(9, 10)
    assert 0.55 < lo < 0.6 and 0.98 < hi <= 1.0
    assert wilson(0, 0) == (0.0, 1.0)


def test_success_model_follows_the_data_and_stays_near_the_rate_when_few():
    rng = np.random.default_rng(0)
    s = rng.uniform(-2, 2, 200)
    y = (s < 0).astype(float)  # firm on one side of the cluster's axis only
    X = np.column_stack([np.ones_like(s), s, s * s])
    w = fit_logistic(X, y)
    assert w[1] < -1.0
    # no firm trial in 3: the probability stays near the posterior rate 1/5, not 0
    w0 = fit_logistic(np.ones((3, 1)), np.zeros(3))
    p = 1 / (1 + np.exp(-w0[0]))
    assert 0.05 < p < 0.25
    entry = {"trials": 3, "firm": 0}
    assert firm_probability(entry, np.zeros(7), None) == pytest.approx(0.2)


def _handle_grasps(rng, n, com_x=0.035):
    """Synthetic grasps along a handle (object x), closing along object y, approach −z."""
    x = rng.normal(-0.075, 0.03, n)
    pos = np.column_stack([x, rng.normal(0, 0.002, n), rng.normal(0, 0.002, n)])
    q = np.tile([0.0, 1.0, 0.0, 0.0], (n, 1))  # 180° about x: closing −y, approach −z
    return np.column_stack([pos, q]), np.abs(x - com_x)


def test_the_lever_is_the_centre_of_mass_distance_from_the_closing_axis():
    g = np.array([[0.0, 0.0, 0.0, 1, 0, 0, 0], [0.1, 0.2, 0.0, 1, 0, 0, 0]])
    # the closing axis is y: a centre of mass along it has no lever, along x a full one
    assert levers(g, [0.0, 0.05, 0.0]) == pytest.approx([0.0, 0.1])
    assert levers(g, [0.03, 0.0, 0.04]) == pytest.approx([0.05, np.hypot(0.07, 0.04)])


def test_success_model_fits_a_known_boundary_of_the_lever():
    rng = np.random.default_rng(3)
    com = np.array([0.035, 0.0, 0.0])
    g, lev = _handle_grasps(rng, 300)
    firm = lev < 0.08  # firm only near the centre of mass (the hammer's handle)
    cov = np.diag([0.03 ** 2, 0.002 ** 2, 0.002 ** 2])
    sm = success_model([-0.075, 0, 0], cov, False, com, g, [None] * len(g), firm)
    assert "lever" in sm["features"] and sm["com"] == pytest.approx(com.tolist())
    entry = {"trials": len(g), "firm": int(firm.sum()), "success_model": sm}
    q = [0.0, 1.0, 0.0, 0.0]
    near = firm_probability(entry, [-0.01, 0, 0, *q], None)  # 4.5 cm from the c.o.m.
    far = firm_probability(entry, [-0.13, 0, 0, *q], None)  # 16.5 cm
    assert near > 0.9 and far < 0.1
    # it classifies fresh grasps from the same boundary
    g2, lev2 = _handle_grasps(np.random.default_rng(4), 200)
    p = np.array([firm_probability(entry, x, None) for x in g2])
    assert np.mean((p > 0.5) == (lev2 < 0.08)) > 0.9


def test_success_model_learns_the_lever_where_the_position_says_nothing():
    from graspplan.quaternion import from_axis_angle, multiply, to_matrix

    rng = np.random.default_rng(6)
    n = 300
    alpha = rng.uniform(-np.pi / 2, np.pi / 2, n)  # the closing axis turns in the x-z plane
    qx = from_axis_angle(np.array([1.0, 0, 0]), np.pi / 2)  # grasp y → object z
    q = np.array([multiply(from_axis_angle(np.array([0, 1.0, 0]), a), qx) for a in alpha])
    assert np.allclose(to_matrix(q)[:, :, 1][:, [0, 2]],
                       np.column_stack([np.sin(alpha), np.cos(alpha)]), atol=1e-9)
    g = np.column_stack([rng.normal(0, 0.003, (n, 3)), q])
    com = [0.0, 0.0, 0.1]  # above the grasps: lever 0.1 |sin α|
    firm = levers(g, com) < 0.05
    assert 0.2 < firm.mean() < 0.8
    sm = success_model([0, 0, 0], np.eye(3) * 0.003 ** 2, False, com, g, [None] * n, firm)
    entry = {"trials": n, "firm": int(firm.sum()), "success_model": sm}
    p = np.array([firm_probability(entry, x, None) for x in g])
    assert np.mean((p > 0.5) == firm) > 0.9


def _trial(cluster, grasp, *, started=True):
    r = TrialResult(False, False, started, 0.0, 0.0, 0.05, ((0, 0), (0, 0)), (0.0, 0.0),
                    (70.0, 70.0), None if started else "start", None if started else
                    "the grasp pose is in collision", 10)
    return Trial(cluster, np.asarray(grasp, dtype=float), None, 0, r)


@pytest.mark.parametrize("radius,executable", [(0.04, False), (0.0375, False), (0.03, True)])
def test_stroke_rule_with_clearance(radius, executable):
    model = load_model(shipped_models()["cylinder"])
    geo = [dict(model.extra["geometry"][0], radius=radius)]
    model = replace(model, extra={**model.extra, "geometry": geo})
    c = next(c for c in model.clusters if c.name == "underhand")
    grasp = np.concatenate([c.mean, c.orientation.axes[0]])
    assert closing_width(model, c, [grasp]) == pytest.approx(2 * radius, abs=2e-3)
    hand = hand_model("panda")
    assert hand.open_width == pytest.approx(0.08, abs=1e-3)
    assert 0.002 <= stroke_clearance() <= 0.005  # a few mm each side
    # a trial that "executed" (touched the pads) does not make a too-wide cluster executable
    exp = experience(model, [_trial("underhand", grasp)], {}, robot="panda",
                     hand_width=hand.open_width, friction=0.5, seed=0)
    e = exp["clusters"]["underhand"]
    assert e["executable"] is executable
    if executable:
        assert e["reason"] is None
    else:
        assert e["reason"].startswith("wider than the stroke (") and "mm > 80 mm" in e["reason"]
        assert executable_clusters(exp, ["underhand"]) == []


def test_executable_clusters_recommended_first_else_executable_else_none():
    exp = {"clusters": {"a": {"executable": True, "recommended": False},
                        "b": {"executable": True, "recommended": True},
                        "c": {"executable": False, "recommended": False}}}
    assert executable_clusters(exp, ["a", "b", "c"]) == ["b"]
    exp["clusters"]["b"]["recommended"] = False
    assert executable_clusters(exp, ["a", "b", "c"]) == ["a", "b"]
    assert executable_clusters(exp, ["c"]) == []
    assert executable_clusters({"clusters": {}}, ["x"]) == ["x"]  # no experience: offered


def _cand(cluster, x):
    return SimpleNamespace(cluster=cluster, object_frame_pose=np.array([x, 0, 0, 0, 1.0, 0, 0]),
                           girdle_angle=None)


def test_ranking_puts_a_firm_candidate_above_a_denser_infirm_one():
    rng = np.random.default_rng(5)
    g, lev = _handle_grasps(rng, 300)
    sm = success_model([-0.075, 0, 0], np.diag([0.03 ** 2, 0.002 ** 2, 0.002 ** 2]), False,
                       [0.035, 0, 0], g, [None] * len(g), lev < 0.08)
    ld_ref = list(np.linspace(-5.0, 15.0, 21))  # the cluster's log-density quantiles
    exp = {"clusters": {"handle": {"trials": 300, "firm": 100, "success_model": sm,
                                   "log_density_quantiles": ld_ref},
                        "head": {"trials": 40, "firm": 4}}}
    cands = [_cand("handle", -0.12), _cand("handle", -0.01), _cand("handle", 0.0),
             _cand("head", 0.14)]
    # the far one (p ≈ 0) is the densest; the head's posterior rate is 5/42
    ld = np.array([15.0, 5.0, 0.0, 20.0])
    kept, ranks = rank_by_experience(cands, exp, ld)
    assert kept[0] is cands[1] and kept[1] is cands[2]  # firm first, the denser of them first
    assert {id(k) for k in kept} == {id(cands[1]), id(cands[2])}  # far below the best p(firm)
    assert ranks[0]["density_quantile"] == pytest.approx(0.5)
    assert ranks[0]["p_firm"] > 0.9 and ranks[0]["density"] == pytest.approx(np.exp(5.0))
    scores = [r["rank_score"] for r in ranks]
    assert scores == sorted(scores, reverse=True)
    # with every candidate kept, the product still puts the firm ones first
    kept_all, ranks_all = rank_by_experience(cands, exp, ld, shortfall=1.0)
    assert len(kept_all) == 4 and kept_all[-1] is cands[0]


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
    sm = h["success_model"]  # two factors: the contact inside the pads, the hold given it
    assert sm["kind"] == "logistic-product" and len(sm["orientation"]) == 2  # a girdle
    assert [f["target"] for f in sm["factors"]][-1] == "firm"
    assert all(len(f["features"]) == len(f["weights"]) for f in sm["factors"])
    assert 0 <= h["firm"] <= h["holds"] <= h["trials"]
    assert h["width_mm"] == pytest.approx(30, abs=2)
    ref = h["log_density_quantiles"]
    assert len(ref) == 21 and ref == sorted(ref)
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
        x = c["experience"]
        assert 0 <= x["p_firm"] <= 1 and x["density"] > 0 and 0 <= x["density_quantile"] <= 1


def test_refine_needs_an_output(capsys):
    rc, _, err = _run(capsys, "refine", "hammer", "--robot", "panda")
    assert rc == 2 and "-o" in err
