"""Draw the pad mapping (docs/img/pad.png) and write its table for docs/play.md, from the mapping file
itself, so the picture and the table stay true:

    python docs/img/pad.py [MAPPING.yaml] [OUT.png]      # default: the shipped default mapping

tests/test_play_docs.py checks that docs/play.md holds the table of the shipped mapping.
"""

from __future__ import annotations

import sys
from pathlib import Path

from gambol.input.mapping import Binding, Mapping, load_mapping
from gambol.input.names import PUSH_DIRECTIONS

HERE = Path(__file__).resolve().parent

# Where each control sits on the drawn pad (an Xbox-style layout; SDL names by position: a = bottom).
CONTROLS: dict[str, tuple[float, float]] = {
    "left": (2.5, 3.4), "leftstick": (2.5, 3.4), "right": (6.4, 1.9), "rightstick": (6.4, 1.9),
    "dpup": (3.6, 2.45), "dpdown": (3.6, 1.35), "dpleft": (3.05, 1.9), "dpright": (4.15, 1.9),
    "y": (7.5, 4.1), "a": (7.5, 2.7), "x": (6.8, 3.4), "b": (8.2, 3.4),
    "back": (4.25, 3.55), "guide": (5.0, 4.1), "start": (5.75, 3.55), "misc1": (5.0, 2.9),
    "leftshoulder": (2.5, 5.6), "rightshoulder": (7.5, 5.6), "lefttrigger": (2.2, 6.25),
    "righttrigger": (7.8, 6.25),
}
# Where each control's label goes: (x, y, alignment). Left column, right column, and below the pad.
LABELS: dict[str, tuple[float, float, str]] = {
    "lefttrigger": (-0.6, 7.2, "right"), "leftshoulder": (-0.6, 6.2, "right"), "left": (-0.6, 4.7, "right"),
    "leftstick": (-0.6, 3.9, "right"), "dpup": (-0.6, 3.0, "right"), "dpleft": (-0.6, 2.2, "right"),
    "dpright": (-0.6, 1.4, "right"), "dpdown": (-0.6, 0.5, "right"),
    "righttrigger": (10.6, 7.2, "left"), "rightshoulder": (10.6, 6.2, "left"), "y": (10.6, 5.1, "left"),
    "b": (10.6, 4.1, "left"), "a": (10.6, 2.9, "left"), "right": (10.6, 1.6, "left"),
    "rightstick": (10.6, 0.5, "left"), "x": (7.7, 7.8, "center"), "guide": (2.4, 7.8, "center"),
    "back": (2.4, -1.0, "center"), "start": (7.6, -1.0, "center"), "misc1": (5.0, -1.8, "center"),
}
SHORT = {"leftshoulder": "LB", "rightshoulder": "RB", "lefttrigger": "LT", "righttrigger": "RT",
         "leftstick": "L3 (click)", "rightstick": "R3 (click)", "left": "left stick", "right": "right stick",
         "dpup": "d-pad up", "dpdown": "d-pad down", "dpleft": "d-pad left", "dpright": "d-pad right",
         "misc1": "share/misc"}


def control_of(b: Binding) -> str:
    return b.name if b.source == "button" else {"leftx,lefty": "left", "rightx,righty": "right"}.get(
        ",".join(b.axes), b.name)


def describe(b: Binding) -> str:
    """A binding in a few words: `select_pose Punch`, `push forward 150 N`."""
    a = b.args
    if b.action == "push":
        d = a.get("direction")
        named = {tuple(v): k for k, v in PUSH_DIRECTIONS.items()}.get(tuple(d) if isinstance(d, list | tuple) else d, d)
        text = f"push {named} {a.get('force'):g} N"
    elif b.action.startswith("select_"):
        text = f"{b.action} {next(iter(a.values()), '')}"
    elif b.action == "ik_target":
        text = f"ik_target {a.get('hand')} hand"
    else:
        text = b.action
    if b.mode not in ("press",):
        text += f" ({b.mode})"
    return text


def labels(mapping: Mapping) -> dict[str, list[str]]:
    """Per control: its plain bindings, then its chords (`LB + ...`)."""
    out: dict[str, list[str]] = {}
    for b in sorted(mapping.bindings, key=lambda b: b.modifier is not None):
        chord = f"{SHORT.get(b.modifier, b.modifier)} + " if b.modifier else ""
        out.setdefault(control_of(b), []).append(chord + describe(b))
    return out


def table(mapping: Mapping) -> str:
    """Markdown table: control, what it does, with a held modifier, keyboard key."""
    kb = mapping.keyboard
    keys: dict[str, str] = {btn: "/".join(k) for btn, k in kb.buttons.items()}
    for axis, (neg, pos) in kb.axes.items():  # negative-positive (SDL: x right, y down = +)
        keys[axis] = "–".join(part for part in ("/".join(neg), "/".join(pos)) if part)
    rows = ["| control | action | while a modifier is held | keyboard |", "|---|---|---|---|"]
    plain: dict[str, list[str]] = {}
    chord: dict[str, list[str]] = {}
    for b in mapping.bindings:
        target = chord if b.modifier else plain
        prefix = f"{SHORT.get(b.modifier, b.modifier)}: " if b.modifier else ""
        target.setdefault(control_of(b), []).append(prefix + describe(b))
    for b in mapping.bindings:  # a control only used to hold a chord gets its own row
        if b.modifier and b.modifier not in plain:
            plain.setdefault(b.modifier, [])
    for acts in plain.values():
        if not acts:
            acts.append("hold: modifier (next column)")
    order = [c for c in CONTROLS if c in plain or c in chord] + sorted((set(plain) | set(chord)) - set(CONTROLS))
    for c in order:
        if c in ("left", "right"):
            key = f"{keys.get(c + 'x', '')}, {keys.get(c + 'y', '')}".strip(", ")
        else:
            key = keys.get(c, "")
        does, held = "; ".join(plain.get(c, [])) or "—", "; ".join(chord.get(c, [])) or "—"
        rows.append(f"| {SHORT.get(c, c)} | {does} | {held} | {key or '—'} |")
    return "\n".join(rows)


def draw(mapping: Mapping, out: str | Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyBboxPatch, Rectangle

    texts = labels(mapping)
    for b in mapping.bindings:  # chord modifiers are controls too
        if b.modifier and b.modifier not in texts:
            texts[b.modifier] = ["hold: chord modifier"]
    missing = sorted(set(texts) - set(CONTROLS))
    if missing:
        raise ValueError(f"{mapping.path}: no place on the drawn pad for {missing}")
    fig, ax = plt.subplots(figsize=(13, 7.2))
    ax.set_xlim(-6.2, 16.2)
    ax.set_ylim(-2.4, 8.7)
    ax.set_aspect("equal")
    ax.axis("off")
    body = "#2f3640"
    ax.add_patch(FancyBboxPatch((0.8, 0.4), 8.4, 4.8, boxstyle="round,pad=0.2,rounding_size=1.6", fc=body, ec="k"))
    for cx in (2.2, 7.8):  # grips
        ax.add_patch(Circle((cx, 0.9), 1.3, fc=body, ec="none"))
    for name, w in (("leftshoulder", 1.8), ("rightshoulder", 1.8)):
        x, y = CONTROLS[name]
        ax.add_patch(FancyBboxPatch((x - w / 2, y - 0.15), w, 0.3, boxstyle="round,pad=0.05", fc="#57606f", ec="k"))
    for name in ("lefttrigger", "righttrigger"):
        x, y = CONTROLS[name]
        ax.add_patch(FancyBboxPatch((x - 0.55, y - 0.25), 1.1, 0.5, boxstyle="round,pad=0.08", fc="#57606f", ec="k"))
    for name in ("left", "right"):
        ax.add_patch(Circle(CONTROLS[name], 0.55, fc="#1e272e", ec="#a4b0be", lw=2))
        ax.add_patch(Circle(CONTROLS[name], 0.3, fc="#57606f", ec="none"))
    cx, cy = 3.6, 1.9
    ax.add_patch(Rectangle((cx - 0.85, cy - 0.25), 1.7, 0.5, fc="#57606f", ec="k"))
    ax.add_patch(Rectangle((cx - 0.25, cy - 0.85), 0.5, 1.7, fc="#57606f", ec="k"))
    colours = {"a": "#2ecc71", "b": "#e74c3c", "x": "#3498db", "y": "#f1c40f"}
    for name, col in colours.items():
        ax.add_patch(Circle(CONTROLS[name], 0.3, fc=col, ec="k"))
        ax.text(*CONTROLS[name], name.upper(), ha="center", va="center", fontsize=10, weight="bold")
    for name in ("back", "start", "misc1"):
        ax.add_patch(FancyBboxPatch((CONTROLS[name][0] - 0.22, CONTROLS[name][1] - 0.1), 0.44, 0.2,
                                    boxstyle="round,pad=0.04", fc="#a4b0be", ec="k"))
    ax.add_patch(Circle(CONTROLS["guide"], 0.32, fc="#dfe4ea", ec="k"))
    for name, lines in texts.items():
        x0, y0 = CONTROLS[name]
        lx, ly, ha = LABELS[name]
        title = SHORT.get(name, name)
        ax.annotate(f"{title}: " + "\n".join(lines), xy=(x0, y0), xytext=(lx, ly), ha=ha, va="center",
                    fontsize=8.5, arrowprops={"arrowstyle": "-", "color": "#747d8c", "lw": 0.8},
                    bbox={"boxstyle": "round,pad=0.25", "fc": "#f1f2f6", "ec": "#ced6e0"})
    ax.set_title(f"gambol pad mapping: {Path(mapping.path).name} (SDL names by position: A = bottom face button)",
                 fontsize=11)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return out


def main(argv: list[str]) -> int:
    mapping = load_mapping(argv[0] if argv else None)
    out = argv[1] if len(argv) > 1 else HERE / "pad.png"
    print(draw(mapping, out), file=sys.stderr)
    print(table(mapping))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
