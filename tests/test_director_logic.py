"""The director's logic in-process (World + Harness: the lockstep graph without sockets): what each
action does to the simulated character, the interactive/autonomous mode, and lockstep ordering."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gambol.nodes.director import LEAN_JOINTS, STICK_STALE_S, Director, DirectorNode

from gambol.control import Outbox
from gambol.sim.harness import Harness
from gambol.sim.world import World

INTERACTIVE = 3  # index of the interactive layer in State.layers


class Rig:
    def __init__(self, **director_args):
        self.world = World("flat", "humanoid")
        self.director = Director(**director_args)
        self.h = Harness(self.world, [("director", self.director)])
        self.out = self.h.controllers[0][2]
        self.h.tick()  # start(): the pose library

    def act(self, name: str, value: float = 1.0, **args) -> None:
        self.director.observe(self.world.state())
        self.director.on_command({"name": name, "value": value, "args": args, "device_id": 0}, self.out)

    def run(self, seconds: float) -> dict:
        return self.h.run(seconds)

    def joint(self, state: dict, field: str, name: str) -> float:
        return float(np.asarray(state[field])[list(state["joint_names"]).index(name)])

    def events(self, kind: str, **match) -> list[dict]:
        return [e for e in self.h.events if e["kind"] == kind and all(e.get(k) == v for k, v in match.items())]


@pytest.fixture
def rig():
    return Rig()


def test_select_pose_drives_the_interactive_layer_then_rests(rig):
    rig.run(0.3)
    rig.act("select_pose", pose="Punch")
    st = rig.run(0.6)
    i = list(st["joint_names"]).index("right_shoulder_y")
    assert st["owner"][i] == INTERACTIVE
    assert math.degrees(rig.joint(st, "target", "right_shoulder_y")) == pytest.approx(88.0)
    assert math.degrees(rig.joint(st, "q", "right_shoulder_y")) > 70.0       # the arm went up
    assert rig.events("pose", pose="Punch", layer="interactive")
    assert rig.events("controller", what="select_pose", name="Punch")
    st = rig.run(1.5)  # pose_hold 1.5 s, then the rest pose blends in and lapses
    assert rig.events("controller", what="rest", name="Stand")
    assert math.degrees(rig.joint(st, "target", "right_shoulder_y")) == pytest.approx(4.0, abs=1e-6)
    assert math.degrees(rig.joint(st, "q", "right_shoulder_y")) < 20.0
    assert st["owner"][i] == -1  # nothing holds it any more: the layers below (here: hold) show through
    assert rig.world.measurements()["falls"] == 0


def test_lean_offsets_waist_and_ankles_and_releases(rig):
    st0 = rig.run(0.3)
    base = {j: rig.joint(st0, "target", j) for j in LEAN_JOINTS}
    rig.act("lean", 0.8, x=0.0, y=0.8)
    st = rig.run(0.8)
    fwd = math.radians(25.0) * 0.8
    assert rig.joint(st, "target", "waist_y") == pytest.approx(base["waist_y"] + fwd)
    assert rig.joint(st, "target", "right_ankle_y") == pytest.approx(base["right_ankle_y"] - 0.17 * fwd)
    assert rig.joint(st, "q", "waist_y") - base["waist_y"] > 0.5 * fwd       # the body leaned
    rig.act("lean", 0.0, x=0.0, y=0.0)
    st = rig.run(0.6)
    i = list(st["joint_names"]).index("waist_y")
    assert st["owner"][i] != INTERACTIVE
    assert [e["on"] for e in rig.events("controller", what="lean")] == [True, False]
    assert rig.world.measurements()["falls"] == 0


def test_a_stick_action_that_is_not_refreshed_goes_stale(rig):
    rig.run(0.2)
    rig.act("ik_target", 1.0, hand="right", x=0.0, y=1.0)   # and then nothing: no refresh, no neutral
    rig.run(1.5)
    ik = rig.director.ik_report["right"]
    # the target moved only until the watchdog stopped it
    assert ik["target_moved"] == pytest.approx(0.4 * STICK_STALE_S, abs=0.4 * 0.02)


def test_world_actions_reach_the_sim(rig):
    rig.run(0.3)
    rig.act("push", direction="forward", force=120.0, duration=0.1)
    st = rig.run(0.05)
    assert rig.world.measurements()["pushes"] == 1
    assert np.asarray(st["root_vel"])[0] > 0.0  # pushed toward +x
    rig.act("toggle_planar")
    rig.act("toggle_skis")
    rig.act("toggle_force_cut")
    st = rig.run(0.4)
    mods = st["modifiers"]
    assert "planar" in mods and mods["geometry"]["variant"] == "ski" and "cut_forces" in mods
    assert rig.h.rejected == []
    rig.act("toggle_planar")
    rig.act("toggle_planar", 0.0)          # a toggle's 0 is a release: no flip
    st = rig.run(0.1)
    assert "planar" not in st["modifiers"]
    rig.act("reset")
    st = rig.run(0.1)
    assert rig.world.measurements()["resets"] == 1
    assert st["modifiers"] == {} and not (rig.director.planar or rig.director.skis or rig.director.force_cut)


def test_unknown_pose_is_an_error_event_not_a_crash(rig):
    rig.act("select_pose", pose="Moonwalk")
    rig.run(0.05)
    errors = rig.events("error", source="director")
    assert len(errors) == 1 and "Moonwalk" in errors[0]["message"]


def _started(**kw) -> tuple[Director, Outbox]:
    d = Director(**kw)
    out = Outbox("director")
    d.start(World("flat", "humanoid").state(), out)
    return d, out


def _commands(out: Outbox) -> list[tuple[str, str, str]]:
    return [(f["target"], f["op"], f["name"]) for t, _k, f in out.take() if t == "commands"]


def test_autonomous_runs_its_behaviour_and_ignores_selections():
    d, out = _started(autonomous={"sequence": "walk", "script": "DunkController"})
    assert _commands(out) == []
    d.on_command({"name": "toggle_mode", "value": 1.0, "args": {}}, out)
    # a script gets the legs: the reactive controller is switched off for it (on again when the mode ends)
    assert _commands(out) == [("sequencer", "select", "walk"), ("balance", "deactivate", ""),
                              ("scripts", "select", "DunkController")]
    for name, args in (("select_pose", {"pose": "Punch"}), ("select_sequence", {"sequence": "hop"}),
                       ("select_script", {"controller": "X"})):
        d.on_command({"name": name, "value": 1.0, "args": args}, out)
    d.on_command({"name": "lean", "value": 0.5, "args": {"x": 0.5, "y": 0.0}}, out)
    d.on_command({"name": "lean", "value": 0.5, "args": {"x": 0.5, "y": 0.0}}, out)  # the stick's refresh
    msgs = out.take()
    assert [t for t, _k, _f in msgs] == ["events"] * 4   # four `ignored` events, nothing sent
    assert d.ignored == 4
    d.on_command({"name": "push", "value": 1.0, "args": {"direction": "left", "force": 100}}, out)
    sent = out.take()
    assert sent[0][0] == "physics" and sent[0][2]["args"]["force"] == [0.0, 100.0, 0.0]   # world actions pass
    d.on_command({"name": "toggle_mode", "value": 1.0, "args": {}}, out)
    assert _commands(out) == [("sequencer", "deactivate", "walk"), ("scripts", "deactivate", "DunkController"),
                              ("balance", "activate", "")]
    d.on_command({"name": "select_sequence", "value": 1.0, "args": {"sequence": "hop"}}, out)
    # the sequence gets the legs: the reactive controller that is on is asked to go idle
    assert _commands(out) == [("sequencer", "select", "hop"), ("balance", "select", "idle")]
    d.on_command({"name": "toggle_reactive", "value": 1.0, "args": {}}, out)  # reactive off
    out.take()
    d.on_command({"name": "select_sequence", "value": 1.0, "args": {"sequence": "hop"}}, out)
    assert _commands(out) == [("sequencer", "select", "hop")]


def test_starting_in_autonomous_mode_starts_the_behaviour():
    d, out = _started(mode="autonomous", autonomous={"script": "JumpToDunk"})
    assert _commands(out) == [("balance", "deactivate", ""), ("scripts", "select", "JumpToDunk")]


def test_reactive_and_steer_commands():
    d, out = _started()
    d.on_command({"name": "select_reactive", "value": 1.0, "args": {"controller": "fall"}}, out)
    assert _commands(out) == [("balance", "deactivate", ""), ("fall", "activate", "")]
    d.on_command({"name": "toggle_reactive", "value": 1.0, "args": {}}, out)
    assert _commands(out) == [("fall", "deactivate", "")]
    d.on_command({"name": "steer", "value": 1.0, "args": {"x": 0.5, "y": 0.5, "max_speed": 0.8}}, out)
    cmd = [f for t, _k, f in out.take() if t == "commands"][0]
    assert (cmd["target"], cmd["op"], cmd["name"]) == ("sequencer", "command", "steer")
    assert cmd["args"] == {"speed": pytest.approx(0.4), "turn": pytest.approx(-0.5)}   # stick right: turn right


def test_director_node_applies_lockstep_actions_in_the_tick_after_their_stamp(monkeypatch):
    node = DirectorNode({"id": "director", "params": {}, "lockstep": True, "lockstep_participant": True})
    node.configure()
    sent: list = []
    monkeypatch.setattr(node, "publish", lambda topic, kind, **f: sent.append((topic, f)))
    monkeypatch.setattr(node, "event", lambda kind, t=None, /, **d: sent.append(("events", {"event": kind, **d})))
    w = World("flat", "humanoid")
    states = []
    for k in range(3):
        st = w.state()
        st.update(time=k * 0.005, tick=k)
        states.append(st)

    def action(stamp: float, seq: int) -> dict:
        return {"kind": "Action", "source": "input", "seq": seq, "stamp": stamp, "name": "select_pose",
                "value": 1.0, "args": {"pose": "Kick" if seq == 2 else "Punch"}, "device_id": 0}

    node.on_state(states[0])
    sent.clear()
    node.on_message("actions", action(0.0, 2))     # polled at tick 0: due at tick 1
    node.on_message("actions", action(0.005, 3))   # polled at tick 1 (it raced ahead of state 1): due at tick 2
    node.on_state(states[1])
    assert [f["pose"] for t, f in sent if t == "targets"] == ["Kick"]
    sent.clear()
    node.on_state(states[2])
    assert [f["pose"] for t, f in sent if t == "targets"] == ["Punch"]
    assert node.inbox == []


def test_director_node_resumes_the_selected_walk_after_the_chain_stood_up(monkeypatch):
    """Lockstep routing of events: the chain's getup -> balance stage event reaches the director, and after
    resume_after_getup the director selects the walk again; other events are dropped on arrival."""
    node = DirectorNode({"id": "director", "params": {"reactive": ["fall"], "reactive_selected": "fall",
                                                      "resume_after_getup": 0.05},
                         "lockstep": True, "lockstep_participant": True})
    node.configure()
    sent: list = []
    monkeypatch.setattr(node, "publish", lambda topic, kind, **f: sent.append((topic, f)))
    monkeypatch.setattr(node, "event", lambda kind, t=None, /, **d: sent.append(("events", {"event": kind, **d})))
    w = World("flat", "humanoid")

    def state(k: int) -> dict:
        st = w.state()
        st.update(time=k * 0.01, tick=k)
        return st

    def msg(topic: str, stamp: float, seq: int, **f) -> dict:
        return {"kind": "X", "source": f.pop("source", "input"), "seq": seq, "stamp": stamp, **f}

    node.on_state(state(0))
    node.on_message("actions", msg("actions", 0.0, 1, name="select_sequence", value=1.0,
                                   args={"sequence": "walk3d"}, device_id=0))
    node.on_message("events", msg("events", 0.0, 1, source="sim", event="contact_begin", t=0.0, data={}))
    assert len(node.inbox) == 1                      # the sim's contact event is not kept
    node.on_state(state(1))
    assert ("commands", {"target": "sequencer", "op": "select", "name": "walk3d", "args": {}}) in sent
    sent.clear()
    node.on_message("events", msg("events", 0.01, 1, source="fall", event="controller", t=0.01,
                                  data={"controller": "fall", "what": "selected", "selected": "balance",
                                        "from": "getup", "reason": "getup_done"}))
    node.on_state(state(2))                          # the event arrives: resume is due at t = 0.06
    node.on_state(state(5))
    assert not [f for t, f in sent if t == "commands" and f["target"] == "sequencer"]
    node.on_state(state(6))
    assert ("commands", {"target": "sequencer", "op": "select", "name": "walk3d", "args": {}}) in sent
    assert ("commands", {"target": "fall", "op": "select", "name": "idle", "args": {}}) in sent
