"""`gambol mocap import CLIP.bvh [--map MAP.yaml] --character NAME --out DIR`: a BVH clip retargeted to a
character, written as

(a) a pose sequence sampled at keys (``DIR/<clip>.yaml``, sequence ``keys``: one state per key with the
    joint angles, blending linearly to the next: the paper's keyframe layer), and
(b) a reference clip (``DIR/<clip>_ref.yaml`` + ``.npy``, gambol.motion.clip) that the sequence ``track``
    of the same file streams every tick on the keyframe layer (a state with ``clip:``), for physics-based
    tracking with the reactive layer above it as usual; plus ``DIR/<clip>_launch.yaml`` to run it.

The joint map (docs/motion.md) says which clip joint drives which character body or joints; without one,
joints are matched by name (a clip gambol exported itself). Frames stream from the file one at a time.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bvh import BvhClip, BvhError, read_bvh
from .rot import Y2G, rotvec
from .skeleton import Skeleton

MAP_KEYS = {"doc", "scale", "axes", "root", "joints"}
AXES = {"x": 0, "y": 1, "z": 2}


class MapError(ValueError):
    """A joint map that is wrong; the message starts with ``file:line:``."""


@dataclass
class JointRule:
    """One character joint driven by one component of a clip joint's rotation (explicit form)."""

    joint: str
    axis: int          # component of the clip joint's rotation vector (character axes)
    sign: float = 1.0
    offset: float = 0.0   # rad


@dataclass
class JointMap:
    file: str = ""
    scale: float = 1.0
    axes: np.ndarray = field(default_factory=lambda: Y2G.copy())   # clip axes -> character axes
    root: str = ""
    bodies: dict[str, str] = field(default_factory=dict)          # character body -> clip joint
    rules: dict[str, list[JointRule]] = field(default_factory=dict)  # clip joint -> explicit joint rules


def _axes_matrix(value: Any, where: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != 3:
        raise MapError(f"{where}: axes is a list of 3 (the clip axis that is the character's x, y, z; e.g. "
                       "[x, -z, y] for a Y-up clip)")
    m = np.zeros((3, 3))
    for row, a in enumerate(value):
        s = str(a).strip().lower()
        sign = -1.0 if s.startswith("-") else 1.0
        s = s.lstrip("+-")
        if s not in AXES:
            raise MapError(f"{where}: axes: {a!r} is not x, y, z (with an optional -)")
        m[row, AXES[s]] = sign
    if abs(abs(np.linalg.det(m)) - 1.0) > 1e-9:
        raise MapError(f"{where}: axes {value} name an axis twice")
    return m


def load_map(path: str | Path | None, clip: BvhClip, sk: Skeleton) -> JointMap:
    """The joint map from a file (checked against the clip and the character: file:line errors) or, for
    ``None``, the identity map: every clip joint named like a body of the character drives that body."""
    if path is None:
        jm = JointMap(file="(by name)", root=clip.joints[0].name)
        for j in clip.joints:
            if j.name in sk.index:
                jm.bodies[j.name] = j.name
        if not jm.bodies:
            raise MapError(f"{clip.path}: no joint of the clip is named like a body of the character "
                           f"({', '.join(sk.names)}); give a joint map with --map")
        if clip.joints[0].name != sk.bones[0].name:
            jm.bodies.pop(sk.bones[0].name, None)
            jm.bodies[sk.bones[0].name] = clip.joints[0].name
        return jm
    from gambol.yamlio import LineDict, YamlError, load

    file = str(path)
    try:
        data = load(path)
    except YamlError as exc:
        raise MapError(str(exc)) from None
    except OSError as exc:
        raise MapError(f"{file}: cannot read: {exc.strerror or exc}") from None
    if not isinstance(data, LineDict):
        raise MapError(f"{file}:1: a joint map is a mapping with `joints:`")
    for k in data:
        if k not in MAP_KEYS:
            raise MapError(f"{data.where(k)}: unknown key {k!r} (keys: {', '.join(sorted(MAP_KEYS))})")
    jm = JointMap(file=file)
    if "scale" in data:
        s = data["scale"]
        if not isinstance(s, int | float) or isinstance(s, bool) or s <= 0:
            raise MapError(f"{data.where('scale')}: scale (metres per clip unit) must be a number > 0, not {s!r}")
        jm.scale = float(s)
    if "axes" in data:
        jm.axes = _axes_matrix(data["axes"], data.where("axes"))
    clip_names = set(clip.names)

    def clip_joint(name: Any, where: str) -> str:
        from gambol.suggest import did_you_mean

        if str(name) not in clip_names:
            raise MapError(f"{where}: unknown clip joint {name!r}{did_you_mean(str(name), clip.names)} "
                           f"(the clip {clip.path.name} has: {', '.join(clip.names)})")
        return str(name)

    jm.root = clip_joint(data.get("root", clip.joints[0].name), data.where("root") if "root" in data else file)
    joints = data.get("joints")
    if not isinstance(joints, LineDict) or not joints:
        raise MapError(f"{data.where('joints') if 'joints' in data else file + ':1'}: `joints:` maps clip joints "
                       "to character bodies (or to joints with axis and sign)")
    from gambol.suggest import did_you_mean

    char_joints = set(sk.joint_bone)
    driven: dict[str, str] = {}   # character joint -> the clip joint that drives it (each joint takes one)

    def drive(joint: str, cname: str, where: str) -> None:
        if joint in driven:
            raise MapError(f"{where}: joint {joint!r} is already driven by clip joint {driven[joint]!r}")
        driven[joint] = cname

    for cj, target in joints.items():
        w = joints.where(cj)
        cname = clip_joint(cj, w)
        if isinstance(target, str) or (isinstance(target, LineDict) and "body" in target):
            body = target if isinstance(target, str) else target["body"]
            bw = w if isinstance(target, str) else target.where("body")
            if body not in sk.index:
                raise MapError(f"{bw}: unknown body {body!r}{did_you_mean(str(body), sk.names)} of character "
                               f"{sk.character!r} (bodies: {', '.join(sk.names)})")
            if body in jm.bodies:
                raise MapError(f"{bw}: body {body!r} is already driven by clip joint {jm.bodies[body]!r}")
            for h in sk.bones[sk.index[body]].hinges:
                drive(h, cname, bw)
            jm.bodies[str(body)] = cname
            continue
        if not isinstance(target, LineDict) or "joints" not in target or not isinstance(target["joints"], LineDict):
            raise MapError(f"{w}: {cj}: give a body name, {{body: NAME}} or {{joints: {{JOINT: {{axis, sign, "
                           "offset}}}}}")
        rules = []
        for jn, spec in target["joints"].items():
            jw = target["joints"].where(jn)
            if jn not in char_joints:
                raise MapError(f"{jw}: unknown joint {jn!r}{did_you_mean(str(jn), sorted(char_joints))} of "
                               f"character {sk.character!r}")
            spec = spec if isinstance(spec, LineDict) else LineDict()
            axis = str(spec.get("axis", "x")).lower()
            if axis not in AXES:
                raise MapError(f"{spec.where('axis') if 'axis' in spec else jw}: axis is x, y or z, not {axis!r}")
            sign = spec.get("sign", 1)
            if sign not in (1, -1):
                raise MapError(f"{spec.where('sign')}: sign is 1 or -1, not {sign!r}")
            off = spec.get("offset", 0)
            if not isinstance(off, int | float) or isinstance(off, bool):
                raise MapError(f"{spec.where('offset')}: offset is degrees, not {off!r}")
            drive(str(jn), cname, jw)
            rules.append(JointRule(str(jn), AXES[axis], float(sign), math.radians(float(off))))
        jm.rules[cname] = rules
    return jm


class Retargeter:
    """Per clip frame: the character's joint angles (rad, in ``joint_names`` order), the root position and
    rotation (character axes, metres)."""

    def __init__(self, clip: BvhClip, jm: JointMap, sk: Skeleton, joint_names: list[str]) -> None:
        self.clip, self.jm, self.sk = clip, jm, sk
        self.joint_names = list(joint_names)
        self.jidx = {n: i for i, n in enumerate(self.joint_names)}
        self.cidx = {n: i for i, n in enumerate(clip.names)}
        self.q_prev: dict[int, np.ndarray] = {}
        self.max_residual = 0.0   # rad: the largest rotation the character's hinges could not reach

    def frame(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pos_c, rot_c = self.clip.world(values)
        A = self.jm.axes
        q = np.zeros(len(self.joint_names))
        world = np.empty((len(self.sk.bones), 3, 3))
        for bi, b in enumerate(self.sk.bones):
            parent_rot = np.eye(3) if b.parent < 0 else world[b.parent]
            cj = self.jm.bodies.get(b.name)
            if cj is not None and (b.hinges or b.parent < 0):
                target = A @ rot_c[self.cidx[cj]] @ A.T
                if b.parent < 0:
                    world[bi] = target
                    continue
                sol, resid = self.sk.solve_hinges(bi, parent_rot.T @ target, self.q_prev.get(bi))
                self.q_prev[bi] = sol
                self.max_residual = max(self.max_residual, resid)
                for name, a in zip(b.hinges, sol, strict=True):
                    q[self.jidx[name]] = a
                world[bi] = parent_rot @ self.sk.hinge_rotation(bi, sol)
            else:
                world[bi] = parent_rot @ (self.sk.hinge_rotation(bi, np.zeros(len(b.axes))))
        for cj, rules in self.jm.rules.items():
            k = self.cidx[cj]
            p = self.clip.joints[k].parent
            local = rot_c[k] if p < 0 else rot_c[p].T @ rot_c[k]
            rv = A @ rotvec(local)
            for r in rules:
                q[self.jidx[r.joint]] = r.sign * rv[r.axis] + r.offset
        root = self.cidx[self.jm.root]
        return q, self.jm.scale * (A @ pos_c[root]), A @ rot_c[root] @ A.T


# =================================================================================================
# writing the outputs
# =================================================================================================
def import_clip(clip_path: str | Path, out_dir: str | Path, *, character: str = "humanoid",
                map_path: str | Path | None = None, key_every: float = 0.1, planar: bool = False,
                balance_feedback: bool = True,
                scene: str = "flat", progress: bool = False, force: bool = False) -> dict[str, Any]:
    """Retarget a BVH clip; returns {sequence_file, reference, launch, frames, keys, duration, ...}. An earlier
    import's sequence or launch file that was edited since (its seal does not match) is not overwritten unless
    ``force``: ValueError naming it, before anything is done."""
    from gambol.sim.model import CharacterModel

    for up in (Path(out_dir), *Path(out_dir).parents):   # the nearest part of --out that exists must be a folder
        if up.exists() or up.is_symlink():
            if not up.is_dir():
                which = "" if up == Path(out_dir) else f"{up} "
                raise ValueError(f"--out {out_dir}: {which}is a file, not a folder")
            break
    stem_out = Path(out_dir) / Path(clip_path).stem
    if not force:
        # (f"{stem}.yaml", not with_suffix: the clip walk.v2.bvh writes walk.v2.yaml)
        edited = [p for p in (Path(f"{stem_out}.yaml"), Path(f"{stem_out}_launch.yaml")) if _edited(p)]
        if edited:
            raise ValueError(f"{edited[0]}: changed since gambol mocap import wrote it (or not written by it): a new "
                             "import would overwrite it; give --force to replace it, or another --out")
    clip = read_bvh(clip_path)
    if clip.n_frames < 1:
        raise BvhError(f"{clip.path}:{clip.motion_line - 1}: the clip has no frames")
    cm = CharacterModel(scene, character)
    sk = Skeleton.from_model(cm)
    jm = load_map(map_path, clip, sk)
    rt = Retargeter(clip, jm, sk, cm.joint_names)
    driven = sorted({j for b in jm.bodies for j in sk.bones[sk.index[b]].hinges}
                    | {r.joint for rules in jm.rules.values() for r in rules}, key=cm.joint_names.index)
    di = [cm.joint_names.index(j) for j in driven]
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out {out}: cannot make the folder: {exc.strerror or exc}") from None
    stem = clip.path.stem
    ref_path = out / f"{stem}_ref.yaml"
    seq_path = out / f"{stem}.yaml"
    launch_path = out / f"{stem}_launch.yaml"
    # everything is written into a staging folder beside the outputs and moved into place only once the whole
    # clip went through: a clip that fails at frame 9000 (a NaN at its file:line) leaves no half-written files,
    # and the files of an earlier good import of the same clip stay as they were
    stage = Path(tempfile.mkdtemp(prefix=f".{stem}.import-", dir=out))
    try:
        result = _write_outputs(clip, cm, jm, rt, driven, di, stage, ref_path, seq_path, launch_path, key_every,
                                planar, balance_feedback, scene, progress)
        for name in (ref_path.with_suffix(".npy").name, ref_path.name, seq_path.name, launch_path.name):
            os.replace(stage / name, out / name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return result


def _q(text: str) -> str:
    """A string for the YAML the import writes: plain where YAML reads it back as that string, in a block and in
    a flow collection (so every usual name is written as before), else double-quoted (a clip `clip #1.bvh`,
    `a: b.bvh`, `[x].bvh`, `yes.bvh`: a `#` would start a comment, `yes` would read as true)."""
    import json

    import yaml

    try:
        if ("\n" not in text and text == text.strip() and yaml.safe_load(f"k: {text}") == {"k": text}
                and yaml.safe_load(f"[{text}]") == [text]):
            return text
    except yaml.YAMLError:
        pass
    return json.dumps(text, ensure_ascii=False)


def _line(text: str) -> str:
    """A name inside a comment line: on one line."""
    return " ".join(text.splitlines())


SEAL = "# gambol mocap import seal: "   # the last line of a file it wrote: the sha256 of the lines above


def _seal(path: Path) -> None:
    """End a written file with its seal, so a later import can tell whether someone edited it since."""
    import hashlib

    body = path.read_bytes()
    with open(path, "a") as fh:
        fh.write(f"{SEAL}{hashlib.sha256(body).hexdigest()}\n")


def _edited(path: Path) -> bool:
    """Whether ``path`` exists and is not as an import wrote it (edited since, or never an import's)."""
    import hashlib

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return False
    except OSError:
        return True
    body, _, last = data.rstrip(b"\n").rpartition(b"\n")
    if not last.startswith(SEAL.encode()):
        return True
    return last[len(SEAL):].decode(errors="replace").strip() != hashlib.sha256(body + b"\n").hexdigest()


def _write_outputs(clip: BvhClip, cm: Any, jm: JointMap, rt: Retargeter, driven: list[str], di: list[int],
                   stage: Path, ref_path: Path, seq_path: Path, launch_path: Path, key_every: float, planar: bool,
                   balance_feedback: bool, scene: str, progress: bool) -> dict[str, Any]:
    """import_clip's files, written into ``stage`` under their final names (the text names the final paths)."""
    from .clip import ClipWriter

    stem = clip.path.stem
    lo = np.array([cm.joints.lo[i] for i in di])
    hi = np.array([cm.joints.hi[i] for i in di])
    # each joint's PD lag kd/ks (pose gain 1): the tracking states sample the clip that much ahead
    lead = [float(cm.joints.kd[i] / cm.joints.ks[i]) if cm.joints.ks[i] > 0 else 0.0 for i in di]
    writer = ClipWriter(stage / ref_path.name, driven, clip.frame_time, clip.n_frames, character=cm.source.name,
                        source=str(clip.path), lead=lead, root=True)
    bar = None
    if progress:
        from gambol.media.render import Progress

        bar = Progress(clip.n_frames, label="mocap import")
    balance = _balance_roles(cm, jm) if balance_feedback else None
    stance: list[int] = []      # per frame: the lower foot (0 right, 1 left): a byte and a float a frame
    pitch: list[float] = []
    step = max(1, int(round(key_every / clip.frame_time)))
    keys_tmp = stage / "keys.tmp"
    clipped = 0
    n_keys = 0
    root_start = root_end = None
    with open(keys_tmp, "w") as kf:  # keys go out as they are sampled: a long clip is never held whole
        for k, values in enumerate(clip.frames()):
            q, root_pos, root_rot = rt.frame(values)
            if balance is not None:
                stance.append(_lower_foot(rt, values, balance, stance[-1] if stance else None))
                pitch.append(_pitch(root_rot))
            qd = q[di]
            if root_start is None:
                root_start = root_pos
            root_end = root_pos
            writer.add(qd, root_pos)
            if k % step == 0:
                inside = np.clip(qd, lo, hi)
                clipped += int(np.count_nonzero(np.abs(inside - qd) > 1e-9))
                joints = ", ".join(f"{j}: {math.degrees(v):.3f}" for j, v in zip(driven, inside, strict=True))
                kf.write(f"      K{n_keys}:\n        joints: {{{joints}}}\n")
                n_keys += 1
            if bar:
                bar.update(k + 1)
    writer.close()
    frames = writer.frames
    dt_key = step * clip.frame_time
    enter = "    enter: [{physics: planar, args: {on: true}}]\n" if planar else ""
    # keys: each state blends to its key over one key interval and moves on: linear interpolation of the keys
    text = [f"# {_line(stem)}: imported from {_line(clip.path.name)} by gambol mocap import (docs/motion.md)\n",
            f"doc: {_q(f'mocap clip {stem} for {cm.source.name}')}\n", "sequences:\n",
            "  track:\n", f"    doc: {_q(f'stream the reference {ref_path.name} every tick ({frames} frames)')}\n",
            enter,
            "    states:\n", *_track_states(ref_path.name, frames, clip.frame_time, balance, stance, pitch),
            "      Hold: {stop: true}\n",
            "  keys:\n", f"    doc: the clip as {n_keys} keyframes every {dt_key:g} s\n", enter,
            f"    defaults: {{blend: {dt_key:.6f}}}\n", "    states:\n"]
    with open(stage / seq_path.name, "w") as fh:
        fh.writelines(text)
        with open(keys_tmp) as kf:
            k = 0
            for line in kf:
                fh.write(line)
                if line.startswith("        joints:"):
                    nxt = f"K{k + 1}" if k + 1 < n_keys else "End"
                    fh.write(f"        transitions: [{{after: {dt_key:.6f}, to: {nxt}}}]\n")
                    k += 1
        fh.write("      End: {stop: true}\n")
    _seal(stage / seq_path.name)
    keys_tmp.unlink()
    (stage / launch_path.name).write_text(
        f"# run the imported clip: gambol launch {_line(str(launch_path))} --headless --lockstep\n"
        f"name: {_q(stem)}\ndescription: {_q(f'the mocap clip {stem} tracked in physics')}\n"
        f"duration: {frames * clip.frame_time + 1.0:.3f}\n"
        "nodes:\n  - id: sim\n    node: sim\n    params:\n"
        f"      scene: {_q(scene)}\n      character: {_q(cm.source.name)}\n"
        "  - id: sequencer\n    node: sequencer\n    ends_graph: true\n    params:\n"
        f"      sequences: [{_q(str(seq_path.resolve()))}]\n      start: track\n      scene: {_q(scene)}\n"
        f"      character: {_q(cm.source.name)}\n")
    _seal(stage / launch_path.name)
    assert root_start is not None and root_end is not None
    return {"sequence_file": str(seq_path), "reference": str(ref_path), "launch": str(launch_path),
            "frames": frames, "keys": n_keys, "duration": (frames - 1) * clip.frame_time, "joints": driven,
            "map": jm.file, "clipped_key_values": clipped,
            "max_residual_deg": math.degrees(rt.max_residual), "balance": balance is not None,
            "stance_phases": _count_phases(stance),
            "root_travel": [float(x) for x in (root_end - root_start)]}


# =================================================================================================
# stance phases: the tracked clip keeps its balance the way the walk did
# =================================================================================================
@dataclass
class _Balance:
    feet: tuple[str, str]        # clip joints of the right and left foot
    hips: tuple[str, str]        # the character's right and left hip flexion joints


def _balance_roles(cm: Any, jm: JointMap) -> _Balance | None:
    """The clip joints of the feet and the character's hip flexion joints, when the roles and the map give
    them (else the clip is tracked without stance feedback)."""
    try:
        feet = (cm.roles.body("right_foot"), cm.roles.body("left_foot"))
        hips = (cm.roles.joint("right_leg", "hip_flexion")[0], cm.roles.joint("left_leg", "hip_flexion")[0])
    except Exception:  # noqa: BLE001 - a character without these roles: plain tracking
        return None
    if not all(f in jm.bodies for f in feet):
        return None
    return _Balance((jm.bodies[feet[0]], jm.bodies[feet[1]]), hips)


def _lower_foot(rt: Retargeter, values: np.ndarray, b: _Balance, prev: int | None) -> int:
    pos, _ = rt.clip.world(values)
    z = [float((rt.jm.axes @ pos[rt.cidx[f]])[2]) * rt.jm.scale for f in b.feet]
    lower = 0 if z[0] <= z[1] else 1
    if prev is not None and lower != prev and abs(z[0] - z[1]) < 0.005:
        return prev  # hysteresis: both feet down (double support) keeps the stance it had
    return lower


def _pitch(rot: np.ndarray) -> float:
    """Forward lean of the root (rad), as gambol.sequence.view measures it."""
    fwd = rot[:, 0].copy()
    fwd[2] = 0.0
    n = float(np.linalg.norm(fwd)) or 1.0
    up = rot[:, 2]
    return math.atan2(float(up @ (fwd / n)), float(up[2]))


def _phases(stance: list[int], min_frames: int) -> list[tuple[int, int, int]]:
    """(first frame, last frame + 1, stance foot) runs; runs shorter than ``min_frames`` join the one before."""
    runs: list[list[int]] = []
    for i, s in enumerate(stance):
        if runs and runs[-1][2] == s:
            runs[-1][1] = i + 1
        elif runs and i - runs[-1][0] < min_frames:
            runs[-1][1], runs[-1][2] = i + 1, s
        else:
            runs.append([i, i + 1, s])
    return [(a, b, s) for a, b, s in runs]


def _count_phases(stance: list[int]) -> int:
    return len(_phases(stance, 3)) if stance else 0


def _track_states(ref: str, frames: int, dt: float, b: _Balance | None, stance: list[int],
                  pitch: list[float]) -> list[str]:
    """States of the `track` sequence: one streaming the whole clip, or (with stance feedback) one per stance
    phase, each holding the root's lean with the stance hip (SIMBICON's upright term) while every other joint
    follows the clip."""
    if b is None or not stance:
        return ["      Track:\n", f"        clip: {{file: {_q(ref)}, lead: true}}\n", "        blend: 0\n",
                f"        transitions: [{{after: {(frames - 1) * dt:.6f}, to: Hold}}]\n"]
    out = []
    phases = _phases(stance, max(1, int(round(0.1 / dt))))
    for k, (a, e, s) in enumerate(phases):
        nxt = f"P{k + 1}" if k + 1 < len(phases) else "Hold"
        lean = math.degrees(float(np.mean(pitch[a:e])))
        side = "right" if s == 0 else "left"
        out += [f"      P{k}:\n", f"        doc: {side} foot stance\n",
                f"        clip: {{file: {_q(ref)}, from: {a * dt:.6f}, lead: true, "
                "follow: {kx: 0.5, kv: 0.35}}\n", "        blend: 0\n",
                f"        feedback: [{{upright: {{joint: {b.hips[s]}, pitch: {lean:.3f}, kp: 800, kd: 100, "
                "joint_kd: 70, max_torque: 300, add: true, gain: 3}}]\n",
                f"        transitions: [{{after: {max(dt, (min(e, frames - 1) - a) * dt):.6f}, to: {nxt}}}]\n"]
    return out


# =================================================================================================
# CLI
# =================================================================================================
def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="mocap_cmd", required=True)
    q = sub.add_parser("import", help="retarget a BVH clip: a pose sequence and a streamed reference")
    q.add_argument("clip", help="a .bvh file")
    q.add_argument("--map", help="joint map (YAML; default: clip joints matched to bodies by name)")
    q.add_argument("--character", required=True, help="character name (humanoid, ...) or path")
    q.add_argument("--out", required=True, help="output directory")
    q.add_argument("--key-every", type=float, default=0.1, help="seconds between keys of the pose sequence")
    q.add_argument("--planar", action="store_true", help="the sequences switch planar mode on (a 2D clip)")
    q.add_argument("--no-balance", action="store_true",
                   help="track without the stance-hip upright feedback (plain PD tracking of the clip)")
    q.add_argument("--scene", default="flat")
    q.add_argument("--json", action="store_true")
    q.add_argument("--force", action="store_true",
                   help="overwrite an earlier import's sequence and launch files even if they were edited since")


def run(args: argparse.Namespace) -> int:
    import json

    from gambol.cli import debugging

    if not (math.isfinite(args.key_every) and args.key_every > 0):
        print(f"gambol mocap import: --key-every {args.key_every:g}: must be a finite number of seconds > 0",
              file=sys.stderr)
        return 2
    try:
        info = import_clip(args.clip, args.out, character=args.character, map_path=args.map,
                           key_every=args.key_every, planar=args.planar, balance_feedback=not args.no_balance,
                           scene=args.scene, progress=True, force=args.force)
    except (BvhError, MapError, OSError, ValueError, KeyError) as exc:
        if debugging():
            raise
        print(f"gambol mocap import: {exc}", file=sys.stderr)
        return 2
    print(f"gambol mocap import: {info['frames']} frames -> {info['sequence_file']} (sequences track, keys), "
          f"reference {info['reference']}; run: gambol launch {info['launch']} --headless", file=sys.stderr)
    if args.json:
        print(json.dumps(info))
    return 0
