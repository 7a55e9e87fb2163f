"""The public API: every name of graspplan.__all__ resolves, lazily (no Pinocchio at import)."""

import subprocess
import sys

import graspplan


def test_every_public_name_resolves():
    for name in graspplan.__all__:
        assert getattr(graspplan, name) is not None, name
    assert set(graspplan._LAZY) <= set(graspplan.__all__)
    assert set(graspplan.__all__) <= set(dir(graspplan))
    assert graspplan.GraspMenu.__module__ == "graspplan.menu"
    assert graspplan.solve_ik.__module__ == "graspplan.robot.ik"


def test_unknown_name_is_an_attribute_error():
    try:
        graspplan.no_such_name  # noqa: B018
    except AttributeError as e:
        assert "no_such_name" in str(e)
    else:
        raise AssertionError("expected AttributeError")


def test_subpackage_all_names_resolve():
    import importlib

    for mod in ("graspplan.learn", "graspplan.robot", "graspplan.synthetic", "graspplan.menu",
                "graspplan.model", "graspplan.learn.convert", "graspplan.resources"):
        m = importlib.import_module(mod)
        for name in m.__all__:
            assert hasattr(m, name), f"{mod}.{name}"


def test_import_is_lazy():
    """``import graspplan`` loads neither numpy, Pinocchio nor the learning code."""
    code = ("import sys, graspplan; print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in ('pinocchio', 'numpy') or m.startswith('graspplan.learn')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
