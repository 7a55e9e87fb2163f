"""The unshipped ACRONYM sample is found through one function (find_sample)."""

import re

import pytest
from conftest import REQUIRE_DATA_ENV, sample_or_skip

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


def test_an_empty_variable_is_unset_and_a_home_path_expands(tmp_path, monkeypatch):
    assert find_sample({ACRONYM_ENV: ""}) == find_sample({})
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "s.h5").write_bytes(b"")
    assert find_sample({ACRONYM_ENV: "~/s.h5"}) == tmp_path / "s.h5"


def test_a_missing_sample_skips_saying_how_and_following_it_works(tmp_path):
    """The skip message names a variable; setting it to a folder with an .h5 finds the file."""
    with pytest.raises(pytest.skip.Exception) as e:
        sample_or_skip(None, {})
    msg = str(e.value)
    var = re.search(r"set (\w+) to an ACRONYM \.h5 file or a folder", msg).group(1)
    assert "https://github.com/NVlabs/acronym" in msg
    (tmp_path / "x.h5").write_bytes(b"")
    assert find_sample({var: str(tmp_path)}) == tmp_path / "x.h5"
    with pytest.raises(pytest.fail.Exception, match=f"{REQUIRE_DATA_ENV}=1 requires it"):
        sample_or_skip(None, {REQUIRE_DATA_ENV: "1"})  # CI: a failure, not a skip
    assert sample_or_skip(tmp_path / "x.h5", {REQUIRE_DATA_ENV: "1"}) == tmp_path / "x.h5"


def test_the_sample_reads(acronym_sample):
    """The real sample (skipped without it, a failure with GRASPPLAN_REQUIRE_DATA=1)."""
    pytest.importorskip("h5py")
    from graspplan.learn.acronym import read_acronym

    g = read_acronym(acronym_sample)
    assert len(g.poses) > 100 and 0 < g.success.mean() < 1
    if acronym_sample.name in SAMPLE_HINT:  # the hint's example is the file the tests use
        assert g.object_file.startswith("meshes/Mug/"), g.object_file
