"""The package's layers only talk through public names (an AST walk over ``graspplan/``).

Two rules, checked on the source of every module (imports inside functions and
``TYPE_CHECKING`` blocks included):

* **Layers.** A module imports only from its own layer or below::

      cli, tools  →  engine, serve, demo, client  →  selector, menu, reachability, viz,
      synthetic  →  robot, learn, sim  →  scene, model  →  utilities (errors, quaternion, …)

* **Private names stay home.** No module imports another module's underscore name
  (``from graspplan.x import _y``), imports an underscore module from outside its package,
  or reads an underscore attribute (``obj._y``) that its own module does not define.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import graspplan

PACKAGE = Path(graspplan.__file__).parent

#: The layers, lowest first: a module's layer is that of its longest listed prefix.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("graspplan", "graspplan.errors", "graspplan.quaternion", "graspplan._io",
     "graspplan.resources", "graspplan.parallel", "graspplan.defaults",
     "graspplan.validate", "graspplan.deprecation"),
    ("graspplan.scene", "graspplan.model"),
    ("graspplan.robot", "graspplan.learn", "graspplan.sim"),
    ("graspplan.selector", "graspplan.menu", "graspplan.reachability", "graspplan.viz",
     "graspplan.synthetic"),
    ("graspplan.engine", "graspplan.serve", "graspplan.demo", "graspplan.client"),
    ("graspplan.cli", "graspplan.tools", "graspplan.__main__"),
)
#: The package's facade: it maps the public names to their modules lazily, so it sits above
#: everything it names (and nothing imports it for more than ``__version__`` and submodules).
FACADE = "graspplan"


def layer_of(module: str) -> int:
    best, level = -1, None
    for i, names in enumerate(LAYERS):
        for n in names:
            if (module == n or module.startswith(n + ".")) and len(n) > best:
                best, level = len(n), i
    if level is None:
        raise AssertionError(f"{module} is in no layer: add it to LAYERS in {__file__}")
    return level


def module_name(path: Path, package: Path = PACKAGE) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules(package: Path = PACKAGE) -> list[tuple[str, Path]]:
    return sorted((module_name(p, package), p) for p in package.rglob("*.py"))


#: Underscore names that are public API of the standard library (NamedTuple's methods,
#: ``os._exit``): not private.
PUBLIC_UNDERSCORE = frozenset({"_replace", "_asdict", "_fields", "_field_defaults", "_make",
                               "_exit"})


def is_private(name: str) -> bool:
    return (name.startswith("_") and not (name.startswith("__") and name.endswith("__"))
            and name not in PUBLIC_UNDERSCORE)


def resolve(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(module: str, path: Path, package: Path = PACKAGE):
    """``(line, imported module, imported name or None)`` of every graspplan import."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    is_package = path.name == "__init__.py"
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "graspplan":
                    yield node.lineno, a.name, None
        elif isinstance(node, ast.ImportFrom):
            target = resolve(module, node, is_package)
            if target.split(".")[0] != "graspplan":
                continue
            for a in node.names:
                sub = f"{target}.{a.name}"
                if (package.parent / (sub.replace(".", "/") + ".py")).exists() or \
                        (package.parent / sub.replace(".", "/") / "__init__.py").exists():
                    yield node.lineno, sub, None  # a submodule
                else:
                    yield node.lineno, target, a.name


def private_names_defined(tree: ast.AST) -> set[str]:
    """Underscore names a module defines: functions, classes, assignments, attributes set."""
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, (ast.Store, ast.Del)):
            out.add(node.attr)
        elif isinstance(node, ast.arg):
            out.add(node.arg)
        elif isinstance(node, ast.alias):
            out.add(node.asname or node.name.split(".")[0])
        elif isinstance(node, ast.keyword) and node.arg:
            out.add(node.arg)  # dataclass/NamedTuple fields built by keyword
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            out.add(node.target.id)
    return {n for n in out if is_private(n)}


def layer_violations(package: Path = PACKAGE) -> list[str]:
    bad = []
    for module, path in modules(package):
        if module == FACADE:
            continue
        here = layer_of(module)
        for line, target, _ in imports(module, path, package):
            if target == FACADE:
                continue  # __version__ and the lazily mapped names' modules
            if layer_of(target) > here:
                bad.append(f"{path.relative_to(package.parent)}:{line}: {module} (layer "
                           f"{here}) imports {target} (layer {layer_of(target)})")
    return bad


def private_violations(package: Path = PACKAGE) -> list[str]:
    bad = []
    for module, path in modules(package):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        own = private_names_defined(tree)
        pkg = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
        where = path.relative_to(package.parent)
        for line, target, name in imports(module, path, package):
            parts = target.split(".")
            for i, part in enumerate(parts):
                if is_private(part):
                    owner = ".".join(parts[:i])
                    if not (pkg == owner or pkg.startswith(owner + ".")):
                        bad.append(f"{where}:{line}: imports the private module {target} "
                                   f"from outside {owner}")
                    break
            if name is not None and is_private(name) and target != module:
                bad.append(f"{where}:{line}: imports the private name {target}.{name}")
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Load)
                    and is_private(node.attr) and node.attr not in own):
                bad.append(f"{where}:{node.lineno}: reads {ast.unparse(node)}, a private "
                           f"name defined elsewhere")
    return bad


#: The fitted attributes of :class:`graspplan.learn.PoseMixture` (scikit-learn style).
ESTIMATOR_ATTRIBUTES = frozenset({"means_", "covariances_", "weights_", "axes_", "kappas_",
                                  "orientation_types_", "precisions_cholesky_"})
#: The modules that own the estimator: the learning code and the menu that serves it.
ESTIMATOR_OWNERS = ("graspplan.learn", "graspplan.menu")


def estimator_violations(package: Path = PACKAGE) -> list[str]:
    """Reads of the estimator's fitted attributes outside its owners (the menu's per-cluster
    view, :meth:`graspplan.menu.GraspMenu.cluster_specs`, is the way in)."""
    bad = []
    for module, path in modules(package):
        if any(module == o or module.startswith(o + ".") for o in ESTIMATOR_OWNERS):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in ESTIMATOR_ATTRIBUTES:
                bad.append(f"{path.relative_to(package.parent)}:{node.lineno}: reads "
                           f"{ast.unparse(node)}")
    return bad


def test_every_module_is_in_a_layer():
    for module, _ in modules():
        layer_of(module)


def test_no_module_imports_from_a_higher_layer():
    bad = layer_violations()
    assert not bad, "imports from a higher layer:\n" + "\n".join(bad)


def test_private_names_are_not_imported_or_read_across_modules():
    bad = private_violations()
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_nothing_outside_learn_reads_the_estimator_internals():
    bad = estimator_violations()
    assert not bad, "estimator internals read outside learn/ and the menu:\n" + "\n".join(bad)


@pytest.mark.parametrize("source, rule", [
    ("def f(mix):\n    return mix.means_[0]\n", estimator_violations),
    ("from graspplan.cli import main\n", layer_violations),
    ("def f():\n    import graspplan.serve.app\n", layer_violations),
    ("from graspplan.robot.description import _KEYS\n", private_violations),
    ("from graspplan.reachability._solver import solve\n", private_violations),
    ("def f(robot):\n    return robot._secret\n", private_violations),
])
def test_the_walk_catches_a_violation(tmp_path, source, rule):
    """A module written to break a rule, in a copy of the package, is reported (and only the
    copy's new module: the checks are not vacuous)."""
    import shutil

    copy = tmp_path / "graspplan"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "scene_probe.py").write_text(source, encoding="utf-8")
    found = [b for b in rule(copy) if "scene_probe" in b]
    assert found, f"{rule.__name__} missed {source!r}"
