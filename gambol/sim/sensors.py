"""Named sensors evaluated every control tick; a sensor becoming active is an event.

Kinds (parameters):
- `height_below` / `height_above`: body, height (m), hysteresis (m, default 0.01)
- `region`: body and either site (a box site: its frame and half sizes) or lo/hi corners [x, y, z]
- `foot_loaded`: body, force (N normal contact force on the body, default 100)
- `contact`: a, b (body names, `*` = any other body)

Each sensor emits `event` (default `sensor`) with {name, type (its kind), body, value, active: true} when it turns on,
and, with `on_exit: true`, an event with active false when it turns off.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

KINDS = ("height_below", "height_above", "region", "foot_loaded", "contact")


@dataclass
class Sensor:
    name: str
    kind: str
    event: str = "sensor"
    body: str = ""
    body_id: int = -1
    params: dict[str, Any] = field(default_factory=dict)
    on_exit: bool = False
    active: bool = False
    fired: int = 0


def parse_text_spec(text: str) -> dict[str, Any]:
    """`kind=region body=Ball site=score_zone event=score` -> dict (numbers parsed, `a,b,c` -> list)."""
    out: dict[str, Any] = {}
    for token in text.split():
        if "=" not in token:
            raise ValueError(f"sensor spec token {token!r} is not key=value")
        key, value = token.split("=", 1)
        out[key] = _parse_value(value)
    return out


def _parse_value(value: str) -> Any:
    if "," in value:
        return [_parse_value(v) for v in value.split(",")]
    for conv in (int, float):
        try:
            return conv(value)
        except ValueError:
            pass
    if value.lower() in ("true", "false"):
        return value.lower() == "true"
    return value


def evaluate(sensor: Sensor, world) -> tuple[bool, float]:
    """(active, value) of one sensor now."""
    p = sensor.params
    kind = sensor.kind
    if kind in ("height_below", "height_above"):
        z = float(world.data.xpos[sensor.body_id, 2])
        h, hyst = p["height"], p.get("hysteresis", 0.01)
        if kind == "height_below":
            on = z < h if not sensor.active else z < h + hyst
        else:
            on = z > h if not sensor.active else z > h - hyst
        return on, z
    if kind == "region":
        pos = world.data.xpos[sensor.body_id]
        if "site_id" in p:
            sid = p["site_id"]
            px, py, pz = pos.tolist()
            sx, sy, sz = world.data.site_xpos[sid].tolist()
            half = world.model.site_size[sid]
            dx, dy, dz = px - sx, py - sy, pz - sz
            if dx * dx + dy * dy + dz * dz > p['radius2']:
                return False, pz          # outside the box's bounding sphere: the cheap, common answer
            local = world.data.site_xmat[sid].reshape(3, 3).T @ (pos - world.data.site_xpos[sid])
            inside = bool(np.all(np.abs(local) <= half))
        else:
            inside = bool(np.all(pos >= p["lo"]) and np.all(pos <= p["hi"]))
        return inside, float(pos[2])
    if kind == "foot_loaded":
        f = world.body_contact_force(sensor.body_id)
        return f >= p.get("force", 100.0), f
    if kind == "contact":
        on = world.bodies_touching(p["a_id"], p["b_id"])
        return on, 1.0 if on else 0.0
    raise ValueError(f"unknown sensor kind {kind!r}")
