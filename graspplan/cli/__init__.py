"""The ``graspplan`` command line: one module per command group, each with ``register()``.

Every command takes ``--json`` (one JSON object on stdout). Bad input gives a message on stderr
and exit code 2; nothing partial is written.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from graspplan import __version__
from graspplan.engine import MAX_PREGRASP_OFFSET, MAX_SEED  # requests' bounds
from graspplan.errors import GraspPlanError, InputError

__all__ = ["main", "build_parser", "emit", "add_json_flag", "check_output_path", "bounded_int",
           "bounded_float", "seed_int", "json_safe", "interrupted_exit", "MAX_SEED",
           "MAX_PREGRASP_OFFSET"]

#: Bounds shared by the commands (stated in each option's --help).
MAX_WORKERS = 4096
MAX_CANDIDATES = 10_000  #: grasp poses sampled by ``select`` / ``reach --model``
MAX_RATE = 10_000.0  #: control rate of ``reach`` [Hz]

#: Exit code of an internal error (an exception graspplan did not raise on purpose), as
#: sysexits' EX_SOFTWARE.
EXIT_INTERNAL = 70
#: The environment variable that turns ``--debug`` on.
DEBUG_ENV = "GRASPPLAN_DEBUG"
#: What to lower when a command runs out of memory: its size bounds.
_SIZE_HINTS = {
    "learn": "the demonstrations' rows (at most 2 000 000), --restarts or --max-clusters",
    "reachability": "--grid, --yaws or --samples (at most 1e8 grasp checks)",
    "select": "-n, the scene's shapes (at most 1 000) or the mesh sizes (at most 64 MiB)",
    "reach": "the scene's shapes (at most 1 000), --rate or --duration",
    "serve": "--workers (at most 64), the models or the scene",
}
_DEFAULT_HINT = ("the input's size: scenes hold at most 1 000 shapes, models 1 000 clusters, "
                 "robots 64 joints, meshes 64 MiB")

#: Command modules under ``graspplan.cli``; each defines ``register(subparsers)``.
_COMMAND_MODULES = (
    "learn", "menu", "robot", "demos", "experiment", "plot",
    "select", "reachability", "demo", "view", "serve",
    "rename", "verify", "refine",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every installed command."""
    parser = argparse.ArgumentParser(
        prog="graspplan",
        description="Learn grasp affordances from demonstration and reach them with a robot.",
    )
    parser.add_argument("--version", action="version", version=f"graspplan {__version__}")
    parser.add_argument("--debug", action="store_true",
                        help=f"let an internal error print its traceback (also ${DEBUG_ENV}=1)")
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


def check_output_path(path, *, what: str | None = None) -> Path:
    """An output file name that can be written (checked before any work).

    See :func:`graspplan._io.check_output_path`: the folder exists and accepts a new file, an
    existing target is a regular file (a device, FIFO or folder is refused, never replaced).
    """
    from graspplan._io import check_output_path as _check

    return _check(path, what=what)


def _parse_number(text, kind: type, expected: str):
    """``text`` stripped and read as ``kind`` (int or float), or an argparse error."""
    try:
        return kind(str(text).strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None


def bounded_int(lo: int, hi: int | None, *, name: str = "value"):
    """An argparse ``type=``: an integer in ``[lo, hi]`` (``hi=None``: no upper bound).

    A bad value is an argparse error (exit 2) that states the bounds.
    """
    def parse(text):
        v = _parse_number(text, int, "an integer")
        if v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"between {lo} and {hi}"
            raise argparse.ArgumentTypeError(f"must be {rng}, got {v}")
        return v

    parse.__name__ = name  # argparse names the type in some messages
    return parse


def bounded_float(lo: float, hi: float, *, name: str = "value", lo_open: bool = False):
    """An argparse ``type=``: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``)."""
    def parse(text):
        v = _parse_number(text, float, "a number")
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if (v <= lo if lo_open else v < lo) or v > hi:
            left = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(f"must be in {left}{lo:g}, {hi:g}], got {v:g}")
        return v

    parse.__name__ = name
    return parse


#: ``--seed``: a non-negative integer (numpy refuses negative seeds).
seed_int = bounded_int(0, MAX_SEED, name="seed")


def add_json_flag(p: argparse.ArgumentParser) -> None:
    """Add the common ``--json`` flag."""
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def json_safe(obj):
    """``obj`` with every non-finite float (NaN, ±inf) replaced by ``None`` (JSON ``null``).

    Numpy scalars and arrays become plain Python numbers and lists.
    """
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (bool, int, str)) or obj is None:
        return obj
    tolist = getattr(obj, "tolist", None)  # numpy scalars and arrays
    if tolist is not None:
        return json_safe(tolist())
    return obj


def emit(args: argparse.Namespace, obj: dict, text: str | None = None) -> None:
    """Print ``obj`` as JSON when ``--json`` was given, otherwise ``text`` (or ``obj`` pretty).

    The JSON is always valid: a non-finite number is written as ``null``.
    """
    if getattr(args, "json", False):
        sys.stdout.write(json.dumps(json_safe(obj), allow_nan=False) + "\n")
    else:
        sys.stdout.write((text if text is not None
                          else json.dumps(json_safe(obj), indent=2, allow_nan=False)) + "\n")
    sys.stdout.flush()


def interrupted_exit(command: str | None, e: BaseException) -> int:
    """The message and exit code of Ctrl-C (130) or a termination signal (128 + its number)."""
    who = f"graspplan{' ' + command if command else ''}"
    signum = getattr(e, "signum", None)
    if signum is None:
        print(f"{who}: interrupted", file=sys.stderr)
        return 130
    print(f"{who}: terminated ({getattr(e, 'name', signum)})", file=sys.stderr)
    return 128 + int(signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    old_handlers: dict = {}
    try:
        if threading.current_thread() is threading.main_thread():
            from graspplan.parallel import terminate_on_signals

            old_handlers = terminate_on_signals()  # SIGTERM / SIGHUP clean up like Ctrl-C
        return _run(argv)
    except KeyboardInterrupt as e:  # while installing the handlers
        return interrupted_exit(None, e)
    finally:
        if old_handlers:
            from graspplan.parallel import restore_signals

            restore_signals(old_handlers)


def _run(argv: Sequence[str] | None) -> int:
    args = None
    try:
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as e:  # argparse: --help / --version (0) or a bad argument (2)
            return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
        rc = args.func(args)
    except InputError as e:
        print(f"graspplan {getattr(args, 'command', '')}: error: {e}", file=sys.stderr)
        return 2
    except GraspPlanError as e:
        print(f"graspplan {getattr(args, 'command', '')}: failed: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as e:  # also parallel.Terminated (SIGTERM, SIGHUP)
        return interrupted_exit(getattr(args, "command", None), e)
    except MemoryError as e:  # a size problem: the message names what to lower
        command = getattr(args, "command", "") or ""
        detail = f" ({_one_line(e)})" if str(e) else ""
        print(f"graspplan {command}: error: out of memory{detail}: the input is too large for "
              f"this machine; lower {_SIZE_HINTS.get(command, _DEFAULT_HINT)}", file=sys.stderr)
        return 2
    except Exception as e:  # the last line of defence: one line, the traceback in a file
        if getattr(args, "debug", False) or os.environ.get(DEBUG_ENV, "") not in ("", "0"):
            raise
        log = _save_traceback(e)
        where = (f"traceback in {log}; " if log else "") + "run again with --debug to print it"
        print(f"graspplan: internal error: {type(e).__name__}: {_one_line(e)} ({where})",
              file=sys.stderr)
        return EXIT_INTERNAL
    return int(rc or 0)


def _one_line(e: BaseException, limit: int = 500) -> str:
    text = " ".join(str(e).split())
    return text if len(text) <= limit else text[:limit] + "…"


def _save_traceback(e: BaseException) -> str | None:
    """The traceback of ``e`` in a new file in the temporary folder (None when unwritable)."""
    import tempfile
    import traceback

    try:
        fd, path = tempfile.mkstemp(prefix="graspplan-internal-error-", suffix=".log")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(f"graspplan {__version__}: {' '.join(sys.argv)}\n")
            f.write("".join(traceback.format_exception(type(e), e, e.__traceback__)))
    except OSError:
        return None
    return path
