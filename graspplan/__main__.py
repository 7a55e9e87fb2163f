"""``python -m graspplan`` and the ``graspplan`` console script."""

import sys


def main(argv=None) -> int:
    """The command line (:func:`graspplan.cli.main`); Ctrl-C while it loads is exit 130."""
    try:
        from graspplan.cli import main as cli_main
    except KeyboardInterrupt:
        print("graspplan: interrupted", file=sys.stderr)
        return 130
    return cli_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
