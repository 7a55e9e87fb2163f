"""Shared, seeded fixtures (pyRiemann style: a seeded rng and factory fixtures)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from graspplan.learn import PoseMixture
from graspplan.learn.demos import write_demonstrations


def hammer_like_mixture() -> PoseMixture:
    """One girdle (a handle along x) and two Watson clusters (the head's two sides)."""
    axes = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])  # rotations about the object x axis
    return PoseMixture.from_parameters(
        weights=[0.4, 0.3, 0.3],
        means=[[0.0, 0.0, 0.0], [0.14, 0.0, 0.02], [0.14, 0.0, -0.02]],
        covariances=[np.diag([1e-3, 1e-5, 1e-5]), 2e-5 * np.eye(3), 2e-5 * np.eye(3)],
        orientation_types=["girdle", "watson", "watson"],
        axes=[axes, [0.7071068, 0, -0.7071068, 0], [0.7071068, 0, 0.7071068, 0]],
        kappas=[40.0, 150.0, 150.0],
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20061)


@pytest.fixture
def truth() -> PoseMixture:
    return hammer_like_mixture()


def shuffled_sample(mix: PoseMixture, n: int, rng: np.random.Generator):
    X, labels = mix.sample(n, rng)
    order = rng.permutation(n)
    return X[order], labels[order]


@pytest.fixture
def hammer_data(truth, rng):
    """1500 shuffled poses from the hammer-like mixture and their labels."""
    return shuffled_sample(truth, 1500, rng)


@pytest.fixture
def demos_csv(tmp_path, hammer_data):
    """A demonstrations CSV (no split column) of 1500 hammer-like poses."""
    path = tmp_path / "hammer_demos.csv"
    write_demonstrations(path, hammer_data[0])
    return path


class MeshClearance:
    """Independent robot-obstacle distances with coal on the URDF's collision meshes.

    Not the code under test: a fresh ``pin.GeometryModel`` with the original meshes (BVH, not
    convex hulls) and ``coal.distance`` / ``coal.collide`` called directly on each link against
    each obstacle (world-frame ``(name, coal geometry, pin.SE3)``). Links on the fixed base
    (they rest on the table) are left out.
    """

    def __init__(self, robot, obstacles):
        import coal
        import pinocchio as pin

        b = robot.spec
        full, col = pin.buildModelsFromUrdf(str(b.urdf), package_dirs=robot.package_dirs,
                                            geometry_types=pin.GeometryType.COLLISION)
        _, (col,) = pin.buildReducedModel(full, [col], list(b.locked_ids), b.q_full_ref)
        self.coal, self.pin, self.robot = coal, pin, robot
        self.col, self.cdata = col, pin.GeometryData(col)
        self.data = robot.model.createData()
        self.links = [g for g in col.geometryObjects if g.parentJoint != 0]
        self.idx = [i for i, g in enumerate(col.geometryObjects) if g.parentJoint != 0]
        self.obstacles = [(n, g, coal.Transform3s(M.rotation, M.translation))
                          for n, g, M in obstacles]

    def _placements(self, q):
        pin = self.pin
        pin.updateGeometryPlacements(self.robot.model, self.data, self.col, self.cdata,
                                     np.asarray(q, dtype=float))
        B = self.robot.base_se3
        for i in self.idx:
            M = B * self.cdata.oMg[i]
            yield self.col.geometryObjects[i], self.coal.Transform3s(M.rotation, M.translation)

    def distance(self, q) -> float:
        """The smallest link-obstacle distance at ``q`` [m] (negative or 0 in contact)."""
        coal = self.coal
        best = np.inf
        for g, T in self._placements(q):
            for _, geo, To in self.obstacles:
                res = coal.DistanceResult()
                best = min(best, coal.distance(g.geometry, T, geo, To,
                                               coal.DistanceRequest(), res))
        return float(best)

    def collides(self, q) -> bool:
        """Some link touches an obstacle at ``q``."""
        coal = self.coal
        for g, T in self._placements(q):
            for _, geo, To in self.obstacles:
                res = coal.CollisionResult()
                if coal.collide(g.geometry, T, geo, To, coal.CollisionRequest(), res):
                    return True
        return False


@pytest.fixture
def mesh_clearance():
    """Factory: ``mesh_clearance(robot, obstacles) -> MeshClearance``."""
    return MeshClearance


#: Set to 1 (``.ci/run`` does) to make a missing data sample or a missing browser (chromium) a
#: failure instead of a skip.
REQUIRE_DATA_ENV = "GRASPPLAN_REQUIRE_DATA"


def skip_unless_required(msg: str, environ) -> None:
    """Skip the test with ``msg``, or fail it when ``environ`` has ``GRASPPLAN_REQUIRE_DATA=1``."""
    if environ.get(REQUIRE_DATA_ENV) == "1":
        pytest.fail(f"{msg} ({REQUIRE_DATA_ENV}=1 requires it)")
    pytest.skip(msg)


def sample_or_skip(path, environ):
    """``path`` (the ACRONYM sample, found), else a skip saying how to get it, or a failure
    when ``environ`` has ``GRASPPLAN_REQUIRE_DATA=1`` (CI).
    """
    from graspplan.learn.acronym import SAMPLE_HINT

    if path is None:
        skip_unless_required(f"the ACRONYM sample is not on this machine: {SAMPLE_HINT}",
                             environ)
    return path


#: Where the browser test looks for Debian's chromium (then on PATH).
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_HINT = ("install Debian's chromium to run it: sudo apt-get install chromium "
                 "(or, as root, make browser)")


def chromium_or_skip(environ, candidates=(CHROMIUM,), which=None) -> str:
    """The chromium executable, else a skip naming how to install it (a failure under CI).

    ``candidates`` are tried in order, then ``which("chromium")`` (default
    :func:`shutil.which`).
    """
    import shutil

    for c in candidates:
        if os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    found = (which or shutil.which)("chromium")
    if found:
        return found
    skip_unless_required(f"chromium is not installed, so the browser test cannot run: "
                         f"{CHROMIUM_HINT}", environ)
    raise AssertionError("unreachable")  # pragma: no cover - skip and fail raise


@pytest.fixture(scope="session")
def acronym_sample():
    """The ACRONYM sample (not shipped: CC BY-NC), or a skip saying how to get it.

    With ``GRASPPLAN_REQUIRE_DATA=1`` (CI) a missing sample fails the test instead.
    """
    from graspplan.learn.acronym import find_sample

    return sample_or_skip(find_sample(), os.environ)
