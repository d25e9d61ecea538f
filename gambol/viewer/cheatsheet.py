"""The cheat sheet the viewer draws (toggled by H): its own keys, then the pad mapping with the keyboard
keys of the input window, read from the mapping file the input node uses (so it cannot go stale)."""

from __future__ import annotations

from typing import Any

from gambol.viewer.controls import KEY_HELP

SHORT = {"leftshoulder": "LB", "rightshoulder": "RB", "lefttrigger": "LT", "righttrigger": "RT",
         "leftstick": "L3", "rightstick": "R3", "left": "left stick", "right": "right stick",
         "dpup": "d-pad up", "dpdown": "d-pad down", "dpleft": "d-pad left", "dpright": "d-pad right",
         "misc1": "share"}


def _describe(b: Any) -> str:
    from gambol.input.names import PUSH_DIRECTIONS

    a = b.args
    if b.action == "push":
        d = a.get("direction")
        named = {tuple(v): k for k, v in PUSH_DIRECTIONS.items()}.get(tuple(d) if isinstance(d, list | tuple) else d, d)
        return f"push {named} {a.get('force', 0):g} N"
    if b.action.startswith("select_"):
        return str(next(iter(a.values()), b.action))
    if b.action == "ik_target":
        return f"IK {a.get('hand')} hand"
    if b.action == "toggle_mode":
        return "autonomous <-> you"
    if b.action.startswith("toggle_"):
        return b.action.removeprefix("toggle_").replace("_", " ") + " on/off"
    return b.action


def _control(b: Any) -> str:
    if b.source == "button":
        return SHORT.get(b.name, b.name)
    return SHORT.get({"leftx,lefty": "left", "rightx,righty": "right"}.get(",".join(b.axes), b.name), b.name)


def cheat_sheet(mapping: str | None = "default") -> tuple[str, str]:
    """(left, right) text columns: viewer keys, then pad controls with their keyboard keys."""
    left, right = ["VIEWER KEYS", *[k for k, _ in KEY_HELP]], ["", *[v for _, v in KEY_HELP]]
    if not mapping:
        return "\n".join(left), "\n".join(right)
    try:
        from gambol.input.mapping import DEFAULT_MAPPING, load_mapping

        # a name is a file in gambol/assets/input (as the input node's `mapping` param), else a path
        path = DEFAULT_MAPPING.parent / f"{mapping}.yaml" if "/" not in mapping and "." not in mapping else mapping
        m = load_mapping(path)
    except Exception as exc:  # a broken mapping is the input node's error to report; here: keys only
        left += ["", "PAD"]
        right += ["", f"(mapping {mapping!r} unreadable: {type(exc).__name__})"]
        return "\n".join(left), "\n".join(right)
    keys = {btn: "/".join(k) for btn, k in m.keyboard.buttons.items()}
    for axis, (neg, pos) in m.keyboard.axes.items():
        keys[axis] = "-".join(part for part in ("/".join(neg), "/".join(pos)) if part)
    left += ["PAD [key]"]
    right += ["(key: input window)"]
    for b in m.bindings:
        if b.modifier:
            continue  # chords: docs/play.md has the full table
        key = keys.get(b.name, "") if b.source == "button" else ",".join(k for k in (keys.get(x) for x in b.axes) if k)
        key = "arrows" if key == "left-right,up-down" else key
        left.append(_control(b) + (f"  [{key}]" if key else ""))
        right.append(_describe(b))
    chords = sorted({SHORT.get(b.modifier, b.modifier) for b in m.bindings if b.modifier})
    if chords:
        left.append(" + ".join(chords))
        right.append("hold: more (docs/play.md)")
    return "\n".join(left), "\n".join(right)
