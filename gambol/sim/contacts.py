"""Contacts between bodies: normal forces per body pair, and the support polygon."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass
class PairContact:
    a: int              # body ids, a < b
    b: int
    force: float        # summed normal force (N)
    pos: np.ndarray     # force-weighted mean contact point (world)
    count: int


def normal_forces(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Normal force (N) of every active contact, straight from efc_force (what mj_contactForce returns as
    its first component: the sum of the pyramid edges, or the normal row of an elliptic cone)."""
    n = data.ncon
    con = data.contact
    adr = con.efc_address[:n]
    valid = adr >= 0
    start = np.where(valid, adr, 0)
    force = data.efc_force
    if model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL:
        dim = con.dim[:n]
        count = np.where(dim > 1, 2 * (dim - 1), 1)
        csum = np.concatenate(([0.0], np.cumsum(force)))
        out = csum[start + count] - csum[start]
    else:
        out = force[start].copy()
    out[~valid] = 0.0
    return np.maximum(out, 0.0)


def body_pair_contacts(model: mujoco.MjModel, data: mujoco.MjData) -> dict[tuple[int, int], PairContact]:
    """All active contacts, grouped by body pair (ids sorted), with summed normal forces."""
    out: dict[tuple[int, int], PairContact] = {}
    n = data.ncon
    if n == 0:
        return out
    con = data.contact
    bodies = model.geom_bodyid[con.geom[:n]].tolist()
    pos = con.pos[:n]
    forces = normal_forces(model, data)
    weights = np.maximum(forces, 1e-9)
    sums: dict[tuple[int, int], list] = {}
    for i, (b1, b2) in enumerate(bodies):
        key = (b1, b2) if b1 < b2 else (b2, b1)
        entry = sums.get(key)
        if entry is None:
            sums[key] = [i]
        else:
            entry.append(i)
    for key, rows in sums.items():
        w = weights[rows]
        f = float(forces[rows].sum())
        out[key] = PairContact(key[0], key[1], f, (pos[rows] * w[:, None]).sum(axis=0) / w.sum(), len(rows))
    return out


def support_points(model: mujoco.MjModel, data: mujoco.MjData, character_body_mask: np.ndarray) -> np.ndarray:
    """xy of contact points between the character and anything not of the character that pushes it up."""
    n = data.ncon
    if n == 0:
        return np.zeros((0, 2))
    geom = data.contact.geom[:n]
    bodies = model.geom_bodyid[geom]
    in_char = character_body_mask[bodies]
    one_side = in_char[:, 0] ^ in_char[:, 1]
    upright = np.abs(data.contact.frame[:n, 2]) > 0.5        # contact normal mostly vertical: ground-like
    keep = one_side & upright
    return data.contact.pos[:n][keep, :2].copy()


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2D points, counter-clockwise, no repeated first vertex (Andrew's monotone chain).
    Plain Python on purpose: for the handful of points of two feet it is several times faster than numpy."""
    pts = sorted({(round(x, 9), round(y, 9)) for x, y in points.tolist()})
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        chain: list[tuple[float, float]] = []
        for p in seq:
            while len(chain) >= 2:
                (ox, oy), (ax, ay) = chain[-2], chain[-1]
                if (ax - ox) * (p[1] - oy) - (ay - oy) * (p[0] - ox) > 0:
                    break
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)
