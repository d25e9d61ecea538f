"""Inverse kinematics by damped least squares on a scratch MjData (the live simulation is never touched).

dq = J^T (J J^T + lambda^2 I)^-1 e, steps clipped to `max_step` rad, joints clipped to their ranges after
every step. An unreachable target ends with the chain stretched toward it: the damping keeps the steps
bounded near the straight-arm singularity instead of blowing up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

_SCRATCH: dict[int, tuple[mujoco.MjModel, mujoco.MjData]] = {}


@dataclass
class IKResult:
    angles: dict[str, float]     # joint -> rad
    error: float                 # remaining distance site -> target (m)
    iterations: int
    reached: bool


def _scratch(model: mujoco.MjModel) -> mujoco.MjData:
    entry = _SCRATCH.get(id(model))
    if entry is None or entry[0] is not model:
        if len(_SCRATCH) > 16:
            _SCRATCH.clear()
        entry = (model, mujoco.MjData(model))
        _SCRATCH[id(model)] = entry
    return entry[1]


_CHAINS: dict[tuple, tuple] = {}


def _chain(model: mujoco.MjModel, effector_site: str, joints: list[str],
           ranges: dict[str, tuple[float, float]] | None) -> tuple:
    """(site, body, qadr, dadr, lo, hi) of an effector and chain: looked up once per model, effector, chain and
    ranges (an IK re-solved every control tick asks for the same chain each time)."""
    key = (id(model), effector_site, tuple(joints),
           None if ranges is None else tuple((j, tuple(ranges[j])) for j in joints if j in ranges))
    hit = _CHAINS.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, effector_site)
    body = -1
    if site < 0:
        # a body works as an effector too (its origin reaches the target)
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, effector_site)
        if body < 0:
            raise KeyError(f"unknown site or body {effector_site!r}")
    jids = []
    for name in joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise KeyError(f"unknown joint {name!r} in IK chain")
        if int(model.jnt_type[jid]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            raise ValueError(f"IK chain joint {name!r} is not a hinge or slide")
        jids.append(jid)
    qadr = model.jnt_qposadr[jids]
    dadr = model.jnt_dofadr[jids]
    lo = np.full(len(jids), -np.inf)
    hi = np.full(len(jids), np.inf)
    for k, (name, jid) in enumerate(zip(joints, jids, strict=True)):
        if ranges is not None and name in ranges:
            lo[k], hi[k] = ranges[name]
        elif model.jnt_limited[jid]:
            lo[k], hi[k] = model.jnt_range[jid]
    for a in (qadr, dadr, lo, hi):
        a.setflags(write=False)  # shared by every solve of this chain
    if len(_CHAINS) > 256:
        _CHAINS.clear()
    _CHAINS[key] = (model, (site, body, qadr, dadr, lo, hi))
    return site, body, qadr, dadr, lo, hi


def _allclose(a: list[float], b: list[float]) -> bool:
    """``np.allclose(a, b, atol=1e-9)`` (rtol 1e-5) on plain floats, term for term numpy's isclose: |a - b| <=
    atol + rtol |b| with b finite, or a == b. The same answer, without numpy's ~20 us of set-up per call."""
    for x, y in zip(a, b, strict=True):
        if not ((abs(x - y) <= 1e-9 + 1e-05 * abs(y) and math.isfinite(y)) or x == y):
            return False
    return True


def ik_solve(model: mujoco.MjModel, q_current_full: np.ndarray, effector_site: str, target_xyz,
             joints: list[str], *, ranges: dict[str, tuple[float, float]] | None = None, iterations: int = 100,
             tol: float = 1e-3, damping: float = 0.05, max_step: float = 0.2,
             data: mujoco.MjData | None = None) -> IKResult:
    """Move the chain `joints` so the site (or body) reaches `target_xyz`; every other joint stays at
    q_current_full."""
    site, body, qadr, dadr, lo, hi = _chain(model, effector_site, joints, ranges)
    target = np.asarray(target_xyz, dtype=float).reshape(3)
    d = data if data is not None else _scratch(model)
    d.qpos[:] = q_current_full
    d.qpos[qadr] = np.clip(d.qpos[qadr], lo, hi)
    jacp = np.zeros((3, model.nv))
    lam2 = damping * damping
    reg = lam2 * np.eye(3)  # the same array every iteration: built once
    err_norm = np.inf
    it = 0
    converged = False
    # The per-iteration tests on the chain's few joints are done on plain floats (numpy's per-call set-up was
    # most of an iteration's time: MuJoCo's kinematics and Jacobian take ~4 us of ~30): comparisons, abs and
    # max are exact, and the norm is numpy's own x.dot(x) then a correctly rounded sqrt, so every solve gives
    # the same bits as the all-numpy loop did (tests/test_sim_ik.py keeps that loop as the reference).
    lo_in, hi_in = [x + 1e-9 for x in lo.tolist()], [x - 1e-9 for x in hi.tolist()]
    where = d.site_xpos[site] if body < 0 else d.xpos[body]  # a view: refreshed by every mj_kinematics
    while it < iterations:
        it += 1
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        err = target - where
        err_norm = math.sqrt(err.dot(err))  # np.linalg.norm's arithmetic for a real vector
        if err_norm < tol:
            converged = True
            break
        if body < 0:
            mujoco.mj_jacSite(model, d, jacp, None, site)
        else:
            mujoco.mj_jacBody(model, d, jacp, None, body)
        J = jacp[:, dadr]
        dq = J.T @ np.linalg.solve(J @ J.T + reg, err)
        q = d.qpos[qadr]
        ql, dql = q.tolist(), dq.tolist()
        blocked = [(a <= b and v < 0) or (a >= c and v > 0)
                   for a, v, b, c in zip(ql, dql, lo_in, hi_in, strict=True)]
        if any(blocked) and not all(blocked):
            # a joint pinned at its limit: solve again without it so the others keep making progress
            Jf = J * ~np.array(blocked)
            dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + reg, err)
            dql = dq.tolist()
        biggest = max(map(abs, dql)) if dql else 0.0
        if biggest > max_step:
            dq *= max_step / biggest
        q_new = np.clip(q + dq, lo, hi)
        if _allclose(q_new.tolist(), q.tolist()):
            converged = True   # stuck against limits or as close as it gets
            break
        d.qpos[qadr] = q_new
    if not converged:
        mujoco.mj_kinematics(model, d)
        err = target - where
        err_norm = math.sqrt(err.dot(err))
    angles = {name: float(d.qpos[a]) for name, a in zip(joints, qadr, strict=True)}
    return IKResult(angles=angles, error=err_norm, iterations=it, reached=err_norm < tol)


def solve_ik(model: mujoco.MjModel, q_current_full: np.ndarray, effector_site: str, target_xyz,
             joints: list[str], **options) -> dict[str, float]:
    """{joint: rad} for the chain; see `ik_solve` for the options and the reached error."""
    return ik_solve(model, q_current_full, effector_site, target_xyz, joints, **options).angles
