"""
Element-wise helpers for the sample kernels: a float or an array (one element per run).

The step functions of the loop (baseline, observer, update law, augmenter,
plant) are written once and run over Python floats (one run: ``simulate``
and the nodes, where a numpy call per operation would cost more than the
maths) or over numpy arrays whose leading axis is the runs (the batch).
Arithmetic operators work on both; these helpers give the few calls that do
not (choice, limits, reductions over runs) for both, with numpy's semantics
(NaN propagates through ``minimum``/``maximum``/``clip`` as through numpy's).
Vectors (the weights, the observer state) are tuples of such components.
"""

import math

import numpy as np

_ARRAY = np.ndarray


def any_(value) -> bool:
    """Return True if the condition holds for any run (a bool for one run)."""
    if value is True or value is False:
        return value
    return bool(value.any()) if isinstance(value, _ARRAY) else bool(value)


def all_(value) -> bool:
    """Return True if the condition holds for every run."""
    if value is True or value is False:
        return value
    return bool(value.all()) if isinstance(value, _ARRAY) else bool(value)


def where(condition, a, b):
    """Return a where the condition holds, else b (per run)."""
    if condition is True:
        return a
    if condition is False:
        return b
    if isinstance(condition, _ARRAY):
        return np.where(condition, a, b)
    return a if condition else b


def minimum(a, b):
    """Element-wise minimum; NaN if either is NaN (as ``np.minimum``)."""
    if isinstance(a, _ARRAY) or isinstance(b, _ARRAY):
        return np.minimum(a, b)
    if a != a or b != b:
        return math.nan
    return a if a <= b else b


def maximum(a, b):
    """Element-wise maximum; NaN if either is NaN (as ``np.maximum``)."""
    if isinstance(a, _ARRAY) or isinstance(b, _ARRAY):
        return np.maximum(a, b)
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


def clip(x, lo, hi):
    """Clip x to [lo, hi] (as ``np.clip``: NaN stays NaN)."""
    if isinstance(x, _ARRAY) or isinstance(lo, _ARRAY) or isinstance(hi, _ARRAY):
        return np.clip(x, lo, hi)
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def sqrt(x):
    """Square root (NaN for NaN; x >= 0 otherwise)."""
    if type(x) is float:
        return math.sqrt(x) if x == x else math.nan
    return np.sqrt(x) if isinstance(x, _ARRAY) else math.sqrt(x) if x == x else math.nan


def isfinite(x):
    """Return True where x is finite."""
    if type(x) is float:
        return math.isfinite(x)
    return np.isfinite(x) if isinstance(x, _ARRAY) else math.isfinite(x)


def sign(x):
    """Sign of x: -1, 0 or 1 (NaN for NaN)."""
    if isinstance(x, _ARRAY):
        return np.sign(x)
    if x != x:
        return math.nan
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0


def dot(a, b):
    """Sum of a[i] * b[i] over the components, from the first on (same rounding per run)."""
    if len(a) == 5:
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4]
    total = a[0] * b[0]
    for ai, bi in zip(a[1:], b[1:]):
        total = total + ai * bi
    return total


def per_run(values):
    """One float when every run has the same value, else the array of values."""
    values = np.asarray(values, dtype=float)
    return float(values[0]) if np.all(values == values[0]) else values
