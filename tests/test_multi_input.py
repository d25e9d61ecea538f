"""One gamepad per character (docs/multi.md): an input source reads only its pad, by plug order, through real
SDL virtual joysticks; hot-plugged pads keep their numbers."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from gambol.input import InputSource, VirtualPad  # noqa: E402
from gambol.input.testing import SimClock, has_action, poll_until  # noqa: E402


@pytest.fixture
def pads():
    made: list[VirtualPad] = []

    def make(**kw) -> VirtualPad:
        pad = VirtualPad(**kw)
        made.append(pad)
        return pad

    yield make
    for pad in made:
        pad.detach()


@pytest.mark.parametrize("mine", [0, 1])
def test_each_source_reads_only_its_pad_in_plug_order(pads, mine: int) -> None:
    clock = SimClock()
    src = InputSource(backends=("sdl",), pad=mine)
    try:
        seen: list = []

        def connected() -> list[dict]:
            return [e["data"] for x in seen for e in x[2] if e["data"]["what"] == "connected"]

        first, second = pads(), pads()
        first.attach()                      # plugged in one after the other: pad 0, then pad 1
        poll_until(src, clock, lambda r: len(connected()) == 1, into=seen)
        second.attach()
        poll_until(src, clock, lambda r: len(connected()) == 2, into=seen)
        assert [(e["pad"], e["read"]) for e in connected()] == [(0, mine == 0), (1, mine == 1)]
        ours, theirs = (first, second) if mine == 0 else (second, first)
        theirs.set_button("b", 1)           # the other character's pad: nothing for us
        for _ in range(10):
            assert src.poll(clock.tick())[1] == []
        ours.set_button("b", 1)
        r = poll_until(src, clock, has_action("select_pose"), max_polls=10)
        ids = {e["sdl_instance_id"]: e["device_id"] for e in connected()}
        assert {a["device_id"] for a in r[1]} == {ids[ours.instance_id]}
        # hot-plug: ours goes away and comes back; it is still our pad (same number), the other still is not
        ours.set_button("b", 0)
        poll_until(src, clock, lambda r: True, into=seen)
        ours.detach()
        poll_until(src, clock, lambda r: any(e["data"]["what"] == "disconnected" for e in r[2]), into=seen)
        ours.attach()
        poll_until(src, clock, lambda r: len(connected()) == 3, into=seen)
        again = connected()[-1]
        assert again["reconnect"] and again["pad"] == mine and again["read"]
        ours.set_button("a", 1)
        r = poll_until(src, clock, has_action("select_pose"), max_polls=10)
        assert {a["device_id"] for a in r[1]} == {again["device_id"]}
    finally:
        src.close()
