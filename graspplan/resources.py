"""Where graspplan's shipped data lives: ``robots/`` and ``models/``.

In a checkout (or an editable install) they are the repository's top-level folders; a wheel
installs them inside the package as ``graspplan/data/robots`` and ``graspplan/data/models``.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["DATA_KINDS", "data_dir"]

#: The shipped data folders.
DATA_KINDS = ("robots", "models")

_PKG = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """The folder of the shipped ``kind`` (``"robots"`` or ``"models"``).

    Parameters
    ----------
    kind : {"robots", "models"}

    Returns
    -------
    Path
        ``graspplan/data/KIND`` when installed from a wheel, else the checkout's ``KIND/``.
    """
    if kind not in DATA_KINDS:
        raise ValueError(f"unknown data kind {kind!r}; choose one of {DATA_KINDS}")
    installed = _PKG / "data" / kind
    if installed.is_dir():
        return installed
    return _PKG.parent / kind
