"""Checks on the few-entry vectors of one control step, in plain Python.

numpy's reductions cost 2-5 us per call on a 2-vector (the ufunc machinery and the
``np.all`` / ``np.nanmax`` wrappers), more than the arithmetic they guard; a control step
makes a few dozen such checks. These give the same answers from the entries as Python
floats, about ten times faster. Any array-like of numbers is accepted (ravelled). No rclpy.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def _floats(v: Any) -> list[float]:
    if type(v) is np.ndarray and v.ndim == 1 and v.dtype == np.float64:
        return v.tolist()                   # (the common case: no conversion, no copy)
    return np.asarray(v, dtype=float).ravel().tolist()


def all_finite(*arrays: Any) -> bool:
    """Whether every entry of every array is finite (np.all(np.isfinite(.)) of each)."""
    isfinite = math.isfinite
    for a in arrays:
        for x in _floats(a):
            if not isfinite(x):
                return False
    return True


def max_abs(v: Any) -> float:
    """max |v_i| over the entries that are not NaN; 0.0 when there are none (np.nanmax of
    |v| with an empty or all-NaN v taken as 0)."""
    best = 0.0
    for x in _floats(v):
        if abs(x) > best:                   # (NaN never is)
            best = abs(x)
    return best


floats = _floats
"""The entries of any array-like of numbers as Python floats (ravelled)."""

__all__ = ['all_finite', 'floats', 'max_abs']
