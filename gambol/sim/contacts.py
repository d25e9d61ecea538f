"""Contacts between bodies: normal forces per body pair, and the support polygon."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import accumulate

import mujoco
import numpy as np


@dataclass
class PairContact:
    a: int              # body ids, a < b
    b: int
    force: float        # summed normal force (N)
    pos: np.ndarray     # force-weighted mean contact point (world)
    count: int


_PYRAMIDAL = int(mujoco.mjtCone.mjCONE_PYRAMIDAL)  # model.opt.cone is a plain int; comparing it to the enum is slow


def normal_forces(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Normal force (N) of every active contact, straight from efc_force (what mj_contactForce returns as
    its first component: the sum of the pyramid edges, or the normal row of an elliptic cone)."""
    return np.array(_normal_forces(model, data), dtype=float)


def _normal_forces(model: mujoco.MjModel, data: mujoco.MjData) -> list[float]:
    """normal_forces as a list. Plain Python: for the ~10 contacts of a character it is several times faster
    than the numpy version was, and gives the same bits (prefix sums in the same order as np.cumsum)."""
    n = data.ncon
    if n == 0:
        return []
    con = data.contact
    adr = con.efc_address[:n].tolist()
    force = data.efc_force
    out: list[float] = []
    if model.opt.cone == _PYRAMIDAL:
        csum = list(accumulate(force.tolist(), initial=0.0))
        for a, dim in zip(adr, con.dim[:n].tolist(), strict=True):
            if a < 0:
                out.append(0.0)
            else:
                f = csum[a + (2 * (dim - 1) if dim > 1 else 1)] - csum[a]
                out.append(f if not f < 0.0 else 0.0)
    else:
        fl = force.tolist()
        for a in adr:
            f = fl[a] if a >= 0 else 0.0
            out.append(f if not f < 0.0 else 0.0)
    return out


def _numpy_sum(values: list[float]) -> float:
    """Sum in numpy's order for arrays shorter than 8 (sequential; numpy goes pairwise from 8 on), so the
    pair forces keep the exact bits they had when they were computed with numpy."""
    total = values[0]
    for v in values[1:]:
        total += v
    return total


def _group_rows(model: mujoco.MjModel, geoms: list[list[int]]) -> dict[tuple[int, int], list[int]]:
    """Contact rows by body pair (ids sorted), pairs in order of their first row."""
    gb = model.geom_bodyid.tolist()
    sums: dict[tuple[int, int], list[int]] = {}
    for i, (g1, g2) in enumerate(geoms):
        b1, b2 = gb[g1], gb[g2]
        key = (b1, b2) if b1 < b2 else (b2, b1)
        entry = sums.get(key)
        if entry is None:
            sums[key] = [i]
        else:
            entry.append(i)
    return sums


def body_pair_contacts(model: mujoco.MjModel, data: mujoco.MjData,
                       groups: dict[bytes, dict[tuple[int, int], list[int]]] | None = None,
                       ) -> dict[tuple[int, int], PairContact]:
    """All active contacts, grouped by body pair (ids sorted), with summed normal forces.

    ``groups``: a dict the caller keeps for one model, so the grouping of a contact set seen before (a
    character standing or walking meets the same geom pairs tick after tick) is looked up, not redone."""
    out: dict[tuple[int, int], PairContact] = {}
    n = data.ncon
    if n == 0:
        return out
    con = data.contact
    forces = _normal_forces(model, data)
    geom = con.geom[:n]
    if groups is None:
        sums = _group_rows(model, geom.tolist())
    else:
        gkey = geom.tobytes()
        sums = groups.get(gkey)  # type: ignore[assignment]
        if sums is None:
            if len(groups) > 512:  # a scene that keeps making new contact sets: start over
                groups.clear()
            sums = groups[gkey] = _group_rows(model, geom.tolist())
    pos = con.pos[:n]
    pos_l = pos.tolist()
    for key, rows in sums.items():
        if len(rows) >= 8:  # numpy sums long arrays pairwise: keep its result for these (rare) pairs
            f_arr = np.array([forces[r] for r in rows])
            w = np.maximum(f_arr, 1e-9)
            out[key] = PairContact(key[0], key[1], float(f_arr.sum()),
                                   (pos[rows] * w[:, None]).sum(axis=0) / w.sum(), len(rows))
            continue
        fs = [forces[r] for r in rows]
        ws = [f if f > 1e-9 else 1e-9 for f in fs]
        wsum = _numpy_sum(ws)
        p0 = pos_l[rows[0]]
        x, y, z = p0[0] * ws[0], p0[1] * ws[0], p0[2] * ws[0]
        for r, w_r in zip(rows[1:], ws[1:], strict=True):
            p = pos_l[r]
            x += p[0] * w_r
            y += p[1] * w_r
            z += p[2] * w_r
        out[key] = PairContact(key[0], key[1], _numpy_sum(fs), np.array([x / wsum, y / wsum, z / wsum]),
                               len(rows))
    return out


def support_points(model: mujoco.MjModel, data: mujoco.MjData, character_body_mask: np.ndarray) -> np.ndarray:
    """xy of contact points between the character and anything not of the character that pushes it up."""
    n = data.ncon
    if n == 0:
        return np.zeros((0, 2))
    con = data.contact
    gb = model.geom_bodyid.tolist()
    upright = con.frame[:n, 2].tolist()       # contact normal mostly vertical: ground-like
    keep = [i for i, (g1, g2) in enumerate(con.geom[:n].tolist())
            if bool(character_body_mask[gb[g1]]) != bool(character_body_mask[gb[g2]]) and abs(upright[i]) > 0.5]
    if len(keep) == n:
        return con.pos[:n, :2].copy()
    return con.pos[:n][keep, :2]


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Convex hull of 2D points, counter-clockwise, no repeated first vertex (Andrew's monotone chain).
    Plain Python on purpose: for the handful of points of two feet it is several times faster than numpy.
    Points are rounded to 1e-9 m first, so contacts a rounding error apart merge into one vertex;
    gambol/sim/_statepack.c rounds the same way (Python's round(x, 9)), bit for bit."""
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
