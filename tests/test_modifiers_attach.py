"""Attachments: a weld toggled at run time holds a prop at the hand, keeps its pose, lets it go."""

from __future__ import annotations

import numpy as np
import pytest

try:
    from test_modifiers_support import gambol_world, set_free_state
except ImportError:  # tests run as a package
    from tests.test_modifiers_support import gambol_world, set_free_state

from gambol.sim.modifiers import ModifierError
from gambol.sim.modifiers_base import quat_conj, quat_mul, quat_to_mat

# Beside the right hand, 1 cm clear of it (hand capsule radius 0.04 at y = -0.19; ball radius 0.12).
BALL_AT_HAND = (0.0, -0.36, 0.80)


def relative_pose(world, link: str, obj: str) -> tuple[np.ndarray, np.ndarray]:
    d = world.data
    a, b = world.body(link), world.body(obj)
    rot = quat_to_mat(d.xquat[a])
    return rot.T @ (d.xpos[b] - d.xpos[a]), quat_mul(quat_conj(d.xquat[a]), d.xquat[b])


def test_attach_holds_the_ball_while_the_arm_moves_then_releases_it():
    world = gambol_world()
    m, d = world.model, world.data
    world.step(300)
    set_free_state(world, "Ball", pos=BALL_AT_HAND, vel=(0.0, 0.0, 0.0))
    world.step(1)  # the ball has started to fall for one step: attaching must not snap it back
    ball, hand = world.body("Ball"), world.body("RightHand")
    qa = m.jnt_qposadr[m.body_jntadr[ball]]
    before = d.qpos[qa:qa + 3].copy()
    assert world.attachments.attach("RightHand", "Ball")
    assert world.events[-1][0] == "attach" and world.events[-1][1]["obj"] == "Ball"
    world.step(1)
    jump = float(np.linalg.norm(d.qpos[qa:qa + 3] - before))
    world.step(1)
    rel_pos0, rel_quat0 = relative_pose(world, "RightHand", "Ball")
    dist0 = float(np.linalg.norm(d.xpos[ball] - d.xpos[hand]))

    # Swing the arm forward and up (shoulder flexion 0 -> 1.2 rad over 0.8 s) with the ball on it.
    shoulder = m.actuator("pd_right_shoulder_y").id
    worst_dist = worst_rot = 0.0
    for k in range(600):
        d.ctrl[shoulder] = 1.2 * min(1.0, k / 400)
        world.step()
        dist = float(np.linalg.norm(d.xpos[ball] - d.xpos[hand]))
        worst_dist = max(worst_dist, abs(dist - dist0))
        _, rel_quat = relative_pose(world, "RightHand", "Ball")
        worst_rot = max(worst_rot, 2 * np.degrees(np.arccos(min(1.0, abs(float(rel_quat @ rel_quat0))))))
    moved = float(np.linalg.norm(d.xpos[ball] - before))
    print(f"\nattach: ball moved {jump * 1000:.3f} mm in the attach step; while the arm swung it "
          f"{moved:.2f} m, hand-ball distance held within {worst_dist * 1000:.2f} mm, "
          f"relative rotation within {worst_rot:.3f} deg")
    assert jump < 0.0005  # no teleport: under 0.5 mm in the step it is attached
    assert moved > 0.3  # the arm really carried it
    assert worst_dist < 0.003
    assert worst_rot < 0.5
    assert world.attachments.is_attached("RightHand", "Ball")
    assert world.attachments.state() == [{"link": "RightHand", "obj": "Ball"}]

    # Release: the ball falls away from the hand.
    z0 = float(d.xpos[ball, 2])
    assert world.attachments.detach("RightHand", "Ball")
    assert world.events[-1][0] == "detach"
    assert not world.attachments.is_attached("RightHand", "Ball")
    assert world.attachments.state() == []
    world.step(150)
    print(f"detach: the ball dropped {z0 - float(d.xpos[ball, 2]):.3f} m in 0.3 s")
    assert float(d.xpos[ball, 2]) < z0 - 0.2
    assert world.attachments.detach("RightHand", "Ball") is False  # already free: a no-op


def test_attach_keeps_the_relative_pose_it_had():
    world = gambol_world()
    world.step(200)
    set_free_state(world, "Ball", pos=BALL_AT_HAND, vel=(0.0, 0.0, 0.0))
    world.step(1)
    world.attachments.attach("RightHand", "Ball")
    rel0, q0 = relative_pose(world, "RightHand", "Ball")
    world.step(1)
    rel1, q1 = relative_pose(world, "RightHand", "Ball")
    world.step(400)
    rel2, q2 = relative_pose(world, "RightHand", "Ball")
    assert np.linalg.norm(rel2 - rel0) < 0.002
    assert abs(float(q2 @ q0)) > 0.99999


def test_paper_alias_and_errors():
    world = gambol_world()
    world.step(100)
    set_free_state(world, "Ball", pos=BALL_AT_HAND, vel=(0.0, 0.0, 0.0))
    att = world.attachments
    # The paper's attachLink("RightArm", "Ball") palms the ball: RightArm means the right hand here.
    assert att.attach("RightArm", "Ball")
    assert att.is_attached("RightArm", "Ball") and att.is_attached("RightHand", "Ball")
    assert att.attach("RightArm", "Ball") is False  # already attached: no second event
    assert sum(1 for k, _ in world.events if k == "attach") == 1
    assert att.detach("RightArm", "Ball")
    with pytest.raises(ModifierError, match="unknown link"):
        att.attach("Tail", "Ball")
    with pytest.raises(ModifierError, match="unknown object"):
        att.attach("RightHand", "Moon")
    with pytest.raises(ModifierError, match="unknown object"):
        att.is_attached("RightHand", "Torso")
    with pytest.raises(ModifierError, match="more than"):
        att.attach("LeftHand", "Ball", max_distance=0.05)
    assert att.state() == []


def test_prepare_spec_rejects_unknown_bodies():
    import mujoco

    from gambol.sim import attach

    spec = mujoco.MjSpec()
    spec.worldbody.add_body(name="Hand")
    with pytest.raises(ModifierError, match="Ghost"):
        attach.prepare_spec(spec, ["Hand"], ["Ghost"])
