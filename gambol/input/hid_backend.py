"""Raw HID backend (hidapi, ``import hid``) for pads SDL does not map.

A per-device *report layout* in YAML says where each axis, button and hat sits in the device's input
report (byte offsets, bit masks, scaling). Reports that do not fit the layout (wrong length, wrong
report id) are counted and dropped, never fatal. See docs/input.md for the format."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gambol import yamlio
from gambol.input.device import DeviceState
from gambol.input.names import DPAD_BUTTONS, TRIGGERS, is_axis_name, is_button_name

HID_DIR = Path(__file__).resolve().parent.parent / "assets" / "input" / "hid"
_TYPES = {"u8": "<B", "s8": "<b", "u16le": "<H", "s16le": "<h", "u16be": ">H", "s16be": ">h"}
# 8-way hat: 0 = up, clockwise; anything else is centred. (x, y) with y = +1 up, as pygame reports.
_HAT8 = ((0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1))


class HidLayoutError(ValueError):
    """A report layout file is wrong; the message starts with ``file:line``."""


@dataclass(frozen=True)
class AxisField:
    name: str
    offset: int
    fmt: str
    lo: float
    hi: float
    center: float | None
    unipolar: bool
    invert: bool

    @property
    def size(self) -> int:
        return struct.calcsize(self.fmt)

    def value(self, data: bytes) -> float:
        (raw,) = struct.unpack_from(self.fmt, data, self.offset)
        if self.unipolar:
            v = (raw - self.lo) / (self.hi - self.lo)
            v = 1.0 - v if self.invert else v
            return min(1.0, max(0.0, v))
        if self.center is None:
            v = 2.0 * (raw - self.lo) / (self.hi - self.lo) - 1.0
        elif raw >= self.center:
            v = (raw - self.center) / (self.hi - self.center)
        else:
            v = (raw - self.center) / (self.center - self.lo)
        v = -v if self.invert else v
        return min(1.0, max(-1.0, v))


@dataclass(frozen=True)
class ButtonField:
    name: str
    offset: int
    mask: int


@dataclass(frozen=True)
class HatField:
    offset: int
    mask: int
    shift: int
    dpad: bool


@dataclass
class HidLayout:
    name: str
    path: str  # the YAML file
    match: list[dict[str, int]]  # each: vendor_id, product_id (and optional usage_page, usage, interface)
    report_id: int | None
    length: int | None
    axes: list[AxisField]
    buttons: list[ButtonField]
    hats: list[HatField]
    device_paths: list[str] = field(default_factory=list)  # opened directly, enumerated or not

    @property
    def axis_names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def button_names(self) -> tuple[str, ...]:
        names = [b.name for b in self.buttons]
        if any(h.dpad for h in self.hats):
            names += [n for n in DPAD_BUTTONS if n not in names]
        return tuple(names)

    @property
    def min_length(self) -> int:
        ends = [a.offset + a.size for a in self.axes] + [b.offset + 1 for b in self.buttons]
        ends += [h.offset + 1 for h in self.hats]
        return max(ends, default=1)

    def matches(self, info: dict[str, Any]) -> bool:
        for m in self.match:
            if all(info.get(k) == v for k, v in m.items()):
                return True
        return False


def _err(where: str, msg: str) -> HidLayoutError:
    return HidLayoutError(f"{where}: {msg}")


def _int(node: Any, key: str, where: str, lo: int = 0, hi: int | None = None) -> int:
    if key not in node:
        raise _err(where, f"{key} is required")
    v = node[key]
    if not isinstance(v, int) or isinstance(v, bool) or v < lo or (hi is not None and v > hi):
        raise _err(where, f"{key} must be an integer in [{lo}, {hi if hi is not None else 'inf'}], got {v!r}")
    return v


def _check(node: Any, allowed: set[str], what: str, where: str) -> None:
    if not isinstance(node, dict):
        raise _err(where, f"{what} must be a mapping, got {node!r}")
    for k in node:
        if k not in allowed:
            raise _err(node.where(k), f"unknown {what} key {k!r} (allowed: {', '.join(sorted(allowed))})")


def load_hid_layout(path: str | Path) -> HidLayout:
    """Load and validate a report layout YAML file."""
    p = Path(path)
    try:
        doc = yamlio.load(p)
    except yamlio.YamlError as exc:
        raise HidLayoutError(str(exc)) from None
    if not isinstance(doc, dict):
        raise _err(f"{p}:1", "a HID layout is a mapping (name, match, report_id, length, axes, buttons, hats)")
    _check(doc, {"name", "match", "report_id", "length", "axes", "buttons", "hats", "paths", "doc"}, "layout",
           f"{p}:1")
    for key in ("axes", "buttons"):
        if key in doc and not isinstance(doc[key], dict):
            raise _err(doc.where(key), f"{key} must map names to fields")
    for key in ("match", "hats", "paths"):
        if key in doc and not isinstance(doc[key], list):
            raise _err(doc.where(key), f"{key} must be a list")
    name = doc.get("name", p.stem)
    match = []
    for i, m in enumerate(doc.get("match") or []):
        w = doc["match"].where(i)
        _check(m, {"vendor_id", "product_id", "usage_page", "usage", "interface_number"}, "match", w)
        if "vendor_id" not in m or "product_id" not in m:
            raise _err(w, "match entries need vendor_id and product_id")
        match.append({k: _int(m, k, m.where(k), 0, 0xFFFF) for k in m})
    report_id = _int(doc, "report_id", doc.where("report_id"), 0, 255) if doc.get("report_id") is not None else None
    length = _int(doc, "length", doc.where("length"), 1, 4096) if "length" in doc else None

    axes: list[AxisField] = []
    for aname, spec in (doc.get("axes") or {}).items():
        w = doc["axes"].where(aname)
        if not is_axis_name(aname):
            raise _err(w, f"unknown axis name {aname!r}")
        _check(spec, {"offset", "type", "min", "max", "center", "unipolar", "invert"}, "axis", w)
        typ = spec.get("type", "u8")
        if typ not in _TYPES:
            raise _err(spec.where("type"), f"unknown type {typ!r} ({', '.join(_TYPES)})")
        fmt = _TYPES[typ]
        bits = struct.calcsize(fmt) * 8
        signed = typ.startswith("s")
        lo_default = -(1 << (bits - 1)) if signed else 0
        hi_default = (1 << (bits - 1)) - 1 if signed else (1 << bits) - 1
        lo = spec.get("min", lo_default)
        hi = spec.get("max", hi_default)
        center = spec.get("center")
        for k, v in (("min", lo), ("max", hi), ("center", center)):
            if v is not None and (not isinstance(v, (int, float)) or isinstance(v, bool)):
                raise _err(spec.where(k), f"{k} must be a number")
        if hi <= lo:
            raise _err(w, f"max ({hi}) must be above min ({lo})")
        if center is not None and not lo < center < hi:
            raise _err(spec.where("center"), f"center must lie between min and max, got {center}")
        unipolar = bool(spec.get("unipolar", aname in TRIGGERS))
        axes.append(AxisField(aname, _int(spec, "offset", spec.where("offset"), 0), fmt, float(lo), float(hi),
                              None if center is None else float(center), unipolar, bool(spec.get("invert", False))))

    buttons: list[ButtonField] = []
    for bname, spec in (doc.get("buttons") or {}).items():
        w = doc["buttons"].where(bname)
        if not is_button_name(bname):
            raise _err(w, f"unknown button name {bname!r}")
        _check(spec, {"offset", "mask"}, "button", w)
        mask = _int(spec, "mask", spec.where("mask"), 1, 255)
        buttons.append(ButtonField(bname, _int(spec, "offset", spec.where("offset"), 0), mask))

    hats: list[HatField] = []
    for i, spec in enumerate(doc.get("hats") or []):
        _check(spec, {"offset", "mask", "dpad", "encoding"}, "hat", doc["hats"].where(i))
        if spec.get("encoding", "8way") != "8way":
            raise _err(spec.where("encoding"), "only encoding: 8way is supported (0 = up, clockwise, else centred)")
        mask = _int(spec, "mask", spec.where("mask"), 1, 255) if "mask" in spec else 0x0F
        shift = (mask & -mask).bit_length() - 1
        hats.append(HatField(_int(spec, "offset", spec.where("offset"), 0), mask, shift, bool(spec.get("dpad"))))

    paths = [str(x) for x in (doc.get("paths") or [])]
    layout = HidLayout(str(name), str(p), match, report_id, length, axes, buttons, hats, paths)
    if length is not None and layout.min_length > length:
        raise _err(doc.where("length"), f"fields reach byte {layout.min_length - 1} but length is {length}")
    if not (axes or buttons or hats):
        raise _err(f"{p}:1", "layout defines no axes, buttons or hats")
    return layout


def default_hid_layouts() -> list[Path]:
    return sorted(HID_DIR.glob("*.layout.yaml"))


@dataclass
class ParsedReport:
    axes: list[float]
    buttons: list[int]
    hats: list[tuple[int, int]]


class HidReportParser:
    """Parses input reports of one layout; counts what it rejects instead of raising."""

    def __init__(self, layout: HidLayout):
        self.layout = layout
        self.accepted = 0
        self.rejected: dict[str, int] = {"length": 0, "report_id": 0}
        self._min = layout.min_length

    @property
    def garbage(self) -> int:
        return sum(self.rejected.values())

    def parse(self, report: bytes | bytearray | list[int]) -> ParsedReport | None:
        lay = self.layout
        data = bytes(report)
        if (lay.length is not None and len(data) != lay.length) or len(data) < self._min:
            self.rejected["length"] += 1
            return None
        if lay.report_id is not None and data[0] != lay.report_id:
            self.rejected["report_id"] += 1
            return None
        self.accepted += 1
        axes = [a.value(data) for a in lay.axes]
        buttons = [1 if data[b.offset] & b.mask else 0 for b in lay.buttons]
        hats = []
        for h in lay.hats:
            v = (data[h.offset] & h.mask) >> h.shift
            hats.append(_HAT8[v] if v < 8 else (0, 0))
        if any(h.dpad for h in lay.hats):
            have = {b.name for b in lay.buttons}
            for h, (hx, hy) in zip(lay.hats, hats, strict=True):
                if h.dpad:
                    extra = {"dpup": int(hy > 0), "dpdown": int(hy < 0), "dpleft": int(hx < 0), "dpright": int(hx > 0)}
                    buttons += [extra[n] for n in DPAD_BUTTONS if n not in have]
                    break
        return ParsedReport(axes, buttons, hats)


class _OpenHid:
    __slots__ = ("dev", "parser", "state", "read_size")

    def __init__(self, dev: Any, parser: HidReportParser, state: DeviceState, read_size: int):
        self.dev, self.parser, self.state, self.read_size = dev, parser, state, read_size


class HidBackend:
    """Finds devices matching the layouts (``hid.enumerate()`` every ``scan_period`` seconds: a low
    rate, enumeration is slow on real machines), opens them non-blocking and parses every pending
    report on each update. Missing devices and failed opens are events, never errors."""

    name = "hid"

    def __init__(self, layouts: list[HidLayout], scan_period: float = 2.0, hid_module: Any = None,
                 max_reads: int = 64):
        if hid_module is None:
            import hid as hid_module  # hidapi
        self.hid = hid_module
        self.layouts = layouts
        self.scan_period = scan_period
        self.max_reads = max_reads
        self.skip: set[tuple[int, int]] = set()  # (vid, pid) that SDL already drives
        self._open: dict[Any, _OpenHid] = {}
        self._next_scan = -float("inf")
        self._failed: dict[Any, str] = {}
        self._announced_none = False
        self.garbage = 0
        self.reports = 0

    @property
    def states(self) -> list[DeviceState]:
        return [o.state for o in self._open.values()]

    def _candidates(self) -> list[tuple[Any, HidLayout, dict[str, Any]]]:
        found: list[tuple[Any, HidLayout, dict[str, Any]]] = []
        try:
            infos = self.hid.enumerate()
        except (OSError, ValueError):
            infos = []
        for info in infos:
            usb = (info.get("vendor_id"), info.get("product_id"))
            if usb in self.skip:
                continue
            for lay in self.layouts:
                if lay.matches(info):
                    found.append((info.get("path"), lay, info))
                    break
        for lay in self.layouts:
            for path in lay.device_paths:
                found.append((path.encode() if isinstance(path, str) else path, lay, {"path": path}))
        return found

    def _scan(self, now: float, events: list[dict]) -> list[tuple[str, DeviceState]]:
        changes: list[tuple[str, DeviceState]] = []
        candidates = self._candidates()
        for path, lay, info in candidates:
            if path in self._open:
                continue
            dev = self.hid.device()
            try:
                dev.open_path(path)
                dev.set_nonblocking(1)
            except (OSError, ValueError) as exc:
                msg = str(exc) or type(exc).__name__
                if self._failed.get(path) != msg:  # report each failure once, not every scan
                    self._failed[path] = msg
                    events.append({"what": "open_failed", "backend": "hid", "path": _text(path),
                                   "layout": lay.name, "error": msg})
                continue
            self._failed.pop(path, None)
            vid, pid = info.get("vendor_id", 0) or 0, info.get("product_id", 0) or 0
            name = info.get("product_string") or lay.name
            guid = f"hid:{vid:04x}:{pid:04x}:{info.get('serial_number') or ''}"
            state = DeviceState(path, "hid", name, guid, "hid", lay.axis_names, lay.button_names, len(lay.hats))
            state.info.update({"usb": (vid, pid), "path": _text(path), "layout": lay.name})
            size = max(64, (lay.length or lay.min_length) + 1)
            self._open[path] = _OpenHid(dev, HidReportParser(lay), state, size)
            changes.append(("connected", state))
        if not self._open and not candidates:
            if not self._announced_none:
                self._announced_none = True
                events.append({"what": "no_device", "backend": "hid",
                               "layouts": [lay.name for lay in self.layouts]})
        else:
            self._announced_none = False
        return changes

    def _drop(self, key: Any, changes: list[tuple[str, DeviceState]]) -> None:
        o = self._open.pop(key)
        try:
            o.dev.close()
        except (OSError, ValueError):
            pass
        o.state.neutralize()
        o.state.connected = False
        changes.append(("disconnected", o.state))

    def update(self, now: float, events: list[dict]) -> list[tuple[str, DeviceState]]:
        changes: list[tuple[str, DeviceState]] = []
        for key in [k for k, o in self._open.items() if o.state.info.get("usb") in self.skip]:
            self._drop(key, changes)  # SDL has taken this pad over: one source per pad
            events.append({"what": "handed_to_sdl", "backend": "hid", "path": _text(key)})
        if now >= self._next_scan:
            self._next_scan = now + self.scan_period
            changes += self._scan(now, events)
        for key in list(self._open):
            o = self._open[key]
            for _ in range(self.max_reads):
                try:
                    data = o.dev.read(o.read_size)
                except (OSError, ValueError):
                    self._drop(key, changes)
                    break
                if not data:
                    break
                self.reports += 1
                parsed = o.parser.parse(data)
                if parsed is None:
                    self.garbage += 1
                    continue
                apply_report(o.state, parsed)
        return changes

    def close(self) -> None:
        for o in self._open.values():
            try:
                o.dev.close()
            except (OSError, ValueError):
                pass
        self._open.clear()


def apply_report(state: DeviceState, parsed: ParsedReport) -> None:
    for i, v in enumerate(parsed.axes):
        state.set_axis(i, v)
    for i, v in enumerate(parsed.buttons):
        state.set_button(i, v)
    for i, v in enumerate(parsed.hats):
        state.set_hat(i, v)


def _text(path: Any) -> str:
    return path.decode(errors="replace") if isinstance(path, (bytes, bytearray)) else str(path)
