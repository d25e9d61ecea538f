"""Several characters in one world (docs/multi.md): names kept apart, per-character layers, modifiers, impacts,
topics in a namespace per character, launch files that bind nodes to characters."""

from __future__ import annotations

import math
import os
import signal
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gambol import codec
from gambol.launchfile import LaunchError
from gambol.launchfile import load as load_launch
from gambol.sim.multi import MultiWorld
from gambol.sim.world import World

PAIR = [{"id": "red", "pos": [0.0, 0.0], "heading_deg": 0}, {"id": "blue", "pos": [0.75, 0.0], "heading_deg": 180}]
APART = [{"id": "red", "pos": [0.0, 0.0]}, {"id": "blue", "pos": [0.0, 2.0]}]


@pytest.fixture(scope="module")
def pair() -> MultiWorld:
    return MultiWorld("flat", PAIR, initial_pose="Stand")


def test_each_character_is_compiled_once_with_its_names_kept_apart(pair: MultiWorld) -> None:
    m = pair.model
    names = [m.body(i).name for i in range(m.nbody)]
    assert "red/Head" in names and "blue/Head" in names and "Head" not in names
    red, blue = pair["red"], pair["blue"]
    # each character sees itself by its plain names, the other one prefixed
    assert "Head" in red.body_names and "blue/Head" in red.body_names and "red/Head" not in red.body_names
    assert red.body_id("Head") == red.body_id("red/Head") == blue.body_id("red/Head") != blue.body_id("Head")
    assert red.joint_names == blue.joint_names == World("flat").joint_names
    # placed where the launch file says, blue turned to face red
    alone = World("flat", initial_pose="Stand").body_position("Pelvis")
    assert np.allclose(red.body_position("Pelvis"), alone, atol=1e-3)
    assert np.allclose(red.body_position("blue/Pelvis"), [0.75 - alone[0], -alone[1], alone[2]], atol=1e-3)
    assert red.root_height() == pytest.approx(blue.root_height(), abs=1e-9)


def test_layers_claims_and_expiry_are_per_character() -> None:
    mw = MultiWorld("flat", APART, initial_pose="Stand")
    red, blue = mw["red"], mw["blue"]
    arms = ["right_shoulder_y", "left_shoulder_y"]
    up = [math.radians(150)] * 2
    script = red.layers.index("script")
    for _ in range(30):                 # both drive their arms on the script layer, renewed every tick...
        red.set_targets("script", arms, up, expiry=0.1)
        blue.set_targets("script", arms, up, expiry=0.1)
        mw.tick()
    for _ in range(30):                 # ... then red's controller dies: only blue's are renewed
        blue.set_targets("script", arms, up, expiry=0.1)
        mw.tick()
    r_owner, b_owner = red.state()["owner"], blue.state()["owner"]
    assert all(r_owner[red.joint_index(j)] != script for j in arms)       # red's lapsed to the hold
    assert all(b_owner[blue.joint_index(j)] == script for j in arms)      # blue's still drive
    ev = mw.drain_events()
    lapsed = [e for e in ev if e["event"] == "layer" and e["data"]["state"] == "lapsed"]
    assert {e["data"]["character"] for e in lapsed} == {"red"}
    assert all(r_owner[red.joint_index(j)] == -1 for j in arms)             # red holds (its last target)
    assert blue.joint_angles(["right_shoulder_y"])["right_shoulder_y"] > math.radians(100)


def test_a_modifier_on_blue_does_not_touch_red() -> None:
    mw = MultiWorld("flat", APART, initial_pose="Stand")
    red, blue = mw["red"], mw["blue"]
    m = mw.model
    red_torso, blue_torso = red.body_id("Torso"), red.body_id("blue/Torso")
    red_mass = float(m.body_mass[red_torso])
    contype = m.geom_contype.copy()
    blue.modifiers.apply("mass_scale", "Torso", {"scale": 3.0})            # `Torso` is blue's own, seen from blue
    blue.modifiers.apply("cut_forces", "RightFoot", {})                  # hold mode: blue's own hold welds
    blue.modifiers.apply("planar", "", {"on": True})                     # blue's own rail
    active = [m.equality(e).name for e in range(m.neq) if mw.data.eq_active[e]]
    assert active and all(n.startswith("blue/") for n in active), active
    assert not [n for n in red.body_names + blue.body_names if "gambol" in n]   # the machinery stays out
    contype_before_skis = m.geom_contype.copy()
    blue.modifiers.apply("geometry", "", {"variant": "ski", "blend": 0.0})     # blue on skis, red not
    swapped = {m.geom(g).name for g in np.nonzero(m.geom_contype != contype_before_skis)[0]}
    assert swapped and all(n.startswith("blue/") for n in swapped), swapped
    assert m.body_mass[blue_torso] == pytest.approx(3.0 * red_mass)
    assert m.body_mass[red_torso] == red_mass
    red_geoms = np.nonzero(red._char_mask[m.geom_bodyid])[0]
    assert np.array_equal(m.geom_contype[red_geoms], contype[red_geoms])
    assert red.state()["modifiers"] == {} and "mass_scale" in blue.state()["modifiers"]
    for _ in range(150):
        mw.tick()
    assert red.root_height() > 0.9 * red.standing_height          # red stands on, untouched
    with pytest.raises(ValueError):                                 # a character's modifiers reach only its bodies
        blue.modifiers.apply("mass_scale", "red/Torso", {"scale": 2.0})


def test_a_punch_is_an_impact_naming_both_characters_bodies() -> None:
    mw = MultiWorld("flat", PAIR, initial_pose="Stand")
    red = mw["red"]
    red.set_pose("keyframe", "Jab", blend=0.12)
    impacts = []
    for _ in range(60):
        mw.tick()
        impacts += [e for e in mw.drain_events() if e["event"] == "impact"]
    on_blue = [e for e in impacts if e["data"]["character"] == "blue"]
    assert on_blue, "the jab hit nothing"
    first = on_blue[0]["data"]
    assert first["by_character"] == "red" and first["by"].startswith("red/") and "/" not in first["body"]
    assert first["force"] > 50.0 and first["impulse"] == pytest.approx(first["force"] * mw.control_dt, rel=1e-6)
    # the same contact seen from red: its own hand, blue's body
    assert any(e["data"]["character"] == "red" and e["data"]["body"] == first["by"][4:] and
               e["data"]["by"] == "blue/" + first["body"] for e in impacts)


def test_two_multi_worlds_step_bit_identically() -> None:
    import hashlib

    digests = []
    for _ in range(2):
        mw = MultiWorld("flat", PAIR, initial_pose="Stand")
        mw["red"].set_pose("keyframe", "Jab", blend=0.12)
        h = hashlib.sha256()
        for _ in range(60):
            mw.tick()
            mw.hash_state(h)
        digests.append(h.hexdigest())
    assert digests[0] == digests[1]


def test_character_topics_have_their_topics_rows() -> None:
    assert codec.topic("red/state").kind == "State" and codec.topic("red/state").policy == "latest"
    assert codec.topic("blue/targets").kind == "PoseTarget"
    assert codec.topic("input/raw").kind == "InputRaw"                     # a slash of its own: not a namespace
    assert codec.split_character_topic("red/input/raw") == ("red", "input/raw")
    assert codec.split_character_topic("red/events") == ("", "red/events")  # events stay global


def test_a_bound_node_speaks_plain_names_and_the_wire_carries_its_character(short_tmp: Path) -> None:
    from gambol.bus import Bus

    ep = f"ipc://{short_tmp}/red.pub"
    pub = Bus("red_ctl", ep, {}, policies={"targets": "queued"}, namespace="red")
    sub = Bus("sim", None, {"red/targets": [ep], "targets": [ep]}, peers={"red_ctl": ep})
    try:
        assert pub.wait_subscribers({"red/targets": 1}, 10.0) == {}
        got: list = []
        for _ in range(200):
            pub.publish("targets", "PoseTarget", 0.0, {"layer": "script", "joints": [], "q": np.zeros(0)})
            got += sub.poll(20)
            if got:
                break
        assert got and got[0][0] == "red/targets"                         # never as the plain `targets`
        assert pub.published_seqs().get("red/targets", 0) >= 1
    finally:
        pub.close()
        sub.close()


def _write(tmp: Path, text: str) -> Path:
    f = tmp / "multi.yaml"
    f.write_text(textwrap.dedent(text))
    return f


def test_launch_binds_nodes_to_characters_and_names_a_wrong_one(tmp_path: Path) -> None:
    f = _write(tmp_path, """\
        name: two
        nodes:
          - id: sim
            node: sim
            params:
              characters: [{id: red, pos: [0, 0]}, {id: blue, pos: [0, 2]}]
          - id: red_balance
            node: balance
            character: red
        """)
    g = load_launch(f, {})
    sim, bal = g.node("sim"), g.node("red_balance")
    assert {"red/state", "blue/state"} <= set(sim.outputs) and "state" not in sim.outputs
    assert {"red/targets", "blue/physics"} <= set(sim.inputs)
    assert "red/state" in bal.inputs and "red/targets" in bal.outputs and "events" in bal.outputs
    bad = _write(tmp_path, f.read_text().replace("character: red", "character: green"))
    with pytest.raises(LaunchError, match=r"multi.yaml:\d+: node 'red_balance' is bound to character 'green'"):
        load_launch(bad, {})


def test_killing_reds_controller_lapses_only_reds_targets(launch, tmp_path: Path) -> None:
    f = tmp_path / "lapse2.yaml"
    f.write_text(textwrap.dedent("""\
        name: lapse2
        nodes:
          - id: sim
            node: sim
            params:
              initial_pose: Stand
              characters: [{id: red, pos: [0, 0]}, {id: blue, pos: [0, 2]}]
          - id: red_arms
            node: hold
            character: red
            params: {pose: ArmsUp, layer: script, expiry: 0.3}
          - id: blue_arms
            node: hold
            character: blue
            params: {pose: ArmsUp, layer: script, expiry: 0.3}
        """))
    run = launch(str(f), "--headless", "--duration", "4")
    g = run.wait_graph(predicate=lambda g: g["nodes"]["red_arms"]["pid"] and g["nodes"]["sim"]["pid"])
    from gambol.bus import Bus

    sim_ep = g["nodes"]["sim"]["publishes"]["red/state"]
    probe = Bus("probe", None, {"red/state": [sim_ep], "blue/state": [sim_ep]})
    try:
        seen: dict[str, float] = {}
        for _ in range(600):
            for topic, m in probe.poll(50):
                if m["layers"].index("script") in m["owner"] and m["time"] >= 0.5:
                    seen[topic] = float(m["time"])
            if len(seen) == 2:
                break
        assert len(seen) == 2, run.output()
        killed_at = seen["red/state"]
        os.kill(g["nodes"]["red_arms"]["pid"], signal.SIGKILL)
    finally:
        probe.close()
    assert run.wait(120) == 1, run.output()
    rep = run.report()
    lay = [e for e in rep["events"] if e["kind"] == "layer" and e.get("layer") == "script"]
    red_lapse = [e for e in lay if e.get("character") == "red" and e["state"] == "lapsed"]
    assert red_lapse and red_lapse[0]["t"] > killed_at and red_lapse[0]["t"] - killed_at <= 0.3 + 0.05
    assert not [e for e in lay if e.get("character") == "blue" and e["state"] != "active"], lay
    # blue's arms are still up at the end (its script layer drives; red's joints hold their last targets)
    b = rep["bodies"]
    assert b["blue/RightHand"][2] > b["blue/Head"][2]
    assert rep["nodes"]["red_arms"]["status"] == "failed" and rep["nodes"]["blue_arms"]["status"] != "failed"


def test_script_api_across_characters() -> None:
    """The script host bound to blue: `skeleton` is blue, `getPosition("red/Head")`, `isColliding(skeleton,
    "red")` and `impactedBy()` reach red."""
    from gambol.scripting.api import ScriptContext, _Functions
    from gambol.scripting.mirror import ModelMirror

    mw = MultiWorld("flat", PAIR, initial_pose="Stand")
    mirror = ModelMirror("flat", characters=PAIR, character_id="blue")
    ctx = ScriptContext("probe", "blue", mirror)
    fn = _Functions(ctx)
    assert set(mirror.character_bodies) == {n for n in mw["blue"].body_names if "/" not in n and n != "world"}
    mw["red"].set_pose("keyframe", "Jab", blend=0.12)
    hit = None
    for _ in range(60):
        mw.tick()
        st = mw["blue"].state()
        ctx.begin({**st, "source": "sim"})
        for ev in mw.drain_events():
            ctx.add_event({"event": ev["event"], "t": ev["t"], "data": ev["data"]})
        impacts = ctx.skeleton.impactedBy(min_force=20.0)
        if impacts and hit is None:
            hit = (impacts[0], fn.is_colliding(ctx.skeleton, "red"))
        ctx.end_step()
    assert hit is not None, "blue's impact sensor never fired"
    first, colliding = hit
    assert first["by_character"] == "red" and first["by"].startswith("red/") and first["force"] >= 20.0
    assert "/" not in first["body"] and first["impulse"] > 0.0
    assert colliding
    head = fn.get_position("red/Head")
    assert np.allclose(head, mw.data.xpos[mw.model.body("red/Head").id], atol=1e-9)
    # only blue's events reach blue's scripts
    ctx.add_event({"event": "impact", "t": 1.0, "data": {"character": "red", "body": "LeftHand", "by": "blue/Torso",
                                                           "force": 99.0}})
    assert ctx.skeleton.impactedBy() == []


def test_each_characters_state_is_the_same_with_the_kinematics_refreshed_once() -> None:
    """The sim refreshes the shared mjData's kinematics for the first character's State only (SimNode): the
    second character's State packed without its own refresh is the same bytes as with it, tick after tick of a
    punch (the kinematics stale after each step, contacts between the two)."""
    mw = MultiWorld("flat", PAIR, initial_pose="Stand")
    red, blue = mw["red"], mw["blue"]
    red.set_pose("keyframe", "Jab", blend=0.12)
    for tick in range(40):
        mw.tick()
        red.state_message(tick, red.time, "sim", {})                 # refreshes the shared data
        once = blue.state_message(tick, blue.time, "sim", {}, refresh=False)
        again = blue.state_message(tick, blue.time, "sim", {}, refresh=True)
        assert once == again, f"tick {tick}"


def test_the_characters_share_one_steps_contacts_and_a_reset_recomputes_them() -> None:
    """World.contacts of several characters: the first one to ask at a step computes the scene's body-pair
    contacts, the others take that result (equal to computing them afresh); a reset in between recomputes."""
    from gambol.sim.contacts import body_pair_contacts

    def same(a: dict, b: dict) -> bool:
        return a.keys() == b.keys() and all(
            a[k].force == b[k].force and a[k].count == b[k].count and np.array_equal(a[k].pos, b[k].pos) for k in a)

    mw = MultiWorld("flat", PAIR, initial_pose="Stand")
    red, blue = mw["red"], mw["blue"]
    red.set_pose("keyframe", "Jab", blend=0.12)
    shared = 0
    for _ in range(40):
        mw.tick()
        r = red.contacts()
        b = blue.contacts()
        fresh = body_pair_contacts(mw.model, mw.data)
        assert same(r, fresh) and same(b, fresh)
        shared += b is r
    assert shared == 40
    mw.tick()
    first = red.contacts()
    blue.reset()                    # mj_forward: the contacts of this step change; blue does not take red's
    after = blue.contacts()
    assert after is not first
    assert same(after, body_pair_contacts(mw.model, mw.data))
