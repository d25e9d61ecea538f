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
