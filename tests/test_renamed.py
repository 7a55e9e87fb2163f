"""One name per concept: the 0.1 names still work, with a DeprecationWarning, and give the
same answers as the canonical ones (the glossary of the reference lists them)."""

import numpy as np
import pytest

from graspplan.errors import InputError
from graspplan.robot import load_robot
from graspplan.robot.ik import solve_approach_batch, solve_ik_batch


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def test_solve_ik_batch_seeds_is_q0(panda):
    rng = np.random.default_rng(3)
    qs = panda.random_configuration(rng, 4)
    targets = np.array([panda.fk(q) for q in qs])
    new = solve_ik_batch(panda, targets, q0=qs, attempts=1)
    with pytest.warns(DeprecationWarning, match=r"solve_ik_batch\(q0=...\)"):
        old = solve_ik_batch(panda, targets, seeds=qs, attempts=1)
    np.testing.assert_array_equal(new.q, old.q)
    with pytest.warns(DeprecationWarning), pytest.raises(InputError, match="not both"):
        solve_ik_batch(panda, targets, q0=qs, seeds=qs)


def test_solve_approach_batch_q_seed_is_q0_and_q_grasp_is_q_goal(panda):
    g = np.array([panda.fk(panda.q_home)])
    new = solve_approach_batch(panda, g, q0=panda.q_home, attempts=1)
    with pytest.warns(DeprecationWarning, match=r"solve_approach_batch\(q0=...\)"):
        old = solve_approach_batch(panda, g, q_seed=panda.q_home, attempts=1)
    np.testing.assert_array_equal(new.q_goal, old.q_goal)
    with pytest.warns(DeprecationWarning, match="q_goal"):
        np.testing.assert_array_equal(new.q_grasp, new.q_goal)


def test_select_q_current_is_q0(panda):
    from graspplan.demo import HAMMER_POSE, default_model_path
    from graspplan.menu import GraspMenu
    from graspplan.selector import GraspSelector

    sel = GraspSelector(GraspMenu.load(default_model_path()), panda, table=0.0)
    q = panda.q_home + 0.05
    a = sel.select(HAMMER_POSE, n_candidates=4, q0=q, rng=np.random.default_rng(0), clearance=0)
    with pytest.warns(DeprecationWarning, match=r"select\(q0=...\)"):
        b = sel.select(HAMMER_POSE, n_candidates=4, q_current=q, rng=np.random.default_rng(0),
                       clearance=0)
    assert [c.score for c in a.candidates] == [c.score for c in b.candidates]
