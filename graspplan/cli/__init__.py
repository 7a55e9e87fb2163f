"""The ``graspplan`` command line: one module per command group, each with ``register()``.

Every command takes ``--json`` (one JSON object on stdout). Bad input gives a message on stderr
and exit code 2; nothing partial is written.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from graspplan import __version__
from graspplan.errors import GraspPlanError, InputError

__all__ = ["main", "build_parser", "emit", "add_json_flag", "check_output_path"]

#: Command modules under ``graspplan.cli``; each defines ``register(subparsers)``.
_COMMAND_MODULES = (
    "learn", "menu", "robot", "demos", "experiment", "plot",
    "select", "reachability", "demo", "view", "serve",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every installed command."""
    parser = argparse.ArgumentParser(
        prog="graspplan",
        description="Learn grasp affordances from demonstration and reach them with a robot.",
    )
    parser.add_argument("--version", action="version", version=f"graspplan {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMAND_MODULES:
        try:
            mod = importlib.import_module(f"graspplan.cli.{name}")
        except ModuleNotFoundError as e:  # a command group not written yet
            if e.name == f"graspplan.cli.{name}":
                continue
            raise
        mod.register(sub)
    return parser


def check_output_path(path) -> Path:
    """An output file name whose folder exists and is writable (checked before any work)."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{path}: output folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{path}: output folder {folder} is not writable")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, not a file name")
    return path


def add_json_flag(p: argparse.ArgumentParser) -> None:
    """Add the common ``--json`` flag."""
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def emit(args: argparse.Namespace, obj: dict, text: str | None = None) -> None:
    """Print ``obj`` as JSON when ``--json`` was given, otherwise ``text`` (or ``obj`` pretty)."""
    if getattr(args, "json", False):
        sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")
    else:
        sys.stdout.write((text if text is not None else json.dumps(obj, indent=2)) + "\n")
    sys.stdout.flush()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except InputError as e:
        print(f"graspplan {args.command}: error: {e}", file=sys.stderr)
        return 2
    except GraspPlanError as e:
        print(f"graspplan {args.command}: failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"graspplan {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)
