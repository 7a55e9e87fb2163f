"""Sphinx helpers for graspplan's API reference.

* ``.. graspplan-module:: NAME`` documents the public names a module *defines* (``__all__``,
  or its public top-level names) with autodoc, and lists the names it re-exports in a table
  whose links go to the one place each object is described (its defining module).
* A ``missing-reference`` handler resolves a Python cross-reference to a public alias
  (``graspplan.robot.Robot``, ``graspplan.GraspMenu``, ``solve_ik`` inside a module that imports
  it) to that one description, so each object is documented once and reachable by every public
  name.
"""

from __future__ import annotations

import ast
import functools
import importlib
import inspect
import pkgutil
import re
from pathlib import Path
from types import ModuleType

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective

logger = logging.getLogger(__name__)


def _top_level_names(module: ModuleType) -> set[str]:
    """Names bound at the top level of a module's source by a def, class or assignment."""
    return _top_level_names_of(module.__name__)


@functools.cache
def _top_level_names_of(name: str) -> frozenset[str]:
    module = importlib.import_module(name)
    try:
        source = Path(inspect.getsourcefile(module) or "").read_text(encoding="utf-8")
    except (OSError, TypeError):
        return frozenset()
    names: set[str] = set()
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    names.add(t.id)
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names.add(node.target.id)
    return frozenset(names)


def _imported_from(module: ModuleType) -> dict[str, str]:
    """``name -> module`` for the ``from X import name`` statements of a module's source."""
    return _imported_from_of(module.__name__)


@functools.cache
def _imported_from_of(name: str) -> dict[str, str]:
    module = importlib.import_module(name)
    try:
        source = Path(inspect.getsourcefile(module) or "").read_text(encoding="utf-8")
    except (OSError, TypeError):
        return {}
    out: dict[str, str] = {}
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                out[a.asname or a.name] = node.module
    return out


def _is_private(dotted: str) -> bool:
    """Whether a dotted module name has a component with a leading underscore."""
    return any(part.startswith("_") for part in dotted.split("."))


def public_names(module: ModuleType) -> list[str]:
    """A module's public names: its ``__all__``, else its public top-level names."""
    names = getattr(module, "__all__", None)
    if names is None:
        names = sorted(n for n in _top_level_names(module) if not n.startswith("_"))
    return [n for n in names if n != "__version__"]


def canonical_name(module: ModuleType, name: str) -> str:
    """The dotted name under which ``module.name`` is described: where it is defined."""
    obj = getattr(module, name)
    if inspect.ismodule(obj):
        return obj.__name__
    if name in _top_level_names(module):
        return f"{module.__name__}.{name}"
    owner = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", None)
    if (inspect.isclass(obj) or inspect.isroutine(obj)) and owner and qualname:
        if _is_private(owner):  # defined in a private module: described where it is public
            return f"{module.__name__}.{name}"
        return f"{owner}.{qualname}"
    source = _imported_from(module).get(name)  # a constant re-exported from a submodule
    if source is not None:
        return canonical_name(importlib.import_module(source), name)
    return f"{module.__name__}.{name}"


def split_names(module: ModuleType) -> tuple[list[str], list[tuple[str, str]]]:
    """The public names a module defines, and ``(name, canonical)`` for those it re-exports."""
    own, reexported = [], []
    for name in public_names(module):
        target = canonical_name(module, name)
        if target == f"{module.__name__}.{name}" and not inspect.ismodule(getattr(module, name)):
            own.append(name)
        else:
            reexported.append((name, target))
    return own, reexported


class ModuleDirective(SphinxDirective):
    """``.. graspplan-module:: NAME``: a module's docstring, its own names, its re-exports."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        """The module's docstring, its re-export table and its own members, as nodes."""
        name = self.arguments[0]
        module = importlib.import_module(name)
        own, reexported = split_names(module)
        lines = [f".. automodule:: {name}", "   :no-members:", ""]
        if reexported:
            lines += ["", ".. rubric:: Re-exported here", "",
                      ".. list-table::", "   :widths: 25 75", ""]
            for alias, target in reexported:
                obj = getattr(module, alias)
                kind = "mod" if inspect.ismodule(obj) else "obj"
                doc = (inspect.getdoc(obj) or "") if kind == "mod" or callable(obj) else ""
                summary = " ".join(doc.split("\n\n")[0].split())
                context = target if kind == "mod" else getattr(obj, "__module__", name)
                lines += [f"   * - :{kind}:`{alias} <{target}>`",
                          f"     - .. currentmodule:: {context}", "",
                          f"       {summary} (:{kind}:`{target}`)" if summary
                          else f"       :{kind}:`{target}`"]
            lines.append("")
        if own:
            lines += ["", ".. currentmodule:: " + name, ""]
            for member in own:
                obj = getattr(module, member)
                if inspect.isclass(obj):
                    lines += [f".. autoclass:: {member}", "   :members:"]
                    if public_bases(obj.__bases__) != [object]:
                        lines.append("   :show-inheritance:")
                    lines.append("")
                elif inspect.isroutine(obj):
                    lines += [f".. autofunction:: {member}", ""]
                else:
                    lines += [f".. autodata:: {member}"]
                    if not _plain_value(obj):  # a path of this checkout, a long table …
                        lines.append("   :no-value:")
                    lines.append("")
        container = nodes.container()
        self.state.nested_parse(StringList(lines, source=f"<graspplan-module {name}>"),
                                self.content_offset, container)
        return container.children


def _summary(module: ModuleType) -> str:
    """The first paragraph of a module's docstring, on one line."""
    doc = inspect.getdoc(module) or ""
    return " ".join(doc.split("\n\n")[0].split())


def submodules(name: str) -> list[str]:
    """The public submodules of a package (none for a module), sorted."""
    module = importlib.import_module(name)
    if not hasattr(module, "__path__"):
        return []
    return sorted(f"{name}.{m.name}" for m in pkgutil.iter_modules(module.__path__)
                  if not m.name.startswith("_"))


def module_table(names: list[str]) -> list[str]:
    """reST lines of a two-column table: each module, linked, and its summary.

    Each summary is read in its own module (its short cross-references resolve there).
    """
    lines = [".. list-table::", "   :widths: 30 70", ""]
    for name in names:
        summary = _summary(importlib.import_module(name))
        lines += [f"   * - :mod:`{name}`", f"     - .. currentmodule:: {name}", "",
                  f"       {summary}"]
    return lines + [""]


#: Top-level modules that get no API page: the command line has its own page (from its
#: parser), the tools are scripts (``python -m graspplan.tools.NAME``).
NOT_IN_API = ("graspplan.cli", "graspplan.tools")


def supporting_modules(main: list[str]) -> list[str]:
    """The package's other public top-level modules: every one not in ``main`` nor NOT_IN_API.

    A module added to the package gets its page without a change to the documentation.
    """
    package = importlib.import_module("graspplan")
    found = (f"graspplan.{m.name}" for m in pkgutil.iter_modules(package.__path__)
             if not m.name.startswith("_"))
    return sorted(n for n in found if n not in main and n not in NOT_IN_API)


class ModuleTableDirective(SphinxDirective):
    """``.. graspplan-module-table::``: a table of modules with their summaries.

    The modules are the content's lines, or with ``:supporting:`` those of
    :func:`supporting_modules`; ``:toctree:`` adds their pages to the table of contents.
    """

    has_content = True
    option_spec = {"supporting": directives.flag, "toctree": directives.flag}

    def run(self) -> list[nodes.Node]:
        """The table (and the hidden toctree), as nodes."""
        if "supporting" in self.options:
            names = supporting_modules(list(self.config.graspplan_api_modules))
        else:
            names = [line.strip() for line in self.content if line.strip()]
        lines = module_table(names) + [".. currentmodule:: None", ""]
        if "toctree" in self.options:
            lines += [".. toctree::", "   :hidden:", ""]
            lines += [f"   generated/{name}" for name in names]
        container = nodes.container()
        self.state.nested_parse(StringList(lines, source="<module table>"),
                                self.content_offset, container)
        return container.children


def page_text(name: str) -> str:
    """The reST source of one module's page (``api/generated/NAME.rst``)."""
    children = [] if name == "graspplan" else submodules(name)
    lines = [name, "=" * len(name), "", f".. graspplan-module:: {name}", ""]
    if children:
        lines += [".. rubric:: Submodules", "", ".. graspplan-module-table::", ""]
        lines += [f"   {c}" for c in children]
        lines += ["", ".. toctree::", "   :hidden:", ""]
        lines += [f"   {c}" for c in children]
    return "\n".join(lines) + "\n"


def all_pages(roots: list[str]) -> list[str]:
    """Every module that gets a page: the roots and, recursively, their public submodules."""
    out: list[str] = []
    stack = list(roots)
    while stack:
        name = stack.pop(0)
        if name not in out:
            out.append(name)
            if name != "graspplan":
                stack[:0] = submodules(name)
    return out


def write_pages(app) -> None:
    """Write (when changed) one page per documented module into ``api/generated``."""
    folder = Path(app.srcdir) / "api" / "generated"
    folder.mkdir(parents=True, exist_ok=True)
    wanted = {}
    main = list(app.config.graspplan_api_modules)
    for name in all_pages(main + supporting_modules(main)):
        wanted[f"{name}.rst"] = page_text(name)
    for stale in folder.glob("*.rst"):
        if stale.name not in wanted:
            stale.unlink()
    for fname, text in wanted.items():
        path = folder / fname
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")


def _resolve_alias(app, env, node, contnode):
    """Resolve a Python reference to a public alias to the one description of the object.

    Each resolution is logged at verbose level (``sphinx -v``): the references that rely on it.
    """
    found = _resolve(app, env, node, contnode)
    if found is not None:
        logger.verbose("graspplan-api: %s %r -> %s", node["reftype"], node["reftarget"],
                       found.get("refid") or found.get("refuri"), location=node)
    return found


def _resolve(app, env, node, contnode):
    """The reference node for ``node`` (see :func:`_resolve_alias`), or None."""
    if node.get("refdomain") != "py":
        return None
    # a target wrapped across two docstring lines reads "graspplan.robot. Robot": no Python
    # name holds a space
    target = re.sub(r"\s+", "", node["reftarget"]).lstrip(".~")
    candidates = [target]
    modname = node.get("py:module")
    if modname and "." not in target.split("(")[0]:
        candidates.insert(0, f"{modname}.{target}")
    classname = node.get("py:class")
    if modname and classname:
        candidates.insert(0, f"{modname}.{classname}.{target}")
    domain = env.get_domain("py")
    found = _resolve_candidates(app, env, node, contnode, domain, candidates)
    if found is not None:
        return found
    # a short name (``Robot.jacobian``, ``CollisionAvoidanceLimit``): the one object described
    # under that name anywhere, as a leading dot asks for (several: left unresolved)
    found = _resolve_fuzzy(app, env, node, contnode, domain, target, node["reftype"])
    if found is not None or node["reftype"] not in ("attr", "data"):
        return found
    # an instance attribute or dataclass field (``Robot.model``), documented in its class's
    # Attributes section: the reference goes to the class
    owner, _, attr = target.rpartition(".")
    if not owner and classname:
        owner = classname
    if not owner:
        return None
    for dotted in ([f"{modname}.{owner}"] if modname else []) + [owner]:
        cls = _import_dotted(_canonical_of_dotted(dotted) or dotted)
        if inspect.isclass(cls) and _has_attribute(cls, attr):
            break
    else:
        return None
    canonical = f"{cls.__module__}.{cls.__qualname__}"
    newnode = node.deepcopy()
    newnode["reftarget"] = canonical
    newnode["refspecific"] = False
    return domain.resolve_xref(env, node["refdoc"], app.builder, "class", canonical, newnode,
                               contnode)


def _resolve_fuzzy(app, env, node, contnode, domain, target, reftype):
    """The one object described under a name ending in ``target`` (None: none or several)."""
    matches = domain.find_obj(env, node.get("py:module"), node.get("py:class"), target,
                              reftype, 1)
    if len(matches) != 1:
        return None
    newnode = node.deepcopy()
    newnode["reftarget"] = matches[0][0]
    newnode["refspecific"] = False
    return domain.resolve_xref(env, node["refdoc"], app.builder, reftype, matches[0][0],
                               newnode, contnode)


def _import_dotted(dotted: str):
    """The object a dotted ``graspplan`` name refers to (None: no such object)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _has_attribute(cls, name: str) -> bool:
    """Whether ``cls`` has an instance attribute or field ``name`` (set, annotated or listed)."""
    if name in getattr(cls, "__dataclass_fields__", {}) or name in getattr(cls, "_fields", ()):
        return True
    for klass in cls.__mro__:
        if name in getattr(klass, "__annotations__", {}):
            return True
        try:
            source = inspect.getsource(klass)
        except (OSError, TypeError):
            continue
        if re.search(rf"self\.{re.escape(name)}\s*[:=]", source):
            return True
    return False


def _resolve_candidates(app, env, node, contnode, domain, candidates):
    """The first of ``candidates`` whose canonical name is described, as a reference node."""
    for dotted in candidates:
        canonical = _canonical_of_dotted(dotted)
        if canonical is None or canonical == dotted:
            continue
        newnode = node.deepcopy()
        newnode["reftarget"] = canonical
        newnode["refspecific"] = False
        found = domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"],
                                    canonical, newnode, contnode)
        if found is not None:
            return found
    return None


def _canonical_of_dotted(dotted: str) -> str | None:
    """``graspplan.robot.Robot`` -> ``graspplan.robot.robot.Robot`` (None: not importable)."""
    parts = dotted.split(".")
    if parts[0] != "graspplan":
        return None
    for i in range(len(parts) - 1, 0, -1):
        modname = ".".join(parts[:i])
        try:
            module = importlib.import_module(modname)
        except ImportError:
            continue
        obj = module
        try:
            for j, attr in enumerate(parts[i:]):
                if j == 0 and inspect.ismodule(obj):
                    prefix = canonical_name(obj, attr)
                    obj = getattr(obj, attr)
                else:
                    prefix = f"{prefix}.{attr}"
                    obj = getattr(obj, attr)
        except AttributeError:
            return None
        if inspect.isclass(obj) or inspect.isroutine(obj):
            qualname = getattr(obj, "__qualname__", None)
            owner = getattr(obj, "__module__", None)
            if owner and qualname and "<locals>" not in qualname and not _is_private(owner):
                return f"{owner}.{qualname}"
        return prefix
    return None


def public_bases(bases) -> list:
    """A class's bases as shown: a private base is replaced by its own bases."""
    out: list = []
    for base in bases:
        stack = [base]
        while stack:
            b = stack.pop(0)
            if getattr(b, "__name__", "").startswith("_"):
                stack[:0] = list(b.__bases__)
            elif b not in out:
                out.append(b)
    return out


def _public_bases(app, name, obj, options, bases):
    """``autodoc-process-bases``: show :func:`public_bases`."""
    bases[:] = public_bases(bases)


def _plain_value(value) -> bool:
    """Whether a constant's value reads well in its signature (a number, a short string …)."""
    if isinstance(value, bool | int | float | str | tuple | frozenset) and len(repr(value)) <= 80:
        return not isinstance(value, tuple | frozenset) or all(map(_plain_value, value))
    return False


def _no_inherited_docstring(app, what, name, obj, options, lines):
    """A constant without a doc comment gets no docstring (not ``int``'s or ``dict``'s)."""
    if what in ("data", "attribute") and lines:
        type_doc = inspect.getdoc(type(obj)) or ""
        if "\n".join(lines).strip() == type_doc.strip():
            lines[:] = []


def _heading_underlines(app, what, name, obj, options, lines):
    """Lengthen a docstring heading's underline that is shorter than its title.

    Docutils refuses such a heading; the reference renders the heading the author meant.
    """
    for i in range(1, len(lines)):
        title, rule = lines[i - 1].rstrip(), lines[i].strip()
        if (title and rule and set(rule) <= set("-=~") and len(set(rule)) == 1
                and len(rule) >= 3 and len(rule) < len(title.strip())):
            lines[i] = lines[i].replace(rule, rule[0] * len(title.strip()))


def setup(app):
    """Register the directive, the reference resolver and the base-class filter."""
    app.connect("autodoc-process-bases", _public_bases)
    app.connect("autodoc-process-docstring", _heading_underlines, priority=100)
    app.connect("autodoc-process-docstring", _no_inherited_docstring, priority=100)
    app.add_config_value("graspplan_api_modules", [], "env")
    app.add_directive("graspplan-module", ModuleDirective)
    app.add_directive("graspplan-module-table", ModuleTableDirective)
    app.connect("builder-inited", write_pages)
    app.connect("missing-reference", _resolve_alias)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
