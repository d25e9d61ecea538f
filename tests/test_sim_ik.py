"""IK by damped least squares: reachable targets within 1 cm, unreachable ones stretched toward, no blow-up."""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest

from gambol.sim.ik import ik_solve
from gambol.sim.world import World


@pytest.fixture(scope="module")
def world() -> World:
    return World("flat")


def _site_after(world: World, angles: dict[str, float], site: str) -> np.ndarray:
    d = mujoco.MjData(world.model)
    d.qpos[:] = world.data.qpos
    for j, q in angles.items():
        d.qpos[world.joints.qadr[world.joint_index(j)]] = q
    mujoco.mj_kinematics(world.model, d)
    return d.site_xpos[mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, site)].copy()


@pytest.mark.parametrize("target", [[0.35, -0.25, 1.30], [0.25, -0.45, 1.05], [0.2, 0.05, 1.6],
                                    [0.4, -0.25, 1.0]])
def test_reachable_hand_target_within_1cm(world: World, target: list[float]) -> None:
    t0 = time.perf_counter()
    angles = world.solve_ik("right_hand", target)
    elapsed = time.perf_counter() - t0
    assert set(angles) == {"right_shoulder_y", "right_shoulder_x", "right_shoulder_z", "right_elbow"}
    hand = _site_after(world, angles, "right_hand_site")
    assert np.linalg.norm(hand - target) < 0.01
    for j, q in angles.items():
        i = world.joint_index(j)
        assert world.joints.lo[i] - 1e-9 <= q <= world.joints.hi[i] + 1e-9
    assert elapsed < 0.5


def test_unreachable_target_ends_stretched_toward_it(world: World) -> None:
    target = np.array([1.6, -0.3, 1.5])
    res = ik_solve(world.model, world.data.qpos.copy(), "right_hand_site", target,
                   world.effector("right_hand")[1],
                   ranges={n: (world.joints.lo[i], world.joints.hi[i]) for n, i in world._joint_index.items()})
    assert not res.reached and math.isfinite(res.error)
    assert all(math.isfinite(q) for q in res.angles.values())
    assert res.angles["right_elbow"] < math.radians(10)             # arm straight
    d = mujoco.MjData(world.model)
    d.qpos[:] = world.data.qpos
    for j, q in res.angles.items():
        d.qpos[world.joints.qadr[world.joint_index(j)]] = q
    mujoco.mj_kinematics(world.model, d)
    shoulder = d.xpos[world.body_id("RightArm")]
    hand = d.site_xpos[mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, "right_hand_site")]
    aim = (hand - shoulder) / np.linalg.norm(hand - shoulder)
    want = (target - shoulder) / np.linalg.norm(target - shoulder)
    assert aim @ want > 0.99                                          # pointing at the target
    assert res.error == pytest.approx(np.linalg.norm(target - hand), abs=1e-6)


def test_ik_respects_joint_ranges_and_leaves_other_joints(world: World) -> None:
    target = [-0.6, -0.2, 1.0]                                        # behind the back: the range stops it
    angles = world.solve_ik("RightArm", target)                       # link alias works as effector
    for j, q in angles.items():
        i = world.joint_index(j)
        assert world.joints.lo[i] - 1e-9 <= q <= world.joints.hi[i] + 1e-9
    before = world.data.qpos.copy()
    world.solve_ik("left_hand", [0.3, 0.3, 1.2])
    assert np.array_equal(before, world.data.qpos)                   # the live simulation is untouched


def test_ik_target_tracked_in_the_live_sim(world: World) -> None:
    w = World("flat")
    w.set_pose("keyframe", "Stand")
    target = np.array([0.35, -0.25, 1.25])
    err = math.inf
    for k in range(150):                                               # re-solve from the current pose
        if k % 5 == 0:
            angles = w.solve_ik("right_hand", target)
            w.set_targets("script", list(angles), list(angles.values()), expiry=0.2)
        w.tick()
    err = float(np.linalg.norm(w.site_position("right_hand_site") - target))
    assert err < 0.05, f"hand {err * 100:.1f} cm from the target"


def _reference_ik_solve(model, q_full, effector, target_xyz, joints, ranges=None, iterations=100, tol=1e-3,
                        damping=0.05, max_step=0.2):
    """The all-numpy loop ik_solve ran before its per-iteration tests moved to plain floats: the reference the
    faster loop must match bit for bit (angles, error, iterations)."""
    from gambol.sim.ik import _allclose, _chain

    site, body, qadr, dadr, lo, hi = _chain(model, effector, joints, ranges)
    target = np.asarray(target_xyz, dtype=float).reshape(3)
    d = mujoco.MjData(model)
    d.qpos[:] = q_full
    d.qpos[qadr] = np.clip(d.qpos[qadr], lo, hi)
    jacp = np.zeros((3, model.nv))
    reg = damping * damping * np.eye(3)
    err_norm, it, converged = np.inf, 0, False
    while it < iterations:
        it += 1
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        err = target - (d.site_xpos[site] if body < 0 else d.xpos[body])
        err_norm = float(np.linalg.norm(err))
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
        blocked = ((q <= lo + 1e-9) & (dq < 0)) | ((q >= hi - 1e-9) & (dq > 0))
        if blocked.any() and not blocked.all():
            Jf = J * ~blocked
            dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + reg, err)
        biggest = float(np.abs(dq).max()) if dq.size else 0.0
        if biggest > max_step:
            dq *= max_step / biggest
        q_new = np.clip(q + dq, lo, hi)
        if _allclose(q_new.tolist(), q.tolist()):
            converged = True
            break
        d.qpos[qadr] = q_new
    if not converged:
        mujoco.mj_kinematics(model, d)
        err_norm = float(np.linalg.norm(target - (d.site_xpos[site] if body < 0 else d.xpos[body])))
    return {n: float(d.qpos[a]) for n, a in zip(joints, qadr, strict=True)}, err_norm, it


def test_ik_gives_the_reference_loops_bits(world: World) -> None:
    """Reachable, unreachable and limit-pinned targets, a site and a body as effector, tight ranges: the same
    angles, error and iteration count as the reference loop, bit for bit (the sims' hashes depend on them)."""
    m, q0 = world.model, world.data.qpos.copy()
    arm = ["right_shoulder_y", "right_shoulder_x", "right_shoulder_z", "right_elbow"]
    leg = ["left_hip_y", "left_hip_x", "left_hip_z", "left_knee"]
    rng = np.random.default_rng(7)
    cases = []
    for effector, chain, spread in (("right_hand_site", arm, 0.25), ("LeftFoot", leg, 0.3)):
        start = _site_after(world, {}, effector) if effector.endswith("_site") else \
            world.data.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, effector)].copy()
        for k in range(40):
            ranges = {chain[0]: (-0.2, 0.2), chain[-1]: (-0.1, 0.1)} if k % 4 == 0 else None  # pinned at limits
            cases.append((effector, chain, start + rng.normal(0, spread, 3), ranges))
        cases.append((effector, chain, start + np.array([3.0, 0, 0]), None))  # far out of reach
    pinned = reached = 0
    for effector, chain, target, ranges in cases:
        got = ik_solve(m, q0, effector, target, chain, ranges=ranges)
        want_angles, want_err, want_it = _reference_ik_solve(m, q0, effector, target, chain, ranges=ranges)
        assert got.angles == want_angles and got.iterations == want_it, (effector, target, ranges)
        assert got.error == want_err and type(got.error) is float
        reached += got.reached
        pinned += ranges is not None and any(abs(got.angles[j] - ranges[j][s]) < 1e-9 for j in ranges for s in (0, 1))
    assert 0 < reached < len(cases) and pinned > 0  # both kinds of end and the limit path were exercised
