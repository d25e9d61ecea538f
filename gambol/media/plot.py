"""Plots of a recorded log: ``gambol plot LOG --out plot.png`` (matplotlib, Agg, no display needed).

Panels, sharing the simulated-time axis: target vs actual angle for the chosen joints (State.target
and State.q), the centre of mass (x, y and its height z), and the pelvis (root) height with the fall
threshold (60 % of the standing height). Events are vertical markers with their kind as label.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

DEFAULT_JOINTS = ("right_hip_y", "right_knee", "right_ankle_y", "waist_y")
NOISY_EVENTS = ("contact_begin", "contact_end")
FALL_FRACTION = 0.6  # SPEC: `fall` when the pelvis drops below 60 % of its standing height


def load_series(log_path: str | Path, joints: list[str] | None = None, root: str | None = None,
                start: float | None = None, end: float | None = None,
                character: str | None = None) -> dict[str, Any]:
    """Time series from a log: t, q/target per joint (rad), com (n, 3), root height, standing height, events.
    ``character``: of a log of several characters, whose (its id); else the sim node's (default: the log's)."""
    from gambol.codec import DecodeError
    from gambol.recording import LogReader, log_character, sim_node

    with LogReader(log_path) as reader:
        sim_id: str | None = None
        topic = "state"
        if character is not None or sim_node(reader.header) is not None:  # (else any State of the log)
            sim_id, topic, _params = log_character(reader.header, character, log_path, "plot")
        # one character of several: its own events (the sim's that name it, its nodes'), and the scene's
        others = _other_characters_nodes(reader.header, topic.split("/")[0]) if topic != "state" else None
        t: list[float] = []
        q: list[np.ndarray] = []
        target: list[np.ndarray] = []
        com: list[np.ndarray] = []
        root_z: list[float] = []
        events: list[dict[str, Any]] = []
        names: list[str] = []
        standing = 0.0
        root_idx: int | None = None
        root_name = root
        for rec in reader.records(topics=[topic, "events"], start=start, end=end):
            try:
                msg = rec.decode()
            except DecodeError as exc:
                raise ValueError(f"{log_path}: the {rec.topic!r} record at t = {rec.stamp:.3f} s (byte "
                                 f"{rec.offset}) does not decode: {exc}") from None
            if rec.topic == "events":
                if others is not None and (msg["source"] in others[0] or msg["data"].get("character") in others[1]):
                    continue
                events.append({"t": msg["t"], "kind": msg["event"], "source": msg["source"], **msg["data"]})
                continue
            if sim_id is not None and msg["source"] != sim_id:
                continue
            if not names:
                names = list(msg["joint_names"])
                bodies = list(msg["body_names"])
                if root_name is None:
                    root_name = "Pelvis" if "Pelvis" in bodies else bodies[0]
                if root_name not in bodies:
                    raise ValueError(f"--root {root_name!r}: not a body of the state (bodies: {', '.join(bodies)})")
                root_idx = bodies.index(root_name)
            t.append(msg["time"])
            q.append(np.asarray(msg["q"]))
            tg = np.asarray(msg["target"])
            target.append(tg if len(tg) == len(names) else np.full(len(names), np.nan))
            com.append(np.asarray(msg["com"]))
            assert root_idx is not None
            root_z.append(float(np.asarray(msg["body_pos"])[3 * root_idx + 2]))
            standing = float(msg["standing_height"]) or standing
        damage = reader.damage
    if not t:
        raise ValueError(f"{log_path}: no state messages to plot")
    chosen = list(joints) if joints else [j for j in DEFAULT_JOINTS if j in names] or names[:4]
    unknown = [j for j in chosen if j not in names]
    if unknown:
        raise ValueError(f"--joints: unknown joint(s) {', '.join(unknown)} (joints: {', '.join(names)})")
    qa, ta = np.array(q), np.array(target)
    idx = [names.index(j) for j in chosen]
    return {"t": np.array(t), "joints": chosen, "q": qa[:, idx], "target": ta[:, idx], "com": np.array(com),
            "root": root_name, "root_z": np.array(root_z), "standing_height": standing, "events": events,
            "damage": None if damage is None else str(damage)}


def plot_series(series: dict[str, Any], out: str | Path, *, event_kinds: list[str] | None = None,
                title: str = "", dpi: int = 110) -> dict[str, Any]:
    from gambol.media import require

    require("matplotlib", "gambol plot").use("Agg")
    import matplotlib.pyplot as plt

    t = series["t"]
    joints = series["joints"]
    n = len(joints) + 2
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.9 * n + 0.8), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for ax, name, k in zip(axes, joints, range(len(joints)), strict=False):
        ax.plot(t, np.degrees(series["target"][:, k]), color="tab:orange", lw=1.2, ls="--", label="target")
        ax.plot(t, np.degrees(series["q"][:, k]), color="tab:blue", lw=1.2, label="actual")
        ax.set_ylabel(f"{name}\n(deg)", fontsize=8)
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    ax_com = axes[len(joints)]
    for c, label, color in zip(range(3), ("x", "y", "z (height)"), ("tab:red", "tab:green", "tab:purple"),
                               strict=True):
        ax_com.plot(t, series["com"][:, c], lw=1.2, label=f"COM {label}", color=color)
    ax_com.set_ylabel("COM (m)", fontsize=8)
    ax_com.legend(loc="upper right", fontsize=7, ncol=3)
    ax_root = axes[-1]
    ax_root.plot(t, series["root_z"], color="tab:blue", lw=1.4, label=f"{series['root']} height")
    if series["standing_height"] > 0:
        thr = FALL_FRACTION * series["standing_height"]
        ax_root.axhline(thr, color="tab:red", ls=":", lw=1.2, label=f"fall threshold {thr:.2f} m")
        ax_root.axhline(series["standing_height"], color="0.6", ls="--", lw=0.8, label="standing")
    ax_root.set_ylabel("height (m)", fontsize=8)
    ax_root.set_xlabel("simulated time (s)")
    ax_root.legend(loc="lower left", fontsize=7, ncol=3)

    kinds = None if event_kinds in (None, ["all"]) else set(event_kinds)
    shown = [e for e in series["events"]
             if (kinds is None and (event_kinds == ["all"] or e["kind"] not in NOISY_EVENTS))
             or (kinds is not None and e["kind"] in kinds)]
    shown = [e for e in shown if t[0] - 1e-9 <= e["t"] <= t[-1] + 1e-9]
    cmap = plt.get_cmap("tab10")
    colors: dict[str, Any] = {}
    for e in shown:
        color = colors.setdefault(e["kind"], cmap(len(colors) % 10))
        for ax in axes:
            ax.axvline(e["t"], color=color, lw=0.9, alpha=0.7)
        label = e["kind"] + (f": {e['pose']}" if e.get("pose") else "") + (f" {e['name']}" if e.get("name") else "")
        axes[0].annotate(label[:28], (e["t"], 1.0), xycoords=("data", "axes fraction"), rotation=90, fontsize=6,
                         va="bottom", ha="center", color=color, annotation_clip=False)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    fig.suptitle(title, fontsize=10, y=0.995)
    fig.tight_layout(rect=(0, 0, 1, 0.975 if not shown else 0.955))
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return {"out": str(out), "states": len(t), "events_shown": len(shown), "joints": joints}


def _other_characters_nodes(header: dict[str, Any], cid: str) -> tuple[set[str], set[str]]:
    """(the nodes bound to another character: what they publish is that character's, the other characters' ids)
    of a log of several characters."""
    nodes = header.get("nodes") or {}
    ids = {str(t).split("/")[0] for info in nodes.values() for t in info.get("publishes") or [] if "/" in str(t)}
    ids.discard(cid)
    bound = {nid for nid, info in nodes.items()
             if any(str(t).split("/")[0] in ids for t in info.get("publishes") or [] if "/" in str(t))
             and not any(str(t).startswith(cid + "/") for t in info.get("publishes") or [])}
    return bound, ids


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="a log written by 'gambol launch --record'")
    p.add_argument("--out", required=True, help="the PNG to write")
    p.add_argument("--joints", nargs="+", help=f"joints to plot (default: {', '.join(DEFAULT_JOINTS)})")
    p.add_argument("--root", help="body whose height is plotted (default: Pelvis)")
    p.add_argument("--events", nargs="+", metavar="KIND",
                   help="event kinds to mark (default: all but contact_begin/contact_end; 'all': every one)")
    p.add_argument("--start", type=float, help="first simulated second")
    p.add_argument("--end", type=float, help="last simulated second")
    p.add_argument("--dpi", type=int, default=110)
    p.add_argument("--character", help="of a log of several characters (sim.characters), the id of the one to plot")


MAX_DPI = 1000  # the figure is about 10 x 12 inches: 1000 dpi is a 10000 x 12000 pixel picture


def check_out(out: str | Path) -> Path:
    """The picture file to write: not a folder, a format matplotlib writes; no extension: PNG, named so."""
    from gambol.media import require

    require("matplotlib", "gambol plot").use("Agg")
    from matplotlib.backend_bases import FigureCanvasBase

    p = Path(out)
    if p.is_dir():
        raise ValueError(f"--out {out}: is a directory; give the picture's file name, like {p / 'plot.png'}")
    if not p.suffix:
        return p.with_name(p.name + ".png")  # what matplotlib writes for a name without an extension
    formats = FigureCanvasBase.get_supported_filetypes()
    if p.suffix[1:].lower() not in formats:
        raise ValueError(f"--out {out}: unknown picture format {p.suffix!r} (formats: {', '.join(sorted(formats))})")
    return p


def check_args(args: argparse.Namespace) -> None:
    import math

    for option, v in (("--start", args.start), ("--end", args.end)):
        if v is not None and not math.isfinite(v):
            raise ValueError(f"{option} {v:g}: must be a finite number of simulated seconds")
    if args.start is not None and args.end is not None and args.end < args.start:
        raise ValueError(f"--end {args.end:g} is before --start {args.start:g}")
    if not 1 <= args.dpi <= MAX_DPI:
        raise ValueError(f"--dpi {args.dpi}: must be 1 to {MAX_DPI}")


def check_events(kinds: list[str] | None, series: dict[str, Any]) -> None:
    """Every kind of --events is one the log has ('all' marks every one)."""
    have = sorted({str(e["kind"]) for e in series["events"]})
    unknown = [k for k in kinds or [] if k != "all" and k not in have]
    if unknown:
        raise ValueError(f"--events {' '.join(unknown)}: no event of that kind in the log (kinds in it: "
                         f"{', '.join(have) or 'none'}; 'all' marks every one)")


def run(args: argparse.Namespace) -> int:
    from gambol.recording import LogError

    try:
        check_args(args)
        out = check_out(args.out)
        from gambol.media.render import check_out_file

        check_out_file(out, args.log)
        series = load_series(args.log, args.joints, args.root, args.start, args.end, args.character)
        check_events(args.events, series)
        title = (f"{Path(args.log).name}{' (' + args.character + ')' if args.character else ''}: "
                 f"{series['t'][0]:.2f}-{series['t'][-1]:.2f} s")
        from gambol.media.render import make_out_folder

        make_out_folder(out)
        try:
            res = plot_series(series, out, event_kinds=args.events, title=title, dpi=args.dpi)
        except OSError as exc:
            raise ValueError(f"--out {out}: cannot write it: {exc.strerror or exc}") from None
    except (OSError, ValueError, LogError) as exc:
        print(f"gambol plot: {exc}", file=sys.stderr)
        return 2
    print(f"gambol plot: wrote {res['out']} ({res['states']} states, {res['events_shown']} events, joints "
          f"{', '.join(res['joints'])})", file=sys.stderr)
    if series["damage"]:
        print(f"gambol plot: log damaged, plotted up to it: {series['damage']}", file=sys.stderr)
    return 0


__all__ = ["load_series", "plot_series", "add_arguments", "run"]
