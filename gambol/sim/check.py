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


def world_keys() -> list[str]:
    """The keyword arguments `world:` may hold (gambol.sim.World's, less those the sim sets itself)."""
    import inspect

    from gambol.sim.world import World

    sig = inspect.signature(World.__init__)
    return sorted(n for n, p in sig.parameters.items() if p.kind is p.KEYWORD_ONLY and n not in SIM_SETS)


@functools.lru_cache(maxsize=16)
def _names(scene: str, character: str, physics_rate: float, control_rate: float, initial_pose: str,
           world_json: str) -> tuple[frozenset[str], dict[str, str]]:
    """Body names and link aliases of the world the sim would build (no settling, no pushes)."""
    from gambol.sim.world import World

    w = World(scene, character, physics_dt=1.0 / physics_rate, control_dt=1.0 / control_rate,
              initial_pose=initial_pose, **{**json.loads(world_json), "settle": 0.0})
    return frozenset(w.body_names), dict(w.character_cfg.get("link_aliases") or {})


def check_sim_params(p: dict[str, Any]) -> None:
    """Raise `ParamProblem` for the first mistake the sim would only find at configure (or at the push)."""
    ratio = p["physics_rate"] / p["control_rate"]
    if not (math.isfinite(ratio) and abs(ratio - round(ratio)) <= 1e-9 and round(ratio) >= 1):
        raise ParamProblem(("control_rate",), f"control_rate {p['control_rate']:g} does not divide physics_rate "
                           f"{p['physics_rate']:g} (the control period must be a whole number of physics steps)")
    duration = p.get("duration")
    if duration is not None and not (math.isfinite(duration) and duration > 0):  # a float param: finite already
        raise ParamProblem(("duration",), f"duration must be a number of simulated seconds > 0, got {duration:g}")
    world = p["world"] or {}
    known = world_keys()
    for key in world:
        if key not in known:
            hint = " (a sim param of its own)" if key in SIM_SETS else ""
            raise ParamProblem(("world", key), f"unknown world key {key!r}{hint}; known: {', '.join(known)}")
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
        bodies, aliases = _names(str(p["scene"]), str(p["character"]), float(p["physics_rate"]),
                                 float(p["control_rate"]), str(p["initial_pose"]), world_json)
    except CharacterError as exc:
        what = "character" if "character" in str(exc) else "scene"
        raise ParamProblem((what,), str(exc)) from None
    except UnknownPoseError as exc:
        raise ParamProblem(("initial_pose",), f"initial_pose: {exc}") from None
    except PoseError as exc:  # a pose file of the character: its own file:line
        raise ParamProblem(("character",), str(exc)) from None
    except (TypeError, ValueError) as exc:  # a world value of the wrong kind (World's own words)
        raise ParamProblem(("world",), f"world: {exc}") from None
    for i, push in enumerate(pushes):
        body = push["body"]
        if body not in bodies and aliases.get(body, body) not in bodies:
            raise ParamProblem(("pushes", i, "body"), f"push {i + 1}: unknown body {body!r}; bodies: "
                               f"{', '.join(sorted(bodies))}")


def _check_characters(p: dict[str, Any]) -> None:
    from gambol.sim.charconfig import CharacterError
    from gambol.sim.multi import build_scene, parse_characters

    try:
        entries = parse_characters(p["characters"])
    except ValueError as exc:
        raise ParamProblem(("characters",), str(exc)) from None
    try:
        build_scene(str(p["scene"]), entries, 1.0 / float(p["physics_rate"]))
    except CharacterError as exc:
        raise ParamProblem(("characters",), str(exc)) from None
