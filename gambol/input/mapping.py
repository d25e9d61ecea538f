"""Mapping files (YAML) from pad buttons and sticks to gambol actions, and the engine that turns
conditioned input into Action messages.

Every error names the file and line. See docs/input.md for the format."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gambol import yamlio
from gambol.input.conditioning import Conditioned, ConditioningConfig, Curve
from gambol.input.names import ACTIONS, PUSH_DIRECTIONS, STICKS, is_axis_name, is_button_name

DEFAULT_MAPPING = Path(__file__).resolve().parent.parent / "assets" / "input" / "default.yaml"
BUTTON_MODES = ("press", "release", "hold", "toggle")
_TIME_EPS = 1e-9  # clocks built by adding dt drift by ulps; a timer due "now" must fire now


class MappingError(ValueError):
    """A mapping file is wrong; the message starts with ``file:line``."""


@dataclass(frozen=True)
class Defaults:
    epsilon: float = 0.01  # a stick action is re-published when a component moves more than this
    refresh: float = 0.0  # re-publish a held (non-neutral) stick every this many seconds; 0 = never
    repeat_delay: float = 0.4
    repeat_rate: float = 8.0
    threshold: float = 0.5  # an axis used as a button is "down" beyond this


@dataclass
class Binding:
    action: str
    source: str  # button | stick
    name: str  # button or axis name (button source); "left"/"right"/"x,y" (stick)
    args: dict[str, Any]
    where: str
    mode: str = "press"
    threshold: float | None = None  # set when a button source is an axis
    repeat: tuple[float, float] | None = None  # (delay, rate)
    modifier: str | None = None  # `while:`: only active while this digital input is held
    modifier_threshold: float | None = None
    axes: tuple[str, str] = ("", "")
    invert_x: bool = False
    invert_y: bool = False
    epsilon: float = 0.01
    refresh: float = 0.0


@dataclass
class KeyboardMap:
    """Keys (pygame key names) driving the same virtual axes/buttons as a pad."""

    buttons: dict[str, list[str]] = field(default_factory=dict)  # pad button -> keys
    axes: dict[str, tuple[list[str], list[str]]] = field(default_factory=dict)  # axis -> (neg, pos) keys


@dataclass
class Mapping:
    path: str
    conditioning: ConditioningConfig
    defaults: Defaults
    bindings: list[Binding]
    keyboard: KeyboardMap
    sdl_mappings: list[tuple[str, str]]  # (mapping string, where)
    sdl_mapping_files: list[tuple[Path, str]]

    @property
    def timed(self) -> bool:
        """Some binding needs the engine to run on every poll, input change or not."""
        return any(b.repeat or b.refresh > 0 for b in self.bindings)


# -- loading --------------------------------------------------------------------------------------
_TOP_KEYS = {"version", "conditioning", "defaults", "bindings", "keyboard", "sdl"}
_BINDING_KEYS = {"button", "stick", "action", "args", "mode", "repeat", "threshold", "while",
                 "invert_x", "invert_y", "epsilon", "refresh"}


def _where(node: Any, key: Any = None, fallback: str = "?") -> str:
    if isinstance(node, (yamlio.LineDict, yamlio.LineList)):
        return node.where(key)
    return fallback


def _expect(cond: bool, where: str, msg: str) -> None:
    if not cond:
        raise MappingError(f"{where}: {msg}")


def _number(node: Any, key: str, where: str, lo: float | None = None, hi: float | None = None) -> float:
    v = node[key]
    _expect(isinstance(v, (int, float)) and not isinstance(v, bool), where, f"{key} must be a number, got {v!r}")
    if lo is not None:
        _expect(v >= lo, where, f"{key} must be >= {lo}, got {v}")
    if hi is not None:
        _expect(v <= hi, where, f"{key} must be <= {hi}, got {v}")
    return float(v)


def _check_keys(node: Any, allowed: set[str], what: str) -> None:
    for key in node:
        _expect(key in allowed, _where(node, key),
                f"unknown {what} key {key!r} (allowed: {', '.join(sorted(allowed))})")


def _curve(value: Any, where: str) -> Curve:
    if isinstance(value, str):
        _expect(value in ("linear", "expo"), where, f"unknown curve {value!r} (linear | expo)")
        return Curve(value, 0.3 if value == "expo" else 0.0)
    _expect(isinstance(value, dict), where, "a curve is 'linear', 'expo' or {type: expo, k: 0..1}")
    _check_keys(value, {"type", "k"}, "curve")
    kind = value.get("type", "linear")
    _expect(kind in ("linear", "expo"), _where(value, "type", where), f"unknown curve {kind!r} (linear | expo)")
    k = _number(value, "k", _where(value, "k", where), 0.0, 1.0) if "k" in value else (0.3 if kind == "expo" else 0.0)
    return Curve(kind, k)


def _conditioning(node: Any, where: str) -> ConditioningConfig:
    if node is None:
        return ConditioningConfig()
    _expect(isinstance(node, dict), where, "conditioning must be a mapping")
    _check_keys(node, {"stick_deadzone", "trigger_deadzone", "axis_deadzone", "curve", "curves", "sticky"},
                "conditioning")
    kw: dict[str, Any] = {}
    for key in ("stick_deadzone", "trigger_deadzone", "axis_deadzone"):
        if key in node:
            kw[key] = _number(node, key, _where(node, key), 0.0, 0.95)
    if "curve" in node:
        kw["curve"] = _curve(node["curve"], _where(node, "curve"))
    if "curves" in node:
        curves = node["curves"]
        _expect(isinstance(curves, dict), _where(node, "curves"), "curves must map stick/axis names to curves")
        out = {}
        for name, value in curves.items():
            w = _where(curves, name)
            _expect(name in STICKS or is_axis_name(name), w, f"unknown stick or axis {name!r} in curves")
            out[name] = _curve(value, w)
        kw["curves"] = out
    if "sticky" in node:
        sticky = node["sticky"]
        _expect(isinstance(sticky, list), _where(node, "sticky"), "sticky must be a list of button names")
        for i, name in enumerate(sticky):
            _expect(isinstance(name, str) and is_button_name(name), _where(sticky, i),
                    f"unknown button {name!r} in sticky")
        kw["sticky"] = frozenset(sticky)
    return ConditioningConfig(**kw)


def _defaults(node: Any, where: str) -> Defaults:
    if node is None:
        return Defaults()
    _expect(isinstance(node, dict), where, "defaults must be a mapping")
    _check_keys(node, {"epsilon", "refresh", "repeat_delay", "repeat_rate", "threshold"}, "defaults")
    kw = {}
    bounds = {"epsilon": (0.0, 1.0), "refresh": (0.0, None), "repeat_delay": (0.0, None),
              "repeat_rate": (0.01, None), "threshold": (-1.0, 1.0)}
    for key, (lo, hi) in bounds.items():
        if key in node:
            kw[key] = _number(node, key, _where(node, key), lo, hi)
    return Defaults(**kw)


def _check_args(action: str, args: Any, where: str) -> dict[str, Any]:
    spec = ACTIONS[action]
    if args is None:
        args = {}
    _expect(isinstance(args, dict), where, f"args of {action} must be a mapping")
    for key in args:
        _expect(key in spec.args, _where(args, key, where),
                f"{action} takes no argument {key!r} (takes: {', '.join(spec.args) or 'none'})")
    out: dict[str, Any] = {}
    for key, arg in spec.args.items():
        if key not in args:
            _expect(not arg.required, where, f"{action} needs argument {key!r}")
            continue
        v, w = args[key], _where(args, key, where)
        if arg.kind == "str":
            _expect(isinstance(v, str) and v != "", w, f"{key} must be a non-empty string, got {v!r}")
        elif arg.kind == "float":
            _expect(isinstance(v, (int, float)) and not isinstance(v, bool), w, f"{key} must be a number, got {v!r}")
            v = float(v)
        elif arg.kind == "hand":
            _expect(v in ("left", "right"), w, f"{key} must be left or right, got {v!r}")
        elif arg.kind == "vector":
            if isinstance(v, str):
                _expect(v in PUSH_DIRECTIONS, w,
                        f"unknown direction {v!r} (one of {', '.join(PUSH_DIRECTIONS)} or [x, y, z])")
                v = list(PUSH_DIRECTIONS[v])
            else:
                ok = isinstance(v, list) and len(v) == 3 and all(
                    isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)
                _expect(ok, w, f"{key} must be a direction name or [x, y, z], got {v!r}")
                _expect(any(c != 0 for c in v), w, f"{key} must not be the zero vector")
                v = [float(c) for c in v]
        out[key] = v
    return out


def _digital_source(name: Any, where: str, defaults: Defaults, threshold: Any = None) -> float | None:
    """Validate a digital source name; return the threshold when it is an axis, else None."""
    _expect(isinstance(name, str), where, f"button name must be a string, got {name!r}")
    if is_button_name(name):
        _expect(threshold is None, where, f"threshold only applies to axes, {name!r} is a button")
        return None
    _expect(is_axis_name(name), where, f"unknown button {name!r}")
    t = defaults.threshold if threshold is None else threshold
    _expect(isinstance(t, (int, float)) and -1.0 <= t <= 1.0 and t != 0, where,
            f"threshold must be in [-1, 1] and not 0, got {t!r}")
    return float(t)


def _binding(node: Any, where: str, defaults: Defaults) -> Binding:
    _expect(isinstance(node, dict), where, "a binding must be a mapping with an action and a button or stick")
    _check_keys(node, _BINDING_KEYS, "binding")
    _expect("action" in node, where, "binding has no action")
    action = node["action"]
    _expect(isinstance(action, str) and action in ACTIONS, _where(node, "action"),
            f"unknown action {action!r} (known: {', '.join(ACTIONS)})")
    spec = ACTIONS[action]
    has_button, has_stick = "button" in node, "stick" in node
    _expect(has_button != has_stick, where, "a binding needs exactly one of button: or stick:")
    args = _check_args(action, node.get("args"), _where(node, "args"))
    b = Binding(action=action, source="button" if has_button else "stick", name="", args=args, where=where,
                epsilon=defaults.epsilon, refresh=defaults.refresh)
    if "while" in node:
        w = _where(node, "while")
        b.modifier = node["while"]
        b.modifier_threshold = _digital_source(node["while"], w, defaults)
    if has_button:
        w = _where(node, "button")
        _expect(spec.source == "button", w, f"{action} needs a stick, not a button")
        for key in ("invert_x", "invert_y", "epsilon", "refresh"):
            _expect(key not in node, _where(node, key), f"{key} applies to stick bindings only")
        b.name = node["button"]
        b.threshold = _digital_source(b.name, w, defaults, node.get("threshold"))
        mode = node.get("mode", "press")
        _expect(mode in BUTTON_MODES, _where(node, "mode"), f"unknown mode {mode!r} ({' | '.join(BUTTON_MODES)})")
        b.mode = mode
        if "repeat" in node:
            r, wr = node["repeat"], _where(node, "repeat")
            _expect(mode == "press", wr, "repeat needs mode: press")
            if r is True:
                b.repeat = (defaults.repeat_delay, defaults.repeat_rate)
            elif r is False or r is None:
                b.repeat = None
            else:
                _expect(isinstance(r, dict), wr, "repeat is true, false or {delay: s, rate: per s}")
                _check_keys(r, {"delay", "rate"}, "repeat")
                delay = _number(r, "delay", _where(r, "delay"), 0.0) if "delay" in r else defaults.repeat_delay
                rate = _number(r, "rate", _where(r, "rate"), 0.01) if "rate" in r else defaults.repeat_rate
                b.repeat = (delay, rate)
    else:
        w = _where(node, "stick")
        _expect(spec.source == "stick", w, f"{action} needs a button, not a stick")
        for key in ("mode", "repeat", "threshold"):
            _expect(key not in node, _where(node, key), f"{key} applies to button bindings only")
        stick = node["stick"]
        if isinstance(stick, str):
            _expect(stick in STICKS, w, f"unknown stick {stick!r} (left | right | [x_axis, y_axis])")
            b.axes = STICKS[stick]
        else:
            ok = isinstance(stick, list) and len(stick) == 2 and all(isinstance(a, str) for a in stick)
            _expect(ok, w, f"stick must be left, right or [x_axis, y_axis], got {stick!r}")
            for i, a in enumerate(stick):
                _expect(is_axis_name(a), _where(stick, i, w), f"unknown axis {a!r}")
            b.axes = (stick[0], stick[1])
        b.name = ",".join(b.axes)
        for key in ("invert_x", "invert_y"):
            if key in node:
                _expect(isinstance(node[key], bool), _where(node, key), f"{key} must be true or false")
                setattr(b, key, node[key])
        if "epsilon" in node:
            b.epsilon = _number(node, "epsilon", _where(node, "epsilon"), 0.0, 1.0)
        if "refresh" in node:
            b.refresh = _number(node, "refresh", _where(node, "refresh"), 0.0)
    return b


def _keys(value: Any, where: str) -> list[str]:
    import warnings

    import pygame

    keys = value if isinstance(value, list) else [value]
    out = []
    for k in keys:
        _expect(isinstance(k, str), where, f"key names are strings, got {k!r}")
        try:
            with warnings.catch_warnings():  # "pygame.init() has not been called": not needed here
                warnings.simplefilter("ignore")
                pygame.key.key_code(k)
        except ValueError:
            raise MappingError(
                f"{where}: unknown key name {k!r} (pygame key names: a, space, left, return, ...)") from None
        out.append(k)
    return out


def _keyboard(node: Any, where: str) -> KeyboardMap:
    km = KeyboardMap()
    if node is None:
        return km
    _expect(isinstance(node, dict), where, "keyboard must be a mapping with buttons: and axes:")
    _check_keys(node, {"buttons", "axes"}, "keyboard")
    buttons = node.get("buttons") or {}
    _expect(isinstance(buttons, dict), _where(node, "buttons"), "keyboard buttons map pad buttons to keys")
    for name, keys in buttons.items():
        w = _where(buttons, name)
        _expect(isinstance(name, str) and is_button_name(name), w, f"unknown button {name!r}")
        km.buttons[name] = _keys(keys, w)
    axes = node.get("axes") or {}
    _expect(isinstance(axes, dict), _where(node, "axes"), "keyboard axes map axis names to [neg_key, pos_key]")
    for name, keys in axes.items():
        w = _where(axes, name)
        _expect(isinstance(name, str) and is_axis_name(name), w, f"unknown axis {name!r}")
        if isinstance(keys, str):  # one key: 0 -> 1 (triggers)
            km.axes[name] = ([], _keys(keys, w))
        else:
            _expect(isinstance(keys, list) and len(keys) == 2, w,
                    "an axis takes [negative_key, positive_key] or one key")
            km.axes[name] = (_keys(keys[0], w), _keys(keys[1], w))
    return km


def _sdl(node: Any, where: str, base: Path) -> tuple[list[tuple[str, str]], list[tuple[Path, str]]]:
    if node is None:
        return [], []
    _expect(isinstance(node, dict), where, "sdl must be a mapping (mappings:, mapping_file:)")
    _check_keys(node, {"mappings", "mapping_file"}, "sdl")
    strings: list[tuple[str, str]] = []
    files: list[tuple[Path, str]] = []
    if "mappings" in node:
        m = node["mappings"]
        _expect(isinstance(m, list), _where(node, "mappings"), "sdl mappings is a list of SDL mapping strings")
        for i, s in enumerate(m):
            w = _where(m, i)
            _expect(isinstance(s, str) and s.count(",") >= 2, w,
                    "an SDL mapping string is 'GUID,name,a:b0,b:b1,...'")
            strings.append((s, w))
    if "mapping_file" in node:
        value = node["mapping_file"]
        values = value if isinstance(value, list) else [value]
        for v in values:
            w = _where(node, "mapping_file")
            _expect(isinstance(v, str), w, "mapping_file is a path (relative to this file)")
            p = (base / v) if not Path(v).is_absolute() else Path(v)
            _expect(p.is_file(), w, f"SDL mapping file {p} does not exist")
            files.append((p, w))
    return strings, files


def load_mapping(path: str | Path | None = None) -> Mapping:
    """Load and validate a mapping file (default: gambol/assets/input/default.yaml)."""
    p = Path(path) if path is not None else DEFAULT_MAPPING
    try:
        doc = yamlio.load(p)
    except yamlio.YamlError as exc:
        raise MappingError(str(exc)) from None
    top = f"{p}:1"
    _expect(isinstance(doc, dict), top, "a mapping file is a YAML mapping with bindings:")
    _check_keys(doc, _TOP_KEYS, "top-level")
    if "version" in doc:
        _expect(doc["version"] == 1, _where(doc, "version"), f"unsupported version {doc['version']!r} (1)")
    conditioning = _conditioning(doc.get("conditioning"), _where(doc, "conditioning"))
    defaults = _defaults(doc.get("defaults"), _where(doc, "defaults"))
    bindings_node = doc.get("bindings")
    _expect(isinstance(bindings_node, list), _where(doc, "bindings", top), "bindings must be a list")
    bindings = [_binding(node, _where(bindings_node, i), defaults) for i, node in enumerate(bindings_node)]
    keyboard = _keyboard(doc.get("keyboard"), _where(doc, "keyboard"))
    sdl_strings, sdl_files = _sdl(doc.get("sdl"), _where(doc, "sdl"), p.parent)
    return Mapping(str(p), conditioning, defaults, bindings, keyboard, sdl_strings, sdl_files)


# -- the engine -----------------------------------------------------------------------------------
class _DeviceMemory:
    __slots__ = ("toggles", "last_xy", "last_emit", "held_by", "repeat_next", "axis_down")

    def __init__(self) -> None:
        self.toggles: dict[int, int] = {}
        self.last_xy: dict[int, tuple[float, float]] = {}
        self.last_emit: dict[int, float] = {}
        self.held_by: dict[int, int] = {}  # source group -> binding index that took the press
        self.repeat_next: dict[int, float] = {}
        self.axis_down: dict[int, int] = {}


def _digital(cond: Conditioned, name: str, threshold: float | None) -> int:
    if threshold is None:
        return cond.digital.get(name, 0)
    v = cond.axis.get(name, 0.0)
    return int(v >= threshold) if threshold > 0 else int(v <= threshold)


class MappingEngine:
    """Turns conditioned device input into Action dicts ``{name, value, args, device_id}``:
    buttons on edges (by mode), sticks as continuous values when they move by more than epsilon,
    and one neutral value when they return to centre (or the binding stops being active)."""

    def __init__(self, mapping: Mapping):
        self.mapping = mapping
        self.bindings = mapping.bindings
        self._memory: dict[int, _DeviceMemory] = {}
        # bindings grouped by source; within a group a `while:` binding whose modifier is held
        # takes precedence over the plain one
        groups: dict[tuple[str, str, float | None], list[int]] = {}
        for i, b in enumerate(self.bindings):
            groups.setdefault((b.source, b.name, b.threshold), []).append(i)
        self._groups = [(src, idxs) for (src, _, _), idxs in groups.items()]

        self._refresh_idxs = [i for i, b in enumerate(self.bindings) if b.source == "stick" and b.refresh > 0]

    def forget(self, device_id: int) -> None:
        self._memory.pop(device_id, None)

    def wants_time(self, device_id: int) -> bool:
        """True when a step is due even without new input: a held repeating button, or a held stick
        whose value is re-sent every `refresh` seconds."""
        mem = self._memory.get(device_id)
        if mem is None:
            return False
        if mem.repeat_next:
            return True
        last = mem.last_xy
        return any(last.get(i, (0.0, 0.0)) != (0.0, 0.0) for i in self._refresh_idxs)

    def _active(self, cond: Conditioned, idxs: list[int]) -> int | None:
        plain = None
        for i in idxs:
            b = self.bindings[i]
            if b.modifier is None:
                if plain is None:
                    plain = i
            elif _digital(cond, b.modifier, b.modifier_threshold):
                return i
        return plain

    def _action(self, b: Binding, value: float, device_id: int, extra: dict[str, Any] | None = None) -> dict:
        args = dict(b.args)
        if extra:
            args.update(extra)
        return {"name": b.action, "value": float(value), "args": args, "device_id": device_id}

    def step(self, device_id: int, cond: Conditioned, now: float) -> list[dict]:
        mem = self._memory.get(device_id)
        if mem is None:
            mem = self._memory[device_id] = _DeviceMemory()
        out: list[dict] = []
        for g, (source, idxs) in enumerate(self._groups):
            active = self._active(cond, idxs)
            if source == "stick":
                self._stick_group(mem, cond, idxs, active, device_id, now, out)
            else:
                self._button_group(mem, cond, g, idxs, active, device_id, now, out)
        return out

    def _stick_group(self, mem: _DeviceMemory, cond: Conditioned, idxs: list[int], active: int | None,
                     device_id: int, now: float, out: list[dict]) -> None:
        for i in idxs:
            b = self.bindings[i]
            last = mem.last_xy.get(i, (0.0, 0.0))
            if i == active:
                x = cond.axis.get(b.axes[0], 0.0)
                # SDL's y axis points down; actions use y = +1 for up/forward (0.0 - v: no -0.0)
                y = 0.0 - cond.axis.get(b.axes[1], 0.0)
                if b.invert_x:
                    x = 0.0 - x
                if b.invert_y:
                    y = 0.0 - y
            else:
                x = y = 0.0
            neutral = x == 0.0 and y == 0.0
            moved = abs(x - last[0]) > b.epsilon or abs(y - last[1]) > b.epsilon
            returned = neutral and last != (0.0, 0.0)
            due = (b.refresh > 0 and not neutral and now - mem.last_emit.get(i, -math.inf) >= b.refresh - _TIME_EPS)
            if moved or returned or due:
                mem.last_xy[i] = (x, y)
                mem.last_emit[i] = now
                out.append(self._action(b, min(1.0, math.hypot(x, y)), device_id, {"x": x, "y": y}))

    def _button_group(self, mem: _DeviceMemory, cond: Conditioned, group: int, idxs: list[int],
                      active: int | None, device_id: int, now: float, out: list[dict]) -> None:
        first = self.bindings[idxs[0]]
        name = first.name
        if first.threshold is None:
            pressed, released = name in cond.pressed, name in cond.released
            down = cond.digital.get(name, 0)
        else:
            was = mem.axis_down.get(group, 0)
            down = _digital(cond, name, first.threshold)
            mem.axis_down[group] = down
            pressed, released = bool(down and not was), bool(was and not down)
        if pressed and active is not None:
            b = self.bindings[active]
            mem.held_by[group] = active
            if b.mode == "press":
                out.append(self._action(b, 1.0, device_id))
                if b.repeat:
                    mem.repeat_next[active] = now + b.repeat[0]
            elif b.mode == "hold":
                out.append(self._action(b, 1.0, device_id))
            elif b.mode == "toggle":
                state = 0 if mem.toggles.get(active) else 1
                mem.toggles[active] = state
                out.append(self._action(b, float(state), device_id))
        holder = mem.held_by.get(group)
        if released and holder is not None:
            b = self.bindings[holder]
            del mem.held_by[group]
            mem.repeat_next.pop(holder, None)
            if b.mode == "hold":
                out.append(self._action(b, 0.0, device_id))
            elif b.mode == "release":
                out.append(self._action(b, 1.0, device_id))
        elif down and holder is not None and not pressed:
            nxt = mem.repeat_next.get(holder)
            if nxt is not None and now >= nxt - _TIME_EPS:
                b = self.bindings[holder]
                out.append(self._action(b, 1.0, device_id))
                period = 1.0 / b.repeat[1]  # type: ignore[index]
                mem.repeat_next[holder] = nxt + period if now - nxt < period else now + period
