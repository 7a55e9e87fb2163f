"""Count the names of the glossary's concepts in graspplan's public API (docs/glossary.md).

``python docs/count_names.py`` prints, for each concept, every name it has today with the number
of public functions and methods taking it as a parameter and of public classes having it as a
field, in public modules of ``graspplan/`` (the command-line modules left out). The glossary's
canonical name of a concept is its most used one.
"""

from __future__ import annotations

import ast
import collections
import sys
from pathlib import Path

#: concept -> the names it goes by.
CONCEPTS = {
    "seed configuration": ("q0", "q_current", "q_seed", "seeds"),
    "start of a motion": ("q_start",),
    "goal configuration": ("q_goal", "q_grasp"),
    "random generator": ("rng", "random_state"),
    "integer seed": ("seed",),
    "object": ("obj", "object"),
    "object pose": ("object_pose",),
    "pre-grasp offset": ("pregrasp_offset", "offset"),
}


def _public(path: Path, package: Path) -> bool:
    parts = path.relative_to(package.parent).with_suffix("").parts
    return "cli" not in parts and not any(p.startswith("_") and p != "__init__" for p in parts)


def count(package: Path) -> tuple[collections.Counter, collections.Counter]:
    """(parameter counts, field counts) of every name over the package's public API."""
    wanted = {n for names in CONCEPTS.values() for n in names}
    params: collections.Counter = collections.Counter()
    fields: collections.Counter = collections.Counter()

    def visit(node: ast.AST, in_class: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                if not child.name.startswith("_") or child.name == "__init__":
                    a = child.args
                    for arg in a.posonlyargs + a.args + a.kwonlyargs:
                        params[arg.arg] += arg.arg in wanted
            elif isinstance(child, ast.ClassDef) and not child.name.startswith("_"):
                visit(child, True)
            elif (in_class and isinstance(child, ast.AnnAssign)
                  and isinstance(child.target, ast.Name) and child.target.id in wanted):
                fields[child.target.id] += 1

    for path in sorted(package.rglob("*.py")):
        if _public(path, package):
            visit(ast.parse(path.read_text(encoding="utf-8")), False)
    return params, fields


def main(argv: list[str]) -> int:
    """Print the counts, concept by concept."""
    package = Path(argv[1]) if len(argv) > 1 else Path(__file__).resolve().parents[1] / "graspplan"
    params, fields = count(package)
    for concept, names in CONCEPTS.items():
        ranked = sorted(names, key=lambda n: -(params[n] + fields[n]))
        print(f"{concept}: " + ", ".join(f"{n} ({params[n]} + {fields[n]})" for n in ranked))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
