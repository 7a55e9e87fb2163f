"""``python -m graspplan`` and the ``graspplan`` console script."""

import importlib
import sys
import types


def main(argv=None) -> int:
    """The command line (:func:`graspplan.cli.main`); Ctrl-C while it loads is exit 130.

    The guard spans the call too: a Ctrl-C can arrive after the import but before
    :func:`graspplan.cli.main` has installed its own handling (while it sets up its signal
    handlers).
    """
    cli: types.ModuleType | None = None
    try:
        cli = importlib.import_module("graspplan.cli")
        return cli.main(argv)
    except KeyboardInterrupt as e:  # also a termination signal (parallel.Terminated)
        if cli is None:  # interrupted while importing: no termination handler installed yet
            print("graspplan: interrupted", file=sys.stderr)
            return 130
        return cli.interrupted_exit(None, e)


if __name__ == "__main__":
    raise SystemExit(main())
