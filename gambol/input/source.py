"""InputSource: the loop API the input node calls. One ``poll(now)`` pumps every backend, conditions
each device, maps it to actions and reports connection events."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gambol.input.conditioning import Conditioned, Conditioner, Curve
from gambol.input.device import DeviceState
from gambol.input.mapping import Mapping, MappingEngine, load_mapping
from gambol.input.session import Recorder, Replay

BACKENDS = ("sdl", "hid", "keyboard")


@dataclass
class _Slot:
    """A device id as gambol reports it: stable while plugged in, and given back to the same pad
    (same backend, GUID and name) when it is plugged in again."""

    id: int
    backend: str
    guid: str
    name: str
    state: DeviceState
    connected: bool = True
    seen_version: int = -1
    last_cond: Conditioned | None = None
    steady: Conditioned | None = None
    last_raw_t: float = -float("inf")
    last_raw: tuple[list[float], list[int], list[int]] | None = None
    info: dict[str, Any] = field(default_factory=dict)
    pad: int | None = None      # plug order among pads (0 = the first pad plugged in); None for a keyboard


def _input_event(now: float, what: str, **data: Any) -> dict:
    return {"event": "input", "t": now, "data": {"what": what, **data}}


class InputSource:
    """Gamepads (SDL, hot-plug), raw HID pads, keyboard, and replayed sessions, mapped to actions.

    ``poll(now)`` returns ``(raw, actions, events)``:

    * raw: InputRaw message fields per device whose conditioned state changed (axes beyond
      ``raw_epsilon``, any button or hat, connection) or every ``raw_period`` seconds (0: only on
      change); ``hats`` flattened to x, y pairs; ``names`` = axis names then button names;
    * actions: Action message fields ``{name, value, args, device_id}``;
    * events: ``{"event": "input", "t": now, "data": {"what": ..., ...}}`` with what one of
      connected, disconnected, no_device, open_failed, hid_garbage, handed_to_sdl,
      backend_unavailable, replay_done.

    Parameters: ``mapping_path`` (None: the shipped default.yaml); ``backends`` any of sdl, hid,
    keyboard; ``replay`` a session file played on virtual SDL pads, clocked by ``poll(now)``
    (session time = now - first poll's now); ``record`` a session file written at ``close()``;
    ``deadzone`` / ``trigger_deadzone`` / ``curve`` (+ ``expo``) override the mapping's
    conditioning; ``hid_layouts`` report layout files (None: the shipped ones); ``hid_scan_period``
    seconds between HID enumerations; ``raw_period`` / ``raw_epsilon`` control raw messages;
    ``terminal`` True = read keys from stdin, an int = from that fd, False = no terminal.

    A pad that goes away yields, in the same poll, a raw message with ``connected: false`` and
    neutral values, the neutral/release actions of whatever it held, and a ``disconnected`` event.
    """

    def __init__(self, mapping_path: str | Path | None = None, backends: tuple[str, ...] | list[str] = BACKENDS,
                 replay: str | Path | None = None, record: str | Path | None = None, *,
                 deadzone: float | None = None, trigger_deadzone: float | None = None,
                 curve: str | Curve | None = None, expo: float = 0.3,
                 hid_layouts: list[str | Path] | None = None, hid_scan_period: float = 2.0,
                 hid_module: Any = None, raw_period: float = 0.1, raw_epsilon: float = 0.002,
                 terminal: int | bool | None = False, terminal_hold: float = 0.5, pad: int | None = None):
        """``pad``: read only that pad, by plug order (0 = the first pad plugged in; a pad unplugged and
        plugged in again keeps its number): one source per character, each with its own pad (docs/multi.md).
        The others' devices (and the keyboard) are still reported as events but give no actions or raw."""
        self.pad = pad
        self._pads = 0
        unknown = [b for b in backends if b not in BACKENDS]
        if unknown:
            raise ValueError(f"unknown input backend(s) {unknown} (known: {', '.join(BACKENDS)})")
        self.mapping: Mapping = load_mapping(mapping_path)
        cfg = self.mapping.conditioning
        overrides: dict[str, Any] = {}
        if deadzone is not None:
            overrides["stick_deadzone"] = deadzone
        if trigger_deadzone is not None:
            overrides["trigger_deadzone"] = trigger_deadzone
        if curve is not None:
            overrides["curve"] = curve if isinstance(curve, Curve) else Curve(curve, expo if curve == "expo" else 0.0)
        if overrides:
            cfg = dataclasses.replace(cfg, **overrides)
        self.conditioner = Conditioner(cfg)
        self.engine = MappingEngine(self.mapping)
        self.raw_period = raw_period
        self.raw_epsilon = raw_epsilon
        self._timed = self.mapping.timed
        self._slots: dict[int, _Slot] = {}
        self._by_state: dict[int, _Slot] = {}
        self._t0: float | None = None
        self._pending_events: list[dict] = []
        self._garbage_reported = 0
        self._garbage_next = -float("inf")
        self._replay_done_sent = False
        self.polls = 0

        self.replay = Replay(replay) if replay is not None else None
        if self.replay is not None and "sdl" not in backends:
            raise ValueError("replay drives a virtual SDL pad: it needs the sdl backend")
        self.recorder = Recorder() if record is not None else None
        self.record_path = Path(record) if record is not None else None

        self.hub = None
        self.sdl = None
        self.keyboard = None
        self.hid = None
        try:
            if "sdl" in backends or "keyboard" in backends:
                from gambol.input.sdl import SdlHub, add_controller_mapping, add_controller_mapping_file

                self.hub = SdlHub.get()
                for mapping, where in self.mapping.sdl_mappings:
                    add_controller_mapping(mapping, where)
                for path, where in self.mapping.sdl_mapping_files:
                    add_controller_mapping_file(path, where)
            if "sdl" in backends:
                from gambol.input.sdl_backend import SdlBackend

                replay_obj = self.replay
                label = (lambda iid: "replay" if replay_obj.owns(iid) else "sdl") if replay_obj else None
                self.sdl = SdlBackend(self.hub, label)
            if "keyboard" in backends:
                from gambol.input.keyboard import KeyboardBackend

                # the terminal is opt-in: a graph launched from a shell shares its stdin
                fd = None
                if terminal is True:
                    import sys

                    fd = sys.stdin.fileno()
                elif terminal is not None and terminal is not False:
                    fd = int(terminal)
                self.keyboard = KeyboardBackend(self.mapping.keyboard, self.hub, fd, terminal_hold)
            if "hid" in backends:
                self._start_hid(hid_layouts, hid_scan_period, hid_module)
        except BaseException:
            self.close()
            raise

    def _start_hid(self, layouts: list[str | Path] | None, scan_period: float, hid_module: Any) -> None:
        from gambol.input.hid_backend import HidBackend, default_hid_layouts, load_hid_layout

        paths = default_hid_layouts() if layouts is None else [Path(p) for p in layouts]
        loaded = [load_hid_layout(p) for p in paths]
        try:
            self.hid = HidBackend(loaded, scan_period, hid_module)
        except ImportError as exc:
            self._pending_events.append(_input_event(0.0, "backend_unavailable", backend="hid", error=str(exc)))

    # -- devices --------------------------------------------------------------------------------
    @property
    def devices(self) -> list[dict[str, Any]]:
        return [{"device_id": s.id, "device": s.name, "backend": s.backend, "guid": s.guid,
                 "connected": s.connected, "layout": s.state.layout} for s in self._slots.values()]

    def _connect(self, now: float, state: DeviceState, events: list[dict]) -> _Slot:
        reuse = None
        for slot in self._slots.values():
            if (not slot.connected and slot.backend == state.backend and slot.guid == state.guid
                    and slot.name == state.name):
                reuse = slot
                break
        if reuse is None:
            slot = _Slot(len(self._slots), state.backend, state.guid, state.name, state)
            if state.backend != "keyboard":
                slot.pad, self._pads = self._pads, self._pads + 1
            self._slots[slot.id] = slot
        else:
            slot = reuse
            slot.state, slot.connected, slot.seen_version = state, True, -1
            slot.last_raw = None
        self._by_state[id(state)] = slot
        info = {k: v for k, v in state.info.items() if k in ("sdl_instance_id", "path", "layout")}
        if "layout" in info:
            info["hid_layout"] = info.pop("layout")
        if slot.pad is not None:
            info["pad"] = slot.pad
            if self.pad is not None:
                info["read"] = slot.pad == self.pad       # this source's pad, or another character's
        events.append(_input_event(now, "connected", device_id=slot.id, device=state.name, backend=state.backend,
                                   guid=state.guid, layout=state.layout, reconnect=reuse is not None, **info))
        if self.recorder is not None:
            self.recorder.plug(now - (self._t0 if self._t0 is not None else now), slot.id, state)
        return slot

    # -- the loop -------------------------------------------------------------------------------
    def poll(self, now: float) -> tuple[list[dict], list[dict], list[dict]]:
        if self._t0 is None:
            self._t0 = now
        self.polls += 1
        events: list[dict] = self._pending_events
        self._pending_events = []
        if self.replay is not None:
            self.replay.advance_to(now - self._t0)
        if self.hub is not None:
            self.hub.pump()
        changes: list[tuple[str, DeviceState]] = []
        if self.sdl is not None:
            changes += self.sdl.update()
        if self.keyboard is not None:
            changes += self.keyboard.update(now)
        if self.hid is not None:
            if self.sdl is not None:
                self.hid.skip = self.sdl.vendor_products()
            hid_events: list[dict] = []
            changes += self.hid.update(now, hid_events)
            events += [_input_event(now, e.pop("what"), **e) for e in hid_events]
            if self.hid.garbage > self._garbage_reported and now >= self._garbage_next:
                self._garbage_reported = self.hid.garbage
                self._garbage_next = now + 5.0
                events.append(_input_event(now, "hid_garbage", count=self.hid.garbage, reports=self.hid.reports))

        gone: list[_Slot] = []
        for what, state in changes:
            if what == "connected":
                self._connect(now, state, events)
            else:
                slot = self._by_state.pop(id(state), None)
                if slot is None:
                    continue
                slot.connected = False
                self.conditioner.release_latches(slot.id)
                gone.append(slot)
                events.append(_input_event(now, "disconnected", device_id=slot.id, device=slot.name,
                                           backend=slot.backend, guid=slot.guid))

        raw: list[dict] = []
        actions: list[dict] = []
        rec_t = now - self._t0
        for slot in list(self._by_state.values()) + gone:
            st = slot.state
            changed = st.version != slot.seen_version
            if self.recorder is not None and changed and slot.connected:
                self.recorder.observe(rec_t, slot.id, st)
            if changed or slot.last_cond is None:
                cond = self.conditioner.condition(slot.id, st)
                slot.seen_version = st.version
                slot.last_cond = cond
                slot.steady = None
                actions += self.engine.step(slot.id, cond, now)
            elif self._timed and self.engine.wants_time(slot.id):
                # same input as last poll, without its edges: only timers (repeat, refresh) fire
                if slot.steady is None:
                    slot.steady = dataclasses.replace(slot.last_cond, pressed=set(), released=set())
                actions += self.engine.step(slot.id, slot.steady, now)
            msg = self._raw(slot, now, changed)
            if msg is not None:
                raw.append(msg)
        for slot in gone:
            if self.recorder is not None:
                self.recorder.unplug(rec_t, slot.id)
        if self.pad is not None and (raw or actions):       # one pad per character: only ours
            mine = {i for i, sl in self._slots.items() if sl.pad == self.pad}
            raw = [r for r in raw if r["device_id"] in mine]
            actions = [a for a in actions if a.get("device_id") in mine]
        if self.replay is not None and self.replay.done and not self._replay_done_sent:
            self._replay_done_sent = True
            events.append(_input_event(now, "replay_done", path=str(self.replay.path),
                                       entries=len(self.replay.entries)))
        return raw, actions, events

    def _raw(self, slot: _Slot, now: float, changed: bool) -> dict | None:
        cond = slot.last_cond
        assert cond is not None
        last = slot.last_raw
        periodic = self.raw_period > 0 and now - slot.last_raw_t >= self.raw_period
        if not changed and last is not None and slot.connected and not periodic:
            return None
        hats = [v for hat in cond.hats for v in hat]
        send = last is None or not slot.connected or periodic or cond.buttons != last[1] or hats != last[2]
        if not send:
            eps = self.raw_epsilon
            send = any(abs(a - b) > eps for a, b in zip(cond.axes, last[0], strict=True))  # type: ignore[index]
        if not send:
            return None
        slot.last_raw = (list(cond.axes), list(cond.buttons), hats)
        slot.last_raw_t = now
        st = slot.state
        return {"device": st.name, "device_id": slot.id, "backend": st.backend, "connected": slot.connected,
                "axes": list(cond.axes), "buttons": list(cond.buttons), "hats": hats,
                "names": [*st.axis_names, *st.button_names]}

    # -- recording ------------------------------------------------------------------------------
    def save_recording(self, path: str | Path | None = None) -> Path | None:
        if self.recorder is None:
            return None
        target = Path(path) if path is not None else self.record_path
        assert target is not None
        return self.recorder.save(target)

    def stats(self) -> dict[str, Any]:
        out: dict[str, Any] = {"polls": self.polls, "devices": len(self._by_state)}
        if self.hid is not None:
            out["hid_reports"] = self.hid.reports
            out["hid_garbage"] = self.hid.garbage
        return out

    def close(self) -> None:
        """Stop: save a recording, release virtual pads, close devices. Safe to call twice."""
        if self.recorder is not None and self.record_path is not None:
            self.recorder.save(self.record_path)
            self.recorder = None
        for backend in (self.sdl, self.keyboard, self.hid):
            if backend is not None:
                backend.close()
        self.sdl = self.keyboard = self.hid = None
        if self.replay is not None:
            self.replay.close()
        self._by_state.clear()

    def __enter__(self) -> InputSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
