"""The sim node's params checked before anything starts (gambol launch, gambol graph FILE).

The sim would refuse these only at configure, in its own process, after the other nodes started. Here the
scene and character are composed and compiled with MuJoCo in the calling process (a World without settling:
about 0.1 s, once per scene and character), so scene bodies, link aliases and pose names are the sim's own.
Each problem is a `ParamProblem` whose ``path`` (``("pushes", 0, "body")``) lets the launch file loader name
the line of the value, or the ``--set`` argument that gave it.
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any

# World keyword arguments the sim node sets itself from its own params: not allowed under `world:`
SIM_SETS = ("physics_dt", "control_dt", "ks_global", "seed", "pushes", "nan_policy", "initial_pose", "standby",
            "shared", "character_id")
PUSH_KEYS = ("t", "body", "force", "duration")
MODIFIER_KEYS = ("op", "body", "args")
# sensor parameters that are numbers (gambol/sim/sensors.py reads them every tick) and corner vectors
SENSOR_NUMBERS = ("height", "hysteresis", "force")
SENSOR_VECTORS = ("lo", "hi")


def error_words(exc: BaseException) -> str:
    """What an error says (a KeyError's str() would quote its message)."""
    return str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)


class ParamProblem(ValueError):
    """A bad sim param; ``path`` is where in the params it is (param name, then list indices / keys)."""

    def __init__(self, path: tuple[Any, ...], message: str) -> None:
        super().__init__(message)
        self.path = path


def _finite(value: Any) -> bool:
    """A finite number, as the World reads it: float() of a number or of a numeric string (YAML 1.1 reads
    `1e12`, without a dot, as a string; the sim has always taken it as the number)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        return False
    try:
        return math.isfinite(float(value))
    except (ValueError, OverflowError):
        return False


def _is_finite_at_least(value: Any, lo: float, open_lo: bool = False) -> bool:
    return _finite(value) and (float(value) > lo if open_lo else float(value) >= lo)


# `world:` values the World would take (float() of them) and then misbehave with: a NaN max_speed makes every
# state "diverging", a negative settle, a NaN gravity halt the run. None means the World's default.
WORLD_VALUES: dict[str, tuple[str, Any]] = {
    "max_speed": ("a finite number > 0 (m/s or rad/s)", lambda v: _is_finite_at_least(v, 0.0, True)),
    "settle": ("a finite number of seconds >= 0", lambda v: v is None or _is_finite_at_least(v, 0.0)),
    "standby_after": ("a finite number of seconds > 0", lambda v: _is_finite_at_least(v, 0.0, True)),
    "hold_damping": ("a finite number >= 0", lambda v: v is None or _is_finite_at_least(v, 0.0)),
    "hold_gain": ("a finite number >= 0", lambda v: v is None or _is_finite_at_least(v, 0.0)),
    "gravity": ("three finite numbers [gx, gy, gz] (m/s^2)",
                lambda v: v is None or isinstance(v, list) and len(v) == 3 and all(_finite(g) for g in v)),
    "limit_springs": ("true or false", lambda v: isinstance(v, bool)),
    "strict_poses": ("true or false", lambda v: isinstance(v, bool)),
}


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _check_world_values(world: dict[str, Any]) -> None:
    for key, value in world.items():
        if key in WORLD_VALUES:
            what, ok = WORLD_VALUES[key]
            if not ok(value):
                raise ParamProblem(("world", key), f"world: {key} must be {what}, got {_short(value)}")


def _check_lists(p: dict[str, Any], at: tuple[Any, ...] = ()) -> None:
    """The shape of `watch`, `sensors`, `modifiers` and `claims` (top level, or one `characters` entry at
    ``at``): what the sim's configure would index or unpack, checked before anything starts."""
    from gambol.sim.modifiers import OPS
    from gambol.sim.sensors import KINDS

    for i, pair in enumerate(p.get("watch") or []):
        if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) and x for x in pair)):
            raise ParamProblem((*at, "watch", i), f"watch {i + 1}: expected a pair of body names [bodyA, bodyB] "
                               f"(a name or '*'), got {_short(pair)}")
    names: set[str] = set()
    for i, sensor in enumerate(p.get("sensors") or []):
        if not isinstance(sensor, dict):
            raise ParamProblem((*at, "sensors", i), f"sensor {i + 1}: expected a mapping {{name, kind, ...}}, "
                               f"got {_short(sensor)}")
        for key in sensor:
            if not isinstance(key, str) or not key.isidentifier():
                raise ParamProblem((*at, "sensors", i), f"sensor {i + 1}: {key!r} is not a parameter name")
        for key in ("name", "kind"):
            if not isinstance(sensor.get(key), str) or not sensor[key]:
                raise ParamProblem((*at, "sensors", i, key) if key in sensor else (*at, "sensors", i),
                                   f"sensor {i + 1}: '{key}' must be a non-empty string, got "
                                   f"{_short(sensor.get(key))}")
        if sensor["kind"] not in KINDS:
            raise ParamProblem((*at, "sensors", i, "kind"), f"sensor {sensor['name']!r}: unknown kind "
                               f"{sensor['kind']!r} (kinds: {', '.join(KINDS)})")
        if sensor["name"] in names:
            raise ParamProblem((*at, "sensors", i, "name"), f"sensor {sensor['name']!r} is defined twice")
        names.add(sensor["name"])
        for key in ("body", "event", "a", "b", "site"):
            if key in sensor and not isinstance(sensor[key], str):
                raise ParamProblem((*at, "sensors", i, key), f"sensor {sensor['name']!r}: '{key}' must be a "
                                   f"string, got {_short(sensor[key])}")
        for key in SENSOR_NUMBERS:
            if key in sensor and not _finite(sensor[key]):
                raise ParamProblem((*at, "sensors", i, key), f"sensor {sensor['name']!r}: '{key}' must be a "
                                   f"finite number, got {_short(sensor[key])}")
        for key in SENSOR_VECTORS:
            v = sensor.get(key)
            if key in sensor and not (isinstance(v, list) and len(v) == 3 and all(_finite(x) for x in v)):
                raise ParamProblem((*at, "sensors", i, key), f"sensor {sensor['name']!r}: '{key}' must be three "
                                   f"finite numbers [x, y, z], got {_short(v)}")
        if "on_exit" in sensor and not isinstance(sensor["on_exit"], bool):
            raise ParamProblem((*at, "sensors", i, "on_exit"), f"sensor {sensor['name']!r}: 'on_exit' must be "
                               f"true or false, got {_short(sensor['on_exit'])}")
    for i, cmd in enumerate(p.get("modifiers") or []):
        if not isinstance(cmd, dict):
            raise ParamProblem((*at, "modifiers", i), f"modifier {i + 1}: expected a mapping {{op, body, args}}, "
                               f"got {_short(cmd)}")
        for key in cmd:
            if key not in MODIFIER_KEYS:
                raise ParamProblem((*at, "modifiers", i, key), f"modifier {i + 1}: unknown key {key!r} (known: "
                                   f"{', '.join(MODIFIER_KEYS)})")
        if cmd.get("op") not in OPS:
            raise ParamProblem((*at, "modifiers", i, "op") if "op" in cmd else (*at, "modifiers", i),
                               f"modifier {i + 1}: 'op' must be one of {', '.join(OPS)}, got {_short(cmd.get('op'))}")
        if "body" in cmd and not isinstance(cmd["body"], str):
            raise ParamProblem((*at, "modifiers", i, "body"), f"modifier {i + 1}: 'body' must be a body name, "
                               f"got {_short(cmd['body'])}")
        if "args" in cmd and not isinstance(cmd["args"], dict):
            raise ParamProblem((*at, "modifiers", i, "args"), f"modifier {i + 1}: 'args' must be a mapping, "
                               f"got {_short(cmd['args'])}")
    for source, globs in (p.get("claims") or {}).items():
        if not isinstance(source, str) or not source:
            raise ParamProblem((*at, "claims"), f"claims: {source!r} is not a node id")
        if not (isinstance(globs, list) and all(isinstance(g, str) and g for g in globs)):
            raise ParamProblem((*at, "claims", source), f"claims: '{source}': expected a list of joint names or "
                               f"globs, like [right_*], got {_short(globs)}")


def check_claim_globs(claims: dict[str, list[str]], joints: list[str], at: tuple[Any, ...] = (),
                      who: str = "") -> None:
    """A claim glob that matches no joint of the character is a typo: every target of that source would be
    refused, every tick."""
    import fnmatch

    for source, globs in claims.items():
        for k, pattern in enumerate(globs):
            if not any(fnmatch.fnmatchcase(j, pattern) for j in joints):
                raise ParamProblem((*at, "claims", source, k), f"{who}claims: '{source}': {pattern!r} matches no "
                                   f"joint of the character (joints: {', '.join(joints)})")


def _check_on_world(p: dict[str, Any], world: dict[str, Any]) -> None:
    """`watch`, `sensors` and `modifiers` applied to a World built as the sim's configure builds it (without
    settling): the same checks, with the same words, before anything starts."""
    from gambol.sim.world import World

    w = World(str(p["scene"]), str(p["character"]), physics_dt=1.0 / float(p["physics_rate"]),
              control_dt=1.0 / float(p["control_rate"]), initial_pose=str(p["initial_pose"]),
              **{**world, "settle": 0.0})
    check_world_setup(w, p["watch"], p["sensors"], p["modifiers"])


def check_world_setup(w: Any, watch: list, sensors: list, modifiers: list, at: tuple[Any, ...] = (),
                      who: str = "") -> None:
    """Apply ``watch``, ``sensors`` and ``modifiers`` to World ``w`` as the sim does; the first it refuses is a
    ParamProblem at ``(*at, "sensors", i)``, in the World's own words (``who``: "character red: ")."""
    steps = [("watch", i, lambda pair=pair: w.watch_contact(pair[0], pair[1])) for i, pair in enumerate(watch)]
    steps += [("sensors", i, lambda s=s: w.add_sensor(**s)) for i, s in enumerate(sensors)]
    steps += [("modifiers", i, lambda c=c: w.modifiers.apply(c["op"], c.get("body", ""), c.get("args", {})))
              for i, c in enumerate(modifiers)]
    for param, i, step in steps:
        try:
            step()
        except (ValueError, KeyError, TypeError) as exc:
            message = error_words(exc)
            label = {"sensors": "sensor", "modifiers": "modifier"}.get(param, param)
            raise ParamProblem((*at, param, i), f"{who}{label} {i + 1}: {message}") from None


def world_keys() -> list[str]:
    """The keyword arguments `world:` may hold (gambol.sim.World's, less those the sim sets itself)."""
    import inspect

    from gambol.sim.world import World

    sig = inspect.signature(World.__init__)
    return sorted(n for n, p in sig.parameters.items() if p.kind is p.KEYWORD_ONLY and n not in SIM_SETS)


@functools.lru_cache(maxsize=16)
def _names(scene: str, character: str, physics_rate: float, control_rate: float, initial_pose: str,
           world_json: str) -> tuple[frozenset[str], dict[str, str], tuple[str, ...]]:
    """Body names, link aliases and joint names of the world the sim would build (no settling, no pushes)."""
    from gambol.sim.world import World

    w = World(scene, character, physics_dt=1.0 / physics_rate, control_dt=1.0 / control_rate,
              initial_pose=initial_pose, **{**json.loads(world_json), "settle": 0.0})
    return frozenset(w.body_names), dict(w.character_cfg.get("link_aliases") or {}), tuple(w.joint_names)


def check_sim_params(p: dict[str, Any]) -> None:
    """Raise `ParamProblem` for the first mistake the sim would only find at configure (or at the push)."""
    ratio = p["physics_rate"] / p["control_rate"]
    if not (math.isfinite(ratio) and abs(ratio - round(ratio)) <= 1e-9 and round(ratio) >= 1):
        raise ParamProblem(("control_rate",), f"control_rate {p['control_rate']:g} does not divide physics_rate "
                           f"{p['physics_rate']:g} (the control period must be a whole number of physics steps)")
    duration = p.get("duration")
    if duration is not None and not (math.isfinite(duration) and duration > 0):  # a float param: finite already
        raise ParamProblem(("duration",), f"duration must be a number of simulated seconds > 0, got {duration:g}")
    from gambol.launchfile import MAX_DURATION

    if duration is not None and duration > MAX_DURATION:
        raise ParamProblem(("duration",), f"duration is at most {MAX_DURATION:g} simulated seconds, got "
                           f"{duration:g}")
    world = p["world"] or {}
    known = world_keys()
    for key in world:
        if key not in known:
            hint = " (a sim param of its own)" if key in SIM_SETS else ""
            raise ParamProblem(("world", key), f"unknown world key {key!r}{hint}; known: {', '.join(known)}")
    _check_world_values(world)
    _check_lists(p)
    for i, entry in enumerate(p.get("characters") or []):
        if isinstance(entry, dict):
            _check_lists(entry, ("characters", i))
    pushes = p["pushes"] or []
    for i, push in enumerate(pushes):
        if not isinstance(push, dict):
            raise ParamProblem(("pushes", i), f"push {i + 1}: expected a mapping {{t, body, force, duration}}")
        for key in push:
            if key not in PUSH_KEYS:
                raise ParamProblem(("pushes", i, key), f"push {i + 1}: unknown key {key!r} (known: "
                                   f"{', '.join(PUSH_KEYS)})")
        if not isinstance(push.get("body"), str) or not push["body"]:
            raise ParamProblem(("pushes", i, "body") if "body" in push else ("pushes", i),
                               f"push {i + 1}: 'body' must name a body")
        force = push.get("force")
        if not (isinstance(force, list) and len(force) == 3 and all(_finite(f) for f in force)):
            raise ParamProblem(("pushes", i, "force") if "force" in push else ("pushes", i),
                               f"push {i + 1}: 'force' must be three finite numbers [fx, fy, fz] (N), got {force!r}")
        t = push.get("t", 0.0)
        if not _finite(t) or float(t) < 0:
            raise ParamProblem(("pushes", i, "t"), f"push {i + 1}: 't' must be a finite time >= 0 s, got {t!r}")
        duration = push.get("duration", 0.2)
        if not _finite(duration) or float(duration) <= 0:
            raise ParamProblem(("pushes", i, "duration"),
                               f"push {i + 1}: 'duration' must be a finite number of seconds > 0, got {duration!r}")
    from gambol.sim.charconfig import CharacterError
    from gambol.sim.poses import PoseError, UnknownPoseError

    if p.get("characters"):     # several characters (docs/multi.md): their entries and the composed scene
        _check_characters(p)
        return

    try:
        world_json = json.dumps(world, sort_keys=True)
    except (TypeError, ValueError):
        raise ParamProblem(("world",), "world values must be plain numbers, strings, lists or booleans") from None
    try:
        bodies, aliases, joints = _names(str(p["scene"]), str(p["character"]), float(p["physics_rate"]),
                                 float(p["control_rate"]), str(p["initial_pose"]), world_json)
    except CharacterError as exc:
        what = "character" if "character" in str(exc) else "scene"
        raise ParamProblem((what,), str(exc)) from None
    except UnknownPoseError as exc:
        raise ParamProblem(("initial_pose",), f"initial_pose: {exc}") from None
    except PoseError as exc:  # a pose file of the character: its own file:line
        raise ParamProblem(("character",), str(exc)) from None
    except (TypeError, ValueError) as exc:  # a world value of the wrong kind (World's own words)
        if not world:   # no world values: the scene or character file itself (MuJoCo's words)
            raise ParamProblem(("scene",), f"scene {str(p['scene'])!r} with character {str(p['character'])!r}: "
                               f"{exc}") from None
        raise ParamProblem(("world",), f"world: {exc}") from None
    for i, push in enumerate(pushes):
        body = push["body"]
        if body not in bodies and aliases.get(body, body) not in bodies:
            raise ParamProblem(("pushes", i, "body"), f"push {i + 1}: unknown body {body!r}; bodies: "
                               f"{', '.join(sorted(bodies))}")
    check_claim_globs(p["claims"] or {}, list(joints))
    if p["watch"] or p["sensors"] or p["modifiers"]:
        _check_on_world(p, world)


def _check_characters(p: dict[str, Any]) -> None:
    from gambol.sim.multi import check_entries, parse_characters

    try:
        parse_characters(p["characters"])
    except ValueError as exc:   # an EntryError says which entry and key
        raise ParamProblem(getattr(exc, "path", ("characters",)), str(exc)) from None
    check_entries(p)   # the scene, each entry's World and the characters' places, as the sim builds them
