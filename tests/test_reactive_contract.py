"""The reactive-controller contract: activation, release, expiry, claims, errors (in-process lockstep)."""

from __future__ import annotations

import math
from typing import ClassVar

import pytest

from gambol.control import Outbox
from gambol.params import ParamError
from gambol.reactive.balance import BalanceController
from gambol.reactive.base import ReactiveController, Targets
from gambol.reactive.chain import ReactiveChain
from gambol.sim.harness import Harness
from gambol.sim.world import World

HOLD = -1


class Knees(ReactiveController):
    """Bends both knees a little; can be told to raise, go silent or reach beyond its claims."""

    name: ClassVar[str] = "knees"
    CLAIMS: ClassVar[tuple[str, ...]] = ("*_knee",)

    def configure(self) -> None:
        self.raise_at = math.inf
        self.silent_at = math.inf
        self.extra: list[str] = []

    def update(self, view):
        if view.time >= self.raise_at:
            raise RuntimeError("boom")
        if view.time >= self.silent_at:
            return None
        q = {"right_knee": 0.3, "left_knee": 0.3}
        q.update({j: 0.1 for j in self.extra})
        return Targets(q=q, pose="knees")


def _owners(world: World, joints: list[str]) -> list[int]:
    return [int(world.layer_stack.owner[world.joint_index(j)]) for j in joints]


def _run(ctl: ReactiveController, seconds: float, claims: dict | None = None) -> tuple[World, Harness]:
    world = World("flat")
    harness = Harness(world, [("knees", ctl)], claims=claims)
    harness.run(seconds)
    return world, harness


def test_an_update_that_raises_is_reported_and_hands_back() -> None:
    ctl = Knees({})
    ctl.raise_at = 0.5
    world, harness = _run(ctl, 1.2)
    errors = [e for e in harness.events if e["kind"] == "error"]
    assert errors and "RuntimeError: boom" in errors[0]["message"] and errors[0]["controller"] == "knees"
    assert ctl.faulted and not ctl.active
    assert _owners(world, ["right_knee", "left_knee"]) == [HOLD, HOLD]       # the lower layers drive them
    assert world.measurements()["falls"] == 0
    # faulted: the automatic condition does not switch it back on; an explicit activate does
    out = Outbox("knees")
    ctl.command("activate", out)
    assert ctl.active and not ctl.faulted


def test_a_target_outside_the_claims_is_refused_by_the_controller() -> None:
    ctl = Knees({})
    ctl.extra = ["right_hip_y"]
    _world, harness = _run(ctl, 0.3)
    errors = [e for e in harness.events if e["kind"] == "error"]
    assert errors and "does not claim" in errors[0]["message"] and "right_hip_y" in errors[0]["message"]


def test_the_sim_rejects_joints_a_controller_does_not_claim() -> None:
    class Rogue(Knees):
        check_claims = False          # skip the controller's own check: the sim is the authority

    ctl = Rogue({})
    ctl.extra = ["right_hip_y"]
    world, harness = _run(ctl, 0.3, claims={"knees": ["*_knee"]})
    assert harness.rejected and "right_hip_y" in harness.rejected[0]
    assert any(e["kind"] == "error" and "does not claim" in e["message"] for e in harness.events)
    assert _owners(world, ["right_knee", "right_hip_y"]) == [HOLD, HOLD]     # the whole message was refused


def test_a_silent_controller_lapses_by_expiry() -> None:
    ctl = Knees({"expiry": 0.1})
    ctl.silent_at = 0.5               # as if the node died: no release, the targets just stop
    world = World("flat")
    harness = Harness(world, [("knees", ctl)])
    harness.run(0.55)
    assert _owners(world, ["right_knee"]) == [2]                            # reactive
    harness.run(0.2)
    assert _owners(world, ["right_knee", "left_knee"]) == [HOLD, HOLD]
    assert any(e["kind"] == "layer" and e.get("layer") == "reactive" and e.get("state") == "lapsed"
               for e in harness.events)


def test_commands_and_actions_switch_it_and_automatic_ignores_them() -> None:
    ctl = Knees({})
    world = World("flat")
    harness = Harness(world, [("knees", ctl)])
    harness.run(0.2)
    out = Outbox("knees")
    # ControllerCommands are the runtime's (as ControllerNode and the harness route them), Actions the controller's
    ctl.runtime.on_command({"op": "deactivate", "target": "knees", "source": "director"}, out)
    assert not ctl.active and any(m[2].get("release") for m in out.messages)
    ctl.runtime.on_command({"op": "toggle", "target": "knees", "source": "director"}, out)
    assert ctl.active
    ctl.on_command({"name": "toggle_reactive", "value": 1.0}, out)                # an Action from the pad
    assert not ctl.active
    ctl.on_command({"name": "select_reactive", "args": {"controller": "knees"}}, out)
    assert ctl.active
    auto = Knees({"activation": "automatic"})
    auto.runtime.on_command({"op": "deactivate", "target": "*", "source": "x"}, out)
    assert auto.active
    events = [m for m in out.messages if m[0] == "events"]
    assert {e[2]["data"]["what"] for e in events} == {"activated", "deactivated"}


def test_release_is_smooth() -> None:
    ctl = Knees({"release_blend": 0.3})
    world = World("flat")
    harness = Harness(world, [("knees", ctl)])
    harness.run(0.6)
    i = world.joint_index("right_knee")
    before = float(world.layer_stack.applied.q[i])
    out = Outbox("knees")
    ctl.command("deactivate", out)
    for _topic, _kind, fields in out.take():
        if _topic == "targets":
            world.set_targets(**{k: v for k, v in fields.items() if k in (
                "layer", "joints", "q", "blend", "release")})
    world.tick()
    after_one = float(world.layer_stack.applied.q[i])
    # one tick into a 0.3 s hand-back the knee target has not jumped to the hold value
    assert abs(after_one - before) < 0.05


def test_chain_select_command_forces_a_stage() -> None:
    chain = ReactiveChain({})
    world = World("flat")
    harness = Harness(world, [("reactive", chain)])
    harness.run(0.3)
    assert chain.stage == "balance"
    chain.on_command({"op": "select", "name": "fall", "target": "reactive", "source": "t"}, Outbox("reactive"))
    harness.run(0.05)
    assert chain.stage == "fall"
    stages = [e for e in harness.events if e["kind"] == "controller" and e.get("what") == "selected"]
    assert [s["selected"] for s in stages] == ["balance", "fall"]


def test_params_are_validated_with_names() -> None:
    with pytest.raises(ParamError, match="param 'activation'"):
        BalanceController({"activation": "sometimes"})
    with pytest.raises(ParamError, match="param 'expiry'"):
        Knees({"expiry": 0.0})
    with pytest.raises(ValueError, match="stages must be distinct names"):
        ReactiveChain({"stages": ["balance", "dance"]})
