"""The shared value checks of the file readers (graspplan.validate)."""

import math

import numpy as np
import pytest

from graspplan.errors import InputError, SceneError
from graspplan.validate import finite_number, is_number, show


@pytest.mark.parametrize("v, ok", [(1, True), (1.5, True), (-0.0, True), (True, False),
                                   (False, False), ("1", False), (None, False),
                                   (10 ** 400, False), (float("nan"), True)])
def test_is_number_is_a_real_int_or_float_never_a_bool(v, ok):
    assert is_number(v) is ok


@pytest.mark.parametrize("v, text", [(True, "true"), (None, "null"), ("a", '"a"'),
                                     ([1, 2.5], "[1, 2.5]"), (float("nan"), "nan"),
                                     (float("-inf"), "-inf"), (np.array([1.0, 2.0]), "[1.0, 2.0]"),
                                     (np.float64(3.0), "3.0")])
def test_show_writes_a_value_as_a_file_would(v, text):
    assert show(v) == text


def test_show_cuts_long_values():
    assert show(list(range(100)), limit=20).endswith("…") and len(show(list(range(100)))) == 61


def test_finite_number_names_where_and_the_value():
    assert finite_number(2, "f: k") == 2.0
    cases = [(True, "f: k: must be a number, got true"), ("x", 'f: k: must be a number, got "x"'),
             (math.inf, "f: k: must be finite, got inf"),
             (10 ** 400, "f: k: must be finite, got an integer of 401 digits")]
    for v, msg in cases:
        with pytest.raises(SceneError) as e:
            finite_number(v, "f: k", SceneError)
        assert str(e.value) == msg
    with pytest.raises(InputError, match="must be > 0, got 0"):
        finite_number(0, "k", positive=True)
    with pytest.raises(InputError, match="must be >= 0, got -1"):
        finite_number(-1, "k", nonneg=True)
    with pytest.raises(InputError, match="must be <= 2, got 3"):
        finite_number(3, "k", hi=2)
