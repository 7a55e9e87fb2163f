"""Sphinx configuration of graspplan's documentation (``make docs``)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import graspplan  # noqa: E402

project = "graspplan"
author = "graspplan developers"
copyright = "graspplan developers"  # noqa: A001
release = version = graspplan.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinxarg.ext",
    "matplotlib.sphinxext.plot_directive",
    "graspplan_api",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
nitpicky = True

# the API: docs/_ext/graspplan_api.py writes one page per module into api/generated
# (gitignored), each of which runs its graspplan-module directive
# Signatures without annotations: the numpy-style docstrings give every type, and annotations
# name other libraries' types (numpy, pinocchio), whose inventories cannot be fetched offline.
autodoc_typehints = "none"
autodoc_member_order = "bysource"
autodoc_default_options = {"exclude-members": "__init__, __new__"}
numpydoc_show_class_members = False  # autodoc's :members: lists them, once
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# Markdown: the README and the format references are included, not copied
myst_enable_extensions = ["colon_fence", "dollarmath"]
myst_heading_anchors = 3

# the grasp-frame figure is drawn at build time by docs/grasp_frame_figure.py
plot_include_source = False
plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [("png", 110)]

html_theme = "alabaster"
html_title = f"graspplan {release}"
html_static_path: list[str] = []
html_show_sourcelink = False

# Cross-references that cannot resolve, each explained here. References to public aliases
# (graspplan.robot.Robot), short names (Robot.jacobian) and instance attributes resolve through
# docs/_ext/graspplan_api.py (`sphinx -v` logs each one).
nitpick_ignore = [
    # a constant of graspplan/reachability/__init__.py outside its __all__ (a docstring fix
    # there is left to the lead: that file is being rewritten)
    ("py:data", "ROWS_PER_UNIT"),
]
nitpick_ignore_regex = [
    # other libraries (numpy, scipy, pydantic, the standard library …): no intersphinx
    # inventory can be fetched on a machine without network, so their names stay plain text
    (r"py:.*", r"(?!graspplan(\.|$)).*\..*"),
]

# the main modules of the API reference, as docs/api/index.rst lists them (every other public
# module of the package gets a page among the supporting modules)
graspplan_api_modules = [
    "graspplan", "graspplan.menu", "graspplan.model", "graspplan.scene", "graspplan.selector",
    "graspplan.learn", "graspplan.robot", "graspplan.reachability", "graspplan.sim",
    "graspplan.serve", "graspplan.client", "graspplan.quaternion", "graspplan.errors",
]
