"""The input node and the director in a real lockstep graph, driven by a replayed pad session through
the virtual SDL joystick: selections, the interactive/autonomous toggle, a stick moving an IK target,
unplug/replug, and bit-identical state streams for identical replays."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

from gambol.input.names import CONTROLLER_AXES, CONTROLLER_BUTTONS

pytestmark = pytest.mark.skipif(os.environ.get("SDL_VIDEODRIVER") not in (None, "dummy"),
                                reason="needs SDL's dummy video driver")

TICK = 1.0 / 200.0  # control period of the test graph
DURATION = 3.0

# (session time s, kind, name, value): what a person does with the pad
SCRIPT = [
    (0.00, "plug", None, None),
    (0.20, "button", "a", 1), (0.26, "button", "a", 0),                 # select_pose Punch
    (0.50, "axis", "lefttrigger", 1.0),                                   # hold: right stick = left hand IK
    (0.55, "axis", "righty", -1.0),                                       # stick up: the target rises
    (1.05, "axis", "righty", 0.0),
    (1.10, "axis", "lefttrigger", 0.0),
    (1.60, "button", "start", 1), (1.66, "button", "start", 0),         # toggle_mode -> autonomous
    (1.75, "button", "b", 1), (1.80, "button", "b", 0),                 # select_pose Kick: ignored
    (1.90, "button", "start", 1), (1.96, "button", "start", 0),         # -> interactive
    (2.00, "axis", "rightx", 0.8),                                        # lean right, held ...
    (2.20, "unplug", None, None),                                         # ... while the pad goes away
    (2.50, "plug", None, None),
    (2.70, "button", "b", 1), (2.76, "button", "b", 0),                 # select_pose Kick
]

GRAPH = """\
name: replay_test
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand, control_rate: 200, physics_rate: 1000, seed: 0}}
  - id: input
    node: input
    params: {{backends: [sdl], {replay}}}
  - id: director
    node: director
    params: {{autonomous: {{script: DunkController}}}}
"""


def write_session(path: Path, script=SCRIPT) -> Path:
    """A session file in the recorder's format (gambol/input/session.py), from named pad actions."""
    entries = []
    for t, kind, name, value in script:
        if kind in ("plug", "unplug"):
            entries.append([t, 0, kind, 0, 0])
        elif kind == "button":
            entries.append([t, 0, "button", CONTROLLER_BUTTONS.index(name), int(value)])
        else:
            entries.append([t, 0, "axis", CONTROLLER_AXES.index(name), float(value)])
    doc = {"format": "gambol-input-session", "version": 1,
           "devices": [{"id": 0, "name": "Test Pad", "guid": "", "layout": "controller",
                        "axes": list(CONTROLLER_AXES), "buttons": list(CONTROLLER_BUTTONS), "hats": 0}],
           "entries": entries}
    path.write_text(yaml.safe_dump(doc, default_flow_style=None, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same replay twice in lockstep, and once without a pad (what the input changes)."""
    from tests.conftest import Launched, tempfile_short

    d = tmp_path_factory.mktemp("replay")
    session = write_session(d / "session.yaml")
    base = Path(tempfile_short())
    out = {}
    recorded = d / "recorded.yaml"
    for name, replay in (("a", f"replay: {session}, record: {recorded}"), ("b", f"replay: {session}"),
                         ("none", "raw_period: 0.1")):
        launch_file = d / f"graph_{name}.yaml"
        launch_file.write_text(GRAPH.format(replay=replay))
        run = Launched([str(launch_file), "--headless", "--lockstep", "--duration", str(DURATION)], base / name,
                       env={"SDL_VIDEODRIVER": "dummy"})
        try:
            rc = run.wait(120)
            assert rc == 0, run.output(tail=True)
            out[name] = run.report()
            assert not run.leftover()
        finally:
            run.stop()
    out["recorded"] = recorded
    return out


def _events(rep, kind, **match):
    return [e for e in rep["events"] if e["kind"] == kind and all(e.get(k) == v for k, v in match.items())]


def _one(rep, kind, **match):
    found = _events(rep, kind, **match)
    assert len(found) == 1, (kind, match, found, [e for e in rep["events"] if e["kind"] in ("controller", "input")])
    return found[0]


def test_button_selects_a_pose_and_the_sim_applies_it(runs):
    rep = runs["a"]
    sel = _one(rep, "controller", what="select_pose", name="Punch")
    # polled in the tick of the press, applied by the director in the next one
    assert 0.20 <= sel["t"] <= 0.20 + 2 * TICK + 1e-9, sel
    assert sel["mode"] == "interactive"
    applied = [e for e in _events(rep, "pose", pose="Punch") if e.get("layer") == "interactive"]
    assert applied and applied[0]["by"] == "director" and applied[0]["t"] >= sel["t"]


def test_toggle_switches_autonomous_and_back_ignoring_selections(runs):
    rep = runs["a"]
    modes = [(round(e["t"], 3), e["name"]) for e in _events(rep, "controller", what="mode")]
    assert [m for _, m in modes] == ["interactive", "autonomous", "interactive"], modes
    t_auto, t_back = modes[1][0], modes[2][0]
    assert 1.60 <= t_auto <= 1.60 + 2 * TICK + 1e-9 and 1.90 <= t_back <= 1.90 + 2 * TICK + 1e-9
    auto = _one(rep, "controller", what="autonomous")
    assert auto["script"] == "DunkController" and auto["t"] == pytest.approx(t_auto)
    ignored = _one(rep, "controller", what="ignored", name="select_pose")
    assert t_auto < ignored["t"] < t_back and ignored["mode"] == "autonomous"
    # the ignored Kick never reached the sim; the one after replugging did
    kicks = [e["t"] for e in _events(rep, "pose", pose="Kick")]
    assert kicks and all(t > 2.6 for t in kicks), kicks


def test_stick_moves_the_ik_target_and_the_hand_follows(runs):
    rep = runs["a"]
    on = _one(rep, "controller", what="ik_target", on=True)
    assert on["name"] == "left_hand" and 0.55 <= on["t"] <= 0.60
    ik = rep["node_reports"]["director"]["ik"]["left"]
    start, target, hand = ik["start"], ik["target"], ik["hand"]
    # 0.5 s of full stick at 0.4 m/s: the target rose ~0.2 m; the simulated hand went with it
    assert target[2] - start[2] == pytest.approx(0.2, abs=0.02)
    assert hand[2] - start[2] > 0.15, ik
    assert ik["tracking_error"] < 0.05, ik


def test_unplug_gives_neutral_input_and_an_event_replug_resumes(runs):
    rep = runs["a"]
    gone = _one(rep, "input", what="disconnected")
    assert 2.20 <= gone["t"] <= 2.20 + TICK + 1e-9 and gone["device_id"] == 0
    lean_on = _one(rep, "controller", what="lean", on=True)
    lean_off = _one(rep, "controller", what="lean", on=False)
    assert lean_on["t"] < gone["t"]
    # the neutral stick action comes out of the very poll that saw the removal; the director acts a tick later
    assert gone["t"] <= lean_off["t"] <= gone["t"] + TICK + 1e-9, (gone, lean_off)
    back = [e for e in _events(rep, "input", what="connected") if e.get("reconnect")]
    assert len(back) == 1 and back[0]["device_id"] == 0 and 2.50 <= back[0]["t"] <= 2.50 + TICK + 1e-9
    kick = _one(rep, "controller", what="select_pose", name="Kick")
    assert kick["t"] > back[0]["t"]
    counts = rep["node_reports"]["input"]["input_events"]
    assert counts["connected"] == 2 and counts["disconnected"] == 1


def test_same_replay_in_lockstep_gives_identical_state_streams(runs):
    a, b, none = runs["a"]["measurements"], runs["b"]["measurements"], runs["none"]["measurements"]
    assert a["ticks"] == b["ticks"] == round(DURATION / TICK)
    assert a["state_hash"] == b["state_hash"]
    # the hash sees the pad: without it the character does something else
    assert none["state_hash"] != a["state_hash"]

    def trace(rep):
        return [(e["t"], e["kind"], e.get("what"), e.get("name")) for e in rep["events"]
                if e["kind"] in ("controller", "pose", "input") and e.get("what") != "no_pad"]

    assert trace(runs["a"]) == trace(runs["b"])
    assert runs["a"]["bodies"] == runs["b"]["bodies"]


def test_the_node_records_the_pad_session_it_saw(runs):
    from gambol.input import load_session

    assert runs["a"]["node_reports"]["input"]["recorded"] == str(runs["recorded"].resolve())
    _devices, entries = load_session(runs["recorded"])
    kinds = [(e[2], e[3], e[4]) for e in entries]
    a = CONTROLLER_BUTTONS.index("a")
    press = [e[0] for e in entries if e[2:] == ["button", a, 1]]
    assert len(press) == 1 and press[0] == pytest.approx(0.20, abs=TICK + 1e-9)
    assert [k for k in kinds if k[0] in ("plug", "unplug")] == [("plug", 0, 0), ("unplug", 0, 0), ("plug", 0, 0)]
    unplug = [e[0] for e in entries if e[2] == "unplug"][0]
    assert unplug == pytest.approx(2.20, abs=TICK + 1e-9)
