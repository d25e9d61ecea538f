"""The per-tick fast paths give exactly what the code they replaced gave (lockstep hashes depend on it).

Each test runs the old code (kept here as the reference) and the new one on many inputs and compares the
results bit for bit."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from gambol.reactive import geometry
from gambol.sim import ik
from gambol.sim.world import World


def _old_polygon_signed_distance(poly: np.ndarray, p: np.ndarray) -> float:
    """geometry.polygon_signed_distance before it moved its edge tests to plain floats."""
    n = len(poly)
    if n == 0:
        return math.inf
    if n == 1:
        return float(np.linalg.norm(p - poly[0]))
    if n == 2:
        return geometry._segment_distance(poly[0], poly[1], p)
    inside, worst, best_out = True, -math.inf, math.inf
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        edge = b - a
        length = math.hypot(edge[0], edge[1])
        if length < 1e-12:
            continue
        side = ((p[0] - a[0]) * edge[1] - (p[1] - a[1]) * edge[0]) / length
        worst = max(worst, side)
        if side > 0:
            inside = False
            best_out = min(best_out, geometry._segment_distance(a, b, p))
    return float(worst) if inside else float(best_out)


def test_polygon_signed_distance_unchanged() -> None:
    rng = np.random.default_rng(3)
    checked = 0
    for n in (1, 2, 3, 4, 5, 8):
        for _ in range(300):
            poly = geometry.convex_hull(rng.normal(size=(n + 2, 2)) * 0.1)[:n] if n > 2 else rng.normal(size=(n, 2))
            p = rng.normal(size=2) * 0.2
            want = _old_polygon_signed_distance(poly, p)
            got = geometry.polygon_signed_distance(poly, p)
            assert got.hex() == want.hex(), (poly, p)
            checked += 1
    assert checked == 1800


def _old_rot(kind: str, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return {"x": np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]),
            "y": np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]),
            "z": np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])}[kind]


def test_rotations_unchanged() -> None:
    rng = np.random.default_rng(5)
    for a in rng.uniform(-7, 7, size=200):
        for kind, fn in (("x", geometry.rot_x), ("y", geometry.rot_y), ("z", geometry.rot_z)):
            assert fn(a).tobytes() == _old_rot(kind, a).tobytes()
    for q in rng.normal(size=(200, 4)):
        w, x, y, z = (float(v) for v in q)
        s = 2.0 / (w * w + x * x + y * y + z * z)
        want = np.array([[1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
                         [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
                         [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)]])
        assert geometry.quat_to_mat(q).tobytes() == want.tobytes()


def test_ik_allclose_is_numpys() -> None:
    rng = np.random.default_rng(9)
    special = [0.0, -0.0, 1e-9, -1e-9, 1e-300, math.inf, -math.inf, math.nan]
    for _ in range(3000):
        n = int(rng.integers(1, 7))
        b = rng.normal(size=n) * 10.0 ** rng.integers(-10, 3)
        a = b + rng.normal(size=n) * 10.0 ** rng.integers(-14, -6)
        if rng.random() < 0.2:
            a[rng.integers(n)] = special[rng.integers(len(special))]
        if rng.random() < 0.2:
            b[rng.integers(n)] = special[rng.integers(len(special))]
        assert ik._allclose(a.tolist(), b.tolist()) == bool(np.allclose(a, b, atol=1e-9)), (a, b)


@pytest.fixture(scope="module")
def world() -> World:
    return World("flat")


def test_ik_chain_cache_follows_ranges_and_chain(world: World) -> None:
    m = world.model
    chain = ["right_shoulder_y", "right_shoulder_x", "right_shoulder_z", "right_elbow"]
    q0 = world.data.qpos.copy()
    target = [0.35, -0.25, 1.30]
    first = ik.ik_solve(m, q0, "right_hand_site", target, chain, iterations=30)
    again = ik.ik_solve(m, q0, "right_hand_site", target, chain, iterations=30)
    assert again.angles == first.angles and again.error == first.error  # the cached chain: the same solve
    # a range that pins the elbow must be honoured, not served from the cache of the unranged chain
    pinned = ik.ik_solve(m, q0, "right_hand_site", target, chain, ranges={"right_elbow": (0.0, 0.0)},
                         iterations=30)
    assert pinned.angles["right_elbow"] == 0.0
    assert pinned.angles != first.angles
    # a shorter chain is its own entry too
    short = ik.ik_solve(m, q0, "right_hand_site", target, chain[:2], iterations=30)
    assert set(short.angles) == set(chain[:2])
    with pytest.raises(KeyError):
        ik.ik_solve(m, q0, "no_such_site", target, chain)
    # the cached arrays cannot be changed by a caller
    site, body, qadr, dadr, lo, hi = ik._chain(m, "right_hand_site", chain, None)
    assert site == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "right_hand_site") and body == -1
    assert not lo.flags.writeable and not qadr.flags.writeable
