"""Shared, seeded fixtures (pyRiemann style: a seeded rng and factory fixtures)."""

from __future__ import annotations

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
