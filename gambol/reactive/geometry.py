"""Small, explicit geometry used by the reactive controllers (no MuJoCo: the C++ port does the same math).

Conventions: quaternions are (w, x, y, z) as in `State.body_quat`; rotation matrices act on column vectors
(world = R @ local); angles in radians; the ground plane is z = 0 and "heading frame" means the world frame
turned by the character's yaw (x forward, y left, z up).
"""

from __future__ import annotations

import math

import numpy as np

from gambol.vec import mat3, norm

GRAVITY = 9.81


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q)
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n if n > 0 else 0.0
    return mat3(
        1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y),
        s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x),
        s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y),
    )


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return mat3(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return mat3(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return mat3(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


def yaw_of(R: np.ndarray) -> float:
    """Heading of a body: the angle of its x axis projected on the ground (rad, 0 = facing +x)."""
    return math.atan2(float(R[1, 0]), float(R[0, 0]))


def tilt_of(R: np.ndarray) -> float:
    """Angle between a body's z axis and the world vertical (rad, 0 = upright)."""
    return math.acos(max(-1.0, min(1.0, float(R[2, 2]))))


def rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def decompose_yx(R: np.ndarray) -> tuple[float, float]:
    """(a, b) with R ~= rot_y(a) @ rot_x(b) (exact when R has that form)."""
    b = math.atan2(-float(R[1, 2]), float(R[1, 1]))
    a = math.atan2(-float(R[2, 0]), float(R[0, 0]))
    return a, b


def polygon_signed_distance(poly: np.ndarray, p: np.ndarray) -> float:
    """Signed distance (m) from point p (2,) to a convex CCW polygon (n, 2): < 0 inside, > 0 outside.

    A polygon with one vertex is a point, with two a segment (distance to it, never negative)."""
    n = len(poly)
    if n == 0:
        return math.inf
    if n == 1:
        return norm(p - poly[0])
    if n == 2:
        return _segment_distance(poly[0], poly[1], p)
    inside = True
    worst = -math.inf
    best_out = math.inf
    # the edge tests on plain floats (the same IEEE products and sums numpy's scalars make, at a fraction of
    # their cost: this runs every tick per foot); the distance to an edge on the arrays as before
    pts = poly.tolist() if type(poly) is np.ndarray else [[float(c) for c in v] for v in poly]
    px, py = float(p[0]), float(p[1])
    for i in range(n):
        (ax, ay), (bx, by) = pts[i], pts[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        length = math.hypot(ex, ey)
        if length < 1e-12:
            continue
        # outward normal of a CCW polygon is (edge_y, -edge_x)
        side = ((px - ax) * ey - (py - ay) * ex) / length
        worst = max(worst, side)
        if side > 0:
            inside = False
            best_out = min(best_out, _segment_distance(poly[i], poly[(i + 1) % n], p))
    if inside:
        return float(worst)
    return float(best_out)


def _segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom < 1e-18 else max(0.0, min(1.0, float((p - a) @ ab) / denom))
    return norm(a + t * ab - p)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (CCW, no repeated vertex) of 2D points, by the monotone chain."""
    pts = sorted({(round(float(x), 9), round(float(y), 9)) for x, y in points})
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def smoothstep(s: float) -> float:
    """0 -> 0, 1 -> 1 with zero slope at both ends (clamped)."""
    s = max(0.0, min(1.0, s))
    return s * s * (3.0 - 2.0 * s)


def clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x
