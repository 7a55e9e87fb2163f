"""User-defined tasks and limits in the QP controller (the Task and Limit protocols).

The joint speed cap of ``examples/08_custom_limit.py`` must hold at every tick, in a bare
controller and in a reach; a limit with general rows (the default ``write_qp_rows``) and a task
of one's own must be used by the controller, not ignored.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from graspplan.errors import InputError
from graspplan.robot import load_robot
from graspplan.robot.controller import ControllerSettings, QPController, default_tasks
from graspplan.robot.limits import Constraint, Limit, default_limits
from graspplan.robot.reach import reach
from graspplan.robot.tasks import PostureTask, Task

DT = 0.002
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "08_custom_limit.py"


def _example():
    spec = importlib.util.spec_from_file_location("custom_limit_example", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


def _far(r):
    return r.fk_se3(r.clip(r.q_home + np.array([0.9, 0.3, 0.0, -0.7, 0.0, 0.6, 0.0])))


def _run(ctl, r, T, ticks=400):
    """The commands of ``ticks`` ticks regulating to ``T`` from home, shape (ticks, nv)."""
    q = r.q_home.copy()
    out = []
    for _ in range(ticks):
        st = ctl.step(q, T)
        out.append(st.qdot)
        q = r.clip(q + st.qdot * DT)
    return np.array(out)


def test_the_examples_speed_cap_holds_at_every_tick(panda):
    r = panda
    cap = np.full(r.nv, np.inf)
    cap[[0, 3]] = 0.4
    Cap = _example().JointSpeedCap
    free = _run(QPController(r, DT), r, _far(r))
    assert np.abs(free[:, [0, 3]]).max() > 0.8  # without the cap these joints go faster
    qd = _run(QPController(r, DT, default_tasks(r), default_limits(r) + (Cap(cap),)), r, _far(r))
    assert np.all(np.abs(qd) <= cap + 1e-12)  # every tick, every joint
    assert np.abs(qd[:, [0, 3]]).max() == pytest.approx(0.4, abs=1e-9)  # and it binds
    # its rows form is the same box
    con = Cap(cap).compute_qp_inequalities(r.model, r.model.createData(), r.q_home, DT)
    assert np.all(con.G @ qd[-1] <= con.h + 1e-12)


def test_the_speed_cap_holds_at_every_tick_of_a_reach(panda):
    r = panda
    cap = np.full(r.nv, np.inf)
    cap[[0, 3]] = 0.4
    target = r.fk(r.clip(r.q_home + np.array([0.9, 0.3, 0.0, -0.7, 0.0, 0.6, 0.0])))
    rep = reach(r, target, record_every=1,
                limits=default_limits(r) + (_example().JointSpeedCap(cap),))
    assert rep.converged, rep.reason
    speed = np.abs(np.diff(rep.qs, axis=0)) / np.diff(rep.ts)[:, None]
    assert np.all(speed <= cap * (1 + 1e-9))
    assert speed[:, [0, 3]].max() > 0.39  # it binds
    free = reach(r, target, record_every=1)
    assert (np.abs(np.diff(free.qs, axis=0)) / np.diff(free.ts)[:, None])[:, 0].max() > 0.5


class RowCap(Limit):
    """|q̇_0| <= c as two general rows (``dim`` = 2, the default write_qp_rows)."""

    dim = 2

    def __init__(self, c):
        self.c = c

    def compute_qp_inequalities(self, model, data, q, dt, qd_prev=None):
        G = np.zeros((2, model.nv))
        G[0, 0], G[1, 0] = 2.0, -3.0  # not at unit norm: the controller scales them
        return Constraint(G, np.array([2.0, 3.0]) * self.c)


def test_a_limit_of_general_rows_holds(panda):
    r = panda
    qd = _run(QPController(r, DT, limits=default_limits(r) + (RowCap(0.3),)), r, _far(r))
    assert np.all(np.abs(qd[:, 0]) <= 0.3 + 1e-4)  # OSQP's tolerance (the box is exact)
    assert np.abs(qd[:, 0]).max() > 0.29


class Centre(Task):
    """Pull joint 0 to 0.5 rad: one row."""

    dim = 1

    def write_rows(self, model, data, q, A, b):
        A[:] = 0.0
        A[0, 0] = 1.0
        b[0] = 20.0 * (0.5 - q[0])


def test_tasks_of_ones_own_drive_the_controller(panda):
    r = panda
    ctl = QPController(r, DT, (Centre(),))
    assert ctl.frame_task is None and ctl.posture_task is None
    q = r.q_home.copy()
    for _ in range(600):
        st = ctl.solve(q)
        q = q + st.qdot * DT
    assert q[0] == pytest.approx(0.5, abs=1e-3)
    np.testing.assert_allclose(q[1:], r.q_home[1:], atol=1e-9)  # the damping keeps the rest
    assert np.isnan(st.position_error)  # no frame task: no pose error to report
    with pytest.raises(InputError, match="no FrameTask"):
        ctl.step(q, r.fk_se3(q))


def test_the_posture_task_object_is_the_posture_term(panda):
    """The controller's PostureTask is used: its weight and target change the command."""
    r = panda
    T = _far(r)
    ctl = QPController(r, DT)
    base = ctl.step(r.q_home, T).qdot
    ctl.posture_task.weight = 1e3  # hold the home posture hard
    held = ctl.step(r.q_home, T).qdot
    assert np.abs(held).max() < 0.05 * np.abs(base).max()
    ctl.posture_task.weight = 1.0
    on_pose = r.fk_se3(r.q_home)
    still = ctl.step(r.q_home, on_pose).qdot  # on the pose and the posture: nothing to do
    assert np.abs(still).max() < 1e-6
    ctl.posture_task.set_target(r.clip(r.q_home + 0.3))
    st = ctl.step(r.q_home, on_pose)  # on the pose: only the posture's new target moves it
    assert np.abs(st.qdot).max() > 1e-2 and st.qdot.sum() > 0


def test_step_overrides_last_one_tick(panda):
    r = panda
    ctl = QPController(r, DT)
    T = r.fk_se3(r.q_home)
    q = r.clip(r.q_home + 0.1)
    a = ctl.step(q, T).qdot
    ctl.step(q, T, q_posture=q, posture_weight=10.0)  # an override for one tick
    ctl.reset()
    b = ctl.step(q, T).qdot  # back to the task's own posture and weight
    np.testing.assert_allclose(a, b, atol=1e-4)  # (OSQP to its tolerance)
    pt = ctl.posture_task
    assert pt.weight == ControllerSettings().posture_weight
    np.testing.assert_array_equal(pt.q_posture, r.q_home)


def test_objects_that_are_not_tasks_or_limits_are_refused(panda):
    r = panda

    class Loose:  # the old duck-typed shape: no longer guessed at
        dim = 2

        def compute_qp_inequalities(self, model, data, q, dt, qd_prev=None):
            return Constraint(np.zeros((2, model.nv)), np.ones(2))

    with pytest.raises(InputError, match=r"limits\[2\] \(Loose\) is not a .*Limit"):
        QPController(r, DT, limits=default_limits(r) + (Loose(),))
    with pytest.raises(InputError, match=r"tasks\[0\] \(str\) is not a .*Task"):
        QPController(r, DT, ("posture",))
    with pytest.raises(InputError, match="settings="):
        QPController(r, DT, ControllerSettings())
    with pytest.raises(InputError, match="PostureTask"):
        reach(r, r.fk(r.q_home), tasks=(PostureTask(r.q_home),))
