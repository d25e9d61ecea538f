"""The protective fall's landed legs with another character close by (docs/reactive.md, docs/multi.md): they do
not stretch out into it (in spar red's stretched legs lay under blue's and neither got up again); alone, they
stretch as before."""

from __future__ import annotations

import math

import pytest

from gambol.reactive.fall import LYING_LEGS, ProtectiveFallController
from gambol.reactive.stateview import StateView
from gambol.sim.multi import MultiWorld
from gambol.sim.scenarios import lay_down
from gambol.sim.world import World


def _landed_knee_after(view_of, tick, ticks: int = 30) -> float:
    """Run the fall controller's landed branch (pelvis down) for `ticks` ticks; the right knee's target (rad)."""
    ctl = ProtectiveFallController({})
    ctl.last_q = {"right_knee": math.radians(90.0), "left_knee": math.radians(90.0)}   # a tucked landing
    ctl.direction[:] = (-1.0, 0.0)                                                   # a backward fall
    ctl.landed = dict(ctl.last_q)                                                    # down (held landing)
    q = {}
    for _ in range(ticks):
        t = ctl.update(view_of())
        q = t.q
        tick()
    return q["right_knee"]


def test_alone_the_landed_legs_stretch_out() -> None:
    world = World("flat", seed=0)
    lay_down(world, "supine", settle_ticks=5)
    knee = _landed_knee_after(lambda: StateView(world.state()), world.tick)
    assert knee == pytest.approx(math.radians(LYING_LEGS["knee"]))


def test_with_another_character_near_the_legs_they_stay_tucked() -> None:
    mw = MultiWorld("flat", [{"id": "red", "pos": [0.0, 0.0], "heading_deg": 0},
                             {"id": "blue", "pos": [0.75, 0.0], "heading_deg": 180}], seed=0, initial_pose="Stand")
    red = mw.worlds["red"]
    knee = _landed_knee_after(lambda: StateView(red.state()), mw.tick)
    assert knee == pytest.approx(math.radians(90.0))
    # the same two characters 3 m apart: nobody near the legs, they stretch
    far = MultiWorld("flat", [{"id": "red", "pos": [0.0, 0.0], "heading_deg": 0},
                              {"id": "blue", "pos": [3.0, 0.0], "heading_deg": 180}], seed=0, initial_pose="Stand")
    knee = _landed_knee_after(lambda: StateView(far.worlds["red"].state()), far.tick)
    assert knee == pytest.approx(math.radians(LYING_LEGS["knee"]))
