"""Value validation shared by the file readers (models, scenes, robot files).

The one place that says what a number is (an ``int`` or ``float``, never a ``bool``, finite),
how a bad value is shown in a message (:func:`show`: as it would be written in JSON or TOML,
cut to 60 characters), and the finite / positive / bounded number check. Each reader keeps its
own error type and prefix (the file and the key) and passes them in.
"""

from __future__ import annotations

import json
import math
from typing import Any

from graspplan.errors import InputError

__all__ = ["is_number", "show", "finite_number"]


def is_number(v: Any) -> bool:
    """Whether ``v`` is a real number as a file holds one: an ``int`` or a ``float`` (not a
    ``bool``), an ``int`` within the range of a float.
    """
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    return not isinstance(v, int) or -1e308 < v < 1e308  # math.isfinite would overflow


def show(v: Any, limit: int = 60) -> str:
    """A bad value for a message, as JSON or TOML would write it (``true``, ``"text"``,
    ``[1, 2]``), cut to ``limit`` characters.
    """
    if hasattr(v, "tolist") and not isinstance(v, (str, bytes)):
        v = v.tolist()  # a numpy array or scalar
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)  # nan, inf, -inf: as TOML writes them
    try:
        t = json.dumps(v, allow_nan=True)
    except (TypeError, ValueError, RecursionError):
        t = repr(v)
    return t if len(t) <= limit else t[:limit] + "…"


def finite_number(v: Any, where: str, error: type[InputError] = InputError, *,
                  positive: bool = False, nonneg: bool = False,
                  hi: float | None = None) -> float:
    """``v`` as a float, checked: a number (:func:`is_number`), finite, and ``> 0`` / ``>= 0``
    / ``<= hi`` when asked.

    Raises
    ------
    InputError
        Of type ``error``: ``"{where}: must be …, got {value}"``.
    """
    if isinstance(v, int) and not isinstance(v, bool) and not is_number(v):
        raise error(f"{where}: must be finite, got an integer of {len(str(v))} digits")
    if not is_number(v):
        raise error(f"{where}: must be a number, got {show(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise error(f"{where}: must be finite, got {x}")
    if positive and not x > 0:
        raise error(f"{where}: must be > 0, got {x:g}")
    if nonneg and x < 0:
        raise error(f"{where}: must be >= 0, got {x:g}")
    if hi is not None and x > hi:
        raise error(f"{where}: must be <= {hi:g}, got {x:g}")
    return x
