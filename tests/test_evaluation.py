"""The scorer on hand-made cases (seed §3.3) and the paired bootstrap test."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from graspplan import quaternion as quat
from graspplan.learn import to_mixture
from graspplan.learn.evaluation import (
    girdle_distance,
    match_matrix,
    paired_bootstrap,
    score_model,
)
from graspplan.model import ClusterSpec, OrientationSpec
from graspplan.synthetic import reference_model


@pytest.fixture
def hammer():
    return reference_model("hammer")


def _replace(model, clusters):
    return dataclasses.replace(model, clusters=tuple(clusters))


def test_perfect(hammer):
    s = score_model(hammer, hammer)
    assert (s.tp, s.fp, s.fn) == (3, 0, 0)
    assert s.tpr == s.prc == 1.0 and s.fdr == 0.0
    assert sorted(n for _, n in s.pairs) == ["handle", "head-a", "head-b"]
    # also through a PoseMixture
    s2 = score_model(to_mixture(hammer), hammer)
    assert (s2.tp, s2.fp, s2.fn) == (3, 0, 0)


def test_split_cluster_is_one_tp_and_one_fp(hammer):
    h = hammer.cluster("handle")
    d = np.array([1.0, 0, 0])
    var_slide = 0.05 ** 2 / 3
    halves = []
    for sign in (-1, 1):
        cov = h.covariance - var_slide * np.outer(d, d) + (var_slide / 4) * np.outer(d, d)
        halves.append(dataclasses.replace(h, name=f"half{sign}", mean=h.mean + sign * 0.025 * d,
                                          covariance=cov, weight=h.weight / 2))
    learned = _replace(hammer, [halves[0], halves[1]] + [c for c in hammer.clusters
                                                         if c.name != "handle"])
    s = score_model(learned, hammer)
    assert (s.tp, s.fp, s.fn) == (3, 1, 0)
    assert s.tpr == 1.0 and s.prc == pytest.approx(0.75) and s.fdr == pytest.approx(0.25)


def test_missing_cluster_is_a_fn(hammer):
    learned = _replace(hammer, [c for c in hammer.clusters if c.name != "head-b"])
    s = score_model(learned, hammer)
    assert (s.tp, s.fp, s.fn) == (2, 0, 1)
    assert s.false_negatives == ("head-b",)
    assert s.tpr == pytest.approx(2 / 3) and s.prc == 1.0


def test_wrong_type_is_a_fp_and_a_fn(hammer):
    h = hammer.cluster("handle")
    wat = dataclasses.replace(h, orientation=OrientationSpec("watson", h.orientation.axes[:1],
                                                             200.0))
    learned = _replace(hammer, [wat] + [c for c in hammer.clusters if c.name != "handle"])
    s = score_model(learned, hammer)
    assert (s.tp, s.fp, s.fn) == (2, 1, 1)
    assert s.false_negatives == ("handle",)


def test_spurious_far_cluster_is_a_fp(hammer):
    far = ClusterSpec("junk", 0.1, [0.5, 0.5, 0.5], 1e-4 * np.eye(3),
                      OrientationSpec("watson", [1.0, 0, 0, 0], 100.0))
    s = score_model(_replace(hammer, list(hammer.clusters) + [far]), hammer)
    assert (s.tp, s.fp, s.fn) == (3, 1, 0) and s.false_positives == (3,)


@pytest.mark.parametrize("deg, ok", [(10, True), (19, True), (30, False), (90, False)])
def test_watson_angle_tolerance(hammer, deg, ok):
    c = hammer.cluster("head-a")
    r = quat.from_axis_angle([0.3, -0.5, 0.8], math.radians(deg))
    moved = dataclasses.replace(c, orientation=OrientationSpec(
        "watson", quat.multiply(c.orientation.mode, r)[None], 300.0))
    m, _ = match_matrix([moved], [c])
    assert bool(m[0, 0]) is ok


def test_position_must_cover_the_reference(hammer):
    c = hammer.cluster("head-a")
    shifted = dataclasses.replace(c, mean=c.mean + [0, 0, 0.05])  # 5 cm off, 5 mm spread
    assert not match_matrix([shifted], [c])[0][0, 0]
    tiny = dataclasses.replace(c, covariance=c.covariance / 1e4, mean=c.mean + [0.004, 0, 0])
    assert not match_matrix([tiny], [c])[0][0, 0]  # does not cover the reference mean


def test_girdle_distance():
    u = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    th = 0.7  # another basis of the same circle
    v = np.array([np.cos(th) * u[0] + np.sin(th) * u[1], -np.sin(th) * u[0] + np.cos(th) * u[1]])
    assert girdle_distance(u, v) == pytest.approx(0.0, abs=1e-7)
    assert girdle_distance(u, -v[::-1]) == pytest.approx(0.0, abs=1e-7)
    r = quat.from_axis_angle([0, 0, 1.0], math.radians(12))  # tilt the free axis by 12°
    w = quat.multiply(r, u)
    assert girdle_distance(u, w) == pytest.approx(math.radians(12), abs=1e-6)
    assert girdle_distance(u, np.array([[0, 0, 1.0, 0], [0, 0, 0, 1.0]])) == pytest.approx(np.pi)


def test_paired_bootstrap():
    rng = np.random.default_rng(0)
    same = paired_bootstrap([1, 2, 3], [1, 2, 3], rng=rng, n_boot=2000)
    assert same["p"] == 1.0 and same["diff"] == 0.0
    a = np.r_[np.ones(10) * 3.0, 2.0]
    b = np.ones(11)
    t = paired_bootstrap(a, b, rng=np.random.default_rng(1), n_boot=2000)
    assert t["diff"] == pytest.approx(21 / 11) and t["p"] < 0.01
    assert t["ci_low"] <= t["diff"] <= t["ci_high"]
    balanced = paired_bootstrap([1, 0, 1, 0, 1, 0], [0, 1, 0, 1, 0, 1],
                                rng=np.random.default_rng(2), n_boot=2000)
    assert balanced["diff"] == 0.0 and balanced["p"] > 0.5
    t2 = paired_bootstrap(a, b, rng=np.random.default_rng(1), n_boot=2000)
    assert t2 == t  # deterministic for the rng
