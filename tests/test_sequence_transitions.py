"""Every transition kind fires from real physics (in-process lockstep harness): timer, contact begin/end with a
force threshold, sequencer sensors, the sim's sensors, sim events; plus runtime rejection of a bad modifier."""

from __future__ import annotations

import textwrap

import pytest

from gambol.sequence import Catalog, Sequencer, load_book
from gambol.sim.harness import Harness
from gambol.sim.world import World


def run(text: str, seconds: float, scene: str = "flat", setup=None, flags=None, sequence=None):
    world = World(scene)
    if setup is not None:
        setup(world)
    catalog = Catalog.from_world(world)
    seq = Sequencer(load_book([], catalog, flags, texts={"t.yaml": textwrap.dedent(text)}), catalog,
                    sequence=sequence)
    harness = Harness(world, [("sequencer", seq)])
    harness.run(seconds)
    return world, seq, harness


def transitions(harness: Harness) -> list[dict]:
    return [e for e in harness.events if e["kind"] == "transition"]


def visit(seq: Sequencer, state: str) -> dict:
    found = [v for v in seq.summary()["visits"] if v["state"] == state]
    assert found, f"{state} never entered: {[v['state'] for v in seq.summary()['visits']]}"
    return found[0]


def test_timer():
    world, seq, h = run("""
        sequences:
          s:
            states:
              A: {pose: Stand, transitions: [{after: 0.3, to: B}]}
              B: {pose: Crouch, blend: 0.5, stop: true}
    """, 1.0)
    tr = transitions(h)
    assert [(e["from"], e["to"]) for e in tr] == [("", "A"), ("A", "B")]
    assert tr[1]["t"] == pytest.approx(0.3) and tr[1]["why"] == "timer 0.3 s"
    assert seq.summary()["transitions_by_kind"] == {"timer": 1}
    assert any(e["kind"] == "sequence" and e.get("what") == "done" for e in h.events)


def test_contact_end_and_begin_with_force_threshold():
    # planar mode so lifting a foot cannot topple the character sideways; the sim confirms the switch
    world, seq, h = run("""
        sequences:
          s:
            enter: [{physics: planar, args: {on: true}}]
            states:
              Ready: {pose: Stand, transitions: [{after: 0.5, to: Lift}]}
              Lift:
                pose: KickChamber
                blend: 0.3
                transitions: [{contact: {a: RightFoot, b: ground, phase: end}, to: Lifted}]
              Lifted:
                pose: KickChamber
                transitions: [{after: 0.4, to: Lower}]
              Lower:
                pose: Stand
                blend: 0.4
                transitions:
                  - {contact: {a: RightFoot, b: ground, min_force: 5000, phase: begin}, to: TooHard}
                  - {contact: {a: RightFoot, b: ground, min_force: 100, phase: begin}, to: Down}
              TooHard: {pose: Stand, stop: true}
              Down: {pose: Stand, stop: true}
    """, 3.0)
    lifted, down = visit(seq, "Lifted"), visit(seq, "Down")
    assert lifted["why"] == "contact end RightFoot/ground"
    assert down["why"].startswith("contact begin RightFoot/ground")
    force = float(down["why"].split()[-2])
    assert force >= 100
    assert "TooHard" not in [v["state"] for v in seq.summary()["visits"]]
    assert any(e["kind"] == "physics" and e.get("op") == "planar" for e in h.events)
    # the sim saw the foot leave the ground before the transition and come back before the landing one
    assert world.measurements()["falls"] == 0


def test_sequencer_sensor_fires_when_the_pelvis_gets_low():
    world, seq, h = run("""
        sensors:
          low: {kind: height_below, body: Pelvis, fraction: 0.9}
        sequences:
          s:
            states:
              A: {pose: Stand, transitions: [{after: 0.3, to: Down}]}
              Down: {pose: Crouch, blend: 0.6, transitions: [{sensor: low, to: Low}, {after: 3, to: Never}]}
              Low: {pose: Stand, blend: 0.6, stop: true}
              Never: {pose: Stand, stop: true}
    """, 2.0)
    low = visit(seq, "Low")
    assert low["why"] == "sensor low"
    assert low["root_min"] < 0.9 * world.standing_height      # it fired on the tick the pelvis went below the line
    assert visit(seq, "Down")["root_min"] >= 0.9 * world.standing_height - 0.01
    assert 0.3 < low["t"] < 1.5


def test_sim_sensor_event_and_sim_event_triggers():
    def setup(world):
        world.add_sensor("sim_low", "height_below", body="Pelvis", height=0.85)

    world, seq, h = run("""
        sensors:
          sim_low: {from: sim}
        sequences:
          s:
            states:
              A:
                pose: Stand
                enter: [{physics: gravity, args: {scale: 1.0}}]
                transitions: [{event: physics, match: {op: gravity}, to: B}]
              B: {pose: Stand, transitions: [{after: 0.2, to: Down}]}
              Down: {pose: Crouch, blend: 0.6, transitions: [{sensor: sim_low, to: Low}]}
              Low: {pose: Stand, blend: 0.6, stop: true}
    """, 2.0, setup=setup)
    b, low = visit(seq, "B"), visit(seq, "Low")
    assert b["why"] == "event physics" and b["t"] <= 0.02
    assert low["why"] == "sensor sim_low (sim)"
    fired = [e for e in h.events if e["kind"] == "sensor" and e.get("name") == "sim_low"]
    assert fired and fired[0]["t"] <= low["t"]
    assert world.measurements()["sensor_fired"]["sim_low"] >= 1


def test_commands_actions_and_selection_in_process():
    world = World("flat")
    catalog = Catalog.from_world(world)
    book = load_book([], catalog, texts={"t.yaml": textwrap.dedent("""
        sequences:
          one:
            states:
              Wait: {pose: Stand, transitions: [{action: wave, args: {hand: right}, to: Wave}]}
              Wave: {pose: Punch, transitions: [{command: back, to: Wait}]}
          two:
            states:
              Crouch: {pose: Crouch, blend: 0.5, stop: true, release: true}
    """)})
    seq = Sequencer(book, catalog)
    h = Harness(world, [("sequencer", seq)])
    h.run(0.2)
    seq.on_command({"kind": "Action", "name": "wave", "args": {"hand": "left"}}, None)   # args do not match
    h.run(0.1)
    assert seq.state.name == "Wait"
    seq.on_command({"kind": "Action", "name": "wave", "args": {"hand": "right"}}, None)
    h.run(0.1)
    assert seq.state.name == "Wave"
    seq.on_command({"kind": "ControllerCommand", "target": "sequencer", "op": "command", "name": "back"}, None)
    h.run(0.1)
    assert seq.state.name == "Wait"
    seq.on_command({"kind": "ControllerCommand", "op": "select", "name": "nope"}, None)
    h.run(0.1)
    errors = [e for e in h.events if e["kind"] == "error"]
    assert errors and "unknown sequence 'nope'" in errors[0]["message"]
    seq.on_command({"kind": "Action", "name": "select_sequence", "args": {"sequence": "two"}}, None)
    h.run(1.0)
    assert (seq.seq.name, seq.state.name) == ("two", "Crouch")
    assert world.root_height() < 0.85 * world.standing_height        # the crouch happened in the physics
    kinds = seq.summary()["transitions_by_kind"]
    assert kinds == {"action": 1, "command": 1}
    # the stop state released the keyframe layer once its pose had blended in: the joints hold the crouch
    h.run(0.5)
    assert all(o == -1 for o in world.state()["owner"])
    assert world.root_height() < 0.85 * world.standing_height
    # activate starts the current sequence again; deactivate gives the joints back
    seq.on_command({"kind": "ControllerCommand", "op": "select", "name": "one"}, None)
    h.run(0.3)
    assert seq.state.name == "Wait" and all(o == 0 for o in world.state()["owner"])
    seq.on_command({"kind": "ControllerCommand", "op": "deactivate"}, None)
    h.run(0.5)
    assert not seq.active and all(o == -1 for o in world.state()["owner"])
    seq.on_command({"kind": "ControllerCommand", "op": "toggle"}, None)
    h.run(0.2)
    assert seq.active and seq.state.name == "Wait"
    what = [e["what"] for e in h.events if e["kind"] == "controller"]
    assert "deactivated" in what and "activated" in what


def test_bad_modifier_values_are_rejected_at_run_time_and_the_run_goes_on():
    world, seq, h = run("""
        sequences:
          s:
            states:
              A:
                pose: Stand
                enter: [{physics: gravity, args: {scale: 1000}}]
                transitions: [{after: 0.2, to: B}]
              B: {pose: Crouch, blend: 0.4, stop: true}
    """, 1.0)
    errors = [e for e in h.events if e["kind"] == "error"]
    assert errors and "gravity" in errors[0]["message"] and "rejected" in errors[0]["message"]
    assert seq.state.name == "B"
    assert world.model.opt.gravity[2] == pytest.approx(-9.81)
    assert world.root_height() < 0.9 * world.standing_height
