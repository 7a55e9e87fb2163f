"""The public API: every name in __all__ resolves (mink once exported an undefined name)."""

import importlib
import pkgutil
import re
from pathlib import Path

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


def _pyproject() -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: the tomli backport (a dependency there)
        import tomli as tomllib

    root = Path(graspplan.__file__).resolve().parents[1]
    return tomllib.loads((root / "pyproject.toml").read_text())


def test_version_is_the_distributions_and_pyprojects_and_pep440():
    from importlib.metadata import version

    from packaging.version import InvalidVersion, Version  # pytest depends on packaging

    v = graspplan.__version__
    assert v == version("graspplan"), "reinstall (make venv): the metadata is stale"
    assert v == _pyproject()["project"]["version"]
    try:
        assert str(Version(v)) == v, f"{v!r} is not in PEP 440's normal form"
    except InvalidVersion:
        raise AssertionError(f"{v!r} is not a PEP 440 version") from None


def test_error_hierarchy():
    from graspplan import errors

    for cls in (errors.InputError, errors.ModelFileError, errors.DemonstrationError,
                errors.UnknownRobotError, errors.SolverError, errors.TrajectoryError):
        assert issubclass(cls, errors.GraspPlanError)
    assert issubclass(errors.ModelFileError, ValueError)
    e = errors.UnknownRobotError("franka", ["panda", "ur5"])
    assert "panda" in str(e) and "ur5" in str(e)


def listed_commands(help_text: str, metavar: str = "COMMAND") -> set[str]:
    """The command names of ``graspplan --help``: the first word of each entry of its command
    list (argparse indents them by 4 spaces under ``COMMAND``), whole words only; empty when
    the help has no such list.
    """
    head = f"\n  {metavar}\n"
    if head not in help_text:
        return set()
    section = help_text.split(head, 1)[1].split("\noptions:")[0]
    return set(re.findall(r"^ {4}([a-z][a-z0-9-]*)(?=\s|$)", section, re.M))


def test_listed_commands_reads_whole_words():
    text = ("usage: graspplan COMMAND\n\npositional arguments:\n  COMMAND\n"
            "    reachability  fractions\n    demo          the job\n\noptions:\n"
            "    -h, --help\n")
    assert listed_commands(text) == {"reachability", "demo"}  # no "reach" inside it


COMMANDS = {"learn", "menu", "select", "fk", "ik", "reach", "reachability", "demo", "view",
            "demos", "experiment", "plot", "serve"}


def test_every_command_is_registered(capsys):
    from graspplan.cli import _COMMAND_MODULES, build_parser

    parser = build_parser()
    listed = listed_commands(parser.format_help())
    assert COMMANDS <= listed, f"not in graspplan --help: {sorted(COMMANDS - listed)}"
    for cmd in sorted(listed):  # each listed name is a command of its own, with its own help
        with pytest.raises(SystemExit) as e:
            parser.parse_args([cmd, "--help"])
        assert e.value.code == 0, cmd
        assert capsys.readouterr().out.startswith(f"usage: graspplan {cmd} "), cmd
    for name in _COMMAND_MODULES:  # every listed command module exists
        importlib.import_module(f"graspplan.cli.{name}")


def _help(parser, argv, capsys) -> str:
    with pytest.raises(SystemExit) as e:
        parser.parse_args([*argv, "--help"])
    assert e.value.code == 0, argv
    return capsys.readouterr().out


def test_every_command_takes_json(capsys):
    """The README: "Every command takes --json" (subcommands included)."""
    from graspplan.cli import build_parser

    parser = build_parser()
    todo = [[c] for c in sorted(listed_commands(parser.format_help()))]
    seen = []
    while todo:
        argv = todo.pop()
        text = _help(parser, argv, capsys)
        subs = listed_commands(text, "SUBCOMMAND")
        if subs:
            todo += [[*argv, c] for c in sorted(subs)]
            continue
        seen.append(" ".join(argv))
        assert re.search(r"^  --json\b", text, re.M), f"graspplan {' '.join(argv)}: no --json"
    assert {"serve", "demos simulate", "demos import-acronym", "reachability"} <= set(seen)


def test_pyproject_lists_every_subpackage():
    """setuptools' explicit package list (needed to ship robots/ and models/) is complete."""
    root = Path(graspplan.__file__).resolve().parents[1]
    cfg = _pyproject()["tool"]["setuptools"]
    listed = set(cfg["packages"])
    found = {".".join(p.parent.relative_to(root).parts)
             for p in (root / "graspplan").rglob("__init__.py")}
    assert found <= listed, f"add to pyproject's packages: {sorted(found - listed)}"
    assert cfg["package-dir"] == {"graspplan.data.robots": "robots",
                                  "graspplan.data.models": "models"}


def test_plotting_needs_no_extra():
    """matplotlib is a runtime dependency: plot and experiment draw figures by default (and
    reachability with --plot), so a plain install must not fail on them."""
    from importlib.metadata import requires

    deps = [r.split(";")[0].replace(" ", "") for r in requires("graspplan") or []
            if "extra ==" not in r]
    assert any(d.startswith("matplotlib") for d in deps), deps


def _ci_run(tmp_path, *, python310: str | None, pyenv_made: bool = False):
    """``.ci/run`` with a recording ``make`` first on PATH, and a ``python3.10`` whose script
    is ``python310`` (``None``: none on PATH); ``PYENV_ROOT`` is ``tmp_path/pyenv`` (empty
    unless ``pyenv_made``).
    """
    import os
    import subprocess

    root = Path(graspplan.__file__).resolve().parents[1]
    bin_ = tmp_path / "bin"
    bin_.mkdir(parents=True)
    log = tmp_path / "make.log"
    (bin_ / "make").write_text(f'#!/bin/sh\necho "$GRASPPLAN_REQUIRE_DATA $*" >> {log}\n')
    fakes = ["make"]
    if python310 is not None:
        (bin_ / "python3.10").write_text(python310)
        fakes.append("python3.10")
    for f in fakes:
        (bin_ / f).chmod(0o755)
    if not pyenv_made:
        (tmp_path / "pyenv").mkdir()
    env = {**os.environ, "PATH": f"{bin_}:{os.environ['PATH']}",
           "PYENV_ROOT": str(tmp_path / "pyenv")}
    r = subprocess.run(["bash", str(root / ".ci" / "run")], capture_output=True, text=True,
                       env=env, timeout=60)
    calls = log.read_text().splitlines() if log.exists() else []
    return r, [c for c in calls if not c.endswith(" browser")]


#: a python3.10 that runs (it answers the version check)
_WORKING = "#!/bin/sh\nexit 0\n"
#: a pyenv shim when 3.10 is installed but not selected: on PATH, runs nothing
_SHIM = "#!/bin/sh\necho 'pyenv: python3.10: command not found' >&2\nexit 127\n"


def test_ci_runs_the_tests_on_python_3_10_when_the_machine_has_it(tmp_path):
    r, calls = _ci_run(tmp_path / "a", python310=_WORKING)
    assert r.returncode == 0, r.stderr
    # the whole make test first (GRASPPLAN_REQUIRE_DATA=1, the default venv), then the tests
    assert calls == ["1 test", "1 pytest PYTHON=python3.10 VENV=.venv310"]
    assert "the tests again on Python 3.10" in r.stdout


def test_ci_takes_pyenvs_python_3_10_when_the_shim_on_path_fails(tmp_path):
    root = tmp_path / "pyenv" / "versions" / "3.10.13" / "bin"
    root.mkdir(parents=True)
    (root / "python3.10").write_text(_WORKING)
    (root / "python3.10").chmod(0o755)
    r, calls = _ci_run(tmp_path, python310=_SHIM, pyenv_made=True)
    assert r.returncode == 0, r.stderr
    assert calls == ["1 test", f"1 pytest PYTHON={root / 'python3.10'} VENV=.venv310"]


def test_ci_skips_python_3_10_when_there_is_none_or_only_a_shim_that_fails(tmp_path):
    # the CI machine's case: pyenv's shim on PATH, exiting 127 (the run failed there)
    for name, script in (("none", None), ("shim", _SHIM)):
        r, calls = _ci_run(tmp_path / name, python310=script)
        assert r.returncode == 0, (name, r.stderr)
        assert calls == ["1 test"], name
        assert "no working python3.10 on this machine: the Python 3.10 run is skipped" \
            in r.stdout, name


def test_the_makefile_takes_another_venv_and_make_test_installs_nothing():
    import subprocess

    root = Path(graspplan.__file__).resolve().parents[1]
    r = subprocess.run(["make", "-n", "-B", "test", "PYTHON=python3.10", "VENV=.venv310"],
                       cwd=root, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "python3.10 -m venv .venv310" in r.stdout and ".venv310/bin/python -m pytest" in r.stdout
    assert ".venv/" not in r.stdout  # every step in the venv asked for
    assert "apt-get" not in r.stdout  # no root needed: the browser test skips instead
