"""Small file helpers: output targets checked up front, atomic writes, input reading.

Every command that writes goes through :func:`check_output_path` (before any work) and
:func:`atomic_write_bytes` / :func:`atomic_write_files` (after it):

- an existing target that is not a regular file (a device, a FIFO, a socket, a folder) is
  refused, never replaced;
- the folder must exist and accept a new file (probed by creating and removing a temporary
  file, so ``/proc``, ``/sys`` and read-only mounts are caught even for root);
- a write error names the path and is an :class:`~graspplan.errors.InputError` (exit 2);
- several outputs are written all or none: every temporary file is written first, then all
  are renamed into place.
"""

from __future__ import annotations

import hashlib
import os
import stat
import sys
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TypeVar

from graspplan.errors import InputError

__all__ = ["atomic_write_text", "atomic_write_bytes", "atomic_write_files", "check_output_path",
           "check_output_paths", "check_input_file", "read_input_bytes", "read_input_text",
           "format_bytes"]

#: A file name: ``str`` or path-like (a mapping's key type: ``Mapping`` is invariant in it).
_PathT = TypeVar("_PathT", bound="str | os.PathLike")

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISSOCK, "a socket"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"))


def _label(path: Path, what: str | None) -> str:
    return f"{what} {path}" if what else str(path)


def _why(e: OSError) -> str:
    return e.strerror or str(e)


def _why_any(e: BaseException) -> str:
    if isinstance(e, OSError):
        return _why(e)
    if isinstance(e, ValueError) and "null" in str(e):
        return "the name contains a NUL byte"
    return str(e)


def format_bytes(n: int) -> str:
    """``n`` bytes for a message: ``64 MiB``, ``1.5 GiB``, ``812 bytes``."""
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n} bytes"


def _folder(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _kind(mode: int) -> str | None:
    """What a file of ``mode`` is when it is not a regular file (None: a regular file)."""
    for test, kind in _KINDS:
        if test(mode):
            return kind
    return None if stat.S_ISREG(mode) else "not a regular file"


def _check_target_kind(path: Path, what: str | None) -> None:
    """Refuse an existing ``path`` that is not a regular file (it would be replaced)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return
    except (OSError, ValueError) as e:  # ValueError: a NUL byte in the name
        raise InputError(f"{_label(path, what)}: cannot write: {_why_any(e)}") from None
    kind = _kind(mode)
    if kind is not None:
        raise InputError(f"{_label(path, what)}: exists and is {kind}, not a regular file; "
                         "refusing to replace it")


def check_output_path(path: str | os.PathLike, *, what: str | None = None) -> Path:
    """An output file name that can be written, checked before any work.

    The folder must exist and accept a new file (a temporary file is created there and removed
    at once); an existing target must be a regular file.

    Parameters
    ----------
    path : path-like
    what : str, optional
        The argument that named it (``"-o/--output"``), for the message.

    Raises
    ------
    InputError
        Naming the path and why it cannot be written.
    """
    path = Path(path)
    if not str(path) or path.name in ("", ".", ".."):
        raise InputError(f"{_label(path, what)}: not a file name")
    fd, tmp = _temp_beside(path, ".probe", _label(path, what), what, "output folder")
    os.close(fd)
    try:
        os.unlink(tmp)
    except OSError:  # pragma: no cover - we just created it
        pass
    return path


def check_output_paths(paths: Iterable[tuple[str | os.PathLike, str | None]]) -> list[Path]:
    """:func:`check_output_path` for every ``(path, what)``; also refuses a path named twice."""
    out: list[Path] = []
    seen: dict[str, tuple[Path, str | None]] = {}
    for p, what in paths:
        q = check_output_path(p, what=what)
        key = os.path.abspath(q)
        if key in seen:
            first = _label(*seen[key])
            raise InputError(f"{_label(q, what)}: the same file as {first}")
        seen[key] = (q, what)
        out.append(q)
    return out


def _file_mode(path: Path) -> int:
    """The mode a plain ``open()`` would give (an existing file's own mode when replacing)."""
    try:
        return path.stat().st_mode & 0o777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _temp_beside(path: Path, suffix: str, label: str, what: str | None,
                 folder_word: str) -> tuple[int, str]:
    """A new temporary file (fd, name) in ``path``'s folder, after checking the folder exists
    and ``path`` is not a folder or a device; errors start with ``label``.
    """
    folder = _folder(path)
    if not folder.is_dir():
        raise InputError(f"{label}: {folder_word} {folder} does not exist")
    _check_target_kind(path, what)
    try:
        return tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=folder)
    except OSError as e:
        raise InputError(f"{label}: cannot write in folder {folder}: {_why(e)}") from None


def _write_temp(path: Path, data: bytes) -> str:
    """``data`` in a temporary file next to ``path`` (fsynced); returns its name."""
    fd, tmp = _temp_beside(path, ".tmp", str(path), None, "folder")
    try:
        os.chmod(tmp, _file_mode(path))  # mkstemp makes the file private (0600)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
    except BaseException as e:
        _unlink(tmp)
        if isinstance(e, OSError):
            raise InputError(f"{path}: cannot write: {_why(e)}") from None
        raise
    return tmp


def _unlink(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except OSError:
        pass


def atomic_write_files(files: Mapping[_PathT, bytes | str]) -> list[Path]:
    """Write several files all or none: every temporary file first, then every rename.

    Text is written as UTF-8. When any temporary file cannot be written, none of the targets
    is touched.

    Raises
    ------
    InputError
        Naming the path that could not be written.
    """
    items = [(Path(p), d.encode("utf-8") if isinstance(d, str) else bytes(d))
             for p, d in files.items()]
    temps: list[tuple[str, Path]] = []
    try:
        for path, data in items:
            temps.append((_write_temp(path, data), path))
        for i, (tmp, path) in enumerate(temps):
            _check_target_kind(path, None)  # may have appeared since
            try:
                os.replace(tmp, path)
            except OSError as e:
                raise InputError(f"{path}: cannot write: {_why(e)}") from None
            temps[i] = ("", path)
    finally:
        for tmp, _ in temps:
            if tmp:
                _unlink(tmp)
    return [p for p, _ in items]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    Either the whole new file is there afterwards or the old one (if any) is untouched. An
    existing target that is not a regular file (a device, a FIFO) is refused, never replaced.

    Raises
    ------
    InputError
        Naming the path when it cannot be written.
    """
    return atomic_write_files({path: data})[0]


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def check_input_file(path: str | os.PathLike, *, what: str | None = None,
                     error: type[InputError] = InputError, max_bytes: int | None = None,
                     missing: str = "not found", label: str | None = None) -> Path:
    """An input file that can be read, checked before it is opened.

    It must exist and be a regular file (a FIFO would block the read, ``/dev/zero`` never
    ends, a folder has no bytes: each is refused with the message the output targets get), and
    hold at most ``max_bytes``. Symlinks are followed; a symlink loop and a NUL byte in the name
    are clean errors.

    Parameters
    ----------
    path : path-like
    what : str, optional
        What the file is (``"scene file"``), for the message.
    error : type of InputError
        The error to raise (``SceneError``, ``DemonstrationError``, …).
    max_bytes : int, optional
        [bytes] the size bound of this kind of file.
    missing : str
        The message for a file that does not exist.
    label : str, optional
        What the messages start with (default: ``what`` and the path).

    Raises
    ------
    InputError
        Of type ``error``, naming the path and the problem.
    """
    path = Path(path)
    label = _label(path, what) if label is None else label
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{label}: {missing}") from None
    except (OSError, ValueError) as e:  # ELOOP: a symlink loop; ValueError: a NUL byte
        raise error(f"{label}: cannot read: {_why_any(e)}") from None
    kind = _kind(st.st_mode)
    if kind is not None:
        raise error(f"{label}: cannot read: is {kind}, not a regular file")
    if max_bytes is not None and st.st_size > max_bytes:
        raise error(f"{label}: {format_bytes(st.st_size)}, larger than the "
                    f"{format_bytes(max_bytes)} such a file may have")
    return path


def read_input_bytes(path: str | os.PathLike, error: type[InputError] = InputError, *,
                     what: str | None = None, max_bytes: int | None = None,
                     missing: str = "cannot read: No such file or directory",
                     label: str | None = None) -> bytes:
    """The bytes of an input file (:func:`check_input_file` first, with ``missing`` and
    ``label``); ``error`` names the file and why it cannot be read.
    """
    path = check_input_file(path, what=what, error=error, max_bytes=max_bytes,
                            missing=missing, label=label)
    label = _label(path, what) if label is None else label
    try:
        with open(path, "rb") as f:
            data = f.read() if max_bytes is None else f.read(max_bytes + 1)
    except OSError as e:
        raise error(f"{label}: cannot read: {_why(e)}") from None
    if max_bytes is not None and len(data) > max_bytes:  # it grew since the check
        raise error(f"{label}: larger than the {format_bytes(max_bytes)} such a file may have")
    return data


def read_input_text(path: str | os.PathLike, error: type[InputError] = InputError, *,
                    what: str | None = None, max_bytes: int | None = None,
                    missing: str = "cannot read: No such file or directory",
                    label: str | None = None, hint: str = "") -> tuple[str, str]:
    """An input file's UTF-8 text (a BOM allowed) and the SHA-256 of its bytes.

    The one reader of the package's text files (models, scenes, robot files, CSVs): the
    checks of :func:`read_input_bytes`, then the decoding, whose error ends with ``hint``
    (e.g. ``"; a scene file is UTF-8 TOML"``).
    """
    raw = read_input_bytes(path, error, what=what, max_bytes=max_bytes, missing=missing,
                           label=label)
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise error(f"{path if label is None else label}: not UTF-8 text ({e.reason} at byte "
                    f"{e.start}){hint}") from None
    return text, hashlib.sha256(raw).hexdigest()


def parse_toml(text: str, error: type[InputError], source: str) -> dict:
    """TOML ``text`` parsed; ``error`` names ``source`` for a syntax error or a document
    nested too deeply.
    """
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover - python 3.10
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{source}: not valid TOML: {e}") from None
    except RecursionError:
        raise error(f"{source}: not valid TOML: nested too deeply") from None
