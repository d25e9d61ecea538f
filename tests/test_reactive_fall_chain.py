"""The protective fall inside the whole chain (balance, then fall, then get up), as the fall demo runs it: the
fall stage takes over from balance, hands or knees land first, and the head stays off the ground until the
get-up starts (issue 18 item 3). The old landing (the last pose held soft, neck included) let the head hit
the floor 0.6-0.9 s after the hands in the +y, -y, -x, +x+y and +x-y falls."""

from __future__ import annotations

import numpy as np
import pytest
from gambol.benches.getup import PROTECTIVE, after_push

from gambol.reactive.fall import head_up, lying_side
from gambol.reactive.scenarios import lay_down
from gambol.reactive.stateview import StateView
from gambol.sim.world import World


# a representative subset of the 8 directions (the bench runs all 8): forward, sideways, backward, diagonal
@pytest.mark.parametrize("direction", ["+x", "+y", "-x", "+x+y"])
def test_chain_fall_lands_on_hands_or_knees_and_keeps_the_head_off_the_ground(direction: str) -> None:
    r = after_push(direction, seconds=5.6)          # to 3.6 s after the push: landed, settled, get-up started
    stages = [s for _, s in r["stages"]]
    assert r["fell"] and stages[:3] == ["balance", "fall", "getup"], r["stages"]
    assert "balance" not in r["head_ticks"] and "fall" not in r["head_ticks"], (r["head_ticks"], r["head_first"])
    assert r["first_contacts"] and r["first_contacts"][0] in PROTECTIVE, r["first_contacts"]
    assert r["hands_or_knees_first"], r["first_contacts"]


def test_head_up_turns_the_head_away_from_the_ground() -> None:
    """Prone: neck extension (face lifted); supine: chin tucked; on the right side: tilted to the left (up)."""
    got = {}
    for how in ("prone", "supine", "side"):
        world = World("flat")
        lay_down(world, how, settle_ticks=20)
        view = StateView(world.state())
        assert lying_side(view) == how
        got[how] = head_up(view, deg=45.0)
    assert got["prone"]["neck_y"] < np.radians(-35) and abs(got["prone"]["neck_x"]) < np.radians(10)
    assert got["supine"]["neck_y"] > np.radians(35) and abs(got["supine"]["neck_x"]) < np.radians(10)
    assert got["side"]["neck_x"] > np.radians(35) and abs(got["side"]["neck_y"]) < np.radians(10)
