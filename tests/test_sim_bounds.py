"""Bounds on physical commands (issue 17 item 3): every number a PoseTarget, a PhysicsCommand or a scheduled push
carries is finite and inside its range in gambol.sim.commands.BOUNDS, or the command is refused with an `error`
event naming the field and the value, and the run goes on. On the old code a single 1e308 N push halted the
physics and ended the graph (report: falls 0)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gambol.sim.commands import BOUNDS, BoundsError, CommandError, apply_command
from gambol.sim.harness import Harness
from gambol.sim.world import World
from tests.bounds_support import BAD

INF, NAN = float("inf"), float("nan")


@pytest.fixture(scope="module")
def world() -> World:
    return World("flat")


def _target(**over) -> dict:
    return {"layer": "script", "joints": ["right_knee", "left_knee"], "q": [0.3, 0.3], "source": "t", **over}


# (field family, message overrides, the field the error must name)
TARGET_CASES = [
    ("q", {"q": [0.3, 1e308]}, "targets.q[left_knee]"),
    ("q", {"q": [-INF, 0.3]}, "targets.q[right_knee]"),
    ("q", {"q": [NAN, 0.3]}, "targets.q[right_knee]"),
    ("q", {"q": [0.3, 7.0]}, "targets.q[left_knee]"),
    ("ks", {"ks": [INF, 100.0]}, "targets.ks[right_knee]"),
    ("ks", {"ks": [100.0, 1e6]}, "targets.ks[left_knee]"),
    ("ks", {"ks": [-1.0, NAN]}, "targets.ks[right_knee]"),
    ("kd", {"kd": [1e308, 1.0]}, "targets.kd[right_knee]"),
    ("kd", {"kd": [1.0, -INF]}, "targets.kd[left_knee]"),
    ("tau", {"tau": [0.0, 1e308]}, "targets.tau[left_knee]"),
    ("tau", {"tau": [NAN, 0.0]}, "targets.tau[right_knee]"),
    ("pose_gain", {"pose_gain": 1e308}, "targets.pose_gain"),
    ("pose_gain", {"pose_gain": NAN}, "targets.pose_gain"),
    ("pose_gain", {"pose_gain": -0.5}, "targets.pose_gain"),
    ("blend", {"blend": INF}, "targets.blend"),
    ("blend", {"blend": -1.0}, "targets.blend"),
    ("blend", {"blend": NAN, "release": True}, "targets.blend"),
    ("expiry", {"expiry": INF}, "targets.expiry"),
    ("expiry", {"expiry": NAN}, "targets.expiry"),
    ("expiry", {"expiry": -1.0}, "targets.expiry"),
    ("stamp", {"stamp": 1e300}, "targets.stamp"),
    ("stamp", {"stamp": NAN}, "targets.stamp"),
    ("stamp", {"stamp": -INF}, "targets.stamp"),
]


@pytest.mark.parametrize(("family", "over", "field"), TARGET_CASES, ids=[f"{c[0]}-{i}" for i, c in
                                                                       enumerate(TARGET_CASES)])
def test_target_fields_out_of_bounds_are_refused_naming_field_and_value(world: World, family, over, field) -> None:
    before = world.layer_stack.live.copy(), world.layer_stack.applied.copy()
    with pytest.raises(BoundsError) as err:
        apply_command(world, "targets", _target(**over))
    assert err.value.field == field, str(err.value)
    assert field in str(err.value)
    value = err.value.value
    assert value in str(err.value) and value in {repr(float(v)) for v in np.ravel(list(over.values())[0])}
    # nothing of the refused message reached the layers
    assert np.array_equal(world.layer_stack.live, before[0])
    assert np.array_equal(world.layer_stack.applied.q, before[1].q)


def test_edges_of_the_ranges_are_accepted() -> None:
    w = World("flat")
    b = BOUNDS
    apply_command(w, "targets", _target(q=[b["targets.q"].hi, b["targets.q"].lo], ks=[b["targets.ks"].hi, NAN],
                                        kd=[0.0, b["targets.kd"].hi], tau=[b["targets.tau"].lo, 0.0],
                                        pose_gain=b["targets.pose_gain"].hi, blend=b["targets.blend"].hi,
                                        expiry=b["targets.expiry"].hi, stamp=w.time + 0.5))
    assert w.layer_stack.live[1].sum() == 2
    apply_command(w, "physics", {"op": "push", "body": "Torso",
                                 "args": {"force": [0.0, b["physics.push.force"].hi, 0.0], "duration": 60.0}})
    assert len(w._pushes) == 1


PUSH_CASES = [
    ({"force": [1e308, 0.0, 0.0]}, "physics.args.force[0]"),
    ({"force": [0.0, -INF, 0.0]}, "physics.args.force[1]"),
    ({"force": [0.0, 0.0, NAN]}, "physics.args.force[2]"),
    ({"force": [8000.0, 8000.0, 0.0]}, "physics.args.force"),           # each in range, the magnitude not
    ({"force": [100.0, 0.0, 0.0], "duration": INF}, "physics.args.duration"),
    ({"force": [100.0, 0.0, 0.0], "duration": NAN}, "physics.args.duration"),
    ({"force": [100.0, 0.0, 0.0], "duration": 0.0}, "physics.args.duration"),
    ({"force": [100.0, 0.0, 0.0], "duration": 1e308}, "physics.args.duration"),
    ({"force": "100 N"}, "physics.args.force"),
]


@pytest.mark.parametrize(("args", "field"), PUSH_CASES)
def test_push_out_of_bounds_is_refused(world: World, args, field) -> None:
    n = len(world._pushes)
    with pytest.raises(BoundsError) as err:
        apply_command(world, "physics", {"op": "push", "body": "Torso", "args": args, "source": "t"})
    assert err.value.field == field, str(err.value)
    assert len(world._pushes) == n


@pytest.mark.parametrize("value", [1e308, -1e308, INF, NAN])
@pytest.mark.parametrize(("op", "body", "args"), [
    ("planar", "", {"on": True, "normal": ["V", 0, 1]}), ("planar", "", {"on": True, "ramp": "V"}),
    ("axis_scale", "Pelvis", {"axes": ["V", 0, 0]}), ("axis_scale", "Pelvis", {"axes": "x", "scale": "V"}),
    ("cut_forces", "Torso", {"duration": "V"}), ("cut_forces", "Torso", {"release": "V"}),
    ("cut_forces", "Torso", {"on_impact": {"min_force": "V"}}), ("geometry", "", {"variant": "ski", "blend": "V"}),
    ("gravity", "", {"scale": "V"}), ("mass_scale", "Torso", {"scale": "V"})])
def test_modifier_numbers_out_of_bounds_are_refused(world: World, op, body, args, value) -> None:
    def put(x):
        if x == "V":
            return value
        if isinstance(x, dict):
            return {k: put(v) for k, v in x.items()}
        if isinstance(x, list):
            return [put(v) for v in x]
        return x

    with pytest.raises(CommandError) as err:
        apply_command(world, "physics", {"op": op, "body": body, "args": put(args), "source": "t"})
    text = str(err.value)
    assert "finite" in text or "outside" in text, text


def test_scheduled_pushes_out_of_bounds_are_refused_and_the_rest_run() -> None:
    w = World("flat", pushes=[{"t": 0.1, "body": "Torso", "force": [1e308, 0, 0], "duration": 0.2},
                              {"t": 0.1, "body": "Torso", "force": [50, 0, 0], "duration": INF},
                              {"t": NAN, "body": "Torso", "force": [50, 0, 0]},
                              {"t": 0.1, "body": "Torso", "force": [40, 0, 0], "duration": 0.1}])
    errors = [e["data"] for e in w.drain_events() if e["event"] == "error"]
    assert [e["field"] for e in errors] == ["sim.pushes[0].force[0]", "sim.pushes[1].duration", "sim.pushes[2].t"]
    assert [e["value"] for e in errors] == ["1e+308", "inf", "nan"]
    assert all(e["topic"] == "sim.pushes" and e["what"] == "bounds" for e in errors)
    for _ in range(50):
        w.tick()
    pushes = [e for e in w.drain_events() if e["event"] == "physics" and e["data"]["op"] == "push"]
    assert [p["data"]["force"] for p in pushes] == [[40.0, 0.0, 0.0]]


def test_a_1e308_push_in_the_harness_is_refused_and_the_character_stands() -> None:
    from gambol.control import Controller

    class Rogue(Controller):
        def step(self, state, out):
            if state["tick"] == 10:
                out.push("Torso", [1e308, 0.0, 0.0], 0.2)
                out.target("script", ["right_knee"], [1e308])

    w = World("flat", initial_pose="Stand")
    h = Harness(w, [("rogue", Rogue())])
    h.run(2.0)
    assert not w.halted and w.measurements()["instabilities"] == 0
    errors = [e for e in h.events if e["kind"] == "error"]
    assert [e["field"] for e in errors] == ["physics.args.force[0]", "targets.q[right_knee]"]
    assert w.measurements()["falls"] == 0 and w.root_height() > 0.9 * w.standing_height


# -- in a graph ---------------------------------------------------------------------------------------------
def _graph(d: Path, rogue: bool) -> Path:
    text = """name: bounds
duration: 2
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand, seed: 0}
"""
    if rogue:
        text += "  - id: rogue\n    node: tests.bounds_support\n    params: {at: 0.5}\n"
    f = d / ("rogue.yaml" if rogue else "plain.yaml")
    f.write_text(text)
    return f


def test_absurd_commands_in_lockstep_are_refused_and_change_nothing(launch, tmp_path: Path) -> None:
    """A 1e308 N scheduled push, and a rogue node sending one absurd value per field family: each is an `error`
    event naming the field, the run goes to its end, the character stands, and the trajectory is the same bit
    for bit as without them."""
    push = "sim.pushes=[{t: 0.5, body: Torso, force: [1e308, 0, 0], duration: 0.2}]"
    bad = launch(str(_graph(tmp_path, True)), "--headless", "--lockstep", "--set", push)
    assert bad.wait(180) == 0, bad.output(tail=True)
    plain = launch(str(_graph(tmp_path, False)), "--headless", "--lockstep")
    assert plain.wait(180) == 0, plain.output(tail=True)
    rep, ref = bad.report(), plain.report()
    m = rep["measurements"]
    assert math.isclose(rep["sim_time"], 2.0, abs_tol=0.011)
    assert m["instabilities"] == 0 and not m["halted"] and m["falls"] == 0
    assert rep["bodies"]["Pelvis"][2] > 0.9 * m["standing_height"]
    errors = [e for e in rep["events"] if e["kind"] == "error"]
    fields = [e.get("field", "") for e in errors]
    assert "sim.pushes[0].force[0]" in fields
    for _topic, _kind, _fields, _stamp, field in BAD:
        if field:
            assert field in fields, (field, fields)
    assert m["rejected_commands"] == len(BAD)
    assert all(e.get("topic") in ("physics", "targets", "sim.pushes") for e in errors), errors
    assert m["state_hash"] == ref["measurements"]["state_hash"]


@pytest.mark.parametrize("q, needle", [([[0.1]], "flat list"), (["x"], "list of numbers"), ([0.1, 0.2], "2 values")])
def test_a_malformed_q_is_named_as_such(q, needle) -> None:
    """A nested, non-numeric or wrong-length q gets an error about q's shape (it used to be flattened silently)."""
    w = World("flat", initial_pose="Stand")
    with pytest.raises(ValueError, match=needle):
        w.set_targets("keyframe", ["right_elbow"], q)
