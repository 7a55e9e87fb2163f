"""Keywords renamed for one name per concept (the reference's glossary): the 0.1 names keep
working in 0.2 with a :class:`DeprecationWarning`, and go in 0.3.
"""

from __future__ import annotations

import warnings
from typing import Any

from graspplan.errors import InputError

__all__ = ["renamed"]


def renamed(fn: str, old: str, old_value: Any, new: str, new_value: Any) -> Any:
    """The value of a renamed keyword of ``fn``: ``new``'s, or ``old``'s with a
    DeprecationWarning pointing at ``fn``'s caller.

    Raises
    ------
    InputError
        When both names are given.
    """
    if old_value is None:
        return new_value
    warnings.warn(f"{fn}({old}=...) is now {fn}({new}=...)", DeprecationWarning, stacklevel=3)
    if new_value is not None:
        raise InputError(f"{fn}: give {new}, not both {new} and {old}")
    return old_value
