"""Apply bus commands (targets, physics, attach, commands) to a World: one place for the sim node
and the in-process harness, so both behave the same.

It also holds the one table of bounds on physical commands (``BOUNDS``, documented in docs/sim.md): every
number a PoseTarget, a PhysicsCommand push or a scheduled push (`sim.pushes`) carries must be finite and inside
its range, or the command is refused with a ``BoundsError`` naming the field and the value (the sim turns it
into an `error` event and goes on). A single 1e308 N push used to halt the physics and end the graph.
"""

from __future__ import annotations

import fnmatch
import math
import reprlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gambol import codec

LAYERS = codec.layers()  # defined once, in messages/schema.yaml

# The repr of a value a sender wrote, bounded in depth and length (reprlib): msgpack allows a list nested 1000
# deep, whose plain repr raises RecursionError, so the error text about it would itself fail (and end the sim).
_SHORT = reprlib.Repr()
_SHORT.maxlevel = 3
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = _SHORT.maxfrozenset = 8
_SHORT.maxstring = _SHORT.maxother = 80
_SHORT.maxlong = 40


def short_repr(value: Any, limit: int = 100) -> str:
    """``repr(value)`` for an error message, shortened (at most ``limit`` characters, three levels of nesting);
    the same as ``repr`` for a small value. Never raises."""
    try:
        text = _SHORT.repr(value)
    except Exception:  # a value whose repr fails: its type is still worth saying
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[:limit - 3] + "..."


class CommandError(ValueError):
    """A command the simulation refuses; the sim turns it into an `error` event and goes on."""


class BoundsError(CommandError):
    """A number outside its documented range (or not finite): names the field and the value."""

    def __init__(self, field: str, value: Any, message: str):
        self.field = field
        self.value = value if isinstance(value, str) else repr(float(value))
        super().__init__(message)


@dataclass(frozen=True)
class Bound:
    lo: float
    hi: float
    unit: str
    doc: str
    lo_open: bool = False      # (lo, hi] rather than [lo, hi]
    nan_default: bool = False  # a NaN entry means "the character's default" (ks, kd): never a value

    def text(self) -> str:
        return f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}] {self.unit}".rstrip()


# Why these numbers: each is far beyond anything a character needs and still far from what breaks the physics
# (a push of 10 kN for 0.2 s flings the 70 kg humanoid at ~30 m/s; MuJoCo stays finite). The actuators' torque
# limits still clamp what the PD and tau produce; the bounds keep absurd values from reaching the model at all.
STAMP_AHEAD_S = 1.0            # a target may be stamped at most this far ahead of the sim's clock
BOUNDS: dict[str, Bound] = {
    "targets.q": Bound(-2 * math.pi, 2 * math.pi, "rad", "target angle of each joint (one turn either way)"),
    "targets.ks": Bound(0.0, 1e5, "N m/rad", "ks_joint per joint; NaN = the character's default",
                        nan_default=True),
    "targets.kd": Bound(0.0, 1e4, "N m s/rad", "kd per joint; NaN = the character's default", nan_default=True),
    "targets.tau": Bound(-1e4, 1e4, "N m", "feed-forward torque per joint (the torque limit still clamps)"),
    "targets.pose_gain": Bound(0.0, 100.0, "", "ks_pose, multiplies ks_joint * ks_global"),
    "targets.blend": Bound(0.0, 60.0, "s", "blend time of a change (also of a release)"),
    "targets.expiry": Bound(0.0, 3600.0, "s", "lapse this long after the stamp; 0 = never"),
    "targets.stamp": Bound(0.0, math.inf, "s", f"sim time the targets belong to; at most {STAMP_AHEAD_S:g} s "
                           "ahead of the sim"),
    "physics.push.force": Bound(0.0, 1e4, "N", "magnitude of the force vector [fx, fy, fz]"),
    "physics.push.duration": Bound(0.0, 60.0, "s", "how long the force acts", lo_open=True),
    "sim.pushes.t": Bound(0.0, 1e6, "s", "start time of a scheduled push"),
    # the modifiers check their own args (ranges in docs/physics.md); these are the ones they took unbounded
    "physics.args.direction": Bound(-1e6, 1e6, "", "each component of a direction (planar normal, axis_scale "
                                    "axes): normalised, so any scale works"),
    "physics.args.on_impact.min_force": Bound(0.0, 1e6, "N", "cut_forces: contact force that opens the cut"),
}


def check_number(field: str, value: Any, where: str = "", bound: Bound | None = None) -> float:
    """``value`` as a float inside BOUNDS[field] (``where``: the field as the sender wrote it, e.g.
    ``sim.pushes[0].duration``). Raises BoundsError."""
    b = BOUNDS[field] if bound is None else bound
    if type(value) is float and b.lo <= value <= b.hi and not (b.lo_open and value == b.lo):
        return value            # the common case, cheap (NaN fails the comparisons)
    name = where or field
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise BoundsError(name, _text(value), f"{name} must be a number, got {_text(value)!r}")
    v = float(value)
    if not math.isfinite(v):
        raise BoundsError(name, v, f"{name} = {v!r} is not finite")
    if v < b.lo or v > b.hi or (b.lo_open and v == b.lo):
        raise BoundsError(name, v, f"{name} = {v!r} is outside {b.text()}")
    return v


def _text(value: Any) -> str:
    """``str(value)`` cut to 40 characters, without recursing into a deeply nested value (short_repr)."""
    return (value if isinstance(value, str) else short_repr(value))[:40]


def check_array(field: str, arr: np.ndarray, joints: Sequence[str]) -> None:
    """Every entry of a per-joint array inside BOUNDS[field] (NaN allowed where it means the default)."""
    if not arr.size:
        return
    b = BOUNDS[field]
    if b.lo == -b.hi and np.maximum.reduce(np.abs(arr)) <= b.hi:    # symmetric range (NaN propagates, fails)
        return
    lo, hi = np.minimum.reduce(arr), np.maximum.reduce(arr)   # NaN propagates into both
    if b.lo <= lo and hi <= b.hi:
        return
    if b.nan_default:
        vals = arr[~np.isnan(arr)]
        if not vals.size or (b.lo <= float(vals.min()) and float(vals.max()) <= b.hi):
            return
        bad_i = int(np.nonzero(~np.isnan(arr) & ((arr < b.lo) | (arr > b.hi)))[0][0])
    else:
        bad_i = int(np.nonzero(~((arr >= b.lo) & (arr <= b.hi)))[0][0])
    v = float(arr[bad_i])
    name = f"{field}[{joints[bad_i]}]"
    if not math.isfinite(v) and not (b.nan_default and math.isnan(v)):
        raise BoundsError(name, v, f"{name} = {v!r} is not finite")
    raise BoundsError(name, v, f"{name} = {v!r} is outside {b.text()}")


def check_stamp(stamp: Any, now: float) -> float:
    t = check_number("targets.stamp", stamp)
    if t > now + STAMP_AHEAD_S:
        raise BoundsError("targets.stamp", t, f"targets.stamp = {t!r} is more than {STAMP_AHEAD_S:g} s ahead of "
                          f"the sim (t = {now:.3f})")
    return t


def check_push(force: Any, duration: Any, where: str = "physics.push") -> tuple[list[float], float]:
    """A push's force (three finite numbers, |force| within bounds) and duration, checked. ``where`` names it
    as the sender wrote it (``physics.push`` for a PhysicsCommand, ``sim.pushes[2]`` for a scheduled one)."""
    if isinstance(force, str) or not isinstance(force, list | tuple | np.ndarray) or len(force) != 3:
        raise BoundsError(f"{where}.force", _text(force), f"{where}.force must be [fx, fy, fz] (N), "
                          f"got {_text(force)}")
    b = BOUNDS["physics.push.force"]
    each = Bound(-b.hi, b.hi, b.unit, "")
    f = [check_number("physics.push.force", c, f"{where}.force[{i}]", each) for i, c in enumerate(force)]
    size = math.sqrt(sum(c * c for c in f))
    if size > b.hi:
        raise BoundsError(f"{where}.force", size, f"{where}.force {f} has magnitude {size:.6g} N, outside {b.text()}")
    return f, check_number("physics.push.duration", duration, f"{where}.duration")


def check_modifier_args(op: str, args: dict[str, Any]) -> None:
    """The numbers of a modifier's args that its own checks leave unbounded (a 1e308 plane normal overflowed
    into the normalisation)."""
    for key in ("normal", "axes"):
        vec = args.get(key)
        if isinstance(vec, list | tuple):
            for i, c in enumerate(vec):
                if isinstance(c, int | float) and not isinstance(c, bool):
                    check_number("physics.args.direction", c, f"physics.args.{key}[{i}]")
    hit = args.get("on_impact")
    if isinstance(hit, dict) and hit.get("min_force") is not None:
        check_number("physics.args.on_impact.min_force", hit["min_force"], "physics.args.on_impact.min_force")


def bounds_fields(exc: CommandError) -> dict[str, Any]:
    """The event fields naming what a BoundsError refused: {what: bounds, field, value} (empty otherwise)."""
    if isinstance(exc, BoundsError):
        return {"what": "bounds", "field": exc.field, "value": exc.value}
    return {}


def claim_violation(claims: dict[str, list[str]], source: str, joints: list[str]) -> str | None:
    """The first joint ``source`` may not drive, or None. Sources without a claim entry may drive any."""
    patterns = claims.get(source)
    if patterns is None:
        return None
    # the same controller sends the same joints every tick: the answer is remembered (a pure function of the
    # patterns and the joints; matching every joint against every glob cost tens of microseconds a tick)
    key = (tuple(patterns), tuple(joints))
    hit = _claim_cache.get(key, _UNSEEN)
    if hit is not _UNSEEN:
        return hit
    bad = None
    for j in joints:
        if not any(fnmatch.fnmatchcase(j, pat) for pat in patterns):
            bad = j
            break
    if len(_claim_cache) > 1024:
        _claim_cache.clear()
    _claim_cache[key] = bad
    return bad


_claim_cache: dict[tuple[tuple[str, ...], tuple[str, ...]], str | None] = {}
_UNSEEN = object()


def _opt(msg: dict[str, Any], key: str) -> Any:
    v = msg.get(key)
    return v if v is not None and len(v) else None


def apply_command(world: Any, topic: str, msg: dict[str, Any], claims: dict[str, list[str]] | None = None,
                  standby: frozenset[str] | set[str] = frozenset()) -> None:
    """Apply one decoded message (header fields optional) to ``world``. Raises CommandError. Targets from a
    source in ``standby`` (hot-standby replicas, the sim's `standby` param) go to their layer's standby row."""
    src = msg.get("source", "")
    try:
        if topic == "targets":
            layer = msg["layer"]
            if layer not in LAYERS:
                raise CommandError(f"unknown layer '{_text(layer)}' (layers: {', '.join(LAYERS)})")
            bad = claim_violation(claims or {}, src, list(msg["joints"]))
            if bad is not None:
                raise CommandError(f"'{src}' sent a target for joint '{bad}' it does not claim")
            world.set_targets(layer, list(msg["joints"]), msg.get("q", []), ks=_opt(msg, "ks"), kd=_opt(msg, "kd"),
                              tau=_opt(msg, "tau"), pose_gain=msg.get("pose_gain", 1.0), blend=msg.get("blend", 0.0),
                              expiry=msg.get("expiry", 0.5), pose=msg.get("pose", ""),
                              release=msg.get("release", False), stamp=msg.get("stamp"), source=src,
                              standby=src in standby)
        elif topic == "physics":
            op, body, args = msg["op"], msg.get("body", ""), dict(msg.get("args") or {})
            if op == "push":
                force, duration = check_push(args.get("force"), args.get("duration", 0.2), "physics.args")
                world.push(body or "Torso", force, duration)
            else:
                check_modifier_args(op, args)
                world.modifiers.apply(op, body, args)
        elif topic == "attach":
            op = msg["op"]
            if op == "attach":
                world.attachments.attach(msg["link"], msg["obj"])
            elif op == "detach":
                world.attachments.detach(msg["link"], msg["obj"])
            else:
                raise CommandError(f"attach op must be attach or detach, not '{_text(op)}'")
        elif topic == "commands":
            if msg.get("target") in ("sim", "*") and msg.get("op") == "command" and msg.get("name") == "reset":
                world.reset()
    except CommandError:
        raise
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        raise CommandError(str(exc)) from None
