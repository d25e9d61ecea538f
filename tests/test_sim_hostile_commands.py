"""Hostile commands found by an attacker against a running graph; each used to end the sim (exit 1, a traceback,
no sim_final.json):
- a PhysicsCommand value nested 1000 deep (msgpack allows it): the error text's repr hit RecursionError;
- `ControllerCommand{target: sim, op: command, name: step, args: {ticks: NaN}}` (inf, "x", null): int() raised
  in gambol/sim/pacing.py; `speed` with realtime_factor NaN was taken as 0.01 and inf as 16;
- any other unexpected exception on one command's path: the sim only caught CommandError.
Now each is refused (an `error` event naming topic, sender and op, counted in `rejected_commands`, or the pacing
commands' `sim {what: ignored}`), the value shown shortened, and the sim goes on. Also: at speed 0.01 (1 s a
tick) the sim heartbeats while it waits out the tick's period, as it does while paused."""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import msgpack
import pytest

from gambol.node import QUEUED, Node, Param
from gambol.sim import simnode as simnode_mod
from gambol.sim.commands import CommandError, apply_command, short_repr
from gambol.sim.pacing import Pacing

INF, NAN = float("inf"), float("nan")


def _nested(depth: int = 1000) -> list:
    x: list = []
    for _ in range(depth):
        x = [x]
    return x


DEEP = _nested()


# -- the repr of a hostile value ------------------------------------------------------------------------------
def test_short_repr_is_bounded_and_plain_for_small_values() -> None:
    assert short_repr(DEEP) == "[[[[...]]]]"
    deep_map: dict = {}
    for _ in range(1000):
        deep_map = {"a": deep_map}
    assert len(short_repr(deep_map)) < 40
    assert len(short_repr("y" * 100000)) <= 100 and len(short_repr(list(range(10**5)))) <= 100
    for v in (1.5, NAN, "Torso", None, [1, 2, 3], {"k": [0.5]}, True):
        assert short_repr(v) == repr(v)


# -- a value nested 1000 deep on each path of a command (unit level) -----------------------------------------
@pytest.fixture(scope="module")
def world():
    from gambol.sim.world import World

    return World("flat", initial_pose="Stand")


NESTED_CASES = [
    # (topic, message, what the error must name)
    ("physics", {"op": "gravity", "args": {"scale": DEEP}}, ["gravity", "args.scale"]),
    ("physics", {"op": "planar", "args": {"on": DEEP}}, ["planar", "args.on"]),
    ("physics", {"op": "cut_forces", "body": "Torso", "args": {"mode": DEEP}}, ["cut_forces", "args.mode"]),
    ("physics", {"op": "cut_forces", "body": "Torso", "args": {"on_impact": DEEP}}, ["cut_forces", "on_impact"]),
    ("physics", {"op": "axis_scale", "body": "Torso", "args": {"axes": "x", "sources": DEEP}},
     ["axis_scale", "args.sources"]),
    ("physics", {"op": "gravity", "body": DEEP, "args": {"scale": 1.0}}, ["gravity", "body"]),
    ("physics", {"op": "gravity", "args": {"scale": 1.0, "body": DEEP}}, ["gravity", "args.body"]),
    ("physics", {"op": DEEP, "args": {}}, ["unknown physics op"]),
    ("physics", {"op": "push", "body": "Torso", "args": {"force": DEEP}}, ["physics.args.force"]),
    ("physics", {"op": "push", "body": "Torso", "args": {"force": [DEEP, 0, 0]}}, ["physics.args.force[0]"]),
    ("targets", {"layer": DEEP, "joints": ["right_knee"], "q": [0.1]}, ["unknown layer"]),
    ("attach", {"op": DEEP, "link": "RightHand", "obj": "box"}, ["attach op"]),
]


@pytest.mark.parametrize(("topic", "msg", "names"), NESTED_CASES, ids=[f"{c[0]}-{i}" for i, c in
                                                                      enumerate(NESTED_CASES)])
def test_a_value_nested_1000_deep_is_refused_naming_op_and_arg(world, topic, msg, names) -> None:
    with pytest.raises(CommandError) as err:
        apply_command(world, topic, {**msg, "source": "rogue"})
    text = str(err.value)
    for name in names:
        assert name in text, text
    assert len(text) < 400 and "[[[[" in text, text          # the value, shortened


# -- the pacing commands' bad values ------------------------------------------------------------------------
def _cmd(name: str, **args: Any) -> dict:
    return {"target": "sim", "op": "command", "name": name, "args": args, "source": "rogue"}


@pytest.mark.parametrize("ticks", [NAN, INF, -INF, "x", None, [1], DEEP])
@pytest.mark.parametrize("paused", [False, True])
def test_step_with_a_bad_tick_count_is_ignored_and_changes_nothing(ticks, paused) -> None:
    events: list[tuple[str, dict]] = []
    p = Pacing(1.0, lockstep=False)
    if paused:
        p.apply(_cmd("pause"), lambda kind, **d: None)
    p.apply(_cmd("step", ticks=ticks), lambda kind, **d: events.append((kind, d)))
    assert (p.paused, p.steps, p.factor) == (paused, 0, 1.0)
    (kind, ev), = events
    assert kind == "sim" and ev["what"] == "ignored" and ev["command"] == "step" and ev["by"] == "rogue"
    assert "args.ticks" in ev["reason"] and short_repr(ticks) in ev["reason"] and len(ev["reason"]) < 200
    assert p.counts["ignored"] == 1 and p.counts["step"] == 0
    assert p.hold() is paused                               # no tick was granted


@pytest.mark.parametrize(("key", "value"), [("realtime_factor", NAN), ("realtime_factor", INF),
                                            ("realtime_factor", -INF), ("realtime_factor", "nan"),
                                            ("realtime_factor", "inf"), ("realtime_factor", DEEP),
                                            ("factor", NAN), ("factor", INF)])
def test_speed_with_a_non_finite_factor_is_ignored(key, value) -> None:
    events: list[dict] = []
    p = Pacing(0.5, lockstep=False)
    p.apply(_cmd("speed", **{key: value}), lambda kind, **d: events.append(d))
    assert p.factor == 0.5 and not p.changed and not p.paused
    (ev,) = events
    assert ev["what"] == "ignored" and f"args.{key}" in ev["reason"] and short_repr(value) in ev["reason"]
    assert p.counts == {"pause": 0, "resume": 0, "step": 0, "speed": 0, "ignored": 1}


def test_valid_pacing_values_still_do_what_they_did() -> None:
    p = Pacing(1.0, lockstep=False)
    noop = lambda kind, **d: None  # noqa: E731
    p.apply(_cmd("step", ticks=2.7), noop)          # int(): 2
    assert p.paused and p.steps == 2
    p.apply(_cmd("step", ticks=0), noop)            # at least one
    p.apply(_cmd("step", ticks="3"), noop)
    assert p.steps == 6
    p.apply(_cmd("speed", factor="0.25"), noop)
    assert p.factor == 0.25
    p.apply(_cmd("speed", realtime_factor=1e300), noop)
    assert p.factor == 16.0
    p.apply(_cmd("speed", realtime_factor=1e-300), noop)
    assert p.factor == 0.01
    assert p.counts["ignored"] == 0


def test_pacing_args_that_are_not_a_map_are_ignored() -> None:
    events: list[dict] = []
    p = Pacing(1.0, lockstep=False)
    p.apply({**_cmd("step"), "args": [1, 2]}, lambda kind, **d: events.append(d))
    assert not p.paused and events[0]["what"] == "ignored" and "args must be a map" in events[0]["reason"]


# -- the sim node: the last line of defence, and the heartbeat in a slow tick --------------------------------
@pytest.fixture
def sim():
    node = simnode_mod.SimNode({"id": "sim", "params": {"scene": "flat", "initial_pose": "Stand"}})
    node.configure()
    return node


def _errors(node) -> list[dict]:
    return [e["data"] for e in node.world.drain_events() if e["event"] == "error"]


def test_the_sim_refuses_a_nested_physics_value_and_goes_on(sim) -> None:
    sim._apply("physics", {"op": "gravity", "args": {"scale": DEEP}, "source": "rogue", "seq": 1})
    sim._apply("physics", {"op": "gravity", "args": {"scale": 0.5}, "source": "rogue", "seq": 2})
    (err,) = _errors(sim)
    assert err["topic"] == "physics" and err["source"] == "rogue" and err["rejected"] == 1
    assert "gravity: args.scale must be a number" in err["message"] and "[[[[...]]]]" in err["message"]
    assert sim.rejected == 1
    assert sim.world.modifiers.gravity_scale == 0.5                                      # the next one applies


def test_an_unexpected_exception_on_one_command_is_that_commands_rejection(sim, monkeypatch, caplog) -> None:
    """A bug on a command's path (here apply_command raising what it never should) refuses that command: an
    error event naming topic, sender and op, one line in the log (no traceback), counted; the sim goes on."""
    real = simnode_mod.apply_command

    def buggy(world, topic, msg, *a, **k):
        if msg.get("op") == "gravity":
            raise RuntimeError("a bug\non two lines " + "x" * 5000)
        return real(world, topic, msg, *a, **k)

    monkeypatch.setattr(simnode_mod, "apply_command", buggy)
    monkeypatch.delenv("GAMBOL_DEBUG", raising=False)
    with caplog.at_level(logging.ERROR):
        sim._apply("physics", {"op": "gravity", "args": {"scale": 0.5}, "source": "rogue", "seq": 1})
        sim._apply("physics", {"op": "mass_scale", "body": "Torso", "args": {"scale": 2.0}, "source": "rogue"})
    (err,) = _errors(sim)
    assert err["topic"] == "physics" and err["source"] == "rogue" and err["op"] == "gravity"
    assert "RuntimeError: a bug on two lines" in err["message"] and len(err["message"]) < 400
    assert sim.rejected == 1
    (rec,) = [r for r in caplog.records if r.name == "sim"]
    assert "\n" not in rec.getMessage() and not rec.exc_info and "gravity" in rec.getMessage()
    # the pacing path too (a command the sim handles itself)
    monkeypatch.setattr(sim.pacing, "apply", lambda msg, emit: 1 / 0)
    sim._apply("commands", {**_cmd("pause"), "seq": 3})
    (err,) = _errors(sim)
    assert err["op"] == "command pause" and "ZeroDivisionError" in err["message"] and sim.rejected == 2


class _Clock:
    """The sim node's `time`, stepped by the fake bus's poll: the wait runs in no wall time."""

    def __init__(self) -> None:
        self.now = 100.0

    def monotonic(self) -> float:
        return self.now


class _Bus:
    def __init__(self, clock: _Clock) -> None:
        self.clock = clock
        self.polls: list[float] = []

    def poll(self, timeout_ms: float, *_a: Any) -> list:
        self.polls.append(timeout_ms)
        self.clock.now += timeout_ms / 1000.0
        return []


def _waiting(sim, monkeypatch, factor: float) -> tuple[_Clock, _Bus, list[float]]:
    clock = _Clock()
    monkeypatch.setattr(simnode_mod, "time", clock)
    bus = sim.bus = _Bus(clock)
    beats: list[float] = []
    monkeypatch.setattr(sim, "_heartbeat", lambda: beats.append(clock.now))
    sim.priority, sim.hb_period, sim.ticks_run = "normal", 0.2, 0
    sim.max_lateness, sim.late_ticks = 0.0, 0
    sim.wall_dt = 1.0 / sim.params["control_rate"] / factor
    sim.t0 = clock.now
    return clock, bus, beats


def test_a_slow_tick_period_heartbeats_while_it_waits(sim, monkeypatch) -> None:
    clock, bus, beats = _waiting(sim, monkeypatch, 0.01)      # 1 s a tick; the supervisor wants one a second
    start = clock.now
    sim._wait_realtime()
    assert math.isclose(clock.now - start, 1.0, abs_tol=1e-9)
    gaps = [b - a for a, b in zip([start, *beats], [*beats, clock.now], strict=True)]
    assert len(beats) >= 4 and max(gaps) <= 0.2 + 1e-9, gaps


def test_at_normal_speed_the_wait_is_as_before(sim, monkeypatch) -> None:
    """A period shorter than the heartbeat's: one poll for the rest of the period, no heartbeat in the wait."""
    clock, bus, beats = _waiting(sim, monkeypatch, 1.0)
    sim._wait_realtime()
    assert beats == [] and math.isclose(bus.polls[0], 10.0) and sum(bus.polls[1:]) < 1e-6, bus.polls


# -- in a running graph --------------------------------------------------------------------------------------
class HostileCommands(Node):
    """Sends, once at `at` s, a gravity command nested 1000 deep and pacing commands with bad values, on its own
    socket (the bus's publish would not encode them); then a valid gravity command."""

    PARAMS = {"at": Param("float", 0.3, "sim time to send them (s)")}
    INPUTS = {"state": True}
    OUTPUTS = {"physics": QUEUED, "commands": QUEUED}
    LOCKSTEP = False

    def configure(self) -> None:
        self.sent = False

    def _raw(self, topic: str, kind: str, fields: dict) -> None:
        assert self.bus is not None and self.bus.pub is not None
        m = {"kind": kind, "seq": self.bus.claim_seq(topic), "stamp": self.sim_time, "source": self.id, **fields}
        self.bus.pub.send_multipart((topic.encode(), msgpack.packb(m, use_bin_type=True)))

    def on_state(self, msg: dict[str, Any]) -> None:
        if self.sent or msg["time"] < self.params["at"]:
            return
        self.sent = True
        self._raw("physics", "PhysicsCommand", {"op": "gravity", "body": "", "args": {"scale": DEEP}})
        for ticks in STEP_TICKS:
            self._raw("commands", "ControllerCommand", {"target": "sim", "op": "command", "name": "step",
                                                        "args": {"ticks": ticks}})
        for factor in SPEED_FACTORS:
            self._raw("commands", "ControllerCommand", {"target": "sim", "op": "command", "name": "speed",
                                                        "args": {"realtime_factor": factor}})
        self._raw("physics", "PhysicsCommand", {"op": "gravity", "body": "", "args": {"scale": 1.0}})
        self.event("hostile", sent=True)


STEP_TICKS = [NAN, INF, "x", None]
SPEED_FACTORS = [NAN, INF]


def test_hostile_commands_in_a_running_graph_are_refused_and_the_run_ends_normally(launch, tmp_path: Path) -> None:
    graph = tmp_path / "hostile.yaml"
    graph.write_text("""name: hostile
duration: 1.5
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand, seed: 0}
  - id: rogue
    node: tests.test_sim_hostile_commands
    lockstep: false
    params: {at: 0.3}
""")
    run = launch(str(graph), "--headless")
    assert run.wait(180) == 0, run.output(tail=True)
    out = run.output()
    assert "Traceback" not in out and "sim_final.json" not in out, out[-4000:]
    rep = run.report()
    m = rep["measurements"]
    assert math.isclose(rep["sim_time"], 1.5, abs_tol=0.011)
    assert any(e["kind"] == "hostile" for e in rep["events"]), "the rogue never sent"
    errors = [e for e in rep["events"] if e["kind"] == "error" and e.get("by") == "rogue"]   # the sender: `by`
    assert len(errors) == 1 and errors[0]["by"] == "rogue" and errors[0]["topic"] == "physics", errors
    assert "gravity: args.scale must be a number, got [[[[...]]]]" in errors[0]["message"]
    assert m["rejected_commands"] == 1
    ignored = [e for e in rep["events"] if e["kind"] == "sim" and e.get("what") == "ignored"]
    assert len(ignored) == len(STEP_TICKS) + len(SPEED_FACTORS), ignored
    assert sum("args.ticks" in e["reason"] for e in ignored) == len(STEP_TICKS)
    assert sum("args.realtime_factor" in e["reason"] for e in ignored) == len(SPEED_FACTORS)
    assert m["pacing"] == {"pause": 0, "resume": 0, "step": 0, "speed": 0, "ignored": 6}
