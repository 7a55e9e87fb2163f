"""The public API: every name in __all__ resolves (mink once exported an undefined name)."""

import importlib

import pytest

import graspplan

MODULES = ["graspplan", "graspplan.quaternion", "graspplan.errors", "graspplan.learn",
           "graspplan.learn.distributions", "graspplan.learn.mixture",
           "graspplan.learn.selection", "graspplan.learn.demos", "graspplan.model",
           "graspplan.parallel"]


@pytest.mark.parametrize("name", MODULES)
def test_all_names_resolve(name):
    mod = importlib.import_module(name)
    for attr in getattr(mod, "__all__", []):
        assert hasattr(mod, attr), f"{name}.__all__ lists {attr!r}, which is not defined"


def test_version():
    assert graspplan.__version__.count(".") == 2


def test_error_hierarchy():
    from graspplan import errors

    for cls in (errors.InputError, errors.ModelFileError, errors.DemonstrationError,
                errors.UnknownRobotError, errors.SolverError, errors.TrajectoryError):
        assert issubclass(cls, errors.GraspPlanError)
    assert issubclass(errors.ModelFileError, ValueError)
    e = errors.UnknownRobotError("franka", ["panda", "ur5"])
    assert "panda" in str(e) and "ur5" in str(e)
