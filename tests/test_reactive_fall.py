"""Protective fall: hands or knees reach the ground before the head, and the head lands slower."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gambol.reactive.fall import ProtectiveFallController, lying_side
from gambol.reactive.helpers import fall_direction, orient_upper_body
from gambol.reactive.metrics import FallRecorder
from gambol.reactive.scenarios import DIRECTIONS, push_spec
from gambol.reactive.stateview import StateView
from gambol.sim.harness import Harness
from gambol.sim.world import World

# The falls of the fall demo: 500 N x 0.2 s on the torso (launch/fall.yaml pushes sideways; here all 8
# horizontal directions). Balance is not in the loop: the character is knocked over.
FALLS = list(DIRECTIONS)
PROTECTIVE = ("RightHand", "LeftHand", "RightForearm", "LeftForearm", "RightShin", "LeftShin")


def _fall(direction: str, controller: bool) -> tuple[FallRecorder, list[dict]]:
    world = World("flat", pushes=[push_spec(direction, 500.0, t=1.0)])
    ctl = [("fall", ProtectiveFallController({"active": False, "activation": "automatic"}))] if controller else []
    harness = Harness(world, ctl)
    rec = FallRecorder(frozenset(world.character_bodies))
    while world.time < 4.0:
        rec.add(harness.tick())
    return rec, harness.events


@pytest.mark.parametrize("direction", FALLS)
def test_hands_or_knees_first_and_a_softer_head(direction: str) -> None:
    on, events = _fall(direction, True)
    off, _ = _fall(direction, False)
    assert any(e["kind"] == "controller" and e.get("what") == "activated" for e in events), "fall not detected"
    first_protective = on.first_of(PROTECTIVE)
    assert first_protective < on.first_of(("Head",)), on.summary()
    # head impact speed: speed of the Head body in the tick before it first touches the ground (0: never)
    v_on = on.head_impact_speed or 0.0
    v_off = off.head_impact_speed or 0.0
    if v_off > 0.0:
        assert v_on < v_off, f"head impact {v_on:.2f} m/s with the controller, {v_off:.2f} m/s without"
    else:
        assert v_on == 0.0, f"the head hits at {v_on:.2f} m/s with the controller and not at all without"


def test_targets_ramp_in() -> None:
    # torques are ramped, not stepped: the applied target moves toward the protective pose over engage_blend
    world = World("flat", pushes=[push_spec("+x", 500.0, t=0.5)])
    ctl = ProtectiveFallController({"active": False, "activation": "automatic"})
    harness = Harness(world, [("fall", ctl)])
    i = world.joint_index("right_shoulder_y")
    trace = []
    while world.time < 2.0:
        state = harness.tick()
        if ctl.active:
            trace.append(float(state["target"][i]))
    steps = np.abs(np.diff(trace[:20]))
    total = abs(trace[19] - trace[0])
    assert total > math.radians(20), "the arm should move toward the fall"
    assert steps.max() < 0.5 * total, "the first ticks should not jump to the final target"


def test_orient_upper_body_turns_the_head_away() -> None:
    world = World("flat")
    view = StateView(world.state())
    fwd = orient_upper_body(view, [1.0, 0.0])          # falling forward: head lifted, chest back
    back = orient_upper_body(view, [-1.0, 0.0])        # falling backward: chin tucked, back rounded
    left = orient_upper_body(view, [0.0, 1.0])         # falling to the left: head tilted right
    assert fwd["neck_y"] < 0 and fwd["waist_y"] < 0
    assert back["neck_y"] > 0 and back["waist_y"] > 0
    assert left["neck_x"] < 0 and left["waist_x"] < 0
    toward = orient_upper_body(view, [1.0, 0.0], toward_ground=True)
    assert toward["waist_y"] > 0
    d = fall_direction(view)
    assert d.shape == (2,) and abs(float(np.linalg.norm(d)) - 1.0) < 1e-9


def test_lying_side() -> None:
    from gambol.reactive.scenarios import lay_down

    for how in ("prone", "supine"):
        world = World("flat")
        lay_down(world, how, settle_ticks=20)
        assert lying_side(StateView(world.state())) == how
