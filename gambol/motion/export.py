"""`gambol export LOG --out run.bvh|run.glb|run.rrd`: bake a recorded run into files other tools read.

The format follows the extension: ``.bvh`` (gambol.motion.bvh), ``.glb`` (gambol.motion.gltf), ``.rrd``
(gambol.motion.rrd, needs the ``motion`` extra: rerun-sdk). Frames are sampled at ``--fps`` between
``--from`` and ``--to`` (simulated seconds), each from the `State` at or just before its time. Progress goes to
stderr as for `gambol render`.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

FORMATS = (".bvh", ".glb", ".rrd")


def _poses(frames: Any, props: list[str]) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    sk = frames.skeleton
    for st in frames.iter_states():
        bp, br = sk.world_poses(st)
        present = [p for p in props if p in st["body_names"]]
        if present:
            pp, pr = sk.world_poses(st, present)
        else:
            pp, pr = np.zeros((0, 3)), np.zeros((0, 3, 3))
        yield bp, br, pp, pr


def bvh_offset_error(sk: Any, bp: np.ndarray, br: np.ndarray) -> float:
    """How far (m) the farthest body of a frame is from where the BVH puts it: a BVH joint sits at a fixed
    offset in its parent's frame, so a body whose hinge is not at its origin (dm_humanoid's knees and ankles)
    swings away from it; 0 (float noise) for the shipped humanoid. The .glb has no such limit."""
    p = np.empty_like(bp)
    p[0] = bp[0]
    for i in range(1, len(sk.bones)):
        b = sk.bones[i]
        p[i] = p[b.parent] + br[b.parent] @ b.offset
    return float(np.linalg.norm(p - bp, axis=1).max())


def export_log(log: str | Path, out: str | Path, *, fps: float = 30.0, start: float | None = None,
               end: float | None = None, character: str | None = None, progress: bool = True) -> dict[str, Any]:
    """Export a log; returns {out, format, frames, sim_span, wall_time, ...}."""
    from gambol.media.render import BadState, Progress, check_fps, check_out_file, check_span, make_out_folder

    check_fps(fps)  # before anything is made (open_log checks them again for its other callers)
    check_span(start, end, "--from", "--to")
    out = Path(out)
    fmt = out.suffix.lower()
    if fmt not in FORMATS:
        raise ValueError(f"--out {out}: unknown format {out.suffix or '(no extension)'!r}; "
                         f"give a file ending in {', '.join(FORMATS)}")
    if out.is_dir():
        raise ValueError(f"--out {out}: is a directory, not a file")
    check_out_file(out, log)
    if fmt == ".rrd":
        from . import rrd  # before reading the log: a missing rerun-sdk is said at once

        rrd.require()
    t0 = time.monotonic()
    frames = _open(log, fps, start, end, character, fmt)
    try:
        make_out_folder(out)   # (after the log is read: a refused log leaves no folder behind)
    except BaseException:
        frames.close()
        raise
    # written under a hidden name beside --out and renamed onto it only once complete: an export that fails part
    # way (a broken State, a full disk, Ctrl-C) leaves no half-written file, and an earlier --out stays as it was
    part = out.with_name(f".{out.stem}.export-{os.getpid()}{out.suffix}")
    final, out = out, part
    try:
        n = len(frames.times)
        bar = Progress(n, label=f"export {fmt[1:]}") if progress else None
        upd = bar.update if bar else None
        sk = frames.skeleton
        props = [p.name for p in sk.props]
        info: dict[str, Any]
        if fmt == ".bvh":
            from .bvh import BvhWriter

            w = BvhWriter(out, sk, fps)
            off = 0.0
            try:
                for k, (bp, br, _, _) in enumerate(_poses(frames, [])):
                    w.frame(bp, br)
                    off = max(off, bvh_offset_error(sk, bp, br))
                    if upd:
                        upd(k + 1)
            finally:
                w.close()
            info = {"frames": w.frames, "joints": len(sk.bones), "max_offset_error_mm": round(1e3 * off, 4)}
        elif fmt == ".glb":
            from .gltf import write_glb

            info = write_glb(out, sk, frames.times, _poses(frames, props), prop_names=props, progress=upd)
        else:
            from .rrd import write_rrd

            info = write_rrd(out, frames, progress=upd)
        damage = frames.reader.damage
        os.replace(part, final)
    except BadState:
        raise
    except OSError as exc:
        if exc.filename is None or Path(exc.filename) != part:
            raise
        # the folder is not writable, the disk is full: said of --out, not of the hidden file
        raise ValueError(f"--out {final}: cannot write it: {exc.strerror or exc}") from None
    except ValueError as exc:  # a State that decodes but cannot be posed (a body missing, a zero quaternion)
        at = "" if frames.at is None else f"the State of the frame at t = {frames.at:.3f} s: "
        raise ValueError(f"{log}: {at}{exc}") from None
    finally:
        frames.close()
        part.unlink(missing_ok=True)
    out = final
    return {"out": str(out), "format": fmt[1:], "fps": fps, "character": sk.character, "sim": frames.sim_id,
            "sim_span": [float(frames.times[0]), float(frames.times[-1])], "wall_time": time.monotonic() - t0,
            "log_damage": None if damage is None else str(damage), **info}


def bake_recorder_exports(graph: Any) -> list[dict[str, Any]]:
    """After a graph has stopped: every recorder's `export` files baked from its closed log (the recorder's
    param; `gambol launch --record LOG --export FILES`). Done here, not in the recorder's shutdown, which the
    supervisor bounds to a few seconds. A failed export is one line on stderr and an `error` entry."""
    from gambol.recording import RECORDER_NODE

    done: list[dict[str, Any]] = []
    for node in graph.nodes:
        if node.executable != RECORDER_NODE or not node.params.get("export"):
            continue
        for out in node.params["export"]:
            try:
                info = export_log(node.params["path"], str(out), fps=float(node.params.get("export_fps", 30.0)),
                                  progress=False)
                done.append({"recorder": node.id, "out": info["out"], "frames": info["frames"]})
                print(f"gambol: exported {info['out']} ({info['frames']} frames)", file=sys.stderr)
            except Exception as exc:  # noqa: BLE001 - a failed export must not hide the run's report
                done.append({"recorder": node.id, "out": str(out), "error": str(exc)})
                print(f"gambol: export of {node.params['path']} to {out} failed: {exc}", file=sys.stderr)
    return done


def _open(log: str | Path, fps: float, start: float | None, end: float | None, character: str | None,
          fmt: str) -> Any:
    from .source import open_log

    return open_log(log, fps=fps, start=start, end=end, character=character, with_events=fmt == ".rrd")


# =================================================================================================
# CLI
# =================================================================================================
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="a log written by 'gambol launch --record'")
    p.add_argument("--out", required=True, help="run.bvh (Blender, Maya, MotionBuilder), run.glb (glTF 2.0 binary) "
                   "or run.rrd (a Rerun recording)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30, at most 1000)")
    p.add_argument("--from", dest="start", type=float, help="first simulated second")
    p.add_argument("--to", dest="end", type=float, help="last simulated second")
    p.add_argument("--character", help="of a log of several characters (sim.characters), the id of the one to "
                   "export (red); else the id of the sim node whose character to export (default: the log's 'sim')")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def run(args: argparse.Namespace) -> int:
    import json

    from gambol.recording import LogError

    try:
        info = export_log(args.log, args.out, fps=args.fps, start=args.start, end=args.end,
                          character=args.character, progress=True)
    except (OSError, LogError, ValueError) as exc:
        from gambol.cli import debugging

        if debugging():
            raise
        print(f"gambol export: {exc}", file=sys.stderr)
        return 2
    print(f"gambol export: wrote {info['out']} ({info['frames']} frames at {info['fps']:g} fps, "
          f"t = {info['sim_span'][0]:.2f}..{info['sim_span'][1]:.2f} s)", file=sys.stderr)
    if info.get("max_offset_error_mm", 0.0) > 0.01:   # (6-decimal text alone: 0.001 mm)
        print(f"gambol export: note: {info['out']} places bodies up to {info['max_offset_error_mm']:.1f} mm from where "
              f"they were: {info['character']}'s hinges are not all at their body's origin and a BVH joint has a "
              "fixed offset (a .glb is exact)", file=sys.stderr)
    if info["log_damage"]:
        print(f"gambol export: the log is damaged; exported what came before: {info['log_damage']}", file=sys.stderr)
    if args.json:
        print(json.dumps(info))
    return 0
