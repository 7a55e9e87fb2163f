"""Demonstration files: object-frame grasp poses as CSV, validated row by row, and the split.

Format (docs/model-format.md): a header is required; columns ``x,y,z,qw,qx,qy,qz`` (metres, unit
wxyz quaternion) and optionally ``split`` (``train``, ``val1``, ``val2``) and ``label`` (a
reference grasp name, empty for a transition). Positions are bounded: ``|x|, |y|, |z| <=``
:data:`MAX_POSITION` (1 km; a grasp is near its object). When ``split`` is absent the learner
splits the rows itself, seeded: the seed's 1000/250/250 for 1500 rows, the same proportions
(2/3, 1/6, 1/6) otherwise.
"""

from __future__ import annotations

import codecs
import csv
import hashlib
import io
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from graspplan._io import atomic_write_text, check_input_file
from graspplan.errors import DemonstrationError
from graspplan.quaternion import UNIT_TOLERANCE

__all__ = [
    "POSE_COLUMNS",
    "OPTIONAL_COLUMNS",
    "SPLITS",
    "Demonstrations",
    "read_demonstrations",
    "write_demonstrations",
    "split_demonstrations",
    "SEED_SPLIT",
    "MAX_POSITION",
    "MAX_ROWS",
    "MAX_CSV_BYTES",
    "check_positions",
]

POSE_COLUMNS = ("x", "y", "z", "qw", "qx", "qy", "qz")
OPTIONAL_COLUMNS = ("split", "label")
SPLITS = ("train", "val1", "val2")
#: The seed's sample sizes.
SEED_SPLIT = (1000, 250, 250)
#: The largest position coordinate [m] a demonstration may have (an object-frame grasp is near
#: its object; beyond this the learner's covariances lose their precision). The raw-stream
#: reader, ``demos convert`` and ``demos import-acronym`` apply the same bound.
MAX_POSITION = 1e3
#: The most data rows a demonstrations CSV may hold (the seed learns from 1 500; EM's time and
#: memory grow linearly with the rows). Checked from the file's line count before parsing.
MAX_ROWS = 2_000_000
#: [bytes] The largest demonstrations CSV (checked before it is read): 2 000 000 rows of
#: seven ``repr`` floats, a split and a label.
MAX_CSV_BYTES = 512 << 20
#: Rows validated at a time (the only per-row Python objects alive at once).
_BLOCK = 1 << 14


def check_positions(vals, names, source: str, where: str) -> None:
    """Refuse a coordinate beyond :data:`MAX_POSITION` in ``vals`` (named by ``names``).

    Raises
    ------
    DemonstrationError
        ``"{source}: {where}, column {name}: {value} m is beyond ±1000 m"``.
    """
    for v, c in zip(vals, names):
        if not abs(v) <= MAX_POSITION:
            raise DemonstrationError(f"{source}: {where}, column {c}: {v:g} m is beyond "
                                     f"±{MAX_POSITION:g} m (positions are bounded)")


@dataclass(frozen=True)
class Demonstrations:
    """Object-frame hand poses with an optional split and reference labels."""

    poses: NDArray  #: (n_samples, 7) [x y z qw qx qy qz], unit quaternions
    split: NDArray | None = None  #: (n_samples,) str in SPLITS, or None
    label: NDArray | None = None  #: (n_samples,) str ('' for a transition), or None
    source: str = "<memory>"
    sha256: str = ""  #: of the file's bytes

    def __post_init__(self):
        self.poses.setflags(write=False)

    def __len__(self) -> int:
        return len(self.poses)

    def subset(self, name: str) -> NDArray:
        """The poses of split ``name``, shape (n, 7)."""
        if self.split is None:
            raise DemonstrationError(f"{self.source}: has no split column")
        return self.poses[self.split == name]


def read_demonstrations(path: str | Path) -> Demonstrations:
    """Read and validate a demonstrations CSV.

    The file is streamed twice, never held whole: once for its SHA-256, its line count (the
    row bound, :data:`MAX_ROWS`, is checked before anything is allocated) and its encoding,
    then parsed in blocks of rows into preallocated arrays (no Python list per row).

    Raises
    ------
    DemonstrationError
        Unreadable file, larger than :data:`MAX_CSV_BYTES` or with more than :data:`MAX_ROWS`
        rows, missing or unknown columns, a non-number, NaN/inf, a quaternion not within 1e-3
        of unit norm, a position beyond :data:`MAX_POSITION`, a bad split value — naming the
        file, the line and the column.
    """
    source = str(path)
    try:
        check_input_file(path, error=DemonstrationError, max_bytes=MAX_CSV_BYTES,
                         missing="cannot read: No such file or directory")
    except DemonstrationError as e:
        if "larger than" in str(e):
            raise DemonstrationError(f"{e} (and at most {MAX_ROWS} rows)") from None
        raise
    try:
        sha, lines = _scan(Path(path), source)
        _check_row_bound(lines - 1, source)
        with open(path, encoding="utf-8-sig", newline="") as f:
            return _parse(csv.reader(f), source=source, sha256=sha, capacity=lines)
    except OSError as e:
        raise DemonstrationError(f"{source}: cannot read: {e.strerror or e}") from None


def _check_row_bound(rows: int, source: str) -> None:
    if rows > MAX_ROWS:
        raise DemonstrationError(f"{source}: {rows} lines after the header; a demonstrations "
                                 f"file holds at most {MAX_ROWS} rows")


def _scan(path: Path, source: str) -> tuple[str, int]:
    """The SHA-256 of the file's bytes and its number of lines, in blocks of 1 MiB.

    Raises
    ------
    DemonstrationError
        Not UTF-8 (naming the byte), or a NUL character (naming the line: a binary file).
    """
    h = hashlib.sha256()
    dec = codecs.getincrementaldecoder("utf-8")()
    lines = pos = 0
    last = b""
    with open(path, "rb") as f:
        while True:
            block = f.read(1 << 20)
            try:
                dec.decode(block, final=not block)
            except UnicodeDecodeError as e:
                raise DemonstrationError(f"{source}: not UTF-8 text ({e.reason} at byte "
                                         f"{max(pos + e.start, 0)})") from None
            if not block:
                break
            nul = block.find(b"\x00")
            if nul >= 0:
                at = lines + block.count(b"\n", 0, nul) + 1
                raise DemonstrationError(f"{source}: line {at}: contains a NUL character "
                                         "(a binary file? a text CSV is expected)")
            h.update(block)
            lines += block.count(b"\n")
            pos += len(block)
            last = block[-1:]
            if pos > MAX_CSV_BYTES:  # it grew since it was checked
                raise DemonstrationError(f"{source}: larger than the "
                                         f"{MAX_CSV_BYTES >> 20} MiB a demonstrations file may "
                                         "have")
    return h.hexdigest(), lines + (1 if last not in (b"", b"\n") else 0)


def csv_rows(text: str, source: str):
    """``csv.reader`` over ``text``, after refusing NUL characters (the csv module of Python
    3.10 stops at one with its own message, later ones read it as data): a NUL means a binary
    file, not a CSV. Raises :class:`DemonstrationError` naming the line.
    """
    nul = text.find("\x00")
    if nul >= 0:
        line = text.count("\n", 0, nul) + 1
        raise DemonstrationError(f"{source}: line {line}: contains a NUL character "
                                 "(a binary file? a text CSV is expected)")
    return csv.reader(io.StringIO(text))


def parse_demonstrations(text: str, *, source: str = "<text>", sha256: str = "") -> Demonstrations:
    """Parse demonstrations CSV text (see :func:`read_demonstrations`)."""
    reader = csv_rows(text, source)
    lines = text.count("\n") + 1
    _check_row_bound(lines - 1, source)
    return _parse(reader, source=source, sha256=sha256, capacity=lines)


def csv_table(reader, *, source: str, required: tuple[str, ...],
              optional: tuple[str, ...] = ()):
    """The header and the data rows of a CSV: the one reader of the package's CSV files.

    Checks the header (every ``required`` column once, nothing outside ``required`` and
    ``optional``; a first line of numbers is called out as a missing header), then yields the
    non-blank rows with their line numbers. Every problem raises :class:`DemonstrationError`
    naming ``source``, the line and the column.

    Parameters
    ----------
    reader : csv.reader
        From :func:`csv_rows`.
    source : str
        The file, for messages.
    required, optional : tuple of str
        The column names.

    Returns
    -------
    header : list of str
        The column names, stripped, in file order.
    rows : iterator of (int, list of str)
        ``(line, cells)`` of each data row.
    """
    spec = ",".join(required) + "".join(f"[,{c}]" for c in optional)
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise DemonstrationError(f"{source}: empty file (a header line is required: "
                                 f"{spec})") from None
    except csv.Error as e:
        raise DemonstrationError(f"{source}: line 1: {e}") from None
    known = set(required) | set(optional)
    unknown = [h for h in header if h not in known]
    if unknown:
        if all(_is_number(h) for h in header if h):
            raise DemonstrationError(f"{source}: line 1 looks like data; a header is "
                                     f"required: {spec}")
        raise DemonstrationError(
            f"{source}: unknown column(s) {', '.join(map(repr, unknown))}; allowed: "
            f"{', '.join(required + optional)}")
    counts = Counter(header)
    dup = sorted(h for h, c in counts.items() if c > 1)
    if dup:
        raise DemonstrationError(f"{source}: duplicate column(s) {', '.join(dup)}")
    missing = [c for c in required if c not in header]
    if missing:
        raise DemonstrationError(f"{source}: missing column(s) {', '.join(missing)} "
                                 f"(required: {','.join(required)})")

    def rows():
        line = 1
        try:
            for row in reader:
                line = reader.line_num
                if row and any(c.strip() for c in row):
                    yield line, row
        except csv.Error as e:
            raise DemonstrationError(f"{source}: line {line}: {e}") from None

    return header, rows()


def _parse(reader, *, source: str, sha256: str, capacity: int) -> Demonstrations:
    """The rows of ``reader`` (at most ``capacity``, the line count) into arrays."""
    header, rows = csv_table(reader, source=source, required=POSE_COLUMNS,
                             optional=OPTIONAL_COLUMNS)
    out = _Rows(header, source, max(capacity, 1))
    block: list[list[str]] = []
    lines: list[int] = []
    for line, row in rows:
        block.append(row)
        lines.append(line)
        if len(block) == _BLOCK:
            out.add(block, lines)
            block, lines = [], []
    if block:
        out.add(block, lines)
    if out.n == 0:
        raise DemonstrationError(f"{source}: no data rows after the header")
    return out.result(sha256)


class _Rows:
    """Preallocated arrays the CSV's rows are validated into, a block of rows at a time.

    Each check is vectorised over the block; when one fails, the first failing row is
    checked again row by row, so the message is the row-by-row one (file, line, column).
    """

    def __init__(self, header: list[str], source: str, capacity: int):
        self.header, self.source = header, source
        self.idx = [header.index(c) for c in POSE_COLUMNS]
        self.i_split = header.index("split") if "split" in header else None
        self.i_label = header.index("label") if "label" in header else None
        self.poses = np.empty((capacity, 7))
        self.split = np.empty(capacity, "<U5") if self.i_split is not None else None
        self.label = np.empty(capacity, object) if self.i_label is not None else None
        self.n = 0

    def _row(self, row: list[str], line: int) -> list[float]:
        """The row-by-row check of one row (raises with its message)."""
        vals = parse_number_cells(row, self.header, POSE_COLUMNS, self.idx, self.source, line)
        check_positions(vals[:3], POSE_COLUMNS[:3], self.source, f"line {line}")
        return vals

    def add(self, rows: list[list[str]], lines: list[int]) -> None:
        m, a = len(rows), self.n
        if a + m > len(self.poses):  # pragma: no cover - rows <= lines
            raise DemonstrationError(f"{self.source}: more rows than lines")
        width = len(self.header)
        for k, r in enumerate(rows):
            if len(r) != width:
                self._row(r, lines[k])  # raises: the field count
        cells = np.array([[r[j] for j in self.idx] for r in rows])  # (m, 7) str
        vals = self.poses[a:a + m]
        try:
            vals[:] = np.char.strip(cells).astype(float)
        except ValueError:  # a cell numpy does not read: row by row (float()'s rules)
            for k, r in enumerate(rows):
                vals[k] = self._row(r, lines[k])
        ok = np.isfinite(vals).all(axis=1) & (np.abs(vals[:, :3]) <= MAX_POSITION).all(axis=1)
        if not ok.all():
            k = int(np.flatnonzero(~ok)[0])
            self._row(rows[k], lines[k])  # raises: NaN / inf or a position out of bounds
        q = vals[:, 3:]
        norm = np.sqrt(np.einsum("ij,ij->i", q, q))
        bad = np.abs(norm - 1.0) > UNIT_TOLERANCE
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise DemonstrationError(
                f"{self.source}: line {lines[k]}: quaternion (qw,qx,qy,qz) has norm "
                f"{norm[k]:.6g}, not within {UNIT_TOLERANCE:g} of 1")
        fix = np.abs(norm - 1.0) > 1e-12  # leave unit quaternions bit-exact
        q[fix] /= norm[fix, None]
        if self.split is not None and self.i_split is not None:
            i_split = self.i_split
            sp = np.char.strip(np.array([r[i_split] for r in rows], dtype=np.str_))
            bad = ~np.isin(sp, SPLITS)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise DemonstrationError(f"{self.source}: line {lines[k]}, column split: "
                                         f"{str(sp[k])!r} is not one of {', '.join(SPLITS)}")
            self.split[a:a + m] = sp
        if self.label is not None and self.i_label is not None:
            i_label = self.i_label
            self.label[a:a + m] = [r[i_label].strip() for r in rows]
        self.n = a + m

    def result(self, sha256: str) -> Demonstrations:
        n = self.n
        cut = (lambda x: x[:n]) if n == len(self.poses) else (lambda x: x[:n].copy())
        return Demonstrations(
            poses=cut(self.poses),
            split=None if self.split is None else cut(self.split),
            label=None if self.label is None else cut(self.label),
            source=self.source, sha256=sha256)


def parse_number_cells(row, header, names, idx, source: str, line: int) -> list[float]:
    """The finite numbers of CSV ``row`` in columns ``names`` (at indices ``idx``).

    Raises
    ------
    DemonstrationError
        Naming the file, the line and the column: a wrong field count, a non-number, NaN or inf.
    """
    if len(row) != len(header):
        raise DemonstrationError(f"{source}: line {line}: {len(row)} fields, the header "
                                 f"has {len(header)}")
    vals = []
    for c, j in zip(names, idx):
        cell = row[j].strip()
        try:
            v = float(cell)
        except ValueError:
            raise DemonstrationError(
                f"{source}: line {line}, column {c}: not a number: {cell!r}") from None
        if not math.isfinite(v):
            raise DemonstrationError(f"{source}: line {line}, column {c}: {cell} "
                                     "(NaN and inf are not allowed)")
        vals.append(v)
    return vals


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def format_demonstrations(poses, split=None, label=None) -> str:
    """CSV text of poses (n, 7) with optional split and label columns (repr floats)."""
    poses = np.asarray(poses, float)
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    cols = list(POSE_COLUMNS) + (["split"] if split is not None else []) + (
        ["label"] if label is not None else [])
    w.writerow(cols)
    for i, p in enumerate(poses):
        row = [repr(float(v)) for v in p]
        if split is not None:
            row.append(str(split[i]))
        if label is not None:
            row.append(str(label[i]))
        w.writerow(row)
    return out.getvalue()


def write_demonstrations(path, poses, split=None, label=None) -> Path:
    """Write a demonstrations CSV atomically."""
    return atomic_write_text(path, format_demonstrations(poses, split, label))


def split_demonstrations(demos: Demonstrations, *, seed: int = 0):
    """The train, val1 and val2 poses.

    Uses the file's ``split`` column when present; otherwise a seeded shuffle into the seed's
    1000/250/250 (or 2/3, 1/6, 1/6 of the rows when there are not exactly 1500).

    Returns
    -------
    train, val1, val2 : ndarray of shape (n_i, 7)

    Raises
    ------
    DemonstrationError
        When a split is empty.
    """
    if demos.split is not None:
        parts = [demos.subset(s) for s in SPLITS]
    else:
        n = len(demos)
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x5EED,)))
        order = rng.permutation(n)
        if n == sum(SEED_SPLIT):
            n_train, n_v1 = SEED_SPLIT[0], SEED_SPLIT[1]
        else:
            n_v1 = n // 6
            n_train = n - 2 * n_v1
        parts = [demos.poses[order[:n_train]], demos.poses[order[n_train:n_train + n_v1]],
                 demos.poses[order[n_train + n_v1:]]]
    for name, part in zip(SPLITS, parts):
        if len(part) == 0:
            raise DemonstrationError(
                f"{demos.source}: the {name} split is empty ({len(demos)} rows"
                + (")" if demos.split is not None else "; at least 6 are needed to split)"))
    return tuple(parts)
