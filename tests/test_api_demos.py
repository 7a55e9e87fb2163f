"""Every ``__all__`` name of the demonstration / teacher / experiment modules resolves."""

import importlib

import pytest

MODULES = ["graspplan.learn.streams", "graspplan.learn.teacher", "graspplan.learn.evaluation",
           "graspplan.learn.acronym", "graspplan.experiment", "graspplan.viz.plots",
           "graspplan.tools.make_models"]


@pytest.mark.parametrize("name", MODULES)
def test_all_names_resolve(name):
    mod = importlib.import_module(name)
    for attr in getattr(mod, "__all__", []):
        assert hasattr(mod, attr), f"{name}.__all__ lists {attr!r}, which is not defined"


def test_commands_registered():
    from graspplan.cli import build_parser

    text = build_parser().format_help()
    for cmd in ("demos", "experiment", "plot"):
        assert cmd in text
