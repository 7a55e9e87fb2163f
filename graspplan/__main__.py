"""``python -m graspplan`` and the ``graspplan`` console script."""

from graspplan.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
