"""Exact fast paths for numpy calls the controllers make every tick on tiny vectors.

Each gives bit for bit what the numpy call it stands for gives (tests/test_vec.py), without the call's
argument handling, which costs several times the arithmetic on a 2- or 3-vector: a controller tick makes
dozens of them, and lockstep runs must keep their ``state_hash``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

_F64 = np.dtype(np.float64)


def norm(v: Any) -> float:
    """``float(np.linalg.norm(v))``. numpy's norm of a float vector (ord None) is ``sqrt(x.dot(x))`` of the vector
    ravelled in order K; this does the same dot and the same correctly rounded sqrt, anything else (a matrix,
    another dtype) goes to numpy itself."""
    x = v if type(v) is np.ndarray else np.asarray(v)
    if x.dtype is not _F64 and x.dtype != _F64 or x.ndim != 1:
        return float(np.linalg.norm(x))
    if not x.flags.c_contiguous:
        x = x.ravel(order="K")
    return math.sqrt(x.dot(x))


def mat3(a: float, b: float, c: float, d: float, e: float, f: float, g: float, h: float, i: float) -> np.ndarray:
    """``np.array([[a, b, c], [d, e, f], [g, h, i]])`` (float64, C order, its own data), built from a flat
    tuple: numpy need not discover a nested list's shape (about a third of the time)."""
    m = np.array((a, b, c, d, e, f, g, h, i), dtype=float)
    m.shape = (3, 3)
    return m


def mean_rows(rows: Any) -> np.ndarray:
    """``np.mean(rows, axis=0)`` for a non-empty sequence of equal-length float vectors. numpy sums along
    axis 0 row after row (from 0.0, each row added in turn) and divides by the count; so does
    this, without building the 2-D array and the reduction's set-up."""
    first = rows[0]
    if not (type(first) is np.ndarray and first.dtype == _F64 and first.ndim == 1):
        return np.mean(rows, axis=0)
    acc = first + 0.0   # numpy's sum starts from its identity, 0.0: a first row's -0.0 becomes +0.0 there too
    for r in rows[1:]:
        if not (type(r) is np.ndarray and r.dtype == _F64 and r.shape == first.shape):
            return np.mean(rows, axis=0)
        acc += r
    acc /= float(len(rows))
    return acc
