"""Read sequence files (YAML a person edits) into a checked `Book`; every mistake is `file:line: message`.

The file format is documented in docs/sequences.md. Checks made before anything runs: unknown keys,
unknown poses, joints, bodies, sensors, flags, states, sequences and event kinds, ill-typed values,
states no transition reaches, dead ends that are not `stop: true`, and cycles that could run in zero
time (every transition of the cycle can fire on the first tick: no `after:` and only level conditions).
Values of physics commands (PhysicsCommand args) are checked against a World at launch
(gambol.sequence.actions.check_physics_actions) and by the simulation when they arrive.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gambol import codec
from gambol.suggest import did_you_mean
from gambol.yamlio import LineDict, LineList, YamlError
from gambol.yamlio import load as load_yaml_file
from gambol.yamlio import loads as load_yaml_text

from . import conditions
from .catalog import GROUND_NAMES, Catalog
from .model import (
    CONTACT_PHASES,
    TRIGGERS,
    Action,
    Balance,
    Book,
    Contact,
    Guard,
    SensorSpec,
    SequenceSpec,
    StateSpec,
    SteerSpec,
    Transition,
    Trigger,
    Upright,
)

try:
    from gambol.sim.modifiers import OPS as PHYSICS_OPS
except ImportError:  # pragma: no cover - the modifiers module is optional for the loader
    PHYSICS_OPS = ("planar", "axis_scale", "cut_forces", "geometry", "gravity", "mass_scale", "push", "reset")

SEQUENCES_DIR = Path(__file__).resolve().parent.parent / "assets" / "sequences"
LAYERS = codec.layers()  # defined once, in messages/schema.yaml
# event kinds a transition may wait for (messages/schema.yaml, Event) besides the ones with their own trigger
EVENT_KINDS = ("pose", "contact_begin", "contact_end", "attach", "detach", "physics", "controller", "sensor",
               "node", "fall", "error", "score", "layer", "input", "transition")

FILE_KEYS = {"doc", "character", "flags", "sensors", "sequences"}
SEQUENCE_KEYS = {"doc", "start", "states", "transitions", "enter", "exit", "defaults", "expiry", "layer", "steer"}
STEER_KEYS = {"lean_per_speed", "lean_range", "turn_rate"}
UPRIGHT_AXES = {"pitch": "sideways", "roll": "forward", "yaw": "vertical"}
DEFAULT_KEYS = {"blend", "pose_gain", "feedback", "gains", "key"}
STATE_KEYS = {"doc", "pose", "mirror_of", "joints", "blend", "pose_gain", "gains", "feedback", "enter", "exit",
              "transitions", "stop", "release", "key", "clip"}
MIRROR_KEYS = {"doc", "mirror_of", "blend", "pose_gain", "enter", "exit", "transitions", "stop", "release", "key"}
TRANSITION_KEYS = {"to", "sequence", "after", "if", "doc", "args", "match", "level", "active", *TRIGGERS}
ACTION_KINDS = ("physics", "attach", "detach", "push", "command")
COMMAND_OPS = ("select", "activate", "deactivate", "toggle", "mode", "command")   # ControllerCommand.op
DEFAULT_BLEND = 0.1
MAX_LISTED = 20            # names shown after "unknown X" (a file of 10000 states must not print them all)
MAX_ARG_VALUES = 10_000    # values in one `args:` / `match:` (YAML aliases can make a few lines expand to millions)
MAX_FEEDBACK_GAIN = 1e3    # |cd|, |cv| (rad per m, per m/s) and upright `gain`: the shipped ones are at most 4
MAX_LEAN_DEG = 90.0        # an upright pitch / roll goal beyond this is a body lying down, not a lean
MAX_TURN_RATE_DEG = 3600.0  # steer.turn_rate (deg/s at full stick; walk3d's is 20)


def _sim_bound(field: str) -> tuple[float, float]:
    """(lowest, highest) the simulation accepts for a PoseTarget / push field (gambol.sim.commands.BOUNDS): a
    file asking for more is refused at load, not by the sim on every tick."""
    try:
        from gambol.sim.commands import BOUNDS
    except ImportError:  # pragma: no cover - the loader works without the sim package
        return -math.inf, math.inf
    b = BOUNDS.get(field)
    return (-math.inf, math.inf) if b is None else (b.lo, b.hi)


KS_MAX, KD_MAX = _sim_bound("targets.ks")[1], _sim_bound("targets.kd")[1]     # N m/rad, N m s/rad
POSE_GAIN_MAX, BLEND_MAX = _sim_bound("targets.pose_gain")[1], _sim_bound("targets.blend")[1]
PUSH_FORCE_MAX, PUSH_DURATION_MAX = _sim_bound("physics.push.force")[1], _sim_bound("physics.push.duration")[1]


class SequenceError(YamlError):
    """A sequence file is wrong; the message starts with `file:line:`."""


def _fail(where: str, message: str) -> SequenceError:
    return SequenceError(f"{where}: {message}")


def _listed(names: Any) -> str:
    """Names for an error message, at most MAX_LISTED of them."""
    names = [str(n) for n in names]
    if len(names) <= MAX_LISTED:
        return ", ".join(names) or "none"
    return ", ".join(names[:MAX_LISTED]) + f", ... ({len(names) - MAX_LISTED} more)"


def _unknown(what: str, name: Any, known: Any) -> str:
    """`unknown WHAT 'name' (did you mean 'x'?) (WHATs: a, b, ...)`-style text: the closest names first."""
    known = [str(k) for k in known]
    hint = did_you_mean(str(name), known) if isinstance(name, str) else ""
    return f"unknown {what} {name!r}{hint}"


def find_sequence_file(name: str | Path) -> Path:
    """A path, or the name of a sequence file of the project folder (gambol.project) or a shipped one (`walk2d`
    or `walk2d.yaml`)."""
    from gambol.project import find_in, sequence_dir

    p = Path(name)
    if p.is_file():
        return p
    mine = find_in(sequence_dir(), p)  # the project folder's sequences come before the shipped ones
    if mine is not None:
        return mine
    stem = p.name if p.suffix in (".yaml", ".yml") else p.name + ".yaml"
    shipped = SEQUENCES_DIR / stem
    if shipped.is_file():
        return shipped
    try:
        res = resources.files("gambol").joinpath("assets", "sequences", stem)
        if res.is_file():
            return Path(str(res))
    except (ModuleNotFoundError, FileNotFoundError):  # pragma: no cover
        pass
    if p.exists():  # a folder, a FIFO, a device: say what it is (read_text_file's words), without reading it
        from gambol.yamlio import read_text_file

        read_text_file(p)
    known = sorted(q.stem for q in SEQUENCES_DIR.glob("*.yaml")) if SEQUENCES_DIR.is_dir() else []
    raise SequenceError(f"{name}: no such sequence file{did_you_mean(p.stem, known)} "
                        f"(shipped: {', '.join(known) or 'none'})")


# ---------------------------------------------------------------------------------------------------
# small typed readers; `where` is "file:line"
# ---------------------------------------------------------------------------------------------------
def _where(d: Any, key: Any = None) -> str:
    if isinstance(d, LineDict | LineList):
        return d.where(key)
    return "?"


def _mapping(value: Any, where: str, what: str) -> LineDict:
    if value is None:
        d = LineDict()
        d.file, d.line, d.lines = where.rsplit(":", 1)[0], 0, {}
        return d
    if not isinstance(value, LineDict):
        raise _fail(where, f"{what} must be a mapping, got {type(value).__name__}")
    return value


def _list(value: Any, where: str, what: str) -> LineList:
    if value is None:
        lst = LineList()
        lst.file, lst.line, lst.lines = where.rsplit(":", 1)[0], 0, []
        return lst
    if not isinstance(value, LineList):
        raise _fail(where, f"{what} must be a list, got {type(value).__name__}")
    return value


def _keys(d: LineDict, allowed: set[str], what: str) -> None:
    for key in d:
        if key not in allowed:
            raise _fail(d.where(key), f"{what}: {_unknown('key', key, allowed)} (known: {', '.join(sorted(allowed))})")


def _number(value: Any, where: str, what: str, lo: float | None = None, lo_open: bool = False,
            hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(where, f"{what} must be a number, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer literal beyond any float (10**400)
        raise _fail(where, f"{what} must be finite, got an integer of {value.bit_length()} bits") from None
    if not math.isfinite(v):
        raise _fail(where, f"{what} must be finite, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v <= lo)):
        raise _fail(where, f"{what} must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise _fail(where, f"{what} must be at most {hi:g}, got {v:g}")
    return v


def _magnitude(value: Any, where: str, what: str, limit: float) -> float:
    """A finite number with |value| <= limit."""
    v = _number(value, where, what)
    if abs(v) > limit:
        raise _fail(where, f"{what} must be within [-{limit:g}, {limit:g}], got {v:g}")
    return v


def _bool(value: Any, where: str, what: str) -> bool:
    if not isinstance(value, bool):
        raise _fail(where, f"{what} must be true or false, got {value!r}")
    return value


def _str(value: Any, where: str, what: str) -> str:
    if not isinstance(value, str) or not value:
        raise _fail(where, f"{what} must be a name (a non-empty string), got {value!r}")
    return value


class _FileLoader:
    """Parses one sequence file against a catalog; cross-file checks happen in `load_book`."""

    def __init__(self, data: Any, file: str, catalog: Catalog, flags: dict[str, bool]):
        self.file = file
        self.cat = catalog
        self.flags = flags
        if data is None:
            raise SequenceError(f"{file}:1: the file is empty (expected `sequences:`)")
        if not isinstance(data, LineDict):
            raise SequenceError(f"{file}:{getattr(data, 'line', 1)}: a sequence file is a mapping with `sequences:`")
        self.data = data
        _keys(data, FILE_KEYS, "sequence file")

    # -- top level -----------------------------------------------------------------------------------
    def load(self) -> tuple[dict[str, SequenceSpec], dict[str, tuple[bool, str]]]:
        d = self.data
        declared: dict[str, tuple[bool, str]] = {}
        flags = _mapping(d.get("flags"), d.where("flags"), "flags")
        for name, value in flags.items():
            declared[str(name)] = (_bool(value, flags.where(name), f"flag {name!r}"), flags.where(name))
            self.flags.setdefault(str(name), declared[str(name)][0])
        self.file_flags = set(declared)
        if "character" in d:   # the character the file's names are written for: another one is a mistake
            who = _str(d["character"], d.where("character"), "character")
            if who != self.cat.character:
                raise _fail(d.where("character"), f"the file is written for character {who!r}, the sequencer runs "
                            f"{self.cat.character!r} (its `character` param)")
        self.sensors = self._sensors(_mapping(d.get("sensors"), d.where("sensors"), "sensors"))
        seqs = d.get("sequences")
        if seqs is None:
            raise _fail(d.where(), "a sequence file needs `sequences:` (name -> sequence)")
        seqs = _mapping(seqs, d.where("sequences"), "sequences")
        if not seqs:
            raise _fail(d.where("sequences"), "`sequences:` is empty")
        out = {}
        for name, body in seqs.items():
            out[str(name)] = self._sequence(str(name), _mapping(body, seqs.where(name), f"sequence {name!r}"),
                                            seqs.where(name))
        return out, declared

    # -- sensors -------------------------------------------------------------------------------------
    def _sensors(self, section: LineDict) -> dict[str, SensorSpec]:
        out: dict[str, SensorSpec] = {}
        for name, raw in section.items():
            where = section.where(name)
            raw = _mapping(raw, where, f"sensor {name!r}")
            params = {k: v for k, v in raw.items() if k not in ("kind", "from", "doc")}
            if raw.get("from") is not None:
                if raw.get("from") != "sim":
                    raise _fail(raw.where("from"), f"sensor {name!r}: `from:` can only be sim")
                kind = "sim"
            else:
                if "kind" not in raw:
                    kinds = ", ".join(k for k in conditions.KINDS if k != "sim")
                    raise _fail(where, f"sensor {name!r} needs `kind:` ({kinds}) or `from: sim`")
                kind = raw["kind"]
                if not isinstance(kind, str) or kind not in conditions.KINDS or kind == "sim":
                    known = [k for k in conditions.KINDS if k != "sim"]
                    raise _fail(raw.where("kind"), f"sensor {name!r}: {_unknown('kind', kind, known)} (kinds: "
                                f"{', '.join(k for k in conditions.KINDS if k != 'sim')}, or `from: sim`)")
            spec = conditions.PARAMS[kind]
            for key, value in params.items():
                kw = raw.where(key)
                if key not in spec:
                    raise _fail(kw, f"sensor {name!r} ({kind}): {_unknown('parameter', key, spec)} "
                                f"(known: {', '.join(sorted(spec)) or 'none'})")
                params[key] = self._sensor_value(spec[key][1], value, kw, f"sensor {name!r}: {key}")
            for key, (required, _t) in spec.items():
                if required and key not in params:
                    raise _fail(where, f"sensor {name!r} ({kind}) needs `{key}:`")
            if kind in ("height_below", "height_above") and ("height" in params) == ("fraction" in params):
                raise _fail(where, f"sensor {name!r} ({kind}) needs exactly one of `height:` (m) or `fraction:`")
            if kind == "com_velocity" and "above" not in params and "below" not in params:
                raise _fail(where, f"sensor {name!r} (com_velocity) needs `above:` and/or `below:` (m/s)")
            self._sensor_sense(name, kind, params, raw)
            out[str(name)] = SensorSpec(str(name), kind, where, params, str(params.pop("event", "sensor")))
        return out

    def _sensor_sense(self, name: str, kind: str, params: dict[str, Any], raw: LineDict) -> None:
        """Values that would make a sensor never (or always) active: refused, naming the parameter."""
        for key in ("hysteresis", "force", "min_force", "fraction"):
            if key in params and params[key] < 0:
                raise _fail(raw.where(key), f"sensor {name!r}: {key} must be >= 0, got {params[key]:g}")
        if kind == "near" and params["distance"] <= 0:
            raise _fail(raw.where("distance"), f"sensor {name!r}: distance must be > 0 (m), got "
                        f"{params['distance']:g}: the bodies could never be that close")
        if kind == "region" and bool(np.any(params["lo"] > params["hi"])):
            raise _fail(raw.where("lo"), f"sensor {name!r}: lo {params['lo'].tolist()} is above hi "
                        f"{params['hi'].tolist()} on some axis: the region is empty")
        if kind == "com_velocity" and "above" in params and "below" in params and params["above"] >= params["below"]:
            raise _fail(raw.where("above"), f"sensor {name!r}: above ({params['above']:g}) must be below `below` "
                        f"({params['below']:g}): no speed is both")

    def _sensor_value(self, kind: str, value: Any, where: str, what: str) -> Any:
        if kind == "number":
            return _number(value, where, what)
        if kind == "str":
            return _str(value, where, what)
        if kind == "axis":
            if value not in conditions.AXES:
                raise _fail(where, f"{what} must be one of {', '.join(conditions.AXES)}, got {value!r}")
            return value
        if kind == "vec3":
            if not isinstance(value, list) or len(value) != 3:
                raise _fail(where, f"{what} must be [x, y, z], got {value!r}")
            return np.array([_number(v, where, what) for v in value])
        if kind == "body":
            return self._body(value, where, what, real=True)
        raise AssertionError(kind)

    def _body(self, value: Any, where: str, what: str, real: bool = False) -> str:
        name = _str(value, where, what)
        if real:
            body = self.cat.link_body(name)
            if body not in self.cat.body_names:
                raise _fail(where, f"{what}: {_unknown('body', name, self._body_choices())} "
                            f"(bodies: {', '.join(self.cat.body_names)})")
            return body
        if not self.cat.is_body(self.cat.link_body(name)):
            known = [*self._body_choices(), *GROUND_NAMES, "skeleton"]
            raise _fail(where, f"{what}: {_unknown('body', name, known)} (bodies: {', '.join(self.cat.body_names)}; "
                        f"also {', '.join(GROUND_NAMES)} for the ground, * for any, skeleton for the character)")
        return self.cat.link_body(name)

    def _body_choices(self) -> list[str]:
        return [*self.cat.body_names, *(self.cat.link_aliases or {})]

    def _joint(self, value: Any, where: str, what: str) -> str:
        name = _str(value, where, what)
        if name not in self.cat.joint_names:
            raise _fail(where, f"{what}: {_unknown('joint', name, self.cat.joint_names)} "
                        f"(joints: {', '.join(self.cat.joint_names)})")
        return name

    def _guard(self, value: Any, where: str) -> Guard:
        text = _str(value, where, "if")
        parts = text.split()
        if len(parts) == 2 and parts[0] == "not":
            flag, want = parts[1], False
        elif len(parts) == 1:
            flag, want = parts[0].lstrip("!"), not parts[0].startswith("!")
        else:
            raise _fail(where, f"if: expected `FLAG` or `not FLAG`, got {text!r}")
        if flag not in self.file_flags:
            raise _fail(where, f"if: {_unknown('flag', flag, self.file_flags)} (declare it under `flags:`; "
                        f"declared: {', '.join(sorted(self.file_flags)) or 'none'})")
        return Guard(flag, want)

    # -- a sequence ------------------------------------------------------------------------------------
    def _sequence(self, name: str, d: LineDict, where: str) -> SequenceSpec:
        _keys(d, SEQUENCE_KEYS, f"sequence {name!r}")
        states_raw = d.get("states")
        if not isinstance(states_raw, LineDict) or not states_raw:
            raise _fail(d.where("states") if "states" in d else where, f"sequence {name!r} needs `states:` "
                        "(state name -> state)")
        defaults = _mapping(d.get("defaults"), d.where("defaults"), "defaults")
        _keys(defaults, DEFAULT_KEYS, f"sequence {name!r} defaults")
        layer = d.get("layer", "keyframe")
        if not isinstance(layer, str) or layer not in LAYERS:
            raise _fail(d.where("layer"), f"layer must be one of {', '.join(LAYERS)}, got {layer!r}"
                        f"{did_you_mean(layer, LAYERS) if isinstance(layer, str) else ''}")
        if not isinstance(d.get("doc", ""), str):
            raise _fail(d.where("doc"), f"sequence {name!r}: doc must be text, got {type(d['doc']).__name__}")
        expiry = _number(d.get("expiry", 0.3), d.where("expiry"), "expiry", 0.0, lo_open=True,
                         hi=_sim_bound("targets.expiry")[1])
        states: dict[str, StateSpec] = {}
        mirrors: list[tuple[str, LineDict]] = []
        for sname, raw in states_raw.items():
            sname = str(sname)
            raw = _mapping(raw, states_raw.where(sname), f"state {sname!r}")
            if "mirror_of" in raw:
                mirrors.append((sname, raw))
            else:
                states[sname] = self._state(sname, raw, states_raw.where(sname), defaults)
        partner: dict[str, str] = {}
        for sname, raw in mirrors:
            src = _str(raw["mirror_of"], raw.where("mirror_of"), "mirror_of")
            if src == sname:
                raise _fail(raw.where("mirror_of"), f"state {sname!r}: mirror_of names the state itself; mirror "
                            "another state")
            if src not in states:
                if src in dict(mirrors):
                    raise _fail(raw.where("mirror_of"), f"state {sname!r}: mirror_of {src!r} is itself a mirror; "
                                "mirror the original state")
                raise _fail(raw.where("mirror_of"), f"state {sname!r}: mirror_of names "
                            f"{_unknown('state', src, states)} (states: {_listed(states_raw)})")
            if src in partner:
                raise _fail(raw.where("mirror_of"), f"state {sname!r}: {src!r} already has a mirror "
                            f"({partner[src]!r})")
            partner[src], partner[sname] = sname, src
        for sname, raw in mirrors:
            states[sname] = self._mirror_state(sname, raw, states_raw.where(sname), states[raw["mirror_of"]],
                                               partner)
        ordered = {str(s): states[str(s)] for s in states_raw}
        start = _str(d["start"], d.where("start"), "start") if "start" in d else next(iter(ordered))
        if start not in ordered:
            raise _fail(d.where("start"), f"sequence {name!r}: start state {start!r} is not one of its states"
                        f"{did_you_mean(start, ordered)} ({_listed(ordered)})")
        seq = SequenceSpec(name=name, where=where, file=self.file, start=str(start), states=ordered,
                           transitions=self._transitions(d.get("transitions"), d.where("transitions")),
                           enter=self._actions(d.get("enter"), d.where("enter")),
                           exit=self._actions(d.get("exit"), d.where("exit")), sensors=self.sensors,
                           expiry=expiry, layer=str(layer), doc=str(d.get("doc", "")),
                           steer=self._steer(d.get("steer"), d.where("steer"), name) if "steer" in d else None)
        self._check_names(seq)
        if seq.steer is not None:
            uprights = [(sn, t) for sn, st in ordered.items() for t in st.feedback
                        if isinstance(t, Upright) and t.axis == "pitch"]
            if not uprights:
                raise _fail(seq.steer.where, f"sequence {name!r}: `steer` leans the `upright` feedback terms, and "
                            "no state of this sequence has one")
            if seq.steer.turn_rate and not any(isinstance(t, Upright) and t.axis == "yaw"
                                               for st in ordered.values() for t in st.feedback):
                raise _fail(seq.steer.where, f"sequence {name!r}: steer.turn_rate turns the heading that `upright` "
                            "terms with axis yaw hold, and no state of this sequence has one")
            for sn, t in uprights:
                if not seq.steer.lean_lo <= t.pitch <= seq.steer.lean_hi:
                    raise _fail(seq.steer.where, f"sequence {name!r}: state {sn!r} leans {math.degrees(t.pitch):g} "
                                "deg, outside steer.lean_range")
        return seq

    def _steer(self, value: Any, where: str, name: str) -> SteerSpec:
        d = _mapping(value, where, "steer")
        _keys(d, STEER_KEYS, f"sequence {name!r} steer")
        for key in ("lean_per_speed", "lean_range"):
            if key not in d:
                raise _fail(where, f"sequence {name!r} steer: needs `{key}`")
        per = _magnitude(d["lean_per_speed"], d.where("lean_per_speed"), "steer.lean_per_speed", 2 * MAX_LEAN_DEG)
        rng = _list(d["lean_range"], d.where("lean_range"), "steer.lean_range")
        if len(rng) != 2:
            raise _fail(d.where("lean_range"), "steer.lean_range is [lowest, highest] lean in degrees")
        lo, hi = (_magnitude(v, rng.where(i), "steer.lean_range", MAX_LEAN_DEG) for i, v in enumerate(rng))
        if not lo < hi:
            raise _fail(d.where("lean_range"), f"steer.lean_range: lowest ({lo:g}) must be below highest ({hi:g})")
        turn = _number(d.get("turn_rate", 0.0), d.where("turn_rate"), "steer.turn_rate", 0.0, hi=MAX_TURN_RATE_DEG)
        return SteerSpec(math.radians(per), math.radians(lo), math.radians(hi), where, math.radians(turn))

    # -- a state ---------------------------------------------------------------------------------------
    def _state(self, name: str, d: LineDict, where: str, defaults: LineDict) -> StateSpec:
        _keys(d, STATE_KEYS, f"state {name!r}")

        def pick(key: str) -> tuple[Any, LineDict]:
            return (d[key], d) if key in d else (defaults.get(key), defaults)

        joints: dict[str, tuple[float, float, float]] = {}
        pose_name = ""
        pose_gain = 1.0
        blend = None
        if "pose" in d:
            pose_name = _str(d["pose"], d.where("pose"), "pose")
            if pose_name not in self.cat.poses:
                raise _fail(d.where("pose"), f"state {name!r}: {_unknown('pose', pose_name, self.cat.poses.names())} "
                            f"(poses: {', '.join(self.cat.poses.names())})")
            pose = self.cat.pose(pose_name)
            for j, q, ks, kd in zip(pose.joints, pose.q_rad, pose.ks, pose.kd, strict=True):
                joints[j] = (float(q), float(ks), float(kd))
            pose_gain = float(pose.pose_gain)
            blend = pose.blend
        inline = _mapping(d.get("joints"), d.where("joints"), "joints")
        for j, deg in inline.items():
            jw = inline.where(j)
            self._joint(j, jw, f"state {name!r}: joints")
            v = _number(deg, jw, f"state {name!r}: {j}")
            lo, hi = self.cat.degrees_range(j)
            if not lo - 1e-9 <= v <= hi + 1e-9:
                raise _fail(jw, f"state {name!r}: {j} = {v:g} deg is outside its range [{lo:g}, {hi:g}]")
            old = joints.get(j, (0.0, math.nan, math.nan))
            joints[j] = (math.radians(v), old[1], old[2])
        clip, clip_loop, clip_from, clip_lead, follow = (self._clip(d, name, joints) if "clip" in d
                                                         else (None, False, 0.0, False, None))
        if not joints and "pose" not in d:
            stop = d.get("stop", False) is True
            if not stop:
                raise _fail(where, f"state {name!r} needs `pose:` (a pose name) and/or `joints:`")
        value, src = pick("gains")
        gains = _mapping(value, _where(src, "gains"), "gains")
        for j, g in gains.items():
            gw = gains.where(j)
            self._joint(j, gw, f"state {name!r}: gains")
            g = _mapping(g, gw, f"gains for {j}")
            _keys(g, {"ks", "kd"}, f"gains for {j}")
            q, ks, kd = joints.get(j, (math.nan, math.nan, math.nan))
            if math.isnan(q):
                raise _fail(gw, f"state {name!r}: gains for {j}, which the state's pose does not set")
            ks = _number(g["ks"], g.where("ks"), f"{j} ks", 0.0, hi=KS_MAX) if "ks" in g else ks
            kd = _number(g["kd"], g.where("kd"), f"{j} kd", 0.0, hi=KD_MAX) if "kd" in g else kd
            joints[j] = (q, ks, kd)
        value, src = pick("pose_gain")
        if value is not None:
            pose_gain = _number(value, _where(src, "pose_gain"), "pose_gain", 0.0, hi=POSE_GAIN_MAX)
        elif pose_gain > POSE_GAIN_MAX:  # the pose library's value: the sim would refuse every target of the state
            raise _fail(d.where("pose"), f"state {name!r}: pose {pose_name!r} has pose_gain {pose_gain:g}, more "
                        f"than the simulation takes ({POSE_GAIN_MAX:g}); set `pose_gain:` in the state")
        value, src = pick("blend")
        if value is not None:
            blend = _number(value, _where(src, "blend"), "blend", 0.0, hi=BLEND_MAX)
        value, src = pick("feedback")
        feedback = self._feedback(value, _where(src, "feedback"), name)
        for term in feedback:
            if term.joint not in joints:
                raise _fail(_where(src, "feedback"), f"state {name!r}: feedback on {term.joint}, which the "
                            "state's pose does not set (feedback adds to the pose's angle)")
        value, src = pick("key")
        key = self._key(value, _where(src, "key"), joints)
        order = tuple(j for j in self.cat.joint_names if j in joints)
        for j in order:   # a pose library's gains (the state's own were checked above)
            _q, ks, kd = joints[j]
            if ks > KS_MAX or kd > KD_MAX:
                raise _fail(d.where("pose") if "pose" in d else where, f"state {name!r}: {j} gains ks {ks:g}, kd "
                            f"{kd:g} are beyond what the simulation takes (ks <= {KS_MAX:g}, kd <= {KD_MAX:g})")
        stop = _bool(d.get("stop", False), d.where("stop"), "stop")
        release = _bool(d.get("release", False), d.where("release"), "release")
        if release and not stop:
            raise _fail(d.where("release"), f"state {name!r}: release only goes with stop: true")
        transitions = self._transitions(d.get("transitions"), d.where("transitions"))
        if stop and transitions:
            raise _fail(d.where("transitions"), f"state {name!r} is a stop state: it cannot have transitions")
        return StateSpec(
            name=name, where=where, pose=pose_name, joints=order,
            q=np.array([joints[j][0] for j in order]), ks=np.array([joints[j][1] for j in order]),
            kd=np.array([joints[j][2] for j in order]), pose_gain=pose_gain,
            blend=DEFAULT_BLEND if blend is None else float(blend), feedback=feedback,
            enter=self._actions(d.get("enter"), d.where("enter")), exit=self._actions(d.get("exit"), d.where("exit")),
            transitions=transitions, stop=stop, release=release, key=key,
            pose_label=pose_name or name, clip=clip, clip_loop=clip_loop, clip_from=clip_from,
            clip_lead=clip_lead, clip_follow=follow)

    def _clip(self, d: LineDict, name: str, joints: dict) -> tuple[Any, bool, float, bool, Any]:
        """`clip: FILE` or `{file, from, loop, lead, follow: {kx, kv}}`: a reference clip (gambol.motion.clip)
        whose joints the state streams every tick from `from` seconds in; its first frame stands in as the
        state's pose (gains and feedback may name its joints). docs/motion.md."""
        from gambol.motion.clip import Clip, ClipError

        w = d.where("clip")
        spec = d["clip"] if isinstance(d["clip"], LineDict) else LineDict({"file": d["clip"]})
        _keys(spec, {"file", "from", "loop", "lead", "follow"}, "clip")
        path = Path(_str(spec.get("file"), w, "clip file"))
        if not path.is_absolute():
            path = Path(self.file).parent / path
        try:
            clip = Clip(path)
        except ClipError as exc:
            raise _fail(w, f"state {name!r}: {exc}") from None
        start = _number(spec.get("from", 0.0), spec.where("from") if "from" in spec else w, "clip from", 0.0)
        first = clip.sample(start)
        for j, q in zip(clip.joints, first, strict=True):
            self._joint(j, w, f"state {name!r}: clip {path.name}")
            old = joints.get(j, (0.0, math.nan, math.nan))
            joints[j] = (float(q), old[1], old[2])
        follow = None
        if "follow" in spec:  # the upright terms lean to keep the root on the clip's root track
            f = _mapping(spec["follow"], spec.where("follow"), "clip follow")
            _keys(f, {"kx", "kv"}, "clip follow")
            if not clip.has_root:
                raise _fail(spec.where("follow"), f"state {name!r}: follow: the clip {path.name} has no root "
                            "track")
            follow = (_number(f.get("kx", 0.0), f.where("kx"), "kx", 0.0),
                      _number(f.get("kv", 0.0), f.where("kv"), "kv", 0.0))
        return (clip, _bool(spec.get("loop", False), spec.where("loop") if "loop" in spec else w, "loop"), start,
                _bool(spec.get("lead", False), spec.where("lead") if "lead" in spec else w, "lead"), follow)

    def _key(self, value: Any, where: str, joints: dict) -> tuple[str, ...]:
        if value is None:
            return ()
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list):
            raise _fail(where, f"key must be a joint or a list of joints, got {value!r}")
        out = []
        for j in value:
            self._joint(j, where, "key")
            if j not in joints:
                raise _fail(where, f"key joint {j} is not set by the state's pose")
            out.append(j)
        return tuple(out)

    def _feedback(self, value: Any, where: str, state: str) -> list[Balance | Upright]:
        terms: list[Balance | Upright] = []
        items = _list(value, where, "feedback")
        for i, item in enumerate(items):
            iw = items.where(i)
            item = _mapping(item, iw, "a feedback term")
            if len(item) != 1 or next(iter(item)) not in ("balance", "upright"):
                raise _fail(iw, "a feedback term is `balance: {...}` or `upright: {...}`")
            kind = next(iter(item))
            p = _mapping(item[kind], item.where(kind), kind)
            if kind == "balance":
                _keys(p, {"joint", "ref", "cd", "cv", "axis", "frame", "range", "band"}, "balance")
                joint = self._joint(p.get("joint"), p.where("joint"), "balance joint")
                refs = p.get("ref")
                if refs is None:
                    raise _fail(p.where(), "balance needs `ref:` (the stance foot, or a list of bodies)")
                refs = refs if isinstance(refs, list) else [refs]
                if not refs:
                    raise _fail(p.where("ref"), "balance ref: an empty list (name the stance foot, or bodies to "
                                "average)")
                ref = tuple(self._body(r, p.where("ref"), "balance ref", real=True) for r in refs)
                axis = p.get("axis", "forward")
                if axis not in ("forward", "left"):
                    raise _fail(p.where("axis"), f"balance axis must be forward or left, got {axis!r}")
                frame = p.get("frame", "world")
                if frame not in ("world", "joint"):
                    raise _fail(p.where("frame"), f"balance frame must be world or joint, got {frame!r}")
                if frame == "world" and not self.cat.pitch_sign.get(joint):
                    raise _fail(p.where("joint"), f"balance frame world: joint {joint} does not turn about the "
                                "sideways axis (use frame: joint)")
                lo, hi = -math.inf, math.inf
                if "range" in p:
                    r = p["range"]
                    if not isinstance(r, list) or len(r) != 2:
                        raise _fail(p.where("range"), "range must be [min, max] in degrees")
                    lo = math.radians(_number(r[0], p.where("range"), "range min"))
                    hi = math.radians(_number(r[1], p.where("range"), "range max"))
                    if lo > hi:
                        raise _fail(p.where("range"), "range: min is above max")
                band = None
                if "band" in p:
                    b = p["band"]
                    if not isinstance(b, list) or len(b) != 2:
                        raise _fail(p.where("band"), "band must be [low, high] in degrees (the offset it ignores)")
                    band = (math.radians(_number(b[0], p.where("band"), "band low")),
                            math.radians(_number(b[1], p.where("band"), "band high")))
                    if band[0] > band[1]:
                        raise _fail(p.where("band"), "band: low is above high")
                for k in ("cd", "cv"):
                    if k not in p:
                        raise _fail(p.where(), f"balance needs `{k}:` (rad per m, rad per m/s)")
                terms.append(Balance(joint, ref, _magnitude(p["cd"], p.where("cd"), "cd", MAX_FEEDBACK_GAIN),
                                     _magnitude(p["cv"], p.where("cv"), "cv", MAX_FEEDBACK_GAIN), str(axis),
                                     str(frame), lo, hi, band))
            else:
                _keys(p, {"joint", "axis", "pitch", "roll", "track", "kp", "kd", "joint_kd", "max_torque", "add",
                          "gain"},
                      "upright")
                joint = self._joint(p.get("joint"), p.where("joint"), "upright joint")
                axis = p.get("axis", "pitch")
                if axis not in UPRIGHT_AXES:
                    raise _fail(p.where("axis"), f"upright axis must be pitch, roll or yaw, got {axis!r}")
                if not self.cat.axis_sign(joint, axis):
                    raise _fail(p.where("joint"), f"upright: joint {joint} does not turn about the "
                                f"{UPRIGHT_AXES[axis]} axis (axis: {axis})")
                for key, only in (("pitch", "pitch"), ("roll", "roll"), ("track", "yaw")):
                    if key in p and axis != only:
                        raise _fail(p.where(key), f"upright: `{key}` is for axis {only}, this term has axis {axis}")
                goal = p.get("roll", 0.0) if axis == "roll" else p.get("pitch", 0.0)
                add = _bool(p.get("add", False), p.where("add"), "add")
                if "gain" in p and not add:
                    raise _fail(p.where("gain"), "upright: `gain` only goes with `add: true` (without it the term "
                                "holds the attitude with kp and kd)")
                terms.append(Upright(
                    joint, math.radians(_magnitude(goal, p.where(axis if axis != "yaw" else "joint"), axis,
                                                   MAX_LEAN_DEG)),
                    _number(p.get("kp", 800.0), p.where("kp"), "kp", 0.0, lo_open=True, hi=KS_MAX),
                    _number(p.get("kd", 100.0), p.where("kd"), "kd", 0.0, hi=KD_MAX),
                    _number(p.get("joint_kd", 10.0), p.where("joint_kd"), "joint_kd", 0.0, hi=KD_MAX),
                    _number(p.get("max_torque", 300.0), p.where("max_torque"), "max_torque", 0.0, lo_open=True,
                            hi=_sim_bound("targets.tau")[1]),
                    str(axis), _number(p.get("track", 0.0), p.where("track"), "track", 0.0, hi=MAX_FEEDBACK_GAIN),
                    add, _number(p.get("gain", 1.0), p.where("gain"), "gain", 0.0, hi=MAX_FEEDBACK_GAIN)))
        # one term per joint, except a banded balance term (a push response), which adds to a balance term
        joints = [t.joint for t in terms if not (isinstance(t, Balance) and t.band is not None)]
        banded = [t.joint for t in terms if isinstance(t, Balance) and t.band is not None]
        upright = {t.joint for t in terms if isinstance(t, Upright)}
        if len(set(joints)) != len(joints) or len(set(banded)) != len(banded) or upright & set(banded):
            raise _fail(where, f"state {state!r}: two feedback terms on the same joint")
        return terms

    # -- mirrored states -----------------------------------------------------------------------------------
    def _mirror_state(self, name: str, d: LineDict, where: str, src: StateSpec, partner: dict[str, str]
                      ) -> StateSpec:
        for key in d:
            if key not in MIRROR_KEYS:
                raise _fail(d.where(key), f"state {name!r} (mirror_of {src.name!r}): {key!r} cannot be changed in a "
                            f"mirrored state (allowed: {', '.join(sorted(MIRROR_KEYS))})")
        cat = self.cat
        joints, q, ks, kd = cat.mirror_pose_arrays(src.joints, src.q, src.ks, src.kd)
        mname = cat.mirror_name

        def mirror_action(a: Action) -> Action:
            f = dict(a.fields)
            if a.kind in ("physics", "push") and f.get("body"):
                f["body"] = mname(f["body"])
            if a.kind in ("attach", "detach"):
                f["link"] = mname(f["link"])
            return Action(a.kind, f, a.where, a.guard)

        def mirror_transition(t: Transition) -> Transition:
            trig = t.trigger
            if trig is not None:
                c = trig.contact
                if c is not None:
                    c = Contact(mname(c.a), mname(c.b), c.min_force, c.phase)
                sensor = trig.name
                if trig.kind == "sensor" and mname(sensor) in self.sensors:
                    sensor = mname(sensor)
                trig = Trigger(trig.kind, sensor, c, trig.level, trig.active, dict(trig.match))
            return Transition(partner.get(t.to, t.to) if t.to else "", t.sequence, t.after, trig, t.guard, t.where)

        feedback: list[Balance | Upright] = []
        for term in src.feedback:
            if isinstance(term, Balance):
                joint, sign = cat.mirror_joint(term.joint)
                # the mirrored joint's angle is sign x the original's, and sideways (axis left) distances and
                # speeds change sign in the mirror
                flip = -sign if term.axis == "left" else sign
                lo, hi = (term.lo, term.hi) if sign > 0 else (-term.hi, -term.lo)
                band = term.band if term.band is None or sign > 0 else (-term.band[1], -term.band[0])
                feedback.append(Balance(joint, tuple(mname(r) for r in term.ref), flip * term.cd, flip * term.cv,
                                        term.axis, term.frame, lo, hi, band))
            else:
                goal = -term.pitch if term.axis == "roll" else term.pitch  # a sideways tilt mirrors
                feedback.append(Upright(cat.mirror_joint(term.joint)[0], goal, term.kp, term.kd, term.joint_kd,
                                        term.max_torque, term.axis, term.track, term.add, term.gain))
        label = src.pose_label
        if src.pose:
            twins = [p for p in cat.poses.names() if cat.poses.get(p).mirror_of == src.pose]
            label = twins[0] if twins else f"{src.pose} (mirrored)"
        stop = _bool(d.get("stop", src.stop), d.where("stop"), "stop")
        transitions = (self._transitions(d["transitions"], d.where("transitions")) if "transitions" in d
                       else [mirror_transition(t) for t in src.transitions])
        if stop and transitions:
            raise _fail(where, f"state {name!r} is a stop state: it cannot have transitions")
        key = tuple(cat.mirror_joint(j)[0] for j in src.key)
        if "key" in d:
            key = self._key(d["key"], d.where("key"), dict.fromkeys(joints))
        return StateSpec(
            name=name, where=where, pose=src.pose, joints=joints, q=q, ks=ks, kd=kd,
            pose_gain=_number(d["pose_gain"], d.where("pose_gain"), "pose_gain", 0.0, hi=POSE_GAIN_MAX)
            if "pose_gain" in d else src.pose_gain,
            blend=_number(d["blend"], d.where("blend"), "blend", 0.0, hi=BLEND_MAX) if "blend" in d else src.blend,
            feedback=feedback,
            enter=(self._actions(d["enter"], d.where("enter")) if "enter" in d
                   else [mirror_action(a) for a in src.enter]),
            exit=(self._actions(d["exit"], d.where("exit")) if "exit" in d
                  else [mirror_action(a) for a in src.exit]),
            transitions=transitions, stop=stop,
            release=_bool(d.get("release", src.release), d.where("release"), "release"),
            key=key, mirror_of=src.name, pose_label=label)

    # -- transitions ----------------------------------------------------------------------------------------
    def _transitions(self, value: Any, where: str) -> list[Transition]:
        items = _list(value, where, "transitions")
        return [self._transition(_mapping(t, items.where(i), "a transition"), items.where(i))
                for i, t in enumerate(items)]

    def _transition(self, d: LineDict, where: str) -> Transition:
        _keys(d, TRANSITION_KEYS, "transition")
        if ("to" in d) == ("sequence" in d):
            raise _fail(where, "a transition needs exactly one of `to:` (a state) or `sequence:` (another sequence)")
        to = _str(d["to"], d.where("to"), "to") if "to" in d else ""
        seq = _str(d["sequence"], d.where("sequence"), "sequence") if "sequence" in d else ""
        after = _number(d["after"], d.where("after"), "after", 0.0) if "after" in d else None
        kinds = [k for k in TRIGGERS if k in d]
        if len(kinds) > 1:
            raise _fail(where, f"a transition has one trigger, this one has {', '.join(kinds)}")
        guard = self._guard(d["if"], d.where("if")) if "if" in d else None
        for extra, needs in (("args", "action"), ("match", "event"), ("level", "sensor"), ("active", "sensor")):
            if extra in d and needs not in kinds:
                raise _fail(d.where(extra), f"`{extra}:` only goes with `{needs}:`")
        if not kinds:
            if after is None:
                raise _fail(where, f"a transition needs a trigger ({', '.join(TRIGGERS)}) or `after:` (a timer)")
            return Transition(to, seq, after, None, guard, where)
        kind = kinds[0]
        kw = d.where(kind)
        value = d[kind]
        if kind == "contact":
            c = _mapping(value, kw, "contact")
            _keys(c, {"a", "b", "min_force", "phase"}, "contact")
            for k in ("a", "b"):
                if k not in c:
                    raise _fail(kw, f"contact needs `{k}:` (a body name)")
            phase = c.get("phase", "begin")
            if not isinstance(phase, str) or phase not in CONTACT_PHASES:
                raise _fail(c.where("phase"), f"contact phase must be one of {', '.join(CONTACT_PHASES)}, "
                            f"got {phase!r}{did_you_mean(phase, CONTACT_PHASES) if isinstance(phase, str) else ''}")
            trig = Trigger("contact", contact=Contact(
                self._body(c["a"], c.where("a"), "contact a"), self._body(c["b"], c.where("b"), "contact b"),
                _number(c.get("min_force", 0.0), c.where("min_force"), "min_force", 0.0), str(phase)))
        elif kind == "sensor":
            name = _str(value, kw, "sensor")
            if name not in self.sensors:
                raise _fail(kw, f"{_unknown('sensor', name, self.sensors)} (declare it under `sensors:`; declared: "
                            f"{', '.join(self.sensors) or 'none'})")
            level = _bool(d.get("level", False), d.where("level"), "level")
            if level and self.sensors[name].kind == "sim":
                raise _fail(d.where("level"), f"sensor {name!r} comes from the sim's events: it has no level")
            active = _bool(d.get("active", True), d.where("active"), "active")
            trig = Trigger("sensor", name, level=level, active=active)
            if not trig.active and self.sensors[name].kind == "sim":
                raise _fail(d.where("active"), f"sensor {name!r} comes from the sim's events: only active: true")
        elif kind == "event":
            name = _str(value, kw, "event")
            if name not in EVENT_KINDS:
                raise _fail(kw, f"{_unknown('event kind', name, EVENT_KINDS)} (kinds: {', '.join(EVENT_KINDS)})")
            match = _mapping(d.get("match"), d.where("match"), "match")
            _plain(match, d.where("match"), "match")   # refuses an alias bomb
            trig = Trigger("event", name, match=dict(match))
        else:
            name = _str(value, kw, kind)
            args = _mapping(d.get("args"), d.where("args"), "args")
            _plain(args, d.where("args"), "args")
            trig = Trigger(kind, name, match=dict(args))
        return Transition(to, seq, after, trig, guard, where)

    # -- actions ---------------------------------------------------------------------------------------------
    def _actions(self, value: Any, where: str) -> list[Action]:
        items = _list(value, where, "actions")
        return [self._action(_mapping(a, items.where(i), "an action"), items.where(i)) for i, a in enumerate(items)]

    def _action(self, d: LineDict, where: str) -> Action:
        kinds = [k for k in ACTION_KINDS if k in d]
        if len(kinds) != 1:
            raise _fail(where, f"an action is exactly one of {', '.join(ACTION_KINDS)} (with `if:` optional)")
        kind = kinds[0]
        guard = self._guard(d["if"], d.where("if")) if "if" in d else None
        kw = d.where(kind)
        if kind == "physics":
            _keys(d, {"physics", "body", "args", "if", "doc"}, "physics action")
            op = _str(d["physics"], kw, "physics")
            if op not in PHYSICS_OPS:
                raise _fail(kw, f"{_unknown('physics op', op, PHYSICS_OPS)} (ops: {', '.join(PHYSICS_OPS)})")
            body = self._body(d["body"], d.where("body"), "physics body", real=True) if "body" in d else ""
            args = _mapping(d.get("args"), d.where("args"), "args")
            return Action("physics", {"op": op, "body": body, "args": _plain(args, d.where("args"), "args")}, where,
                          guard)
        _keys(d, {kind, "if", "doc"}, f"{kind} action")
        f = _mapping(d[kind], kw, kind)
        if kind in ("attach", "detach"):
            _keys(f, {"link", "obj"}, kind)
            link = _str(f.get("link"), f.where("link"), "link")
            if not self.cat.is_character_link(link):
                raise _fail(f.where("link"), f"{kind}: {link!r} is not a body of the character")
            obj = self._body(f.get("obj"), f.where("obj"), f"{kind} obj", real=True)
            if obj in self.cat.character_bodies:
                raise _fail(f.where("obj"), f"{kind}: obj {obj!r} is part of the character (attach a scene prop)")
            return Action(kind, {"link": link, "obj": obj}, where, guard)
        if kind == "push":
            _keys(f, {"body", "force", "duration"}, "push")
            body = self._body(f.get("body"), f.where("body"), "push body", real=True)
            force = f.get("force")
            if not isinstance(force, list) or len(force) != 3:
                raise _fail(f.where("force"), "push force must be [fx, fy, fz] (N)")
            force = [_number(v, f.where("force"), "force") for v in force]
            if math.hypot(*force) > PUSH_FORCE_MAX:
                raise _fail(f.where("force"), f"push force: {math.hypot(*force):g} N, more than the simulation takes "
                            f"({PUSH_FORCE_MAX:g} N)")
            duration = _number(f.get("duration", 0.2), f.where("duration"), "duration", 0.0, lo_open=True,
                               hi=PUSH_DURATION_MAX)
            return Action("push", {"body": body, "force": force, "duration": duration}, where, guard)
        _keys(f, {"target", "op", "name", "args"}, "command")
        op = _str(f.get("op"), f.where("op"), "op")
        if op not in COMMAND_OPS:
            raise _fail(f.where("op"), f"command: {_unknown('op', op, COMMAND_OPS)} (ops: {', '.join(COMMAND_OPS)})")
        cname = f.get("name", "")
        if not isinstance(cname, str):
            raise _fail(f.where("name"), f"command name must be a name (a string), got {cname!r}")
        return Action("command", {"target": _str(f.get("target", "*"), f.where("target"), "target"),
                                  "op": op, "name": cname,
                                  "args": _plain(_mapping(f.get("args"), f.where("args"), "args"), f.where("args"),
                                                 "args")}, where, guard)

    # -- names inside one sequence ----------------------------------------------------------------------------
    def _check_names(self, seq: SequenceSpec) -> None:
        for t in _all_transitions(seq):
            if t.to and t.to not in seq.states:
                raise _fail(t.where, f"transition to {_unknown('state', t.to, seq.states)} (states of {seq.name!r}: "
                            f"{_listed(seq.states)})")


def _key_name(k: Any) -> str:
    # YAML 1.1 reads the bare keys `on` / `off` (and yes/no) as booleans; PhysicsCommand args mean `on`
    if k is True:
        return "on"
    if k is False:
        return "off"
    return str(k)


def _plain(d: Any, where: str = "?", what: str = "args") -> Any:
    """Plain dicts and lists (`on` / `off` keys restored), refusing more than MAX_ARG_VALUES values: YAML
    aliases let a few lines name millions (a "billion laughs" file), which would be copied and sent."""
    budget = [MAX_ARG_VALUES]

    def walk(x: Any) -> Any:
        budget[0] -= 1
        if budget[0] < 0:
            raise _fail(where, f"{what}: more than {MAX_ARG_VALUES} values (YAML aliases expanding?)")
        if isinstance(x, dict):
            return {_key_name(k): walk(v) for k, v in x.items()}
        if isinstance(x, list):
            return [walk(v) for v in x]
        return x

    return walk(d)


def _all_transitions(seq: SequenceSpec):
    for s in seq.states.values():
        yield from s.transitions
    yield from seq.transitions


# ---------------------------------------------------------------------------------------------------
# graph checks
# ---------------------------------------------------------------------------------------------------
def check_graph(seq: SequenceSpec) -> None:
    """Unreachable states, dead ends and zero-duration cycles, each an error naming the state's line."""
    reach = {seq.start}
    todo = [seq.start]
    global_targets = [t.to for t in seq.transitions if t.to]
    while todo:
        s = todo.pop()
        for t in list(seq.states[s].transitions) + list(seq.transitions):
            if t.to and t.to not in reach:
                reach.add(t.to)
                todo.append(t.to)
    for name, st in seq.states.items():
        if name not in reach:
            raise _fail(st.where, f"state {name!r} of sequence {seq.name!r} is unreachable: no transition from "
                        f"the start state {seq.start!r} leads to it")
        if not st.transitions and not st.stop and not seq.transitions:
            raise _fail(st.where, f"state {name!r} has no transitions: add one, or mark it `stop: true` if the "
                        "sequence ends there")
    del global_targets
    # zero-duration cycles: edges that may fire on the first tick in a state
    edges: dict[str, list[Transition]] = {}
    for name, st in seq.states.items():
        edges[name] = [t for t in list(st.transitions) + list(seq.transitions) if t.to and t.instant]
    color: dict[str, int] = {}
    path: list[tuple[str, Transition | None]] = []

    def visit(root: str) -> None:
        # depth first without recursion (a file may chain thousands of states); `path` holds the edges taken
        color[root] = 1
        stack = [(root, iter(edges[root]))]
        while stack:
            node, todo = stack[-1]
            t = next(todo, None)
            if t is None:
                color[node] = 2
                stack.pop()
                if path:
                    path.pop()
                continue
            if color.get(t.to) == 1:
                path.append((node, t))
                names = [n for n, _ in path]
                cycle = names[names.index(t.to):] + [t.to]
                first = next(tr for n, tr in path if n == t.to) if t.to in names else t
                if len(cycle) > MAX_LISTED:   # a long ring: its start and end
                    cycle = [*cycle[:10], f"... ({len(cycle) - 13} more)", *cycle[-3:]]
                raise _fail(first.where if first else seq.states[t.to].where,
                            f"sequence {seq.name!r}: zero-duration cycle {' -> '.join(cycle)}: no transition on it "
                            "waits (`after:`) or needs an event; it could loop without time passing")
            if color.get(t.to, 0) == 0:
                path.append((node, t))
                color[t.to] = 1
                stack.append((t.to, iter(edges[t.to])))

    for name in seq.states:
        if color.get(name, 0) == 0:
            visit(name)


# ---------------------------------------------------------------------------------------------------
# the entry points
# ---------------------------------------------------------------------------------------------------
def load_book(files: list[str | Path], catalog: Catalog, flags: dict[str, Any] | None = None,
              texts: dict[str, str] | None = None) -> Book:
    """Load and check sequence files (names of shipped ones or paths). `flags` override the files' defaults;
    `texts` maps a pseudo file name to YAML text (tests)."""
    sequences: dict[str, SequenceSpec] = {}
    merged: dict[str, bool] = {}
    declared: dict[str, tuple[bool, str]] = {}
    names: list[str] = []
    sources: list[tuple[str, Any]] = []
    for f in files:
        path = find_sequence_file(f)
        sources.append((str(path), load_yaml_file(path)))
    for name, text in (texts or {}).items():
        sources.append((name, load_yaml_text(text, name)))
    if not sources:
        raise SequenceError("no sequence files given")
    for file, data in sources:
        loader = _FileLoader(data, file, catalog, merged)
        seqs, file_flags = loader.load()
        for fname, (value, where) in file_flags.items():
            if fname in declared and declared[fname][0] != value:
                raise _fail(where, f"flag {fname!r} declared with default {value} here and {declared[fname][0]} at "
                            f"{declared[fname][1]}")
            declared[fname] = (value, where)
        for sname, seq in seqs.items():
            if sname in sequences:
                raise _fail(seq.where, f"sequence {sname!r} is defined twice (also at {sequences[sname].where})")
            sequences[sname] = seq
            names.append(sname)
        names.append("")
    for key, value in (flags or {}).items():
        if key not in declared:
            raise SequenceError(f"flags: unknown flag {key!r} (the sequence files declare: "
                                f"{', '.join(sorted(declared)) or 'none'})")
        if not isinstance(value, bool):
            raise SequenceError(f"flags: {key} must be true or false, got {value!r}")
        merged[key] = value
    for seq in sequences.values():
        for t in _all_transitions(seq):
            if t.sequence and t.sequence not in sequences:
                raise _fail(t.where, f"transition to {_unknown('sequence', t.sequence, sequences)} (sequences: "
                            f"{_listed(sequences)})")
        check_graph(seq)
    return Book(sequences=sequences, flags=merged, files=[f for f, _ in sources],
                first=next(n for n in names if n))
