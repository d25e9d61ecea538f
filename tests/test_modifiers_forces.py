"""cut_forces (a ball thrown at the chest) and axis_scale (scaled pushes), measured."""

from __future__ import annotations

import numpy as np
import pytest

try:
    from test_modifiers_support import gambol_world, set_free_state
except ImportError:  # tests run as a package
    from tests.test_modifiers_support import gambol_world, set_free_state

from gambol.sim.modifiers import ModifierError

CHEST_Z = 0.97 + 0.10 + 0.27  # Pelvis origin + Torso offset + chest capsule (humanoid.xml)


def throw_ball_at_chest(world, speed: float = 10.0, horizon: float = 1.0) -> dict:
    """A 2 kg ball at `speed` m/s into the chest; returns what the pelvis and the waist did."""
    m, d = world.model, world.data
    start_x = 1.2
    flight = (start_x - 0.25) / speed
    set_free_state(world, "Ball", pos=(start_x, 0.0, CHEST_Z), vel=(-speed, 0.0, 9.81 * flight / 2))
    pelvis = world.body("Pelvis")
    va = m.jnt_dofadr[m.body_jntadr[pelvis]]
    waist = m.jnt_qposadr[m.joint("waist_y").id]
    vb = m.jnt_dofadr[m.body_jntadr[world.body("Ball")]]
    ball_vx = -speed
    v0 = d.qvel[va:va + 3].copy()
    q0 = float(d.qpos[waist])
    dv = 0.0
    waist_dev = 0.0
    hit = False
    for _ in range(int(horizon / m.opt.timestep)):
        world.step()
        dv = max(dv, float(np.linalg.norm(d.qvel[va:va + 3] - v0)))
        waist_dev = max(waist_dev, abs(float(d.qpos[waist]) - q0))
        ball_vx = max(ball_vx, float(d.qvel[vb]))
        hit = hit or any("ball" in (m.geom(g0).name, m.geom(g1).name) and "chest" in (m.geom(g0).name, m.geom(g1).name)
                         for g0, g1 in d.contact.geom[:d.ncon])
    return {"root_dv": dv, "waist_deg": float(np.degrees(waist_dev)), "hit": hit,
            "pelvis_z": float(d.xpos[pelvis, 2]), "ball_vx": ball_vx}


@pytest.fixture(scope="module")
def baseline():
    world = gambol_world()
    world.step(250)
    return throw_ball_at_chest(world)


@pytest.mark.parametrize("mode", ["hold", "impulse"])
def test_cut_forces_on_the_root_against_a_ball_at_the_chest(baseline, mode):
    world = gambol_world()
    world.step(250)
    world.modifiers.apply("cut_forces", "", {"duration": 0.4, "mode": mode,
                                             "on_impact": {"by": "Ball", "min_force": 20.0}})
    assert world.modifiers.state()["cut_forces"][0]["phase"] == "armed"
    cut = throw_ball_at_chest(world)
    assert baseline["hit"] and cut["hit"]
    print(f"\nball at the chest, 2 kg at 10 m/s: root |dv| {baseline['root_dv']:.3f} m/s without, "
          f"{cut['root_dv']:.3f} with cut_forces({mode}); waist bend {baseline['waist_deg']:.2f} vs "
          f"{cut['waist_deg']:.2f} deg; pelvis z after 1 s {baseline['pelvis_z']:.3f} vs {cut['pelvis_z']:.3f}")
    phases = [e.get("phase") for k, e in world.events if k == "physics" and e.get("op") == "cut_forces"]
    assert "triggered" in phases and "ended" in phases
    assert "cut_forces" not in world.modifiers.state()
    assert cut["root_dv"] < 0.25 * baseline["root_dv"]
    assert cut["waist_deg"] > 0.05  # the upper body still shows the impact
    assert cut["pelvis_z"] > 0.9  # still standing
    assert cut["ball_vx"] > 0  # the ball bounced back off the character


def test_cut_forces_hold_keeps_the_upper_body_moving(baseline):
    world = gambol_world()
    world.step(250)
    world.modifiers.apply("cut_forces", "Pelvis", {"duration": 0.4})  # opens now, mode hold
    cut = throw_ball_at_chest(world)
    assert cut["waist_deg"] > baseline["waist_deg"]  # held root: the waist takes the hit


def test_cut_forces_bad_input():
    world = gambol_world()
    mods = world.modifiers
    for body, args, needle in (
        ("", {"duration": -1}, "duration"),
        ("", {"duration": "long"}, "number"),
        ("", {"mode": "magic"}, "mode"),
        ("", {"on_impact": {"by": "Nothing"}}, "unknown"),
        ("", {"on_impact": {"by": "Torso"}}, "character"),
        ("", {"on_impact": {"by": "Ball", "min_force": -5}}, "min_force"),
        ("", {"on_impact": "Ball"}, "map"),
        ("Nope", {}, "unknown"),
        ("Ball", {}, "unknown"),
        ("", {"duration": 0.2, "extra": 1}, "unknown args"),
    ):
        with pytest.raises(ModifierError, match=needle):
            mods.apply("cut_forces", body, args)
    assert mods.state() == {}


def lateral_push_response(world, scale: float | None, axes="y", force=(0.0, 600.0, 0.0)) -> float:
    """COM velocity along y right after a 0.1 s push on the Torso."""
    if scale is not None:
        world.modifiers.apply("axis_scale", "", {"axes": axes, "scale": scale})
    d = world.data
    root = world.body("Pelvis")
    v0 = d.subtree_com[root].copy()
    for _ in range(50):
        d.xfrc_applied[world.body("Torso"), :3] = force
        world.step()
    d.xfrc_applied[world.body("Torso"), :3] = 0.0
    world.step()
    return float((d.subtree_com[root] - v0)[1])


def test_axis_scale_scales_a_push_along_the_chosen_axes():
    moved = {}
    for scale in (None, 0.5, 0.0):
        world = gambol_world(ball=False)
        world.step(250)
        moved[scale] = lateral_push_response(world, scale)
    print(f"\n600 N x 0.1 s lateral push on the Torso: COM moved {moved[None] * 1000:.1f} mm unscaled, "
          f"{moved[0.5] * 1000:.1f} mm at scale 0.5, {moved[0.0] * 1000:.2f} mm at scale 0")
    assert moved[None] > 0.02
    assert moved[0.5] == pytest.approx(0.5 * moved[None], rel=0.15)
    assert abs(moved[0.0]) < 0.05 * moved[None]
    # Scaling a different axis leaves the lateral push alone.
    world = gambol_world(ball=False)
    world.step(250)
    other = lateral_push_response(world, 0.0, axes="xz")
    assert other == pytest.approx(moved[None], rel=0.1)
    # A direction vector works like the axis it names.
    world = gambol_world(ball=False)
    world.step(250)
    vec = lateral_push_response(world, 0.0, axes=[0.0, 2.0, 0.0])
    assert abs(vec) < 0.05 * moved[None]


def test_axis_scale_state_and_bad_input():
    world = gambol_world(ball=False)
    mods = world.modifiers
    mods.apply("axis_scale", "Torso", {"axes": "y", "scale": 0.25, "subtree": False})
    entry = mods.state()["axis_scale"][0]
    assert entry == {"body": "Torso", "axes": ["y"], "scale": 0.25, "subtree": False,
                     "sources": ["applied", "contacts"]}
    mods.apply("axis_scale", "Torso", {"axes": "y", "scale": 1.0})
    assert "axis_scale" not in mods.state()
    mods.apply("axis_scale", "", {"axes": "x"})
    mods.apply("axis_scale", "", {"on": False})
    assert "axis_scale" not in mods.state()
    for args, needle in (({"axes": "w"}, "axes"), ({"axes": "y", "scale": 2}, "scale"), ({}, "required"),
                         ({"axes": [0, 0]}, "3 numbers"), ({"axes": "y", "sources": ["gravity"]}, "sources")):
        with pytest.raises(ModifierError, match=needle):
            mods.apply("axis_scale", "", args)
    with pytest.raises(ModifierError, match="unknown"):
        mods.apply("axis_scale", "Tail", {"axes": "y"})
