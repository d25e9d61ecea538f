"""The C State packer (gambol/sim/_statepack.c) gives the Python reference's bytes, tick after tick.

The reference is codec.encode("State", ...) of World.state() plus a barrier. Each scenario runs a World and
compares every tick's two payloads byte for byte: standing, pushed over (many body pairs in contact), props
(a box and a ball), attachments, planar mode (its internal rail bodies), ski feet, an elliptic friction cone,
the dm_control humanoid, no contacts at all, and a pair with 8 contact rows (left to the Python path, counted).
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np
import pytest

from gambol import codec
from gambol.sim import statepack
from gambol.sim.world import World

pytestmark = pytest.mark.skipif(not statepack.available(), reason=f"C State packer: {statepack.why_not()}")


BARRIERS = ({}, {"hold": {"targets": 3}}, {"a": {"targets": 1, "physics": 2}, "b": {}})


def assert_same_bytes(world: World, ticks: int, each_tick=None) -> statepack.StatePayload:
    packer = statepack.StatePayload(world)
    for i in range(ticks):
        if each_tick is not None:
            each_tick(world, i)
        world.tick()
        barrier = BARRIERS[i % len(BARRIERS)]
        st = world.state()
        st["barrier"] = barrier
        ref = codec.encode("State", i + 1, world.time, "sim", st)
        got = packer.pack(i + 1, world.time, "sim", barrier)
        if got is None:
            continue
        if got != ref:
            a, b = codec.decode("state", ref), codec.decode("state", got)
            diff = [k for k in a if not np.array_equal(np.asarray(a[k], dtype=object), np.asarray(b[k], dtype=object))
                    and not (isinstance(a[k], np.ndarray) and np.array_equal(a[k], b[k]))]
            raise AssertionError(f"tick {i}: C and Python State differ in {diff}")
    return packer


def test_standing_and_pushed_over_give_identical_bytes() -> None:
    w = World("flat", "humanoid")
    w.push("Torso", [400.0, 150.0, 0.0], 0.2, start=0.5)
    packer = assert_same_bytes(w, 300)
    assert w.measurements()["falls"] == 1          # it did go down: many links met the floor
    assert packer.fallbacks == 0


def test_props_attachments_and_world_state_fields() -> None:
    w = World("props", "humanoid")

    def grab(world: World, i: int) -> None:
        if i == 20:
            world.attachments.attach("RightHand", "Ball")
        if i == 80:
            world.attachments.detach("RightHand", "Ball")

    assert_same_bytes(w, 120, grab)


@pytest.mark.parametrize("op,args", [("planar", {"on": True, "ramp": 0.0}), ("geometry", {"variant": "ski"}),
                                     ("cut_forces", {"duration": 0.3})])
def test_modifiers_give_identical_bytes(op: str, args: dict) -> None:
    w = World("flat", "humanoid")
    w.modifiers.apply(op, "", args)
    w.push("Torso", [0.0, 300.0, 0.0], 0.2, start=0.3)
    assert_same_bytes(w, 150)


def test_elliptic_cone() -> None:
    w = World("flat", "humanoid")
    w.model.opt.cone = int(mujoco.mjtCone.mjCONE_ELLIPTIC)
    assert_same_bytes(w, 100)


def test_no_contacts_in_the_air() -> None:
    w = World("flat", "humanoid")
    w.data.qpos[w._root_free_qadr + 2] += 5.0
    packer = assert_same_bytes(w, 5)
    assert w.data.ncon == 0 and packer.fallbacks == 0


def test_dm_control_humanoid() -> None:
    dm_control = pytest.importorskip("dm_control")
    path = os.path.join(os.path.dirname(dm_control.__file__), "suite", "humanoid.xml")
    w = World("flat", path, initial_pose="")
    assert_same_bytes(w, 60)


def test_a_pair_with_eight_rows_takes_the_python_path(tmp_path: Path) -> None:
    """numpy sums 8 or more values pairwise: the C packer leaves such ticks to Python, and counts them."""
    scene = (Path(__file__).resolve().parents[1] / "gambol" / "assets" / "scenes" / "props.xml").read_text()
    two_boxes = ('<body name="Crate" pos="1.2 0 0.06" childclass="prop"><freejoint/>'
                 '<geom type="box" size="0.05 0.05 0.05" pos="-0.06 0 0" mass="0.4"/>'
                 '<geom type="box" size="0.05 0.05 0.05" pos="0.06 0 0" mass="0.4"/></body>')
    path = tmp_path / "crate.xml"
    path.write_text(scene.replace("</worldbody>", two_boxes + "</worldbody>"))
    w = World(path, "humanoid")
    packer = assert_same_bytes(w, 40)
    assert packer.fallbacks > 0
    reference = codec.encode("State", 1, w.time, "sim", {**w.state(), "barrier": {}})
    assert w.state_message(1, w.time, "sim", {}) == reference
    assert w.measurements().get("state_python_ticks", 0) >= 1


def test_state_message_is_the_reference_on_both_paths(monkeypatch: pytest.MonkeyPatch) -> None:
    fast = World("flat", "humanoid")
    fast.state_message(1, fast.time, "sim", {})  # the path is chosen at the first message
    monkeypatch.setenv(statepack.DISABLE_ENV, "1")
    slow = World("flat", "humanoid")
    for _ in range(20):
        fast.tick()
        slow.tick()
    a = fast.state_message(7, fast.time, "sim", {"x": {}})
    b = slow.state_message(7, slow.time, "sim", {"x": {}})
    assert fast.state_path == "c" and slow.state_path == "python" and "GAMBOL_PY_STATE" in slow.state_path_note
    assert a == b


def test_support_points_round_as_python_does() -> None:
    """The hull merges points a rounding error apart, by Python's round(x, 9): the C one must agree bit for bit,
    at ties (x * 1e9 ending in .5: ties go to even) and next to them, at zero's sign, and far out."""
    import math
    import random
    import struct

    from gambol.sim import _statepack

    rng = random.Random(7)
    xs = [0.0, -0.0, 1 / 1024, -1 / 1024, 3 / 2048, 5e-10, -5e-10, 1.5e-9, 2.5e-9, 1e300, -1e300, 1e15 + 0.3]
    for _ in range(20000):
        k = rng.randint(-3_000_000_000, 3_000_000_000)
        tie = (k + 0.5) / 1e9
        xs += [rng.uniform(-3, 3), rng.uniform(-1e-8, 1e-8), tie, math.nextafter(tie, 1), math.nextafter(tie, -1),
               k / 1e9]
    bits = struct.Struct("<d").pack
    bad = [x for x in xs if bits(round(x, 9)) != bits(_statepack.round9(x))]
    assert not bad, bad[:5]


def test_after_a_reset_and_with_streamed_targets() -> None:
    w = World("flat", "humanoid")
    names = w.joint_names[:6]

    def drive(world: World, i: int) -> None:
        world.set_targets("script", names, np.full(len(names), 0.3 * np.sin(i / 10)), expiry=0.2)
        if i == 60:
            world.reset()

    assert_same_bytes(w, 120, drive)
