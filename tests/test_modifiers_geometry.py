"""geometry: ski feet switched on and off at run time; gravity and mass_scale."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

try:
    from test_modifiers_support import contact_forces, dm_world, gambol_world, set_free_state
except ImportError:  # tests run as a package
    from tests.test_modifiers_support import contact_forces, dm_world, gambol_world, set_free_state

from gambol.sim.modifiers import ModifierError


def switch_and_watch(world, variant: str, blend: float, steps: int = 300) -> dict:
    world.modifiers.apply("geometry", "", {"variant": variant, "blend": blend})
    peak_total = 0.0
    for _ in range(steps):
        world.step()
        peak_total = max(peak_total, sum(f for _, _, f in contact_forces(world)))
    names = [(a, b) for a, b, _ in contact_forces(world)]
    return {"peak": peak_total, "ski": sum(1 for a, b in names if "ski" in a or "ski" in b),
            "foot": sum(1 for a, b in names if ("foot" in a or "foot" in b) and "ski" not in a + b)}


@pytest.mark.parametrize("make", [gambol_world, dm_world], ids=["gambol", "dm_control"])
def test_ski_geometry_switch_is_smooth_and_reversible(make):
    peaks = {}
    for blend in (0.0, 0.2):
        world = make(ball=False)
        world.step(400)
        weight = float(world.model.body_subtreemass[world.body(world.character_root)] * 9.81)
        before = switch_and_watch(world, "normal", 0.0, steps=1)
        assert before["ski"] == 0 and before["foot"] > 0
        ski = switch_and_watch(world, "ski", blend)
        assert ski["ski"] > 0 and ski["foot"] == 0, ski
        state = world.modifiers.state()["geometry"]
        assert state["variant"] == "ski" and not state["blending"]
        sk = world.modifiers.geometry.skis[0]
        assert world.model.geom_rgba[sk, 3] > 0  # visible while on
        back = switch_and_watch(world, "normal", blend)
        assert back["ski"] == 0 and back["foot"] > 0, back
        assert world.model.geom_rgba[sk, 3] == 0.0
        assert "geometry" not in world.modifiers.state()
        assert not world.blew_up()
        peaks[blend] = (ski["peak"] / weight, back["peak"] / weight)
        print(f"\n{make.__name__} blend {blend} s: peak total contact force at the switch to skis "
              f"{ski['peak']:.0f} N ({ski['peak'] / weight:.2f} x weight), back to feet {back['peak']:.0f} N "
              f"({back['peak'] / weight:.2f} x weight)")
    # Blending beats switching in one step, both ways.
    assert peaks[0.2][0] < peaks[0.0][0] and peaks[0.2][1] < peaks[0.0][1]
    if make is gambol_world:  # flat box feet, ski soles 1 mm above them: the load just moves over
        assert peaks[0.2][0] < 1.25 and peaks[0.2][1] < 1.25
    else:  # capsule feet; the added 0.94 m skis start 7.6 mm embedded and rock once on the PD ankles
        assert peaks[0.2][0] < 2.0 and peaks[0.2][1] < 2.0


def forward_push_survives(world, force: float) -> bool:
    d = world.data
    pelvis = world.body(world.character_root)
    z0 = float(d.xpos[pelvis, 2])
    for k in range(900):
        d.xfrc_applied[world.body("Torso"), :3] = (force, 0.0, 0.0) if k < 100 else 0.0
        world.step()
        if d.xpos[pelvis, 2] < 0.6 * z0:
            return False
    return True


def test_skis_enlarge_the_support():
    """A forward push that topples the stiff-PD character on normal feet is taken on skis."""
    results = {}
    for variant in ("normal", "ski"):
        for force in (150.0, 250.0, 400.0):
            world = gambol_world(ball=False)
            world.step(300)
            if variant == "ski":
                world.modifiers.apply("geometry", "", {"variant": "ski"})
                world.step(200)
            results[(variant, force)] = forward_push_survives(world, force)
    print("\nforward push 0.2 s on the Torso, survived: " +
          ", ".join(f"{v} {f:.0f} N: {'yes' if ok else 'no'}" for (v, f), ok in results.items()))
    strongest = {v: max([f for (vv, f), ok in results.items() if vv == v and ok], default=0.0)
                 for v in ("normal", "ski")}
    assert strongest["ski"] > strongest["normal"]


def test_geometry_bad_input():
    world = gambol_world(ball=False)
    for args, needle in (({"variant": "wings"}, "variant"), ({}, "required"),
                         ({"variant": "ski", "blend": -1}, "blend"), ({"variant": "ski", "x": 1}, "unknown")):
        with pytest.raises(ModifierError, match=needle):
            world.modifiers.apply("geometry", "", args)


def test_gravity_scale_halves_free_fall():
    accel = {}
    for scale in (1.0, 0.5):
        world = gambol_world()
        if scale != 1.0:
            world.modifiers.apply("gravity", "", {"scale": scale})
        set_free_state(world, "Ball", pos=(3.0, 0.0, 3.0), vel=(0.0, 0.0, 0.0))
        vb = world.model.jnt_dofadr[world.model.body_jntadr[world.body("Ball")]]
        world.step(1)
        v0, t0 = float(world.data.qvel[vb + 2]), world.time
        world.step(100)
        accel[scale] = (float(world.data.qvel[vb + 2]) - v0) / (world.time - t0)
    print(f"\ndropped ball: a = {accel[1.0]:.3f} m/s^2 at gravity scale 1, {accel[0.5]:.3f} at 0.5")
    assert accel[1.0] == pytest.approx(-9.81, rel=1e-3)
    assert accel[0.5] == pytest.approx(0.5 * accel[1.0], rel=1e-3)
    world.modifiers.apply("reset", "", {})
    assert world.model.opt.gravity[2] == pytest.approx(-9.81)
    with pytest.raises(ModifierError, match="scale"):
        world.modifiers.apply("gravity", "", {"scale": float("nan")})
    with pytest.raises(ModifierError, match="required"):
        world.modifiers.apply("gravity", "", {})


def test_mass_scale_keeps_the_model_consistent():
    world = gambol_world()
    world.step(200)
    m, d = world.model, world.data
    ball, pelvis = world.body("Ball"), world.body("Pelvis")
    qpos = d.qpos.copy()
    total = float(m.body_subtreemass[pelvis])
    world.modifiers.apply("mass_scale", "Ball", {"scale": 3.0})
    world.modifiers.apply("mass_scale", "Torso", {"scale": 2.0})
    assert np.array_equal(d.qpos, qpos)  # mj_setConst ran on scratch data, the state is untouched
    assert m.body_mass[ball] == pytest.approx(6.0)
    torso_mass = 24.0  # abdomen 9 + chest 15 (humanoid.xml)
    assert m.body_subtreemass[pelvis] == pytest.approx(total + torso_mass)
    # The derived constants match a model compiled with those masses from the start.
    spec = world.spec.copy()
    ref = spec.compile()
    ref.body_mass[:] = m.body_mass
    ref.body_inertia[:] = m.body_inertia
    mujoco.mj_setConst(ref, mujoco.MjData(ref))
    for field in ("body_subtreemass", "body_invweight0", "dof_invweight0"):
        assert np.allclose(getattr(m, field), getattr(ref, field)), field
    # A heavier ball falls the same (gravity) but hits harder; the sim keeps running.
    world.step(300)
    assert not world.blew_up()
    state = world.modifiers.state()["mass_scale"]
    assert {e["body"]: e["scale"] for e in state} == {"Ball": 3.0, "Torso": 2.0}
    world.modifiers.apply("reset", "", {})
    assert m.body_mass[ball] == pytest.approx(2.0) and world.modifiers.state() == {}
    for body, args, needle in (("", {"scale": 2}, "body is required"), ("Ball", {"scale": 0}, "outside"),
                               ("Ball", {"scale": -1}, "outside"), ("Nope", {"scale": 2}, "unknown"),
                               ("Ball", {}, "required")):
        with pytest.raises(ModifierError, match=needle):
            world.modifiers.apply("mass_scale", body, args)
