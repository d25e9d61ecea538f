"""The modifiers and attachments inside the real gambol.sim.world.World (helper-1's engine), with the
shipped character standing on its own pose control. Pushes are written to xfrc_applied directly so
these tests depend only on World's compose/tick/hook contract."""

from __future__ import annotations

import numpy as np
import pytest

world_mod = pytest.importorskip("gambol.sim.world")


def make(scene: str = "flat"):
    world = world_mod.World(scene, "humanoid")
    tick_for(world, 0.5)
    return world


def tick_for(world, seconds: float, each=None) -> None:
    for _ in range(int(round(seconds / world.control_dt))):
        if each is not None:
            each(world)
        world.tick()


def push_torso(world, force, duration: float, after: float) -> dict:
    """Hold an xfrc push on the Torso for `duration`, then watch; pelvis excursion and lowest height."""
    d = world.data
    torso, pelvis = world.body_id("Torso"), world.root_id
    p0 = d.xpos[pelvis].copy()
    out = {"dy": 0.0, "zmin": float(p0[2]), "z0": float(p0[2])}
    t_end = world.time + duration

    def each(w):
        d.xfrc_applied[torso, :3] = force if w.time < t_end - 1e-9 else 0.0
        out["dy"] = max(out["dy"], abs(float(d.xpos[pelvis, 1] - p0[1])))
        out["zmin"] = min(out["zmin"], float(d.xpos[pelvis, 2]))

    tick_for(world, duration + after, each)
    d.xfrc_applied[torso] = 0.0
    out["fell"] = out["zmin"] < 0.6 * world.standing_height
    return out


def test_world_planar_against_a_side_push():
    world = make()
    world.modifiers.apply("planar", "", {"on": True, "ramp": 0.0})
    held = push_torso(world, (0.0, 1000.0, 0.0), 0.2, 1.5)
    print(f"\nWorld, planar on, 1000 N x 0.2 s on the Torso: pelvis sideways {held['dy'] * 1000:.2f} mm, "
          f"lowest {held['zmin']:.3f} m")
    assert held["dy"] < 0.01 and not held["fell"]
    world.modifiers.apply("planar", "", {"on": False})
    free = push_torso(world, (0.0, 1000.0, 0.0), 0.2, 1.5)
    print(f"World, planar off: pelvis sideways {free['dy']:.2f} m, lowest {free['zmin']:.2f} m")
    assert free["fell"]
    events = [e for e in world.drain_events() if e["event"] == "physics" and e["data"].get("op") == "planar"]
    assert [e["data"]["on"] for e in events] == [True, False]


def test_world_planar_switched_on_while_tilted():
    world = make()
    torso = world.body_id("Torso")
    steps = 0
    while True:
        rot = world.data.xmat[world.root_id].reshape(3, 3)
        roll = abs(float(np.degrees(np.arcsin(np.clip(rot[2, 1], -1, 1)))))
        if roll >= 12.0:
            break
        world.data.xfrc_applied[torso, 1] = 300.0 if steps < 20 else 0.0
        world.tick()
        steps += 1
        assert steps < 300
    world.data.xfrc_applied[torso] = 0.0
    world.modifiers.apply("planar", "", {"on": True})
    assert world.modifiers.state()["planar"]["ramp"] > 0  # automatic ramp: tilted and falling
    peak = 0.0

    def each(w):
        nonlocal peak
        peak = max(peak, w.modifiers.planar.constraint_force()[0])

    tick_for(world, 2.0, each)
    rot = world.data.xmat[world.root_id].reshape(3, 3)
    roll_after = float(np.degrees(np.arcsin(np.clip(rot[2, 1], -1, 1))))
    print(f"\nWorld, planar on at {roll:.1f} deg roll: peak weld force {peak:.0f} N, roll after 2 s {roll_after:.2f}")
    assert not world.halted
    assert abs(roll_after) < 1.0
    assert peak < 3 * world.model.body_subtreemass[world.root_id] * 9.81


def _root_velocities(throw: bool, cut: bool) -> tuple[np.ndarray, bool, np.ndarray]:
    """Root linear velocity and waist_y angle per tick over 0.8 s after a ball is thrown (or not) at
    the chest."""
    world = make("block")
    tick_for(world, 0.5)
    m, d = world.model, world.data
    if cut:
        world.modifiers.apply("cut_forces", "", {"duration": 0.4, "on_impact": {"by": "Ball"}})
    if throw:
        ball = world.body_id("Ball")
        qa = m.jnt_qposadr[m.body_jntadr[ball]]
        d.qpos[qa:qa + 3] = (1.2, 0.0, float(world.body_position("Torso")[2]) + 0.27)
        d.qvel[m.jnt_dofadr[m.body_jntadr[ball]]:][:3] = (-10.0, 0.0, 9.81 * 0.09 / 2)
    va = m.jnt_dofadr[m.body_jntadr[world.root_id]]
    waist = m.jnt_qposadr[m.joint("waist_y").id]
    out, bend = [], []
    for _ in range(80):
        world.tick()
        out.append(d.qvel[va:va + 3].copy())
        bend.append(float(d.qpos[waist]))
    hit = any(e["event"] == "contact_begin" and {"Ball", "Torso"} <= {e["data"].get("a"), e["data"].get("b")}
              for e in world.drain_events())
    return np.array(out), hit, np.degrees(bend)


def test_world_cut_forces_blocks_the_thrown_ball():
    """Velocity the impact adds to the root, against the same run without a throw (deterministic)."""
    calm, _, calm_bend = _root_velocities(throw=False, cut=False)
    hit, was_hit, hit_bend = _root_velocities(throw=True, cut=False)
    blocked, was_hit_cut, blocked_bend = _root_velocities(throw=True, cut=True)
    effect = float(np.linalg.norm(hit - calm, axis=1).max())
    effect_cut = float(np.linalg.norm(blocked - calm, axis=1).max())
    bend, bend_cut = float(np.abs(hit_bend - calm_bend).max()), float(np.abs(blocked_bend - calm_bend).max())
    print(f"\nWorld block scene, 1 kg ball at 10 m/s into the chest: the impact changes the root velocity by "
          f"{effect:.3f} m/s, with cut_forces (hold) {effect_cut:.3f} m/s (the hold also stops the root's sway); "
          f"waist bend from the impact {bend:.2f} vs {bend_cut:.2f} deg")
    assert was_hit and was_hit_cut
    assert effect_cut < 0.3 * effect
    assert bend_cut > 0.5 * bend  # the upper body still shows the impact


def test_world_ski_geometry():
    world = make()
    world.modifiers.apply("geometry", "", {"variant": "ski"})
    tick_for(world, 0.4)
    pairs = world.contacts()
    names = {world.model.geom(g).name for g in world.data.contact.geom[:world.data.ncon].ravel()}
    assert {"right_ski", "left_ski"} <= names and "right_foot" not in names, (names, pairs)
    world.modifiers.apply("geometry", "", {"variant": "normal"})
    tick_for(world, 0.4)
    names = {world.model.geom(g).name for g in world.data.contact.geom[:world.data.ncon].ravel()}
    assert {"right_foot", "left_foot"} <= names and not any("ski" in n for n in names)
    assert not world.halted


def test_world_attach_and_reset():
    world = make("block")
    ball = world.body_id("Ball")
    hand = world.body_id("RightHand")
    m, d = world.model, world.data
    qa = m.jnt_qposadr[m.body_jntadr[ball]]
    d.qpos[qa:qa + 3] = world.body_position("RightHand") + np.array([0.0, -0.17, -0.02])
    d.qvel[m.jnt_dofadr[m.body_jntadr[ball]]:][:6] = 0.0
    world.tick()
    assert world.attachments.attach("RightArm", "Ball")
    dist0 = float(np.linalg.norm(d.xpos[ball] - d.xpos[hand]))
    worst = 0.0

    def each(w):
        nonlocal worst
        worst = max(worst, abs(float(np.linalg.norm(d.xpos[ball] - d.xpos[hand])) - dist0))

    tick_for(world, 1.0, each)
    assert world.state()["attachments"] == [{"link": "RightHand", "obj": "Ball"}]
    assert worst < 0.003
    world.modifiers.apply("gravity", "", {"scale": 0.5})
    world.reset()
    assert world.state()["attachments"] == [] and world.state()["modifiers"] == {}
    assert any(e["event"] == "detach" for e in world.drain_events())
