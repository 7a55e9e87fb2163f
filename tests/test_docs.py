"""The reference (docs/): the command-line page covers the real parser; the API pages' helpers.

The whole reference is built by ``make docs`` (warnings as errors, cross-references checked),
which ``make test`` runs first; these tests build only the command-line page, in a temporary
folder, and check it against :func:`graspplan.cli.build_parser` command by command.
"""

import argparse
import importlib
import inspect
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
sys.path.insert(0, str(DOCS / "_ext"))

import graspplan_api  # noqa: E402  (docs/_ext: the API pages' directive and resolver)

#: The public modules the API reference must have a page for (issue 21, item 8).
PUBLIC = ["graspplan", "graspplan.menu", "graspplan.model", "graspplan.scene",
          "graspplan.selector", "graspplan.learn", "graspplan.robot", "graspplan.reachability",
          "graspplan.sim", "graspplan.serve", "graspplan.client", "graspplan.quaternion",
          "graspplan.errors"]


def commands(parser: argparse.ArgumentParser, prefix=("graspplan",)) -> dict:
    """Every (sub)command path of a parser -> the option strings of that command (``-h``
    aside: sphinx-argparse leaves every command's help flag out)."""
    out = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                path = (*prefix, name)
                out[path] = {s for a in sub._actions for s in a.option_strings
                             if not isinstance(a, argparse._HelpAction)}
                out.update(commands(sub, path))
    return out


def build_cli_page(tmp_path: Path, module: str = "graspplan.cli") -> ET.Element:
    """Build docs/cli.md alone (docutils XML, warnings as errors); ``module`` gives the parser."""
    src = tmp_path / "src"
    src.mkdir()
    page = (DOCS / "cli.md").read_text(encoding="utf-8")
    assert ":module: graspplan.cli\n" in page and ":func: build_parser\n" in page
    (src / "cli.md").write_text(page.replace(":module: graspplan.cli\n", f":module: {module}\n"),
                                encoding="utf-8")
    (src / "conf.py").write_text('extensions = ["myst_parser", "sphinxarg.ext"]\n'
                                 'root_doc = "cli"\nnitpicky = True\n', encoding="utf-8")
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "xml",
                        str(src), str(tmp_path / "out")], capture_output=True, text=True,
                       env=env, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return ET.parse(tmp_path / "out" / "cli.xml").getroot()


def documented(root: ET.Element) -> dict:
    """Section id -> (its title, all text inside it) for every section of the built page."""
    out = {}
    for section in root.iter("section"):
        title = section.find("title")
        for sid in section.get("ids", "").split():
            out[sid] = ("".join(title.itertext()) if title is not None else "",
                        " ".join(section.itertext()))
    return out


def missing_commands(parser: argparse.ArgumentParser, root: ET.Element) -> list[str]:
    """The commands (and ``command --option`` pairs) of ``parser`` the page leaves out."""
    sections = documented(root)
    missing = []
    for path, options in commands(parser).items():
        entry = sections.get("-".join(path))
        if entry is None or entry[0] != path[-1]:
            missing.append(" ".join(path))
            continue
        missing += [f"{' '.join(path)} {o}" for o in sorted(options) if o not in entry[1]]
    return missing


def test_cli_page_documents_every_command_and_option(tmp_path):
    from graspplan.cli import build_parser

    parser = build_parser()
    paths = commands(parser)
    # the real parser: nested groups included, and "reach" is not found inside "reachability"
    assert {("graspplan", "reach"), ("graspplan", "reachability"),
            ("graspplan", "demos", "import-acronym")} <= set(paths)
    assert missing_commands(parser, build_cli_page(tmp_path)) == []


def test_the_cli_check_fails_on_a_page_without_a_command(tmp_path):
    """A parser without ``rename`` and ``demos convert`` renders a page the check refuses."""
    (tmp_path / "cli_without_two.py").write_text(
        "import argparse\n"
        "from graspplan.cli import build_parser as real\n\n"
        "def drop(parser, name):\n"
        "    sub = next(a for a in parser._actions\n"
        "               if isinstance(a, argparse._SubParsersAction))\n"
        "    del sub.choices[name]\n"
        "    sub._choices_actions = [a for a in sub._choices_actions if a.dest != name]\n"
        "    return sub\n\n"
        "def build_parser():\n"
        "    parser = real()\n"
        "    drop(parser, 'rename')\n"
        "    demos = next(a for a in parser._actions\n"
        "                 if isinstance(a, argparse._SubParsersAction)).choices['demos']\n"
        "    drop(demos, 'convert')\n"
        "    return parser\n", encoding="utf-8")
    from graspplan.cli import build_parser

    root = build_cli_page(tmp_path, module="cli_without_two")
    assert missing_commands(build_parser(), root) == ["graspplan demos convert",
                                                       "graspplan rename"]


def test_every_public_module_gets_a_page():
    supporting = graspplan_api.supporting_modules(PUBLIC)
    assert {"graspplan.parallel", "graspplan.resources", "graspplan.synthetic",
            "graspplan.viz"} <= set(supporting)
    assert not set(supporting) & {*PUBLIC, "graspplan.cli", "graspplan.tools", "graspplan._io"}
    pages = graspplan_api.all_pages(PUBLIC + supporting)
    assert set(PUBLIC) <= set(pages)
    assert "graspplan.robot.ik" in pages and "graspplan.learn.mixture" in pages
    assert not [p for p in pages if any(part.startswith("_") for part in p.split("."))]
    conf = (DOCS / "conf.py").read_text(encoding="utf-8")
    index = (DOCS / "api" / "index.rst").read_text(encoding="utf-8")
    for name in PUBLIC:  # the main table and the pages' list name the same modules
        assert f'"{name}"' in conf and f"   {name}\n" in index, name


@pytest.mark.parametrize("module", PUBLIC)
def test_every_public_name_is_described_once(module):
    """Each name is described on its module's page, or linked to the page that describes it."""
    mod = importlib.import_module(module)
    own, reexported = graspplan_api.split_names(mod)
    assert sorted(own + [a for a, _ in reexported]) == sorted(graspplan_api.public_names(mod))
    for alias, target in reexported:
        if inspect.ismodule(getattr(mod, alias)):  # a submodule: it has its own page
            assert target in graspplan_api.all_pages(PUBLIC), (alias, target)
            continue
        owner, _, name = target.rpartition(".")  # described on its defining module's page
        assert name in graspplan_api.split_names(importlib.import_module(owner))[0], target


def test_canonical_names(tmp_path, monkeypatch):
    import graspplan.robot

    robot = graspplan.robot.Robot  # described where it is defined, whatever re-exports it
    defined = f"{robot.__module__}.{robot.__qualname__}"
    assert defined != "graspplan.robot.Robot"
    assert graspplan_api.canonical_name(graspplan.robot, "Robot") == defined
    assert graspplan_api.canonical_name(graspplan, "Robot") == defined

    # a package that re-exports a function of a private module and a constant of a submodule
    pkg = tmp_path / "docpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(
        '"""A package."""\nfrom docpkg._impl import solve\nfrom docpkg.grid import SIZE\n'
        '__all__ = ["solve", "SIZE"]\n', encoding="utf-8")
    (pkg / "_impl.py").write_text('def solve():\n    """Solve."""\n', encoding="utf-8")
    (pkg / "grid.py").write_text('"""Grids."""\n#: The size.\nSIZE = 3\n', encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    docpkg = importlib.import_module("docpkg")
    # defined in a private module: described where it is public
    assert graspplan_api.canonical_name(docpkg, "solve") == "docpkg.solve"
    # a constant: described in the submodule that assigns it
    assert graspplan_api.canonical_name(docpkg, "SIZE") == "docpkg.grid.SIZE"
    own, reexported = graspplan_api.split_names(docpkg)
    assert own == ["solve"] and reexported == [("SIZE", "docpkg.grid.SIZE")]
