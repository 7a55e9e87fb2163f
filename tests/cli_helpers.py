"""Running ``graspplan`` in the test's own process (one helper for the CLI tests)."""

from __future__ import annotations

from graspplan.cli import main


def run(capsys, *argv) -> tuple[int, str, str]:
    """``graspplan ARGV`` (each argument as a string): (exit code, stdout, stderr)."""
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def run_cli(args, capsys) -> tuple[int, str, str]:
    """``graspplan ARGS``: (exit code, stdout, stderr), argparse's exit included, never a
    traceback on stderr.
    """
    try:
        rc = main([str(a) for a in args])
    except SystemExit as e:  # argparse
        rc = e.code
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err
