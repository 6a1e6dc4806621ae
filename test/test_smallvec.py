"""vsa_controller.smallvec: the plain-Python checks give numpy's answers on any entries."""
from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from vsa_controller.smallvec import all_finite, max_abs

entries = st.floats(allow_nan=True, allow_infinity=True, width=64)
vectors = st.lists(entries, min_size=0, max_size=6)


@given(vectors, vectors)
def test_all_finite_is_numpys(a, b):
    expected = bool(np.all(np.isfinite(np.asarray(a, dtype=float)))
                    and np.all(np.isfinite(np.asarray(b, dtype=float))))
    assert all_finite(a, b) is expected
    assert all_finite(np.asarray(a, dtype=float).reshape(-1, 1)) is bool(np.all(np.isfinite(np.asarray(a, float))))


@given(vectors)
def test_max_abs_is_nanmax_of_the_magnitudes(v):
    a = np.abs(np.asarray(v, dtype=float))
    expected = float(np.nanmax(a)) if a.size and not np.all(np.isnan(a)) else 0.0
    assert max_abs(v) == expected


def test_a_few_cases():
    assert all_finite([1.0, 2.0], np.zeros(3)) and all_finite()
    assert not all_finite([1.0], [np.nan]) and not all_finite([np.inf])
    assert max_abs([np.nan, -3.0, 2.0]) == 3.0 and max_abs([np.nan]) == 0.0 and max_abs([]) == 0.0
    assert max_abs([-np.inf, 1.0]) == np.inf


@given(vectors)
def test_float64_vectors_take_the_short_way_to_the_same_answers(v):
    a = np.asarray(v, dtype=float)
    assert all_finite(a) is all_finite(v)
    assert max_abs(a) == max_abs(v)
