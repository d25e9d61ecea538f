"""Recording pad sessions and replaying them through a virtual SDL pad.

File (YAML, or msgpack when the name ends in .msgpack/.mpk)::

    format: gambol-input-session
    version: 1
    devices:            # one per recorded device id: the pad's layout
      - {id: 0, name: Xbox Controller, guid: ..., layout: controller, axes: [leftx, ...],
         buttons: [a, ...], hats: 0}
    entries:            # [time offset s, device id, kind, index, value]
      - [0.0, 0, plug, 0, 0]
      - [0.5, 0, button, 0, 1]          # buttons 0/1
      - [0.8, 0, axis, 2, 0.75]         # axes [-1, 1], triggers [0, 1]
      - [1.0, 0, hat, 0, [1, 0]]        # hats (x, y), y = +1 up
      - [2.0, 0, unplug, 0, 0]

Replay drives a VirtualPad, so the replayed input takes the whole SDL path (hot-plug events, SDL's
GameController mapping), then gambol's conditioning and mapping, like a real pad."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import msgpack
import yaml

from gambol import yamlio
from gambol.input.device import DeviceState
from gambol.input.names import CONTROLLER_AXES, CONTROLLER_BUTTONS
from gambol.input.virtual import VirtualPad

FORMAT = "gambol-input-session"
KINDS = ("plug", "unplug", "axis", "button", "hat")
MAX_HATS = 16  # hats a session device may have (SDL virtual pads: a handful at most)
SESSIONS_DIR = Path(__file__).resolve().parent.parent / "assets" / "input" / "sessions"


class SessionError(ValueError):
    """A session file is wrong; the message names file and line (YAML) or entry."""


def _is_msgpack(path: Path) -> bool:
    return path.suffix in (".msgpack", ".mpk")


class Recorder:
    """Collects device changes (before conditioning) as session entries."""

    def __init__(self) -> None:
        self.devices: dict[int, dict[str, Any]] = {}
        self.entries: list[list[Any]] = []
        self._snap: dict[int, tuple[list[float], list[int], list[tuple[int, int]]]] = {}

    def plug(self, t: float, device_id: int, state: DeviceState) -> None:
        self.devices.setdefault(device_id, {"id": device_id, **state.layout_header()})
        self.entries.append([round(t, 6), device_id, "plug", 0, 0])
        self._snap[device_id] = ([0.0] * len(state.axes), [0] * len(state.buttons), [(0, 0)] * len(state.hats))
        self.observe(t, device_id, state)

    def unplug(self, t: float, device_id: int) -> None:
        self.entries.append([round(t, 6), device_id, "unplug", 0, 0])
        self._snap.pop(device_id, None)

    def observe(self, t: float, device_id: int, state: DeviceState) -> None:
        snap = self._snap.get(device_id)
        if snap is None:
            return
        axes, buttons, hats = snap
        t = round(t, 6)
        for i, v in enumerate(state.axes):
            if v != axes[i]:
                self.entries.append([t, device_id, "axis", i, float(v)])
                axes[i] = v
        for i, v in enumerate(state.buttons):
            if i in state.taps and not v and not buttons[i]:  # pressed and released between polls
                self.entries.append([t, device_id, "button", i, 1])
                self.entries.append([t, device_id, "button", i, 0])
            elif v != buttons[i]:
                self.entries.append([t, device_id, "button", i, int(v)])
                buttons[i] = v
        for i, v in enumerate(state.hats):
            if tuple(v) != tuple(hats[i]):
                self.entries.append([t, device_id, "hat", i, [int(v[0]), int(v[1])]])
                hats[i] = tuple(v)

    def document(self) -> dict[str, Any]:
        return {"format": FORMAT, "version": 1, "devices": list(self.devices.values()), "entries": self.entries}

    def save(self, path: str | Path) -> Path:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        doc = self.document()
        if _is_msgpack(p):
            p.write_bytes(msgpack.packb(doc, use_bin_type=True))
        else:
            p.write_text("# gambol input session (see gambol/input/session.py)\n"
                         + yaml.safe_dump(doc, default_flow_style=None, sort_keys=False, width=120))
        return p


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _finite(v: Any) -> bool:
    """A number (not a bool) that is finite as a float: NaN, inf and an int too big for a float are not."""
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _names(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def load_session(path: str | Path) -> tuple[list[dict[str, Any]], list[list[Any]]]:
    """Read and validate a session file: (devices, entries sorted by time)."""
    p = Path(path)
    if _is_msgpack(p):
        try:
            doc = msgpack.unpackb(p.read_bytes(), raw=False)
        except (OSError, ValueError, msgpack.ExtraData) as exc:
            raise SessionError(f"{p}: cannot read session: {exc}") from None
    else:
        try:
            doc = yamlio.load(p)
        except yamlio.YamlError as exc:
            raise SessionError(str(exc)) from None

    def where(node: Any, key: Any = None, index: int | None = None) -> str:
        if isinstance(node, (yamlio.LineDict, yamlio.LineList)):
            return node.where(key if index is None else index)
        return f"{p}: entry {index}" if index is not None else str(p)

    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise SessionError(f"{where(doc, 'format')}: not a gambol input session (format: {FORMAT})")
    devices = doc.get("devices")
    entries = doc.get("entries")
    if not isinstance(devices, list) or not isinstance(entries, list):
        raise SessionError(f"{where(doc)}: a session needs devices: and entries: lists")
    layouts: dict[int, dict[str, Any]] = {}
    for i, d in enumerate(devices):
        ok = isinstance(d, dict) and _is_int(d.get("id")) and _names(d.get("axes")) \
            and _names(d.get("buttons")) and _is_int(d.get("hats", 0)) and 0 <= d.get("hats", 0) <= MAX_HATS
        if not ok:
            raise SessionError(f"{where(devices, index=i)}: a device needs id (an integer), axes and buttons "
                               f"(lists of names), hats (0 .. {MAX_HATS})")
        if d["id"] in layouts:
            raise SessionError(f"{where(devices, index=i)}: device id {d['id']} is given twice")
        layouts[d["id"]] = d
    last_t = -float("inf")
    out: list[list[Any]] = []
    for i, e in enumerate(entries):
        w = where(entries, index=i)
        if not (isinstance(e, list) and len(e) == 5):
            raise SessionError(f"{w}: an entry is [t, device, kind, index, value]")
        t, dev, kind, index, value = e
        if not _finite(t) or t < 0:
            raise SessionError(f"{w}: time {t!r} must be a finite number of seconds, 0 or more")
        if t < last_t:
            raise SessionError(f"{w}: time {t!r} is before the previous entry's ({last_t!r}): entries go in "
                               "time order")
        if dev not in layouts:
            raise SessionError(f"{w}: device {dev!r} is not in devices:")
        if kind not in KINDS:
            raise SessionError(f"{w}: unknown kind {kind!r} ({', '.join(KINDS)})")
        size = {"axis": len(layouts[dev]["axes"]), "button": len(layouts[dev]["buttons"]),
                "hat": layouts[dev].get("hats", 0)}.get(kind, 1)
        if not isinstance(index, int) or not 0 <= index < size:
            raise SessionError(f"{w}: {kind} index {index!r} out of range for device {dev}")
        if kind == "hat" and not (isinstance(value, list) and len(value) == 2
                                  and all(_is_int(v) and -1 <= v <= 1 for v in value)):
            raise SessionError(f"{w}: a hat value is [x, y], each -1, 0 or 1 (got {value!r})")
        if kind == "axis" and not _finite(value):
            raise SessionError(f"{w}: axis value {value!r} must be a finite number (sticks -1 .. 1, "
                               "triggers 0 .. 1)")
        if kind == "button" and not (isinstance(value, bool) or (_finite(value) and value in (0, 1))):
            raise SessionError(f"{w}: button value {value!r} must be 0 (released) or 1 (pressed)")
        last_t = float(t)
        out.append([float(t), dev, kind, index, value])
    return [yamlio.plain(d) for d in devices], out


class _ReplayPad:
    """A recorded device played on a virtual pad: recorded index -> virtual pad index."""

    def __init__(self, layout: dict[str, Any]):
        axes, buttons, nhats = layout["axes"], layout["buttons"], layout.get("hats", 0)
        standard = set(axes) <= set(CONTROLLER_AXES) and set(buttons) <= set(CONTROLLER_BUTTONS)
        if standard:
            self.pad = VirtualPad(controller=True, nhats=nhats)
            self.axis_map = [CONTROLLER_AXES.index(a) for a in axes]
            self.button_map = [CONTROLLER_BUTTONS.index(b) for b in buttons]
        else:
            self.pad = VirtualPad(controller=False, naxes=len(axes), nbuttons=len(buttons), nhats=nhats)
            self.axis_map = list(range(len(axes)))
            self.button_map = list(range(len(buttons)))

    def apply(self, kind: str, index: int, value: Any) -> None:
        pad = self.pad
        if kind == "plug":
            pad.attach()
        elif kind == "unplug":
            pad.detach()
        elif not pad.attached:
            return
        elif kind == "axis":
            pad.set_axis(self.axis_map[index], float(value))
        elif kind == "button":
            pad.set_button(self.button_map[index], bool(value))
        elif kind == "hat":
            pad.set_hat(index, value)


class Replay:
    """Plays a session on virtual pads as a clock you drive advances: ``advance_to(t)`` applies every
    entry up to session time ``t`` (wall time, or simulation time for lockstep determinism).

    SDL only reports a virtual pad's state as of each event pump, so a change that would be undone
    before the next pump (a tap recorded within one poll) is held back to the next ``advance_to``:
    every recorded press is seen, in order, at most one poll late."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.devices, self.entries = load_session(self.path)
        self._pads = {d["id"]: _ReplayPad(d) for d in self.devices}
        self._next = 0
        self.time = 0.0

    @property
    def done(self) -> bool:
        return self._next >= len(self.entries)

    @property
    def duration(self) -> float:
        return self.entries[-1][0] if self.entries else 0.0

    @property
    def instance_ids(self) -> set[int]:
        """SDL instance ids of the attached replay pads."""
        return {rp.pad.instance_id for rp in self._pads.values() if rp.pad.attached}  # type: ignore[misc]

    def owns(self, instance_id: int) -> bool:
        return any(rp.pad.attached and rp.pad.instance_id == instance_id for rp in self._pads.values())

    def advance_to(self, t: float) -> int:
        """Apply the entries due by ``t``; returns how many were applied."""
        self.time = t
        touched: set[tuple[int, str, int]] = set()
        n = 0
        entries = self.entries
        while self._next < len(entries):
            et, dev, kind, index, value = entries[self._next]
            if et > t:
                break
            element = (dev, "plug" if kind in ("plug", "unplug") else kind, index)
            if element in touched:
                break  # this element already changed since the last pump: wait for the next one
            touched.add(element)
            self._pads[dev].apply(kind, index, value)
            self._next += 1
            n += 1
        return n

    def rewind(self) -> None:
        self.close()
        self._next = 0
        self.time = 0.0

    def close(self) -> None:
        for rp in self._pads.values():
            rp.pad.detach()
