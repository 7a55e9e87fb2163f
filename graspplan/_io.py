"""Small file helpers: atomic writes, so a file being written is never left half-written."""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

from graspplan.errors import InputError

__all__ = ["atomic_write_text", "atomic_write_bytes", "read_input_bytes", "read_input_text"]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    Either the whole new file is there afterwards or the old one (if any) is untouched.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise InputError(f"{path}: folder {folder} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        try:
            mode = path.stat().st_mode & 0o777
        except FileNotFoundError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def read_input_bytes(path: str | os.PathLike, error: type[InputError] = InputError) -> bytes:
    """The bytes of an input file; ``error`` names the file and why it cannot be read."""
    path = Path(path)
    try:
        return path.read_bytes()
    except OSError as e:
        raise error(f"{path}: cannot read: {e.strerror or e}") from None


def read_input_text(path: str | os.PathLike,
                    error: type[InputError] = InputError) -> tuple[str, str]:
    """An input file's UTF-8 text (a BOM allowed) and the SHA-256 of its bytes."""
    raw = read_input_bytes(path, error)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise error(f"{path}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    return text, hashlib.sha256(raw).hexdigest()
