"""Demonstration files: object-frame grasp poses as CSV, validated row by row, and the split.

Format (docs/model-format.md): a header is required; columns ``x,y,z,qw,qx,qy,qz`` (metres, unit
wxyz quaternion) and optionally ``split`` (``train``, ``val1``, ``val2``) and ``label`` (a
reference grasp name, empty for a transition). Positions are bounded: ``|x|, |y|, |z| <=``
:data:`MAX_POSITION` (1 km; a grasp is near its object). When ``split`` is absent the learner
splits the rows itself, seeded: the seed's 1000/250/250 for 1500 rows, the same proportions
(2/3, 1/6, 1/6) otherwise.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from graspplan._io import atomic_write_text, read_input_text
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

    Raises
    ------
    DemonstrationError
        Unreadable file, missing or unknown columns, a non-number, NaN/inf, a quaternion not
        within 1e-3 of unit norm, a position beyond :data:`MAX_POSITION`, a bad split value
        — naming the file, the line and the column.
    """
    text, sha = read_input_text(path, DemonstrationError)
    return parse_demonstrations(text, source=str(path), sha256=sha)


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
    try:
        header = next(reader)
    except StopIteration:
        raise DemonstrationError(f"{source}: empty file (a header line is required: "
                                 f"{','.join(POSE_COLUMNS)})") from None
    except csv.Error as e:
        raise DemonstrationError(f"{source}: line 1: {e}") from None
    header = [h.strip() for h in header]
    known = set(POSE_COLUMNS) | set(OPTIONAL_COLUMNS)
    unknown = [h for h in header if h not in known]
    if unknown:
        if all(_is_number(h) for h in header if h):
            raise DemonstrationError(
                f"{source}: line 1 looks like data; a header is required: "
                f"{','.join(POSE_COLUMNS)}[,split][,label]")
        raise DemonstrationError(
            f"{source}: unknown column(s) {', '.join(map(repr, unknown))}; allowed: "
            f"{', '.join(POSE_COLUMNS + OPTIONAL_COLUMNS)}")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise DemonstrationError(f"{source}: duplicate column(s) {', '.join(dup)}")
    missing = [c for c in POSE_COLUMNS if c not in header]
    if missing:
        raise DemonstrationError(f"{source}: missing column(s) {', '.join(missing)} "
                                 f"(required: {','.join(POSE_COLUMNS)})")
    idx = [header.index(c) for c in POSE_COLUMNS]
    i_split = header.index("split") if "split" in header else None
    i_label = header.index("label") if "label" in header else None
    poses, splits, labels = [], [], []
    line = 1
    try:
        for row in reader:
            line = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            vals = parse_number_cells(row, header, POSE_COLUMNS, idx, source, line)
            check_positions(vals[:3], POSE_COLUMNS[:3], source, f"line {line}")
            norm = math.sqrt(sum(v * v for v in vals[3:]))
            if abs(norm - 1.0) > UNIT_TOLERANCE:
                raise DemonstrationError(
                    f"{source}: line {line}: quaternion (qw,qx,qy,qz) has norm {norm:.6g}, not "
                    f"within {UNIT_TOLERANCE:g} of 1")
            if abs(norm - 1.0) > 1e-12:  # leave unit quaternions bit-exact
                vals[3:] = [v / norm for v in vals[3:]]
            poses.append(vals)
            if i_split is not None:
                sp = row[i_split].strip()
                if sp not in SPLITS:
                    raise DemonstrationError(f"{source}: line {line}, column split: {sp!r} is "
                                             f"not one of {', '.join(SPLITS)}")
                splits.append(sp)
            if i_label is not None:
                labels.append(row[i_label].strip())
    except csv.Error as e:
        raise DemonstrationError(f"{source}: line {line}: {e}") from None
    if not poses:
        raise DemonstrationError(f"{source}: no data rows after the header")
    return Demonstrations(
        poses=np.array(poses, dtype=float),
        split=np.array(splits) if i_split is not None else None,
        label=np.array(labels, dtype=object) if i_label is not None else None,
        source=source, sha256=sha256)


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
