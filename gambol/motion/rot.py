"""Rotation helpers (numpy only): quaternions are (w, x, y, z) as MuJoCo writes them, matrices act on columns.

Axis conventions (docs/motion.md): gambol and Blender are Z-up, right-handed, metres, gambol's characters face
+x. BVH and glTF files are written Y-up (glTF requires it; BVH readers assume it), by the fixed rotation
``G2Y``: (x, y, z) in gambol is (x, z, -y) in the file. Blender's importers turn Y-up files back into Z-up with
the inverse, so a clip imported with their default settings stands where gambol had it.
"""

from __future__ import annotations

import math

import numpy as np

# gambol (Z-up) -> file (Y-up): x stays, the file's y is gambol's z, the file's z is gambol's -y
G2Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
Y2G = G2Y.T


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) w,x,y,z -> (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """(3, 3) -> (4,) w,x,y,z with w >= 0 (Shepperd's method: stable for every rotation)."""
    m = np.asarray(m, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array([(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s])
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = np.array([(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = np.array([(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


_AXIS = {"X": 0, "Y": 1, "Z": 2}


def euler_to_mat(order: str, angles_deg: np.ndarray | list[float]) -> np.ndarray:
    """BVH convention: channels listed as ``order`` (e.g. "ZXY") give R = R_Z(a) @ R_X(b) @ R_Y(c)."""
    r = np.eye(3)
    for ax, deg in zip(order, angles_deg, strict=True):
        e = np.zeros(3)
        e[_AXIS[ax]] = 1.0
        r = r @ axis_angle(e, math.radians(float(deg)))
    return r


def mat_to_euler_yxz(m: np.ndarray) -> tuple[float, float, float]:
    """Degrees (a, b, c) with m = R_Y(a) @ R_X(b) @ R_Z(c): the "Yrotation Xrotation Zrotation" channels.

    The middle axis (X, gambol's forward) is where Euler angles lock; a body rolled 90 degrees sideways is
    rarer in these clips than one turned (Y, up) or bent forward (Z, gambol's -y)."""
    b = math.asin(max(-1.0, min(1.0, -m[1, 2])))
    if abs(m[1, 2]) < 1.0 - 1e-9:
        a = math.atan2(m[0, 2], m[2, 2])
        c = math.atan2(m[1, 0], m[1, 1])
    else:  # locked: put everything on a
        a = math.atan2(-m[2, 0], m[0, 0])
        c = 0.0
    return math.degrees(a), math.degrees(b), math.degrees(c)


def unwrap_deg(prev: np.ndarray | None, cur: np.ndarray) -> np.ndarray:
    """Shift each angle by whole turns to the value nearest the previous frame's (no 360-degree jumps)."""
    if prev is None:
        return cur
    return cur - 360.0 * np.round((cur - prev) / 360.0)


def rotvec(m: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of a rotation matrix."""
    q = mat_to_quat(m)
    s = float(np.linalg.norm(q[1:]))
    if s < 1e-12:
        return np.zeros(3)
    return q[1:] / s * 2.0 * math.atan2(s, q[0])
