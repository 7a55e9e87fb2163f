"""Demonstration CSV files: parsing, validation naming line and column, splitting."""

import numpy as np
import pytest

from graspplan.errors import DemonstrationError
from graspplan.learn.demos import (
    parse_demonstrations,
    read_demonstrations,
    split_demonstrations,
    write_demonstrations,
)

HEADER = "x,y,z,qw,qx,qy,qz"


def test_roundtrip(tmp_path, hammer_data):
    X = hammer_data[0][:20]
    split = np.array(["train"] * 10 + ["val1"] * 5 + ["val2"] * 5)
    label = np.array(["handle"] * 19 + [""], dtype=object)
    p = write_demonstrations(tmp_path / "d.csv", X, split, label)
    d = read_demonstrations(p)
    np.testing.assert_array_equal(d.poses, X)
    assert list(d.split) == list(split) and list(d.label) == list(label)
    assert len(d.sha256) == 64
    tr, v1, v2 = split_demonstrations(d)
    assert (len(tr), len(v1), len(v2)) == (10, 5, 5)


def test_seeded_split_sizes(hammer_data):
    from graspplan.learn.demos import Demonstrations

    d = Demonstrations(hammer_data[0])
    a = split_demonstrations(d, seed=4)
    assert [len(p) for p in a] == [1000, 250, 250]
    b = split_demonstrations(d, seed=4)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    d2 = Demonstrations(hammer_data[0][:600])
    assert [len(p) for p in split_demonstrations(d2)] == [400, 100, 100]


def test_renormalises_nearly_unit_quaternions():
    d = parse_demonstrations(HEADER + "\n0,0,0,1.0004,0,0,0\n")
    assert d.poses[0, 3] == 1.0


@pytest.mark.parametrize("text, match", [
    ("", "empty file"),
    ("x,y,z,qw,qx,qy\n0,0,0,1,0,0\n", "missing column.*qz"),
    (HEADER + ",color\n0,0,0,1,0,0,0,red\n", "unknown column.*'color'"),
    ("0,0,0,1,0,0,0\n", "header is required"),
    (HEADER + "\n0,0,nan,1,0,0,0\n", "line 2, column z.*NaN"),
    (HEADER + "\n0,0,0,1,0,0,0\n0,0,inf,1,0,0,0\n", "line 3, column z"),
    (HEADER + "\n0,0,0,1,0,0,0\n0,0,0,2,0,0,0\n", "line 3: quaternion.*norm 2"),
    (HEADER + "\n0,0,zero,1,0,0,0\n", "line 2, column z: not a number: 'zero'"),
    (HEADER + "\n0,0,0,1,0,0\n", "line 2: 6 fields"),
    (HEADER + ",split\n0,0,0,1,0,0,0,test\n", "line 2, column split: 'test'"),
    (HEADER + "\n", "no data rows"),
    (HEADER + ",x\n0,0,0,1,0,0,0,0\n", "duplicate column"),
])
def test_bad_files_name_the_problem(text, match):
    with pytest.raises(DemonstrationError, match=match):
        parse_demonstrations(text, source="bad.csv")


def test_empty_split_is_an_error():
    text = HEADER + ",split\n" + "\n".join(["0,0,0,1,0,0,0,train"] * 5 + ["0,0,0,1,0,0,0,val1"])
    d = parse_demonstrations(text, source="s.csv")
    with pytest.raises(DemonstrationError, match="val2 split is empty"):
        split_demonstrations(d)


def test_unreadable(tmp_path):
    with pytest.raises(DemonstrationError, match="cannot read"):
        read_demonstrations(tmp_path / "missing.csv")
    with pytest.raises(DemonstrationError, match="cannot read"):
        read_demonstrations(tmp_path)
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(DemonstrationError, match="UTF-8"):
        read_demonstrations(tmp_path / "bin.csv")
