"""An event's `t` is the simulation time at which it happened (docs/protocol.md, Event.t).

- the input node in realtime keeps only the first State (it unsubscribes: latency), so its own sim_time stays
  there; its events take the sim clock it keeps from the sim's heartbeats (stamp = the sim's time);
- a controller switched by an Action or a ControllerCommand says so at its own latest State's time, not at the
  sender's stamp (a realtime input node's stamp is that first State's time)."""

from __future__ import annotations

import os
from typing import Any, ClassVar

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from gambol.control import Controller, ControllerRuntime, Outbox  # noqa: E402
from gambol.input.inputnode import SIM_CLOCK_AHEAD_S, InputNode, _SimClock  # noqa: E402
from gambol.reactive.base import ReactiveController, Targets  # noqa: E402


# -- the input node's sim clock ---------------------------------------------------------------------------
def test_sim_clock_follows_the_heartbeats_at_the_sims_pace() -> None:
    c = _SimClock()
    assert c.at(5.0) is None                       # nothing heard: the node's sim_time (0) is all there is
    c.heard(0.005, 100.0)                          # the first State
    assert c.at(100.0) == 0.005
    assert c.at(100.1) == pytest.approx(0.105)     # pace 1 until a second sample says otherwise
    c.heard(0.105, 100.2)                          # the sim runs at half speed (realtime_factor 0.5, an overrun)
    assert c.at(100.4) == pytest.approx(0.205)
    c.heard(0.205, 100.4)
    assert c.at(100.4 + 10.0) == pytest.approx(0.205 + 0.5 * SIM_CLOCK_AHEAD_S)  # a silent sim: not far ahead
    c.heard(0.205, 100.6)                          # paused: the clock stops, and never goes back
    assert c.at(100.7) == pytest.approx(0.205 + 0.5 * SIM_CLOCK_AHEAD_S)
    c.heard(0.0, 101.0)                            # the sim's time went back (a reset): so does the clock
    assert c.at(101.0) == 0.0
    c.heard(float("nan"), 101.1)                   # a broken stamp is no sample
    assert c.at(101.0) == 0.0


class FakeBus:
    pub = object()

    def __init__(self) -> None:
        self.sent: list[tuple[str, str, float, dict[str, Any]]] = []
        self.dropped: list[str] = []

    def publish(self, topic: str, kind: str, stamp: float, fields: dict[str, Any]) -> int:
        self.sent.append((topic, kind, stamp, fields))
        return len(self.sent)

    def drop_subscription(self, topic: str) -> None:
        self.dropped.append(topic)


SESSION = """format: gambol-input-session
version: 1
devices:
- {id: 0, name: pad, guid: g, layout: controller, axes: [leftx, lefty, rightx, righty, lefttrigger, righttrigger],
   buttons: [a, b], hats: 0}
entries:
- [0.0, 0, plug, 0, 0]
- [0.3, 0, unplug, 0, 0]
"""


def test_realtime_input_events_carry_the_sim_time_not_the_first_states(tmp_path) -> None:
    session = tmp_path / "unplug.yaml"
    session.write_text(SESSION)
    node = InputNode({"id": "input", "headless": True,
                      "params": {"replay": str(session), "backends": ["sdl"], "window": "never"}})
    node.configure()
    assert node.config_error is None and not node.lockstep
    wall = [1000.0]
    node.wall_clock = lambda: wall[0]
    node.bus = FakeBus()  # type: ignore[assignment]
    try:
        node._dispatch("state", {"source": "sim", "time": 0.005, "tick": 1})
        assert node.bus.dropped == ["state"] and node.sim_time == 0.005   # it keeps only the first State
        wall[0] = 1000.2
        node._dispatch("_hb", {"source": "director", "stamp": 99.0})         # another node's clock: not the sim's
        node._dispatch("_hb", {"source": "sim", "stamp": 0.205})
        node.seen_state = True
        node._poll(1000.2)                                                   # the replay starts: plug
        wall[0] = 1000.4
        node._dispatch("_hb", {"source": "sim", "stamp": 0.405})
        node._poll(1000.45)                                                  # session time 0.25: nothing
        node._poll(1000.55)                                                  # session time 0.35: unplugged
    finally:
        node.deactivate()
    events = {f["data"]["what"]: f["t"] for topic, _k, _s, f in node.bus.sent if topic == "events"}
    assert events["connected"] == pytest.approx(0.205)
    assert events["disconnected"] == pytest.approx(0.555)
    assert events["replay_done"] == pytest.approx(0.555)
    assert node.sim_time == 0.005, "the messages' stamps are left as they were"


# -- controllers switched by a message -------------------------------------------------------------------
class Idle(Controller):
    name: ClassVar[str] = "idle"


def _controller_events(out: Outbox) -> list[tuple[str, float]]:
    return [(f["data"]["what"], f["t"]) for topic, _k, f in out.take() if topic == "events"
            and f["event"] == "controller"]


def test_a_command_switches_a_controller_at_its_latest_state_time() -> None:
    rt = ControllerRuntime(Idle({}), "idle", activation="interactive")
    out = Outbox("idle")
    rt.on_state({"time": 0.615, "tick": 123, "joint_names": []}, out)
    out.take()
    rt.on_command({"op": "deactivate", "target": "idle", "source": "director", "stamp": 0.0}, out)
    rt.on_command({"op": "activate", "target": "idle", "source": "rogue", "stamp": 1e9}, out)
    assert _controller_events(out) == [("deactivated", 0.615), ("activated", 0.615)]


class Still(ReactiveController):
    name: ClassVar[str] = "still"
    CLAIMS: ClassVar[tuple[str, ...]] = ("*_knee",)

    def update(self, view):
        return Targets(q={"right_knee": 0.0, "left_knee": 0.0})


def test_toggle_reactive_from_a_realtime_pad_is_stamped_with_the_controllers_time() -> None:
    from gambol.sim.harness import Harness
    from gambol.sim.world import World

    ctl = Still({"activation": "interactive"})
    Harness(World("flat"), [("still", ctl)]).run(0.6)
    assert ctl.active
    t_state = float(ctl.runtime.state["time"])
    assert t_state > 0.5
    out = Outbox("still")
    # a realtime input node's Actions: stamped with the first State it saw
    ctl.on_command({"name": "toggle_reactive", "value": 1.0, "args": {}, "stamp": 0.0, "source": "input"}, out)
    ctl.on_command({"name": "select_reactive", "value": 1.0, "args": {"controller": "still"}, "stamp": 0.0,
                    "source": "input"}, out)
    assert _controller_events(out) == [("deactivated", t_state), ("activated", t_state)]
