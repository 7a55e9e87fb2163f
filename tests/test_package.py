"""The public API: every name in __all__ resolves (mink once exported an undefined name)."""

import importlib
import pkgutil

import pytest

import graspplan

#: Every module of the package (the meshcat server entry point included).
MODULES = ["graspplan"] + sorted(
    m.name for m in pkgutil.walk_packages(graspplan.__path__, "graspplan."))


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


def test_every_command_is_registered():
    from graspplan.cli import _COMMAND_MODULES, build_parser

    text = build_parser().format_help()
    for cmd in ("learn", "menu", "select", "fk", "ik", "reach", "reachability", "demo", "view",
                "demos", "experiment", "plot"):
        assert cmd in text
    for name in _COMMAND_MODULES:  # every listed command module exists
        importlib.import_module(f"graspplan.cli.{name}")


def test_pyproject_lists_every_subpackage():
    """setuptools' explicit package list (needed to ship robots/ and models/) is complete."""
    from pathlib import Path

    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: the tomli backport (a dependency there)
        import tomli as tomllib

    root = Path(graspplan.__file__).resolve().parents[1]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {".".join(p.parent.relative_to(root).parts)
             for p in (root / "graspplan").rglob("__init__.py")}
    assert found <= listed, f"add to pyproject's packages: {sorted(found - listed)}"
    assert cfg["package-dir"] == {"graspplan.data.robots": "robots",
                                  "graspplan.data.models": "models"}


def test_plotting_needs_no_extra():
    """matplotlib is a runtime dependency: plot, experiment and reachability draw figures by
    default, so a plain install must not fail on them."""
    from importlib.metadata import requires

    deps = [r.split(";")[0].replace(" ", "") for r in requires("graspplan") or []
            if "extra ==" not in r]
    assert any(d.startswith("matplotlib") for d in deps), deps
