"""The Modifiers command surface: errors, state, reset, events, and the cost of the hooks."""

from __future__ import annotations

import msgpack
import mujoco
import pytest

try:
    from test_modifiers_support import gambol_world
except ImportError:  # tests run as a package
    from tests.test_modifiers_support import gambol_world

from gambol.sim import modifiers
from gambol.sim.modifiers import ModifierError


def test_bad_commands_raise_clear_errors_and_change_nothing():
    world = gambol_world()
    mods = world.modifiers
    cases = [
        ("fly", "", {}, "unknown physics op 'fly'"),
        ("gravity", "", {"scale": "half"}, "args.scale must be a number"),
        ("gravity", "", {"scale": 50}, "outside"),
        ("gravity", "", {"scale": True}, "must be a number"),
        ("gravity", "", {"scale": 0.5, "sclae": 1}, "unknown args sclae"),
        ("gravity", "", [1, 2], "args must be a map"),
        ("mass_scale", "Wheel", {"scale": 2}, "unknown mass_scale body 'Wheel'"),
        ("axis_scale", "Ball", {"axes": "y"}, "unknown axis_scale body 'Ball'"),  # not the character
        ("planar", "", {"on": 1}, "true or false"),
        ("geometry", "", {"variant": 3}, "not one of"),
        ("push", "Torso", {"force": [1, 0, 0]}, "World"),
        ("reset", "", {"now": True}, "unknown args"),
        ("mass_scale", "Torso", {"body": "Head", "scale": 2}, "disagree"),
        ("cut_forces", 7, {}, "body must be a string"),
    ]
    for op, body, args, needle in cases:
        with pytest.raises(ModifierError, match=needle):
            mods.apply(op, body, args)
    assert issubclass(ModifierError, ValueError)
    assert mods.state() == {}
    assert not any(kind == "physics" for kind, _ in world.events)


def test_state_is_plain_and_reset_turns_everything_off():
    world = gambol_world()
    mods = world.modifiers
    m = world.model
    world.step(100)
    mods.apply("planar", "", {"on": True})
    mods.apply("axis_scale", "", {"axes": "y", "scale": 0.0})
    mods.apply("cut_forces", "", {"duration": 5.0, "on_impact": {"by": "Ball", "min_force": 10}})
    mods.apply("geometry", "", {"variant": "ski"})
    mods.apply("gravity", "", {"scale": 0.5})
    mods.apply("mass_scale", "", {"body": "Head", "scale": 1.5})
    world.step(50)
    state = mods.state()
    assert set(state) == set(modifiers.OPS) - {"push", "reset"}
    assert msgpack.unpackb(msgpack.packb(state)) == state  # plain types only
    assert [k for k, e in world.events if k == "physics"] == ["physics"] * 6
    assert world.events[0][1]["op"] == "planar" and world.events[0][1]["on"] is True

    mods.apply("reset", "", {})
    assert mods.state() == {}
    assert not any(world.data.eq_active)  # no planar, hold or attachment weld left on
    assert m.opt.gravity[2] == pytest.approx(-9.81)
    assert m.body_mass[world.body("Head")] == pytest.approx(5.0)
    skis = mods.geometry.skis
    assert all(m.geom_conaffinity[g] == 0 for g in skis)
    world.step(200)
    assert not world.blew_up()


def test_internal_helpers_are_marked():
    world = gambol_world()
    internal = world.modifiers.internal_bodies()
    assert "gambol_planar_rail" in internal and "gambol_planar_base" in internal
    assert all(modifiers.is_internal_name(n) for n in internal)
    assert not any(modifiers.is_internal_name(n) for n in world.character_bodies)


def test_prepare_spec_finds_the_root_without_config():
    spec = mujoco.MjSpec.from_file(str(world_path()))
    spec.worldbody.add_body(name="Crate").add_freejoint()  # a prop with a free joint too
    assert modifiers.character_root_name(spec, {}) == "Pelvis"
    assert modifiers.character_root_name(spec, {"root": "Pelvis"}) == "Pelvis"
    with pytest.raises(ModifierError, match="root"):
        modifiers.prepare_spec(mujoco.MjSpec(), {})


def world_path():
    try:
        from test_modifiers_support import GAMBOL_HUMANOID
    except ImportError:
        from tests.test_modifiers_support import GAMBOL_HUMANOID
    return GAMBOL_HUMANOID


def test_idle_modifiers_add_no_per_step_work(monkeypatch):
    """With no modifier on (none yet, or after a reset) World.tick calls neither substep hook and steps a tick's
    substeps in one mj_step call, and the modifiers install no MuJoCo callback: idle, they add no work to any
    substep. Checked by structure, not by a stopwatch (the old bounds, under 1 us a substep and 5 % of mj_step,
    were a timing assertion, which fails on a loaded CI machine); the cost itself is `gambol bench modifiers`
    (docs/performance.md), beside bare mj_step in the same run."""
    from gambol.sim.world import World

    world = World("flat")
    mods, sub = world.modifiers, world.substeps
    calls = {"before": 0, "after": 0}
    steps: list[int] = []

    def counted(name, hook):
        def wrapped():
            calls[name] += 1
            hook()
        return wrapped

    world._mod_before = counted("before", world._mod_before)   # what tick() calls around a substep
    world._mod_after = counted("after", world._mod_after)
    bare = mujoco.mj_step

    def spy(m, d, nstep=1):
        steps.append(nstep)
        bare(m, d, nstep)

    monkeypatch.setattr(mujoco, "mj_step", spy)
    callbacks = sorted(n for n in dir(mujoco) if n.startswith("get_mjcb_"))

    def ticks(n):
        steps.clear()
        calls.update(before=0, after=0)
        for _ in range(n):
            world.tick()
        return list(steps), dict(calls), [n for n in callbacks if getattr(mujoco, n)() is not None]

    idle = ([sub] * 20, {"before": 0, "after": 0}, [])
    assert mods.substep_hooks_idle()
    assert ticks(20) == idle
    # a modifier with per-substep work is seen by the same count (so the count can fail), then a reset drops it
    mods.apply("axis_scale", "", {"axes": "y", "scale": 0.0})
    assert ticks(4) == ([1] * 4 * sub, {"before": 4 * sub, "after": 4 * sub}, [])
    mods.apply("reset", "", {})
    assert mods.substep_hooks_idle()
    assert ticks(20) == idle


def test_prepared_model_steps_about_as_fast():
    """The rail (3 DoF) and the inactive welds cost little in mj_step: the prepared model has 3 more DoF and its
    welds, all off, add no constraint row on any step (the step's cost is its DoF and constraint rows). Checked
    by structure, not by a stopwatch (a timing assertion failed on a loaded CI machine, 26.1 against 1.2 x 21.6
    ms); the speed itself is `gambol bench sim`'s step_ratio (docs/performance.md)."""
    spec = mujoco.MjSpec.from_file(str(world_path()))
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[10, 10, 0.1], contype=1, conaffinity=2)
    plain = spec.copy().compile()
    modifiers.prepare_spec(spec, {})
    prepared = spec.compile()
    assert prepared.nv == plain.nv + 3 and prepared.neq > 0 and not prepared.eq_active0.any()
    rows = {}
    for name, model in (("plain", plain), ("prepared", prepared)):
        data = mujoco.MjData(model)
        rows[name] = []
        for _ in range(300):   # both replay the same collapse from qpos0
            mujoco.mj_step(model, data)
            rows[name].append((int(data.nefc), int(data.ncon)))
    assert rows["prepared"] == rows["plain"], "the inactive welds (or the rail) added constraint rows"
