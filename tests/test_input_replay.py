"""Record and replay through the real SDL path (virtual pads), driven by a simulation clock."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from gambol.input import InputSource, Replay, SessionError, VirtualPad, load_session  # noqa: E402
from gambol.input.testing import DEMO_SESSION, SimClock  # noqa: E402


def run_replay(path, polls: int = 700, dt: float = 0.004) -> list[tuple]:
    """(time, action or event) for every output of a replay polled at a fixed simulation step."""
    src = InputSource(backends=("sdl",), replay=path)
    out: list[tuple] = []
    try:
        clock = SimClock(dt)
        src.poll(0.0)
        for _ in range(polls):
            t = clock.tick()
            _, actions, events = src.poll(t)
            out += [(t, a["name"], a["value"], tuple(sorted(a["args"].items())), a["device_id"]) for a in actions]
            out += [(t, "event", e["data"]["what"], e["data"].get("reconnect")) for e in events]
    finally:
        src.close()
    return out


def test_demo_session_replays_the_same_actions_twice():
    first = run_replay(DEMO_SESSION)
    second = run_replay(DEMO_SESSION)
    assert first == second
    names = [x[1] if x[1] != "event" else x[2] for x in first]
    # press a select button, toggle mode, move the right stick, unplug, replug, press again
    leans = [x for x in first if x[1] == "lean"]
    assert names[:3] == ["connected", "select_pose", "toggle_mode"]
    assert len(leans) >= 5 and leans[-1][2] == 0.0  # stick moves ... then one neutral
    assert all(a[2] < b[2] for a, b in zip(leans[:-2], leans[1:-1], strict=True))  # growing lean
    tail = [n for n in names if n != "lean"]
    assert tail == ["connected", "select_pose", "toggle_mode", "toggle_reactive", "disconnected", "connected",
                    "select_pose", "replay_done"]
    reconnect = [x for x in first if x[1] == "event" and x[2] == "connected"]
    assert [x[3] for x in reconnect] == [False, True]
    poses = [dict(x[3])["pose"] for x in first if x[1] == "select_pose"]
    assert poses == ["Punch", "Kick"]
    assert {x[4] for x in first if x[1] != "event"} == {0}  # same device id after the replug


def test_recording_a_live_pad_and_replaying_it_gives_the_same_actions(tmp_path):
    """Live pad -> InputSource(record=) -> file -> InputSource(replay=): same actions, same times."""
    path = tmp_path / "live.yaml"
    script = {0.02: ("attach",), 0.1: ("button", "x", 1), 0.14: ("button", "x", 0),
              0.2: ("stick", 0.7, -0.3), 0.3: ("stick", 0.0, 0.0), 0.4: ("button", "dpleft", 1),
              0.5: ("detach",), 0.6: ("attach",), 0.7: ("button", "y", 1)}
    pad = VirtualPad()
    src = InputSource(backends=("sdl",), record=path)
    live: list[tuple] = []
    try:
        clock = SimClock(0.01)
        src.poll(0.0)
        for _ in range(80):
            t = clock.tick()
            step = script.get(round(t, 2))
            if step:
                if step[0] == "attach":
                    pad.attach()
                elif step[0] == "detach":
                    pad.detach()
                elif step[0] == "button":
                    pad.set_button(step[1], step[2])
                else:
                    pad.set_stick("left", step[1], step[2])
            live += [(t, a["name"], a["value"], tuple(sorted(a["args"].items()))) for a in src.poll(t)[1]]
    finally:
        src.close()  # writes the recording
        pad.detach()
    devices, entries = load_session(path)
    assert devices[0]["layout"] == "controller"
    assert [e[2] for e in entries].count("plug") == 2 and [e[2] for e in entries].count("unplug") == 1
    replayed = [x[:4] for x in run_replay(path, polls=80, dt=0.01) if x[1] != "event"]
    assert [x[:2] for x in replayed] == [x[:2] for x in live]
    for a, b in zip(replayed, live, strict=True):
        assert a[2] == pytest.approx(b[2], abs=1e-3)
    assert [x[1] for x in live] == ["select_sequence", "steer", "steer", "push", "select_script"]


def test_msgpack_sessions_and_replay_driven_by_advance_to(tmp_path):
    devices, entries = load_session(DEMO_SESSION)
    from gambol.input.session import Recorder

    rec = Recorder()
    rec.devices = {d["id"]: d for d in devices}
    rec.entries = entries
    mp = rec.save(tmp_path / "demo.msgpack")
    assert load_session(mp) == (devices, entries)
    replay = Replay(mp)
    try:
        assert replay.advance_to(0.0) == 0
        assert replay.advance_to(0.25) == 2  # plug, press a
        assert replay.instance_ids and not replay.done
        n = 2
        t = 0.25
        while not replay.done:
            t += 0.004
            n += replay.advance_to(t)
        assert n == len(entries) and t < replay.duration + 0.1
    finally:
        replay.close()
    assert replay.instance_ids == set()


def test_replay_holds_back_a_change_undone_within_one_poll(tmp_path):
    path = tmp_path / "tap.yaml"
    path.write_text(
        "format: gambol-input-session\nversion: 1\n"
        "devices:\n- {id: 0, name: p, guid: g, layout: controller, axes: [leftx, lefty, rightx, righty, "
        "lefttrigger, righttrigger], buttons: [a, b], hats: 0}\n"
        "entries:\n- [0.0, 0, plug, 0, 0]\n- [0.1, 0, button, 0, 1]\n- [0.1, 0, button, 0, 0]\n"
        "- [0.1, 0, button, 1, 1]\n")
    out = run_replay(path, polls=40, dt=0.004)
    assert [(x[1], dict(x[3]).get("pose")) for x in out if x[1] == "select_pose"] == [("select_pose", "Punch"),
                                                                                     ("select_pose", "Kick")]


def test_bad_session_names_file_and_line(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("format: gambol-input-session\nversion: 1\ndevices:\n- {id: 0, axes: [leftx], buttons: [a]}\n"
                 "entries:\n- [0.0, 0, plug, 0, 0]\n- [0.1, 0, wiggle, 0, 1]\n")
    with pytest.raises(SessionError, match=rf"^{p}:7: unknown kind 'wiggle'"):
        load_session(p)
    p.write_text("format: gambol-input-session\nversion: 1\ndevices:\n- {id: 0, axes: [leftx], buttons: [a]}\n"
                 "entries:\n- [0.2, 0, plug, 0, 0]\n- [0.1, 0, button, 0, 1]\n")
    with pytest.raises(SessionError, match=rf"^{p}:7: time 0.1"):
        load_session(p)
