"""Hostile pad session files: every bad number is refused at load, naming file:line (YAML) or the entry
(msgpack), before anything reaches the virtual pad (a NaN axis used to read as full deflection)."""

from __future__ import annotations

import os

import msgpack
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from gambol.input import SessionError, load_session  # noqa: E402
from gambol.input.inputnode import InputNode  # noqa: E402

DEVICE = ("- {id: 0, name: p, guid: g, layout: controller, axes: [leftx, lefty, rightx, righty, lefttrigger, "
          "righttrigger], buttons: [a, b], hats: 1}\n")


def session(entry: str, device: str = DEVICE) -> str:
    """A session whose third entry (line 8) is ``entry``."""
    return ("format: gambol-input-session\nversion: 1\ndevices:\n" + device +
            "entries:\n- [0.0, 0, plug, 0, 0]\n- [0.1, 0, button, 0, 1]\n" + entry + "\n- [2.0, 0, unplug, 0, 0]\n")


BAD_ENTRIES = {
    "axis nan": ("- [0.5, 0, axis, 2, .nan]", "axis value nan"),
    "axis inf": ("- [0.5, 0, axis, 2, .inf]", "axis value inf"),
    "axis -inf": ("- [0.5, 0, axis, 2, -.inf]", "axis value -inf"),
    "axis huge int": ("- [0.5, 0, axis, 2, " + "9" * 400 + "]", "axis value 9999"),
    "axis bool": ("- [0.5, 0, axis, 2, true]", "axis value True"),
    "button nan": ("- [0.5, 0, button, 1, .nan]", "button value nan"),
    "button 2": ("- [0.5, 0, button, 1, 2]", "button value 2"),
    "hat nan": ("- [0.5, 0, hat, 0, [.nan, 0]]", r"a hat value is \[x, y\]"),
    "hat 5": ("- [0.5, 0, hat, 0, [5, 0]]", r"a hat value is \[x, y\]"),
    "hat str": ("- [0.5, 0, hat, 0, [up, 0]]", r"a hat value is \[x, y\]"),
    "time nan": ("- [.nan, 0, axis, 2, 0.5]", "time nan"),
    "time inf": ("- [.inf, 0, axis, 2, 0.5]", "time inf"),
    "time huge int": ("- [" + "9" * 400 + ", 0, axis, 2, 0.5]", "time 9999"),
    "time negative": ("- [-0.5, 0, axis, 2, 0.5]", "time -0.5"),
    "time backwards": ("- [0.05, 0, axis, 2, 0.5]", r"time 0.05 is before the previous entry's \(0.1\)"),
    "time bool": ("- [true, 0, axis, 2, 0.5]", "time True"),
}


@pytest.mark.parametrize("name", list(BAD_ENTRIES))
def test_a_bad_number_is_refused_at_its_line(tmp_path, name: str) -> None:
    entry, message = BAD_ENTRIES[name]
    p = tmp_path / "bad.yaml"
    p.write_text(session(entry))
    with pytest.raises(SessionError, match=rf"^{p}:8: {message}"):
        load_session(p)


def test_a_negative_first_time_is_refused_too(tmp_path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("format: gambol-input-session\nversion: 1\ndevices:\n" + DEVICE
                 + "entries:\n- [-1.0, 0, plug, 0, 0]\n")
    with pytest.raises(SessionError, match=rf"^{p}:6: time -1.0 must be a finite number"):
        load_session(p)


BAD_DEVICES = {
    "negative hats": DEVICE.replace("hats: 1", "hats: -1"),
    "too many hats": DEVICE.replace("hats: 1", "hats: 100000"),
    "bool id": DEVICE.replace("id: 0", "id: false"),
    "axis not a name": DEVICE.replace("[leftx,", "[[leftx],"),
}


@pytest.mark.parametrize("name", list(BAD_DEVICES))
def test_a_bad_device_is_refused_at_its_line(tmp_path, name: str) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(session("- [0.5, 0, axis, 2, 0.5]", BAD_DEVICES[name]))
    with pytest.raises(SessionError, match=rf"^{p}:4: a device needs id"):
        load_session(p)


def test_a_device_id_given_twice_is_refused(tmp_path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(session("- [0.5, 0, axis, 2, 0.5]", DEVICE + DEVICE))
    with pytest.raises(SessionError, match=rf"^{p}:5: device id 0 is given twice"):
        load_session(p)


def test_good_values_still_load(tmp_path) -> None:
    p = tmp_path / "good.yaml"
    p.write_text(session("- [0.5, 0, axis, 2, -1.0]\n- [0.5, 0, axis, 4, 1]\n- [0.6, 0, hat, 0, [-1, 1]]\n"
                         "- [0.7, 0, button, 1, 0]\n- [0.7, 0, button, 1, true]"))
    _devices, entries = load_session(p)
    assert [e[2] for e in entries] == ["plug", "button", "axis", "axis", "hat", "button", "button", "unplug"]


def test_msgpack_sessions_name_the_entry(tmp_path) -> None:
    doc = {"format": "gambol-input-session", "version": 1,
           "devices": [{"id": 0, "axes": ["leftx", "lefty"], "buttons": ["a"], "hats": 0}],
           "entries": [[0.0, 0, "plug", 0, 0], [0.5, 0, "axis", 1, float("nan")]]}
    p = tmp_path / "bad.msgpack"
    p.write_bytes(msgpack.packb(doc, use_bin_type=True))
    with pytest.raises(SessionError, match=rf"^{p}: entry 1: axis value nan"):
        load_session(p)
    doc["entries"][1] = [float("-inf"), 0, "axis", 1, 0.5]
    p.write_bytes(msgpack.packb(doc, use_bin_type=True))
    with pytest.raises(SessionError, match=rf"^{p}: entry 1: time -inf"):
        load_session(p)


def test_the_input_node_refuses_a_nan_session_naming_file_and_line(tmp_path) -> None:
    p = tmp_path / "nan.yaml"
    p.write_text(session("- [0.5, 0, axis, 2, .nan]"))
    node = InputNode({"id": "input", "headless": True,
                      "params": {"replay": str(p), "backends": ["sdl"], "window": "never"}})
    node.configure()
    assert node.source is None
    assert node.config_error == f"SessionError: {p}:8: axis value nan must be a finite number " \
                                "(sticks -1 .. 1, triggers 0 .. 1)"
