"""Mapping files (validation with file:line), conditioning maths and the mapping engine, without SDL."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest

from gambol.input.conditioning import Conditioner, ConditioningConfig, Curve, axis_deadzone, radial_deadzone
from gambol.input.device import DeviceState
from gambol.input.mapping import DEFAULT_MAPPING, MappingEngine, MappingError, load_mapping
from gambol.input.names import ACTIONS


def write(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "mapping.yaml"
    p.write_text(textwrap.dedent(body))
    return p


def error_of(tmp_path: Path, body: str) -> str:
    p = write(tmp_path, body)
    with pytest.raises(MappingError) as exc:
        load_mapping(p)
    return str(exc.value)


def test_default_mapping_loads_and_covers_every_action():
    m = load_mapping()
    assert m.path == str(DEFAULT_MAPPING)
    assert {b.action for b in m.bindings} == set(ACTIONS)
    assert m.keyboard.buttons["a"] == ["space"]


def test_unknown_action_names_file_and_line(tmp_path):
    msg = error_of(tmp_path, """\
        bindings:
          - {button: a, action: select_pose, args: {pose: Punch}}
          - button: b
            action: fly_away
        """)
    assert msg.startswith(f"{tmp_path / 'mapping.yaml'}:4:")
    assert "unknown action 'fly_away'" in msg


def test_unknown_button_names_file_and_line(tmp_path):
    msg = error_of(tmp_path, """\
        # comment
        bindings:
          - {button: a, action: reset}
          - {button: zz_top, action: reset}
        """)
    assert msg.startswith(f"{tmp_path / 'mapping.yaml'}:4:") and "unknown button 'zz_top'" in msg


@pytest.mark.parametrize("body, line, text", [
    ("bindings:\n  - {stick: middle, action: lean}\n", 2, "unknown stick 'middle'"),
    ("bindings:\n  - {stick: [leftx, nope], action: lean}\n", 2, "unknown axis 'nope'"),
    ("bindings:\n  - {button: a, action: lean}\n", 2, "lean needs a stick"),
    ("bindings:\n  - {stick: left, action: reset}\n", 2, "reset needs a button"),
    ("bindings:\n  - button: a\n    action: select_pose\n", 2, "needs argument 'pose'"),
    ("bindings:\n  - button: a\n    action: select_pose\n    args: {pose: P, speed: 3}\n", 4, "no argument 'speed'"),
    ("bindings:\n  - {button: a, action: push, args: {direction: sideways, force: 5}}\n", 2, "unknown direction"),
    ("bindings:\n  - {button: a, mode: sometimes, action: reset}\n", 2, "unknown mode 'sometimes'"),
    ("bindings:\n  - {button: a, action: reset, colour: red}\n", 2, "unknown binding key 'colour'"),
    ("bindings:\n  - {button: a, while: nothing, action: reset}\n", 2, "unknown button 'nothing'"),
    ("bindings:\n  - {button: a, action: reset, repeat: true, mode: hold}\n", 2, "repeat needs mode: press"),
    ("bindings: []\nconditioning:\n  stick_deadzone: 1.5\n", 3, "stick_deadzone must be <= 0.95"),
    ("bindings: []\nconditioning:\n  curve: {type: expo, k: 2}\n", 3, "k must be <= 1.0"),
    ("bindings: []\nkeyboard:\n  buttons:\n    a: notakey\n", 4, "unknown key name 'notakey'"),
    ("bindings: []\nkeyboard:\n  axes:\n    leftx: [a]\n", 4, "[negative_key, positive_key]"),
    ("bindings: []\nextras: 1\n", 2, "unknown top-level key 'extras'"),
    ("bindings:\n  - {button: a, action: reset\n", 3, ""),  # YAML syntax error: line from PyYAML
])
def test_bad_mappings_fail_with_line(tmp_path, body, line, text):
    msg = error_of(tmp_path, body)
    assert msg.startswith(f"{tmp_path / 'mapping.yaml'}:{line}:"), msg
    assert text in msg


def test_radial_deadzone_and_curves():
    assert radial_deadzone(0.1, 0.1, 0.2) == (0.0, 0.0)  # |r| 0.141 inside
    x, y = radial_deadzone(0.6, 0.0, 0.2)
    assert x == pytest.approx(0.5) and y == 0.0
    x, y = radial_deadzone(1.0, 1.0, 0.2)  # a square gate's corner: magnitude capped at 1
    assert math.hypot(x, y) == pytest.approx(1.0) and x == pytest.approx(y)
    expo = Curve("expo", 0.5)
    assert expo(0.0) == 0.0 and expo(1.0) == pytest.approx(1.0)
    assert expo(0.5) == pytest.approx(0.5 * 0.5 + 0.5 * 0.125)
    assert all(expo(a / 100) < expo((a + 1) / 100) for a in range(100))  # monotonic
    assert axis_deadzone(-0.04, 0.05) == 0.0 and axis_deadzone(-0.525, 0.05) == pytest.approx(-0.5)


def _pad_state() -> DeviceState:
    return DeviceState.controller(1, "sdl", "pad", "guid")


def test_conditioner_triggers_edges_and_sticky():
    cond = Conditioner(ConditioningConfig(trigger_deadzone=0.1, sticky=frozenset({"x"})))
    st = _pad_state()
    st.set_axis(4, 0.05)  # lefttrigger inside its deadzone
    st.set_axis(5, 0.55)
    st.set_button(0, 1)
    c = cond.condition(0, st)
    assert c.axis["lefttrigger"] == 0.0 and c.axis["righttrigger"] == pytest.approx(0.5)
    assert c.pressed == {"a"} and c.released == set()
    st.set_button(0, 0)
    st.set_button(2, 1)  # sticky x: down
    c = cond.condition(0, st)
    assert c.released == {"a"} and c.pressed == {"x"}
    st.set_button(2, 0)
    c = cond.condition(0, st)
    assert c.digital["x"] == 1 and not c.pressed and not c.released
    st.set_button(2, 1)
    c = cond.condition(0, st)
    assert c.digital["x"] == 0 and c.released == {"x"}


def test_conditioner_sees_a_tap_between_polls():
    cond = Conditioner()
    st = _pad_state()
    cond.condition(0, st)
    st.set_button(1, 1)
    st.set_button(1, 0)  # both before the next poll
    c = cond.condition(0, st)
    assert c.pressed == {"b"} and c.released == {"b"}
    c = cond.condition(0, st)
    assert not c.pressed and not c.released


def test_engine_repeat_and_refresh(tmp_path):
    mapping = load_mapping(write(tmp_path, """\
        conditioning: {stick_deadzone: 0.0, curve: linear}
        defaults: {epsilon: 0.05}
        bindings:
          - {button: dpup, action: push, args: {direction: up, force: 10}, repeat: {delay: 0.5, rate: 4}}
          - {stick: right, action: lean, refresh: 0.3}
        """))
    engine = MappingEngine(mapping)
    cond = Conditioner(mapping.conditioning)
    st = _pad_state()
    times: list[float] = []
    leans: list[float] = []
    st.set_button(11, 1)  # dpup held from t = 0 to t = 1.6
    st.set_axis(2, 0.5)  # right stick held at x = 0.5
    for k in range(0, 201):
        t = k * 0.01
        if k == 160:
            st.set_button(11, 0)
        for a in engine.step(0, cond.condition(0, st), t):
            (times if a["name"] == "push" else leans).append(round(t, 2))
    # press at 0, repeats from 0.5 every 0.25 s while held (1.6 s)
    assert times == [0.0, 0.5, 0.75, 1.0, 1.25, 1.5]
    # first publish, then every 0.3 s while held
    assert leans == [0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8]
    assert engine.wants_time(0)


def test_engine_modifier_switch_sends_neutral_to_the_inactive_binding(tmp_path):
    mapping = load_mapping(write(tmp_path, """\
        conditioning: {stick_deadzone: 0.0, curve: linear}
        bindings:
          - {stick: right, action: lean}
          - {stick: right, while: lefttrigger, action: ik_target, args: {hand: left}}
        """))
    engine, cond, st = MappingEngine(mapping), Conditioner(mapping.conditioning), _pad_state()
    st.set_axis(2, 0.5)
    assert [a["name"] for a in engine.step(0, cond.condition(0, st), 0.0)] == ["lean"]
    st.set_axis(4, 1.0)  # hold the left trigger: the stick now moves the left hand's IK target
    got = engine.step(0, cond.condition(0, st), 0.01)
    assert [(a["name"], a["value"]) for a in got] == [("lean", 0.0), ("ik_target", 0.5)]
    assert got[1]["args"] == {"hand": "left", "x": 0.5, "y": 0.0}
