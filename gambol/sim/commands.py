"""Apply bus commands (targets, physics, attach, commands) to a World: one place for the sim node
and the in-process harness, so both behave the same."""

from __future__ import annotations

import fnmatch
from typing import Any

from gambol import codec

LAYERS = codec.layers()  # defined once, in messages/schema.yaml


class CommandError(ValueError):
    """A command the simulation refuses; the sim turns it into an `error` event and goes on."""


def claim_violation(claims: dict[str, list[str]], source: str, joints: list[str]) -> str | None:
    """The first joint ``source`` may not drive, or None. Sources without a claim entry may drive any."""
    patterns = claims.get(source)
    if patterns is None:
        return None
    for j in joints:
        if not any(fnmatch.fnmatchcase(j, pat) for pat in patterns):
            return j
    return None


def _opt(msg: dict[str, Any], key: str) -> Any:
    v = msg.get(key)
    return v if v is not None and len(v) else None


def apply_command(world: Any, topic: str, msg: dict[str, Any], claims: dict[str, list[str]] | None = None) -> None:
    """Apply one decoded message (header fields optional) to ``world``. Raises CommandError."""
    src = msg.get("source", "")
    try:
        if topic == "targets":
            layer = msg["layer"]
            if layer not in LAYERS:
                raise CommandError(f"unknown layer '{layer}' (layers: {', '.join(LAYERS)})")
            bad = claim_violation(claims or {}, src, list(msg["joints"]))
            if bad is not None:
                raise CommandError(f"'{src}' sent a target for joint '{bad}' it does not claim")
            world.set_targets(layer, list(msg["joints"]), msg.get("q", []), ks=_opt(msg, "ks"), kd=_opt(msg, "kd"),
                              tau=_opt(msg, "tau"), pose_gain=msg.get("pose_gain", 1.0), blend=msg.get("blend", 0.0),
                              expiry=msg.get("expiry", 0.5), pose=msg.get("pose", ""),
                              release=msg.get("release", False), stamp=msg.get("stamp"), source=src)
        elif topic == "physics":
            op, body, args = msg["op"], msg.get("body", ""), dict(msg.get("args") or {})
            if op == "push":
                force = args.get("force")
                if not (isinstance(force, list | tuple) and len(force) == 3):
                    raise CommandError("push needs args.force = [fx, fy, fz] (N)")
                world.push(body or "Torso", [float(f) for f in force], float(args.get("duration", 0.2)))
            else:
                world.modifiers.apply(op, body, args)
        elif topic == "attach":
            op = msg["op"]
            if op == "attach":
                world.attachments.attach(msg["link"], msg["obj"])
            elif op == "detach":
                world.attachments.detach(msg["link"], msg["obj"])
            else:
                raise CommandError(f"attach op must be attach or detach, not '{op}'")
        elif topic == "commands":
            if msg.get("target") in ("sim", "*") and msg.get("op") == "command" and msg.get("name") == "reset":
                world.reset()
    except CommandError:
        raise
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        raise CommandError(str(exc)) from None
