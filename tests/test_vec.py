"""gambol.vec: the fast paths give bit for bit what numpy gives (lockstep hashes depend on it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gambol import vec


def _cases() -> list:
    rng = np.random.default_rng(7)
    out: list = []
    for n in (0, 1, 2, 3, 4, 7):
        for _ in range(200):
            out.append(rng.normal(size=n) * 10.0 ** rng.integers(-8, 8))
    m = rng.normal(size=(6, 3))
    out += [m[:, 0], m[1], m[::2, 1], m[2, ::2]]          # strided and contiguous views
    out += [np.array([3.0, 4.0]), np.array([1e308, 1e308]), np.array([np.nan, 1.0]), np.array([np.inf, 0.0])]
    out += [[1.0, 2.0, 2.0], (3, 4), np.array([1, 2, 2]), np.array([1.0, 2.0], dtype=np.float32)]
    out += [rng.normal(size=(2, 3))]                       # a matrix: numpy's own path
    return out


@pytest.mark.filterwarnings("ignore:overflow")
def test_norm_is_numpys_bit_for_bit() -> None:
    cases = _cases()
    for v in cases:
        want = float(np.linalg.norm(v))
        got = vec.norm(v)
        assert type(got) is float
        assert (math.isnan(want) and math.isnan(got)) or got.hex() == want.hex(), v
    assert len(cases) > 1200


def test_mat3_is_the_nested_array() -> None:
    c, s = math.cos(0.3), math.sin(0.3)
    want = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    got = vec.mat3(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    assert got.dtype == want.dtype and got.shape == want.shape and got.flags.c_contiguous and got.flags.owndata
    assert got.tobytes() == want.tobytes()
    got[0, 0] = 5.0   # its own, writable data
    assert want[0, 0] == c


def test_mean_rows_is_numpys_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    for n in range(1, 9):
        for dim in (2, 3):
            for _ in range(300):
                rows = [rng.normal(size=dim) * 10.0 ** rng.integers(-6, 6) for _ in range(n)]
                want = np.mean(rows, axis=0)
                got = vec.mean_rows(rows)
                assert got.dtype == want.dtype and got.shape == want.shape
                assert got.tobytes() == want.tobytes(), rows
    m = rng.normal(size=(4, 3))
    rows = [m[0], m[1][::-1], np.array([-0.0, 0.0, -0.0])]   # views, a reversed view, signed zeros
    assert vec.mean_rows(rows).tobytes() == np.mean(rows, axis=0).tobytes()
    assert vec.mean_rows([np.array([-0.0, 1.0])]).tobytes() == np.mean([np.array([-0.0, 1.0])], axis=0).tobytes()
    for n in range(1, 5):                                   # signed zeros in every position
        for k in range(n):
            rows = [np.array([-0.0, 1.0]) if i == k else np.array([-0.0, -1.0]) for i in range(n)]
            assert vec.mean_rows(rows).tobytes() == np.mean(rows, axis=0).tobytes(), rows
    mixed = [np.array([1, 2]), np.array([3.0, 4.0])]         # not all float vectors: numpy's own path
    assert vec.mean_rows(mixed).tobytes() == np.mean(mixed, axis=0).tobytes()
    src = [np.array([1.0, 2.0])]
    vec.mean_rows(src)[0] = 9.0                               # its own array: the input is untouched
    assert src[0][0] == 1.0
