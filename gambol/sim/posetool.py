"""`gambol pose ...`: look at joints and poses, check static balance, make poses by IK, render snapshots.

Mounted by the CLI with `add_arguments(parser)` / `run(args)`; every function is usable on its own.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .contacts import convex_hull
from .ik import ik_solve
from .model import CharacterModel, PosedModel
from .poses import Pose, pose_to_yaml
from .world import World


class Preview(PosedModel):
    """A character to look at: its CharacterModel (no settling simulation) and one MjData to pose."""

    def __init__(self, character: str = "humanoid", scene: str = "flat"):
        super().__init__(CharacterModel.load(character, scene), angles={})


def _world(character: str = "humanoid", scene: str = "flat") -> Preview:
    return Preview(character, scene)


# ---------------------------------------------------------------------------------------------------------
# joints and poses
# ---------------------------------------------------------------------------------------------------------

def list_joints(character: str = "humanoid") -> list[dict[str, Any]]:
    """Every actuated joint: name, range (deg), ks, kd, torque limit, limb."""
    w = _world(character)
    limb_of = {j: limb for limb, joints in w.joints.limbs.items() for j in joints}
    rows = []
    for j in w.describe()["joints"]:
        j["limb"] = limb_of.get(j["name"], "")
        rows.append(j)
    return rows


def list_poses(character: str = "humanoid") -> list[dict[str, Any]]:
    w = _world(character)
    return [{"name": p.name, "doc": p.doc, "joints": len(p.joints), "source": p.source,
             "pose_gain": p.pose_gain} for p in (w.poses.get(n) for n in w.poses.names())]


def show_pose(name: str, character: str = "humanoid") -> dict[str, Any]:
    w = _world(character)
    pose = w.poses.get(name)
    joints = {}
    for j, q, ks, kd in zip(pose.joints, pose.q_rad, pose.ks, pose.kd, strict=True):
        entry: dict[str, Any] = {"deg": round(math.degrees(q), 3)}
        if not math.isnan(ks):
            entry["ks"] = float(ks)
        if not math.isnan(kd):
            entry["kd"] = float(kd)
        joints[j] = entry
    return {"name": pose.name, "doc": pose.doc, "pose_gain": pose.pose_gain, "blend": pose.blend,
            "base": pose.base, "mirror_of": pose.mirror_of, "source": pose.source, "joints": joints,
            "warnings": [m for m in w.poses.warnings if f"pose {name!r}" in m]}


# ---------------------------------------------------------------------------------------------------------
# static placement and balance
# ---------------------------------------------------------------------------------------------------------

def _feet(world: Any) -> list[str]:
    cm = world.character_model
    feet = [b for b in cm.character_cfg.get("feet", []) if b in cm.body_names]
    return feet or [b for b in cm.roles.side_bodies("foot").values() if b in cm.body_names]


def place_static(world: World | Preview, angles: dict[str, float], flat_feet: bool = True) -> None:
    """Put the character kinematically in a pose as the simulation starts it (`CharacterModel.stand_qpos`:
    the file's own root orientation, lowest point on the floor, at the origin). With `flat_feet`, the root is
    then tilted (never turned about the vertical, never reset to identity: a root the file turns upright
    stays upright) so the soles of the feet (`feet:` or the foot roles) lie level: the mean of their sole
    normals (the plane through the bottoms of each foot's collision geoms) is made vertical."""
    cm = world.character_model
    m, d = cm.model, world.data
    cm.stand_qpos(d, angles)
    qa = cm._root_free_qadr
    feet = _feet(world)
    if qa is None or not flat_feet or not feet:
        return
    soles = _sole_normals(cm, feet)
    if not soles:
        return
    n = sum(d.xmat[cm.body_id(b)].reshape(3, 3) @ u for b, u in soles.items())
    n = n / np.linalg.norm(n)
    axis = np.cross(n, [0.0, 0.0, 1.0])
    s_ = float(np.linalg.norm(axis))
    if s_ > 1e-12:
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, axis / s_, math.atan2(s_, float(n[2])))
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, quat, d.qpos[qa + 3:qa + 7].copy())
        d.qpos[qa + 3:qa + 7] = out / np.linalg.norm(out)
    cm.place_on_ground(d)
    mujoco.mj_forward(m, d)


def _sole_normals(cm: CharacterModel, feet: list[str]) -> dict[str, np.ndarray]:
    """{foot: the sole's upward normal in the foot's frame}, a constant of the model: the plane through the
    bottoms of the foot's load-bearing geoms, found with the character in its initial pose."""
    cached = getattr(cm, "_sole_normals", None)
    if cached is not None:
        return cached
    d = mujoco.MjData(cm.model)
    name = cm.initial_pose_name()
    cm.stand_qpos(d, cm.pose_angles(name) if name in cm.poses else {})
    out = {}
    for b in feet:
        n = _sole_normal(cm, d, [b])
        if n is not None:
            out[b] = d.xmat[cm.body_id(b)].reshape(3, 3).T @ n
    cm._sole_normals = out
    return out


def _sole_normal(cm: CharacterModel, d: mujoco.MjData, feet: list[str]) -> np.ndarray | None:
    """Upward normal of the plane through the bottoms of the feet's load-bearing geoms (None: too few)."""
    m = cm.model
    ids = {cm.body_id(b) for b in feet}
    pts = []
    for g in range(m.ngeom):
        if m.geom_bodyid[g] not in ids or m.geom_conaffinity[g] == 0:
            continue
        pos, mat, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        kind = m.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            corners = [pos + mat @ (size * [sx, sy, sz]) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
            pts += sorted(corners, key=lambda c: c[2])[:4]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            pts += [pos + mat[:, 2] * size[1], pos - mat[:, 2] * size[1]]
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            pts.append(pos.copy())
    if len(pts) < 3:
        return None
    p = np.array(pts)
    _, sv, vt = np.linalg.svd(p - p.mean(axis=0))
    if sv[1] < 1e-6:            # all on one line: no plane
        return None
    n = vt[2]
    return n if n[2] > 0 else -n


def support_polygon_static(world: World, tolerance: float = 0.005) -> np.ndarray:
    """Convex hull (xy) of the corners and ends of character geoms within `tolerance` of the floor."""
    m, d = world.model, world.data
    pts = []
    for g in np.nonzero(world._char_mask[m.geom_bodyid])[0]:
        if m.geom_conaffinity[g] == 0:      # dormant geoms (the skis) do not carry weight
            continue
        pos, mat, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        pts.append(pos + mat @ (size * [sx, sy, sz]))
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            for s in (-1, 1):
                end = pos + mat[:, 2] * size[1] * s
                pts.append(end - [0, 0, size[0]])
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            pts.append(pos - [0, 0, size[0]])
    pts = np.array(pts) if pts else np.zeros((0, 3))
    low = pts[pts[:, 2] < tolerance, :2] if len(pts) else np.zeros((0, 2))
    return convex_hull(low) if len(low) else np.zeros((0, 2))


def polygon_margin(point: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance (m) from a point to the edges of a CCW convex polygon; > 0 inside. A support that is a
    line or a point (a foot not flat, a capsule heel) has no inside: minus the distance to it. No support
    at all: NaN."""
    if len(hull) == 0:
        return math.nan
    if len(hull) < 3:
        a, b = hull[0], hull[-1]
        ab = b - a
        t = 0.0 if float(ab @ ab) < 1e-18 else min(1.0, max(0.0, float((point - a) @ ab) / float(ab @ ab)))
        return -float(np.linalg.norm(point - (a + t * ab)))
    margin = math.inf
    for i in range(len(hull)):
        a, b = hull[i], hull[(i + 1) % len(hull)]
        edge = b - a
        normal = np.array([-edge[1], edge[0]]) / np.linalg.norm(edge)   # inward for CCW
        margin = min(margin, float(normal @ (point - a)))
    return margin


def _margin_text(margin: float, support_points: int) -> str:
    if math.isnan(margin):
        return "COM margin    n/a   (nothing touches the floor)"
    kind = "statically stable" if margin > 0 else "needs balance control"
    if support_points < 3:
        kind += ", support is a " + ("point" if support_points == 1 else "line")
    return f"COM margin {margin * 100:6.1f} cm ({kind})"


def static_balance(name_or_angles: str | dict[str, float], character: str = "humanoid",
                   world: World | None = None) -> dict[str, Any]:
    """Where the COM of a pose falls over its feet when placed flat-footed: margin > 0 = statically stable."""
    w = world or _world(character)
    if isinstance(name_or_angles, str):
        stand = w.character_model.initial_pose_name() or "Stand"
        base = w.poses.get(stand).as_dict() if stand in w.poses else {}
        angles = {**base, **w.poses.get(name_or_angles).as_dict()}
    else:
        angles = dict(name_or_angles)
    place_static(w, angles)
    hull = support_polygon_static(w)
    com = w.data.subtree_com[w.root_id].copy()
    centre = hull.mean(axis=0) if len(hull) else np.zeros(2)
    root_mat = w.data.xmat[w.root_id].reshape(3, 3)
    pitch = math.degrees(math.atan2(root_mat[0, 2], root_mat[2, 2]))
    return {"com": [float(v) for v in com], "support": hull.tolist(), "margin": polygon_margin(com[:2], hull),
            "support_points": len(hull),
            "com_offset_from_centre": [float(v) for v in com[:2] - centre], "root_pitch_deg": pitch,
            "root_height": float(w.root_height())}


# ---------------------------------------------------------------------------------------------------------
# IK into a pose file
# ---------------------------------------------------------------------------------------------------------

def ik_pose(name: str, effector: str, target_xyz, base: str = "Stand", character: str = "humanoid",
            joints: list[str] | None = None, doc: str = "") -> tuple[str, dict[str, Any]]:
    """Solve IK for `effector` to reach `target_xyz` (world frame, the character placed flat-footed in the
    base pose at the origin) and return (YAML text of the new pose, info). The pose lists the base's joints
    with the chain's solved angles."""
    w = _world(character)
    base_pose = w.poses.get(base) if base else None
    angles = base_pose.as_dict() if base_pose else {}
    place_static(w, angles)
    site, chain = w.effector(effector)
    chain = chain if joints is None else joints
    result = ik_solve(w.model, w.data.qpos.copy(), site, target_xyz, chain, ranges=w.character_model.ranges())
    angles.update(result.angles)
    text = pose_to_yaml(name, angles, doc=doc or f"IK: {effector} to {list(map(float, target_xyz))}",
                        base=None)
    return text, {"error_m": result.error, "reached": result.reached, "iterations": result.iterations,
                  "site": site, "chain": chain}


# ---------------------------------------------------------------------------------------------------------
# snapshots
# ---------------------------------------------------------------------------------------------------------

CAMERAS = {  # azimuth, elevation, distance
    "side": (90.0, -10.0, 3.2),
    "front": (180.0, -10.0, 3.2),
    "iso": (135.0, -20.0, 3.5),
}


@contextlib.contextmanager
def _headless_gl():
    """MuJoCo picks its GL backend when it is first imported (MUJOCO_GL). If that was GLFW and there is no
    display, use EGL (or OSMesa) for this render instead of failing, whoever imported mujoco first."""
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:  # pragma: no cover - other mujoco layouts
        yield
        return
    chosen = getattr(gl_context, "_MUJOCO_GL", "")
    if chosen not in ("", "glfw", "enable", "enabled", "on", "true", "1") or os.environ.get("DISPLAY"):
        yield
        return
    old = gl_context.GLContext
    for backend in ("egl", "osmesa"):
        try:
            gl_context.GLContext = importlib.import_module(f"mujoco.{backend}").GLContext
            break
        except (ImportError, OSError, AttributeError):
            continue
    try:
        yield
    finally:
        gl_context.GLContext = old


def render_pose(name: str, out: str | Path, character: str = "humanoid", scene: str = "flat",
                width: int = 640, height: int = 480, camera: str = "iso") -> Path:
    """Render a PNG of a pose placed flat-footed (MuJoCo offscreen renderer; headless: EGL)."""
    from gambol.media import require

    iio = require("imageio.v3", "gambol pose snapshot")

    w = Preview(character, scene)
    pose: Pose = w.poses.get(name)
    stand = w.character_model.initial_pose_name() or "Stand"
    angles = w.poses.get(stand).as_dict() if stand in w.poses else {}
    angles.update(pose.as_dict())
    place_static(w, angles)
    cam = mujoco.MjvCamera()
    az, el, dist = CAMERAS.get(camera, CAMERAS["iso"])
    # the azimuths are for a character facing +x: turn them with the character's forward role
    fwd = w.character_model.forward_world(w.data)
    cam.azimuth = az + math.degrees(math.atan2(fwd[1], fwd[0]))
    cam.elevation, cam.distance = el, dist
    com = w.data.subtree_com[w.root_id]
    cam.lookat[:] = [com[0], com[1], 0.9]
    width = min(width, int(w.model.vis.global_.offwidth))
    height = min(height, int(w.model.vis.global_.offheight))
    with _headless_gl(), mujoco.Renderer(w.model, height=height, width=width) as renderer:
        renderer.update_scene(w.data, camera=cam)
        pixels = renderer.render()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(out, pixels)
    return out


# ---------------------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------------------

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--character", default="humanoid", help="character name or path (default humanoid)")
    sub = parser.add_subparsers(dest="pose_cmd", required=True)
    sub.add_parser("joints", help="list joints with limits (deg), gains and torque limits")
    sub.add_parser("list", help="list the poses of the character")
    p = sub.add_parser("show", help="print a pose (degrees)")
    p.add_argument("name")
    p = sub.add_parser("check", help="validate the pose files and report static balance of each pose")
    p.add_argument("names", nargs="*", help="poses to check (default: all)")
    p = sub.add_parser("ik", help="solve IK for an effector and print/write a pose file")
    p.add_argument("name", help="name of the new pose")
    p.add_argument("--effector", required=True, help="effector (right_hand, left_hand, ...), link or site")
    p.add_argument("--target", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"))
    p.add_argument("--base", default="Stand", help="pose to start from (default Stand)")
    p.add_argument("--out", help="write the pose file here (refuses to overwrite without --force)")
    p.add_argument("--force", action="store_true")
    p = sub.add_parser("snapshot", help="render a PNG of a pose")
    p.add_argument("name")
    p.add_argument("--out", required=True)
    p.add_argument("--camera", choices=sorted(CAMERAS), default="iso")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    for sp in sub.choices.values():   # also accepted after the subcommand
        sp.add_argument("--json", action="store_true", default=argparse.SUPPRESS, help="machine-readable output")
        sp.add_argument("--character", default=argparse.SUPPRESS, help="character name or path")


def _print(obj: Any, as_json: bool, text: str) -> None:
    print(json.dumps(obj, indent=1) if as_json else text)


def run(args: argparse.Namespace) -> int:
    cmd = args.pose_cmd
    as_json = getattr(args, "json", False)
    if cmd == "joints":
        rows = list_joints(args.character)
        text = "\n".join(f"{r['name']:20s} [{r['lo_deg']:7.1f}, {r['hi_deg']:7.1f}] deg  ks {r['ks']:7.1f}  "
                         f"kd {r['kd']:6.1f}  torque {r['torque']:6.1f}  {r['limb']}" for r in rows)
        _print(rows, as_json, text)
    elif cmd == "list":
        rows = list_poses(args.character)
        _print(rows, as_json, "\n".join(f"{r['name']:14s} {r['doc']}" for r in rows))
    elif cmd == "show":
        info = show_pose(args.name, args.character)
        lines = [f"{info['name']}: {info['doc']}  (pose_gain {info['pose_gain']}, from {info['source']})"]
        lines += [f"  {j:20s} {v['deg']:8.2f}" + "".join(f"  {k} {v[k]}" for k in ("ks", "kd") if k in v)
                  for j, v in info["joints"].items()]
        lines += [f"  warning: {m}" for m in info["warnings"]]
        _print(info, as_json, "\n".join(lines))
    elif cmd == "check":
        w = _world(args.character)
        names = args.names or w.poses.names()
        rows = []
        for n in names:
            b = static_balance(n, world=w)
            margin = None if math.isnan(b["margin"]) else b["margin"]
            rows.append({"name": n, "margin_m": margin, "root_pitch_deg": b["root_pitch_deg"],
                         "support_points": b["support_points"]})
        text = "\n".join(f"{r['name']:14s} " + _margin_text(math.nan if r["margin_m"] is None else r["margin_m"],
                                                           r["support_points"]) for r in rows)
        text += "".join(f"\nwarning: {m}" for m in w.poses.warnings)
        _print({"poses": rows, "warnings": w.poses.warnings}, as_json, text)
    elif cmd == "ik":
        if not all(math.isfinite(x) for x in args.target):   # a nan/inf target would be solved into .nan angles
            raise ValueError(f"--target {' '.join(f'{x:g}' for x in args.target)}: the target must be three finite "
                             "numbers X Y Z (m, world frame)")
        try:
            text, info = ik_pose(args.name, args.effector, args.target, base=args.base, character=args.character)
        except KeyError as exc:     # an unknown effector or base pose: its own words, not the KeyError's repr
            raise ValueError(str(exc.args[0]) if exc.args else str(exc)) from None
        if args.out:
            out = Path(args.out)
            if out.exists() and not args.force:
                print(f"gambol pose ik: error: --out {out}: the file exists (--force overwrites it)", file=sys.stderr)
                return 2
            out.write_text(text)
        reached = "reached" if info["reached"] else "not reached"
        summary = f"# IK {info['site']} error {info['error_m'] * 1000:.1f} mm ({reached})"
        _print({**info, "yaml": text}, as_json, text if not args.out else summary)
        if not args.out and not as_json:
            print(summary, file=sys.stderr)
    elif cmd == "snapshot":
        path = render_pose(args.name, args.out, args.character, width=args.width, height=args.height,
                           camera=args.camera)
        _print({"png": str(path)}, as_json, str(path))
    else:  # pragma: no cover - argparse guards this
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gambol pose", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
