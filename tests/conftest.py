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


#: Set to 1 (``.ci/run`` does) to make a missing data sample a failure instead of a skip.
REQUIRE_DATA_ENV = "GRASPPLAN_REQUIRE_DATA"


@pytest.fixture(scope="session")
def acronym_sample():
    """The ACRONYM sample (not shipped: CC BY-NC), or a skip saying how to get it.

    With ``GRASPPLAN_REQUIRE_DATA=1`` (CI) a missing sample fails the test instead.
    """
    from graspplan.learn.acronym import SAMPLE_HINT, find_sample

    path = find_sample()
    if path is None:
        msg = f"the ACRONYM sample is not on this machine: {SAMPLE_HINT}"
        if os.environ.get(REQUIRE_DATA_ENV) == "1":
            pytest.fail(f"{msg} ({REQUIRE_DATA_ENV}=1 requires it)")
        pytest.skip(msg)
    return path
