"""The unshipped ACRONYM sample is found through one function (find_sample)."""

import pytest

from graspplan.errors import DemonstrationError
from graspplan.learn.acronym import ACRONYM_ENV, SAMPLE_HINT, find_sample


def test_environment_variable_file_or_folder(tmp_path):
    a, b = tmp_path / "b.h5", tmp_path / "a.h5"
    a.write_bytes(b"")
    b.write_bytes(b"")
    assert find_sample({ACRONYM_ENV: str(a)}) == a
    assert find_sample({ACRONYM_ENV: str(tmp_path)}) == b  # a folder: its first *.h5 by name
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DemonstrationError, match=ACRONYM_ENV):
        find_sample({ACRONYM_ENV: str(empty)})
    with pytest.raises(DemonstrationError, match="no such"):
        find_sample({ACRONYM_ENV: str(tmp_path / "nope.h5")})


def test_hint_says_where_to_get_it():
    assert ACRONYM_ENV in SAMPLE_HINT and "NVlabs/acronym" in SAMPLE_HINT


def test_the_sample_reads(acronym_sample):
    """The real sample (skipped without it, a failure with GRASPPLAN_REQUIRE_DATA=1)."""
    pytest.importorskip("h5py")
    from graspplan.learn.acronym import read_acronym

    g = read_acronym(acronym_sample)
    assert len(g.poses) > 100 and 0 < g.success.mean() < 1
