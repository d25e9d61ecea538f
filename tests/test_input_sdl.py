"""SDL backend through real virtual joysticks (SDL_VIDEODRIVER=dummy): actions, deadzones,
toggle/sticky, hot-plug, several pads, custom mappings."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from gambol.input import InputSource, VirtualPad  # noqa: E402
from gambol.input.testing import SimClock, has_action, has_event, poll_until  # noqa: E402

REPO = Path(__file__).resolve().parent.parent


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


@pytest.fixture
def sources():
    made: list[InputSource] = []

    def make(*args, **kw) -> InputSource:
        kw.setdefault("backends", ("sdl",))
        src = InputSource(*args, **kw)
        made.append(src)
        return src

    yield make
    for src in made:
        src.close()


def write_mapping(tmp_path: Path, body: str, name: str = "map.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(body))
    return p


def connect(src: InputSource, clock: SimClock, pad: VirtualPad) -> int:
    pad.attach()
    r = poll_until(src, clock, has_event("connected"))
    return next(e["data"]["device_id"] for e in r[2] if e["data"]["what"] == "connected")


def actions_until_quiet(src: InputSource, clock: SimClock, polls: int = 5) -> list[dict]:
    out: list[dict] = []
    for _ in range(polls):
        out += src.poll(clock.tick())[1]
    return out


def test_button_press_becomes_mapped_action(pads, sources):
    clock = SimClock()
    src = sources()  # the shipped default mapping: a -> select_pose Punch
    pad = pads()
    dev = connect(src, clock, pad)
    pad.set_button("a", 1)
    r = poll_until(src, clock, has_action("select_pose"), max_polls=5)
    assert r[1] == [{"name": "select_pose", "value": 1.0, "args": {"pose": "Punch"}, "device_id": dev}]
    names = r[0][0]["names"]
    assert r[0][0]["buttons"][names.index("a") - names.index("righttrigger") - 1] == 1
    pad.set_button("a", 0)
    assert actions_until_quiet(src, clock) == []  # press mode: nothing on release
    pad.set_button("start", 1)
    r = poll_until(src, clock, has_action("toggle_mode"), max_polls=5)
    assert [a["name"] for a in r[1]] == ["toggle_mode"]


LINEAR = """\
    conditioning: {stick_deadzone: 0.2, trigger_deadzone: 0.1, curve: linear}
    defaults: {epsilon: 0.01, refresh: 0}
    bindings:
      - {stick: left, action: steer}
      - {button: righttrigger, threshold: 0.5, action: reset}
      - {button: leftstick, mode: toggle, action: toggle_planar}
      - {button: x, mode: hold, action: toggle_skis}
      - {button: a, action: select_pose, args: {pose: Punch}}
      - {button: a, while: leftshoulder, action: select_pose, args: {pose: Hop}}
    """


def test_stick_inside_deadzone_gives_nothing_outside_gives_scaled_value(pads, sources, tmp_path):
    clock = SimClock()
    src = sources(write_mapping(tmp_path, LINEAR))
    pad = pads()
    connect(src, clock, pad)
    pad.set_stick("left", 0.12, -0.12)  # |r| = 0.17 < 0.2
    got = actions_until_quiet(src, clock)
    assert got == []
    raw = src.poll(clock.tick())[0]
    assert raw == [] or raw[0]["axes"][:2] == [0.0, 0.0]
    pad.set_stick("left", 0.6, 0.0)
    r = poll_until(src, clock, has_action("steer"), max_polls=5)
    a = next(a for a in r[1] if a["name"] == "steer")
    assert a["args"]["x"] == pytest.approx((0.6 - 0.2) / 0.8, abs=1e-3)  # 0.5: rescaled from the deadzone edge
    assert a["args"]["y"] == 0.0
    pad.set_stick("left", 0.0, -1.0)  # SDL: up is -1; actions: up/forward is +1
    r = poll_until(src, clock, has_action("steer"), max_polls=5)
    a = next(a for a in r[1] if a["name"] == "steer")
    assert a["args"]["y"] == pytest.approx(1.0, abs=1e-3) and a["args"]["x"] == 0.0
    assert a["value"] == pytest.approx(1.0, abs=1e-3)
    # diagonal: radial deadzone keeps the direction
    pad.set_stick("left", 0.5, 0.5)
    r = poll_until(src, clock, has_action("steer"), max_polls=5)
    a = next(a for a in r[1] if a["name"] == "steer")
    m = (math.hypot(0.5, 0.5) - 0.2) / 0.8
    assert a["args"]["x"] == pytest.approx(m / math.sqrt(2), abs=2e-3)
    assert a["args"]["y"] == pytest.approx(-m / math.sqrt(2), abs=2e-3)
    # back to the centre: exactly one neutral action
    pad.set_stick("left", 0.0, 0.0)
    got = actions_until_quiet(src, clock)
    assert [(a["name"], a["value"], a["args"]) for a in got] == [("steer", 0.0, {"x": 0.0, "y": 0.0})]


def test_small_stick_moves_are_not_republished(pads, sources, tmp_path):
    clock = SimClock()
    src = sources(write_mapping(tmp_path, LINEAR))
    pad = pads()
    connect(src, clock, pad)
    pad.set_stick("left", 0.6, 0.0)
    poll_until(src, clock, has_action("steer"), max_polls=5)
    pad.set_stick("left", 0.605, 0.0)  # 0.00625 after rescaling: below epsilon 0.01
    assert actions_until_quiet(src, clock) == []
    pad.set_stick("left", 0.63, 0.0)
    assert [a["name"] for a in actions_until_quiet(src, clock)] == ["steer"]


def test_trigger_as_button_toggle_and_hold(pads, sources, tmp_path):
    clock = SimClock()
    src = sources(write_mapping(tmp_path, LINEAR))
    pad = pads()
    connect(src, clock, pad)
    pad.set_axis("righttrigger", 0.3)  # below threshold 0.5
    assert actions_until_quiet(src, clock) == []
    pad.set_axis("righttrigger", 0.9)
    assert [a["name"] for a in actions_until_quiet(src, clock)] == ["reset"]
    values = []
    for _ in range(3):  # toggle: 1, 0, 1 on successive presses
        pad.set_button("leftstick", 1)
        values += [a["value"] for a in actions_until_quiet(src, clock, 3) if a["name"] == "toggle_planar"]
        pad.set_button("leftstick", 0)
        values += [a["value"] for a in actions_until_quiet(src, clock, 3) if a["name"] == "toggle_planar"]
    assert values == [1.0, 0.0, 1.0]
    pad.set_button("x", 1)
    assert [(a["name"], a["value"]) for a in actions_until_quiet(src, clock, 3)] == [("toggle_skis", 1.0)]
    pad.set_button("x", 0)
    assert [(a["name"], a["value"]) for a in actions_until_quiet(src, clock, 3)] == [("toggle_skis", 0.0)]


def test_chord_modifier_selects_other_binding(pads, sources, tmp_path):
    clock = SimClock()
    src = sources(write_mapping(tmp_path, LINEAR))
    pad = pads()
    connect(src, clock, pad)
    pad.set_button("leftshoulder", 1)
    actions_until_quiet(src, clock, 2)
    pad.set_button("a", 1)
    got = actions_until_quiet(src, clock, 3)
    assert [a["args"] for a in got] == [{"pose": "Hop"}]
    pad.set_button("a", 0)
    pad.set_button("leftshoulder", 0)
    actions_until_quiet(src, clock, 2)
    pad.set_button("a", 1)
    assert [a["args"] for a in actions_until_quiet(src, clock, 3)] == [{"pose": "Punch"}]


def test_sticky_button_latches(pads, sources, tmp_path):
    clock = SimClock()
    mapping = write_mapping(tmp_path, """\
        conditioning: {sticky: [y]}
        bindings:
          - {button: y, mode: hold, action: toggle_force_cut}
        """)
    src = sources(mapping, raw_period=0)
    pad = pads()
    connect(src, clock, pad)
    y_index = 3
    pad.set_button("y", 1)
    got = actions_until_quiet(src, clock, 3)
    pad.set_button("y", 0)  # released, but sticky: stays down
    got += actions_until_quiet(src, clock, 3)
    assert [(a["name"], a["value"]) for a in got] == [("toggle_force_cut", 1.0)]
    raw = src.poll(clock.tick())[0]
    assert raw == []  # nothing changed after the latch
    pad.set_button("y", 1)  # second press releases the latch
    r = poll_until(src, clock, lambda r: bool(r[1]), max_polls=5)
    assert [(a["name"], a["value"]) for a in r[1]] == [("toggle_force_cut", 0.0)]
    assert r[0][0]["buttons"][y_index] == 0


def test_unplug_gives_neutral_and_disconnected_at_once_and_replug_resumes(pads, sources, tmp_path):
    clock = SimClock()
    src = sources(write_mapping(tmp_path, LINEAR), raw_period=0)
    pad = pads()
    dev = connect(src, clock, pad)
    pad.set_stick("left", 0.9, 0.0)
    pad.set_button("x", 1)  # hold mode: must be released on unplug
    actions_until_quiet(src, clock, 3)
    pad.detach()
    raw, actions, events = src.poll(clock.tick())  # the very next poll
    assert [(e["data"]["what"], e["data"]["device_id"]) for e in events] == [("disconnected", dev)]
    assert len(raw) == 1 and raw[0]["connected"] is False
    assert all(v == 0.0 for v in raw[0]["axes"]) and all(b == 0 for b in raw[0]["buttons"])
    got = {(a["name"], a["value"]) for a in actions}
    assert got == {("steer", 0.0), ("toggle_skis", 0.0)}
    assert actions_until_quiet(src, clock) == []
    assert src.devices[0]["connected"] is False
    pad.attach()
    r = poll_until(src, clock, has_event("connected"), max_polls=5)
    ev = next(e["data"] for e in r[2] if e["data"]["what"] == "connected")
    assert ev["device_id"] == dev and ev["reconnect"] is True
    pad.set_stick("left", 0.0, 1.0)
    r = poll_until(src, clock, has_action("steer"), max_polls=5)
    assert next(a for a in r[1] if a["name"] == "steer")["device_id"] == dev


def test_pads_plugged_after_start_and_several_at_once(pads, sources):
    clock = SimClock()
    src = sources()
    assert src.poll(clock.tick()) == ([], [], [])
    p1, p2 = pads(), pads()
    p1.attach()
    p2.attach()
    seen: list = []

    def connected(_r) -> list[dict]:
        return [e["data"] for x in seen for e in x[2] if e["data"]["what"] == "connected"]

    poll_until(src, clock, lambda r: len(connected(r)) == 2, into=seen)
    ids = [e["device_id"] for e in connected(None)]
    assert len(set(ids)) == 2
    by_instance = {e["sdl_instance_id"]: e["device_id"] for e in connected(None)}
    p2.set_button("b", 1)
    r = poll_until(src, clock, has_action("select_pose"), max_polls=5)
    assert [(a["args"]["pose"], a["device_id"]) for a in r[1]] == [("Kick", by_instance[p2.instance_id])]
    p1.detach()
    r = src.poll(clock.tick())
    assert [e["data"]["device_id"] for e in r[2]] == [by_instance[p1.instance_id]]
    p2.set_button("b", 0)
    p2.set_button("a", 1)
    r = poll_until(src, clock, has_action("select_pose"), max_polls=5)
    assert r[1][0]["device_id"] == by_instance[p2.instance_id]


def test_unmapped_joystick_uses_numbered_names_and_hat_directions(pads, sources, tmp_path):
    clock = SimClock()
    mapping = write_mapping(tmp_path, """\
        conditioning: {axis_deadzone: 0.1, curve: linear}
        bindings:
          - {button: button1, action: reset}
          - {button: hat0up, action: push, args: {direction: forward, force: 100}}
          - {stick: [axis0, axis1], action: lean}
        """)
    src = sources(mapping)
    pad = pads(controller=False, naxes=3, nbuttons=4, nhats=1)
    pad.attach()
    r = poll_until(src, clock, has_event("connected"))
    ev = next(e["data"] for e in r[2] if e["data"]["what"] == "connected")
    assert ev["layout"] == "joystick"
    pad.set_button(1, 1)
    pad.set_hat(0, (0, 1))
    r = poll_until(src, clock, lambda r: len(r[1]) >= 2, max_polls=5)
    assert sorted(a["name"] for a in r[1]) == ["push", "reset"]
    assert r[0][0]["hats"] == [0, 1]
    pad.set_axis(0, 0.55)  # per-axis deadzone 0.1 on plain axes
    r = poll_until(src, clock, has_action("lean"), max_polls=5)
    assert r[1][0]["args"]["x"] == pytest.approx((0.55 - 0.1) / 0.9, abs=1e-3)


def _virtual_joystick_guid() -> str:
    import pygame

    pad = VirtualPad(controller=False, naxes=4, nbuttons=10, nhats=1)
    pad.attach()
    try:
        from gambol.input.sdl import device_index_of

        return pygame.joystick.Joystick(device_index_of(pad.instance_id)).get_guid()
    finally:
        pad.detach()


CHILD = r"""
import json, os, sys
os.environ["SDL_VIDEODRIVER"] = "dummy"
from gambol.input import InputSource, VirtualPad
from gambol.input.testing import SimClock, poll_until, has_action, has_event
clock = SimClock()
pad = VirtualPad(controller=False, naxes=4, nbuttons=10, nhats=1)
src = InputSource(sys.argv[1] if len(sys.argv) > 1 else None, backends=("sdl",))
try:
    pad.attach()
    r = poll_until(src, clock, has_event("connected"))
    ev = [e["data"] for e in r[2] if e["data"]["what"] == "connected"][0]
    pad.set_button(2, 1)   # the custom mapping says a:b2
    r = poll_until(src, clock, has_action("select_pose"), max_polls=5)
    print(json.dumps({"event": ev, "actions": r[1]}))
finally:
    src.close(); pad.detach()
"""


def _run_child(args: list[str], env_extra: dict[str, str]) -> dict:
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", **env_extra}
    proc = subprocess.run([sys.executable, "-c", CHILD, *args], capture_output=True, text=True, timeout=60,
                          env=env, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_custom_pad_mapped_by_sdl_gamecontrollerconfig():
    guid = _virtual_joystick_guid()
    mapping = f"{guid},Gambol Custom Pad,a:b2,b:b3,leftx:a0,lefty:a1,start:b9,dpup:h0.1,platform:Linux,"
    out = _run_child([], {"SDL_GAMECONTROLLERCONFIG": mapping})
    assert out["event"]["layout"] == "controller" and out["event"]["device"] == "Gambol Custom Pad"
    assert [(a["name"], a["args"]) for a in out["actions"]] == [("select_pose", {"pose": "Punch"})]


def test_custom_pad_mapped_by_mapping_file(tmp_path):
    guid = _virtual_joystick_guid()
    mp = write_mapping(tmp_path, f"""\
        sdl:
          mappings: ["{guid},Mapped From File,a:b2,b:b3,leftx:a0,lefty:a1,platform:Linux,"]
        bindings:
          - {{button: a, action: select_pose, args: {{pose: Wave}}}}
        """)
    out = _run_child([str(mp)], {"SDL_GAMECONTROLLERCONFIG": ""})
    assert out["event"]["device"] == "Mapped From File"
    assert [(a["name"], a["args"]) for a in out["actions"]] == [("select_pose", {"pose": "Wave"})]


def test_tap_between_two_polls_is_not_lost(pads, sources):
    clock = SimClock()
    src = sources()
    pad = pads()
    connect(src, clock, pad)
    pad.set_button("a", 1)
    src.hub.pump()  # SDL sees the press ...
    pad.set_button("a", 0)
    src.hub.pump()  # ... and the release, before InputSource polls
    got = actions_until_quiet(src, clock, 2)
    assert [a["name"] for a in got] == ["select_pose"]


def test_pads_that_come_and_go_between_two_polls_are_resynced(pads, sources):
    """pygame loses a batch of events when a pad is plugged and unplugged between two pumps; the
    backend then re-reads the device list and states instead of missing pads."""
    clock = SimClock()
    src = sources()
    a, b = pads(), pads()
    a.attach()
    a.set_button("x", 1)
    a.detach()  # gone before any poll
    b.attach()
    b.set_button("y", 1)  # held when first seen
    r = src.poll(clock.tick())
    connected = [e["data"] for e in r[2] if e["data"]["what"] == "connected"]
    assert [c["sdl_instance_id"] for c in connected] == [b.instance_id]
    assert [(x["name"], x["device_id"]) for x in r[1]] == [("select_script", connected[0]["device_id"])]
    b.detach()
    r = poll_until(src, clock, has_event("disconnected"), max_polls=3)
    assert len(src.devices) == 1
