"""planar: a sideways push cannot topple the character while on; switching on while tilted is smooth."""

from __future__ import annotations

import numpy as np
import pytest

try:
    from test_modifiers_support import dm_world, gambol_world, roll_deg
except ImportError:  # tests run as a package
    from tests.test_modifiers_support import dm_world, gambol_world, roll_deg

WORLDS = {
    "gambol": (gambol_world, "Pelvis", "Torso"),
    "dm_control": (dm_world, "pelvis", "torso"),
}


def side_push(world, torso: str, pelvis: str, force: float = 1000.0, duration: float = 0.2,
              after: float = 1.8) -> dict:
    """Push the torso sideways (+y) and watch the pelvis."""
    d = world.data
    tb, pb = world.body(torso), world.body(pelvis)
    y0 = float(d.xpos[pb, 1])
    z0 = float(d.xpos[pb, 2])
    steps = int(round(duration / world.model.opt.timestep))
    dy = 0.0
    zmin = z0
    for k in range(steps + int(round(after / world.model.opt.timestep))):
        d.xfrc_applied[tb, :3] = (0.0, force, 0.0) if k < steps else (0.0, 0.0, 0.0)
        world.step()
        dy = max(dy, abs(float(d.xpos[pb, 1]) - y0))
        zmin = min(zmin, float(d.xpos[pb, 2]))
    return {"dy": dy, "z0": z0, "zmin": zmin, "fell": zmin < 0.6 * z0}


@pytest.mark.parametrize("which", sorted(WORLDS))
def test_planar_stops_a_1000N_side_push_and_off_it_topples(which):
    make, pelvis, torso = WORLDS[which]
    world = make(ball=False)
    world.step(250)
    world.modifiers.apply("planar", "", {"on": True, "ramp": 0.0})
    assert world.modifiers.state()["planar"]["normal"] == pytest.approx([0, 1, 0], abs=0.02)
    held = side_push(world, torso, pelvis)
    assert not world.blew_up()
    print(f"{which}: planar on, 1000 N x 0.2 s: pelvis sideways {held['dy'] * 1000:.2f} mm")
    assert held["dy"] < 0.01
    assert not held["fell"]

    # Same push after switching planar off mid-run: the character goes down.
    world.modifiers.apply("planar", "", {"on": False})
    assert "planar" not in world.modifiers.state()
    world.step(100)
    free = side_push(world, torso, pelvis)
    print(f"{which}: planar off: pelvis sideways {free['dy']:.2f} m, lowest {free['zmin']:.2f} m of {free['z0']:.2f}")
    assert free["fell"] and free["dy"] > 0.3


@pytest.mark.parametrize("which", sorted(WORLDS))
def test_planar_switched_on_while_tilted(which):
    """Falling sideways at 10-15 degrees: ramped switch-on brings it upright without a yank."""
    make, pelvis, torso = WORLDS[which]
    results = {}
    for ramp in (0.0, 0.6):
        world = make(ball=False)
        world.step(250)
        tb = world.body(torso)
        k = 0
        while abs(roll_deg(world, torso)) < 12.0:
            world.data.xfrc_applied[tb, 1] = 250.0 if k < 100 else 0.0
            world.step()
            k += 1
            assert k < 2000, "the test push did not tilt the character"
        world.data.xfrc_applied[tb] = 0.0
        roll0 = roll_deg(world, torso)
        world.modifiers.apply("planar", "", {"on": True, "ramp": ramp})
        peak_f = peak_acc = 0.0
        va = world.model.jnt_dofadr[world.model.body_jntadr[world.body(world.character_root)]]
        for _ in range(1000):
            world.step()
            f, _ = world.modifiers.planar.constraint_force()
            peak_f = max(peak_f, f)
            peak_acc = max(peak_acc, float(np.linalg.norm(world.data.qacc[va:va + 3])))
        assert not world.blew_up()
        results[ramp] = (roll0, peak_f, peak_acc, roll_deg(world, torso))
        print(f"{which}: switch on at roll {roll0:.1f} deg, ramp {ramp} s: peak weld force {peak_f:.0f} N, "
              f"peak root acceleration {peak_acc:.1f} m/s^2, roll after 2 s {roll_deg(world, torso):.2f} deg")
    instant, ramped = results[0.0], results[0.6]
    assert 10.0 <= abs(ramped[0]) <= 15.0
    assert abs(ramped[3]) < 1.0  # upright in the plane
    assert ramped[1] < 0.5 * instant[1] and ramped[2] < 0.5 * instant[2]


def test_planar_explicit_normal_and_bad_values():
    world = gambol_world(ball=False)
    world.step(100)
    world.modifiers.apply("planar", "", {"on": True, "normal": [1.0, 1.0, 0.0]})
    assert world.events[-1][1]["ramp"] == 0.0  # automatic ramp: standing still, so stiff at once
    n = world.modifiers.state()["planar"]["normal"]
    assert n == pytest.approx([0.7071, 0.7071, 0.0], abs=1e-3)
    world.step(400)
    # Motion along the normal is blocked, along the plane free: push along the normal.
    pb = world.body("Pelvis")
    p0 = world.data.xpos[pb].copy()
    for k in range(300):
        world.data.xfrc_applied[world.body("Torso"), :3] = (700.0, 700.0, 0.0) if k < 100 else 0.0
        world.step()
    moved = world.data.xpos[pb] - p0
    assert abs(moved @ np.array(n)) < 0.01
    # The plane is diagonal to the facing: the character keeps its heading, it is not twisted round.
    assert world.data.xmat[pb].reshape(3, 3)[:, 0] @ np.array([1.0, 0.0, 0.0]) > 0.99
    from gambol.sim.modifiers import ModifierError

    for bad in ({"on": "yes"}, {}, {"on": True, "normal": [0, 0, 0]}, {"on": True, "normal": [1, 2]},
                {"on": True, "ramp": -1}, {"on": True, "bogus": 1}):
        with pytest.raises(ModifierError):
            world.modifiers.apply("planar", "", bad)
    with pytest.raises(ModifierError, match="root"):
        world.modifiers.apply("planar", "Torso", {"on": True})
