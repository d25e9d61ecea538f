"""Pose files (YAML a person edits) and the pose library.

A pose file holds either one pose (a mapping with `joints:`; its name is `name:` or the file stem) or a
library (each top-level key is a pose name). A pose entry:

    Punch:
      doc: right straight punch           # optional text
      base: Stand                         # optional: start from another pose's joints
      mirror_of: LeftPunch                # optional: the mirror image of another pose (see mirror map)
      pose_gain: 1.5                      # optional ks_pose (paper eq. 3), default 1
      blend: 0.15                         # optional seconds to blend into this pose
      joints:                             # angles in degrees
        right_shoulder_y: 85
        right_elbow: {angle: 5, ks: 200, kd: 10}   # optional per-joint ks_joint (N m/rad) and kd (N m s/rad)

Validation: bad YAML, an unknown key, an unknown joint, a non-number, an unknown base/mirror pose or a cycle is
a `PoseError` naming file and line. An angle outside the joint's range is clamped to the range and recorded
as a warning naming file and line (`PoseLibrary.warnings`; with `strict=True` it is an error instead).
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gambol.suggest import did_you_mean
from gambol.yamlio import LineDict, YamlError
from gambol.yamlio import load as load_yaml_file
from gambol.yamlio import loads as load_yaml_text

log = logging.getLogger(__name__)

POSE_KEYS = {"name", "doc", "base", "mirror_of", "pose_gain", "blend", "joints"}
JOINT_VALUE_KEYS = {"angle", "ks", "kd"}


class PoseError(YamlError):
    """A pose file is malformed; the message starts with `file:line:`."""

    def __init__(self, path: str, line: int | None, message: str):
        self.path, self.line, self.detail = str(path), line, message
        super().__init__(f"{path}:{line}: {message}" if line else f"{path}: {message}")


class UnknownJointInPoseError(PoseError):
    """A pose names a joint the character does not have (often: the poses of another character)."""


class UnknownPoseError(KeyError):
    def __init__(self, name: str, known: list[str]):
        self.name = name
        if not known:  # a bare MJCF, or a character.yaml without `poses:`: say what gives it poses
            super().__init__(f"unknown pose {name!r}: this character has no poses (a character.yaml beside its "
                             f"MJCF with `poses:`, a folder of pose files, gives it some: docs/character.md)")
            return
        super().__init__(f"unknown pose {name!r}{did_you_mean(name, known)}; known poses: {', '.join(known)}")

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Pose:
    """A dynamic pose (theta_d, ks, kd) of paper section 3. Arrays follow `joints`; NaN ks/kd = default."""

    name: str
    joints: tuple[str, ...]
    q_rad: np.ndarray
    ks: np.ndarray
    kd: np.ndarray
    pose_gain: float = 1.0
    blend: float | None = None
    doc: str = ""
    source: str = ""
    base: str | None = None
    mirror_of: str | None = None

    def degrees(self) -> dict[str, float]:
        return {j: math.degrees(q) for j, q in zip(self.joints, self.q_rad, strict=True)}

    def as_dict(self) -> dict[str, float]:
        return dict(zip(self.joints, (float(q) for q in self.q_rad), strict=True))


@dataclass
class _RawPose:
    name: str
    entry: LineDict
    path: str
    line: int | None


@dataclass(frozen=True)
class PoseFile:
    """One pose file read and parsed, not yet checked against a model's joints (`PoseLibrary.load_parsed`).

    Reading is the slow part of loading a library (YAML parsing), and needs no model: a controller node reads
    at configure time and resolves against the State's joint names on its first tick. A file that could not
    be read or parsed keeps its error, raised when the library is loaded, so it is reported as before.
    """

    path: str
    data: Any = None
    error: Exception | None = None
    layer: int = 0   # 0: the shipped library; 1: the project folder (gambol.project), whose poses override by name


def pose_files_in(folder: str | Path) -> list[Path]:
    """The pose files of a folder, in load order."""
    folder = Path(folder)
    return sorted(list(folder.glob("*.yaml")) + list(folder.glob("*.yml")))


def read_pose_files(files: list[str | Path], layer: int = 0) -> list[PoseFile]:
    out: list[PoseFile] = []
    for path in files:
        try:
            out.append(PoseFile(str(path), load_yaml_file(path), layer=layer))
        except Exception as exc:  # kept for load_parsed: an earlier file's content error must still come first
            out.append(PoseFile(str(path), error=exc, layer=layer))
    return out


def project_pose_files(character: str) -> list[PoseFile]:
    """The pose files of ``character`` in the project folder in force (gambol.project), read as layer 1."""
    from gambol.project import pose_dir

    folder = pose_dir(character)
    return [] if folder is None or not folder.is_dir() else read_pose_files(pose_files_in(folder), layer=1)


@dataclass
class PoseLibrary:
    """Named poses for one character. `joint_names`, `lo`, `hi` (rad) come from the model."""

    joint_names: list[str]
    lo: np.ndarray
    hi: np.ndarray
    mirror: dict[str, tuple[str, float]] = field(default_factory=dict)
    strict: bool = False
    # joint roles a pose file may name instead of joints: role -> (joint, sign), from character.yaml `roles:`
    aliases: dict[str, tuple[str, float]] = field(default_factory=dict)
    poses: dict[str, Pose] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=list)

    # ---- queries -------------------------------------------------------------------------------------
    def get(self, name: str) -> Pose:
        try:
            return self.poses[name]
        except KeyError:
            raise UnknownPoseError(name, sorted(self.poses)) from None

    def __contains__(self, name: object) -> bool:
        return name in self.poses

    def names(self) -> list[str]:
        return sorted(self.poses)

    # ---- loading -------------------------------------------------------------------------------------
    def load_dir(self, folder: str | Path) -> PoseLibrary:
        return self.load_files(pose_files_in(folder))

    def load_files(self, files: list[str | Path]) -> PoseLibrary:
        return self.load_parsed(read_pose_files(files))

    def load_parsed(self, files: list[PoseFile]) -> PoseLibrary:
        """Files read by `read_pose_files` (perhaps long before the joints were known), in their order: the
        first file that could not be read or parsed raises its error when its turn comes, as `load_files`.
        A pose of a higher `layer` (a project's) replaces one of the same name from a lower layer; within a
        layer a name defined twice is an error."""
        raw: dict[str, _RawPose] = {}
        for layer in sorted({f.layer for f in files}):
            mine: dict[str, _RawPose] = {}
            for f in (f for f in files if f.layer == layer):
                if f.error is not None:
                    raise f.error
                self._collect(f.data, f.path, mine)
                self.files.append(f.path)
            raw.update(mine)
        self._resolve_all(raw)
        return self

    def load_text(self, text: str, path: str = "<string>") -> PoseLibrary:
        raw: dict[str, _RawPose] = {}
        self._collect(load_yaml_text(text, path), path, raw)
        self._resolve_all(raw)
        return self

    def _collect(self, data: Any, path: str, raw: dict[str, _RawPose]) -> None:
        if data is None or data == {}:  # an empty file is a mistake (a truncated save), not a file of no poses
            raise PoseError(path, 1, "the pose file is empty (expected `Name: {joints: {joint: degrees}}`)")
        if not isinstance(data, LineDict):
            raise PoseError(path, getattr(data, "line", 1), "a pose file must be a mapping")
        if "joints" in data or "mirror_of" in data or "base" in data:
            name = str(data.get("name", Path(path).stem))
            entries = [(name, data, data.line)]
        else:
            entries = [(str(k), v, data.line_of(k)) for k, v in data.items()]
        for name, entry, line in entries:
            if not isinstance(entry, LineDict):
                raise PoseError(path, line, f"pose {name!r}: expected a mapping with `joints:`")
            if name in raw or name in self.poses:
                where = raw[name].path if name in raw else self.poses[name].source
                raise PoseError(path, line, f"pose {name!r} is defined twice (also in {where})")
            for key in entry:
                if key not in POSE_KEYS:
                    raise PoseError(path, entry.line_of(key),
                                    f"pose {name!r}: unknown key {key!r} (known: {', '.join(sorted(POSE_KEYS))})")
            raw[name] = _RawPose(name, entry, path, line)

    def _resolve_all(self, raw: dict[str, _RawPose]) -> None:
        resolving: list[str] = []

        def resolve(name: str, ref_path: str, ref_line: int | None) -> Pose:
            if name in self.poses:
                return self.poses[name]
            if name not in raw:
                raise PoseError(ref_path, ref_line, f"unknown pose {name!r} (known: {', '.join(sorted(raw))})")
            if name in resolving:
                raise PoseError(ref_path, ref_line, f"pose cycle: {' -> '.join(resolving + [name])}")
            resolving.append(name)
            pose = self._build(raw[name], resolve)
            resolving.pop()
            self.poses[name] = pose
            return pose

        for name, item in raw.items():
            resolve(name, item.path, item.line)

    def _build(self, item: _RawPose, resolve) -> Pose:
        entry, path, name = item.entry, item.path, item.name
        index = {j: i for i, j in enumerate(self.joint_names)}
        q: dict[str, float] = {}
        ks: dict[str, float] = {}
        kd: dict[str, float] = {}
        base_name = entry.get("base")
        mirror_name = entry.get("mirror_of")
        if base_name is not None:
            base = resolve(str(base_name), path, entry.line_of("base"))
            for j, v, s, d in zip(base.joints, base.q_rad, base.ks, base.kd, strict=True):
                q[j], ks[j], kd[j] = float(v), float(s), float(d)
        if mirror_name is not None:
            other = resolve(str(mirror_name), path, entry.line_of("mirror_of"))
            for j, v, s, d in zip(other.joints, other.q_rad, other.ks, other.kd, strict=True):
                target, sign = self.mirror.get(j, (j, 1.0))
                q[target], ks[target], kd[target] = sign * float(v), float(s), float(d)
        joints = entry.get("joints", _empty())
        if joints is None:
            joints = _empty()
        if not isinstance(joints, LineDict):
            raise PoseError(path, entry.line_of("joints"), f"pose {name!r}: `joints:` must map joint -> degrees")
        for joint, value in joints.items():
            line = joints.line_of(joint)
            sign = 1.0
            if joint not in index and joint in self.aliases:
                joint, sign = self.aliases[joint]      # a role (right_knee_flexion): its joint and sign
            if joint not in index:
                raise UnknownJointInPoseError(path, line, f"pose {name!r}: unknown joint {joint!r}"
                                f" (joints: {', '.join(self.joint_names)})")
            j_ks = j_kd = math.nan
            if isinstance(value, LineDict):
                for key in value:
                    if key not in JOINT_VALUE_KEYS:
                        raise PoseError(path, value.line_of(key), f"pose {name!r}, joint {joint!r}: unknown key"
                                        f" {key!r} (known: angle, ks, kd)")
                if "angle" not in value:
                    raise PoseError(path, line, f"pose {name!r}, joint {joint!r}: needs `angle:` (degrees)")
                angle = value["angle"]
                j_ks = _number(value.get("ks", math.nan), path, value.line_of("ks"), name, joint, "ks", nonneg=True)
                j_kd = _number(value.get("kd", math.nan), path, value.line_of("kd"), name, joint, "kd", nonneg=True)
            else:
                angle = value
            deg = sign * _number(angle, path, line, name, joint, "angle")
            rad = math.radians(deg)
            i = index[joint]
            if rad < self.lo[i] - 1e-9 or rad > self.hi[i] + 1e-9:
                lo_d, hi_d = math.degrees(self.lo[i]), math.degrees(self.hi[i])
                msg = (f"{path}:{line}: pose {name!r}: {joint} = {deg:g} deg is outside its range "
                       f"[{lo_d:g}, {hi_d:g}]")
                if self.strict:
                    raise PoseError(path, line, msg.split(": ", 1)[1])
                rad = min(max(rad, self.lo[i]), self.hi[i])
                self.warnings.append(msg + f"; clamped to {math.degrees(rad):g}")
                log.warning("%s; clamped", msg)
            q[joint] = rad
            ks[joint] = j_ks if not math.isnan(j_ks) else ks.get(joint, math.nan)
            kd[joint] = j_kd if not math.isnan(j_kd) else kd.get(joint, math.nan)
        if not q:
            raise PoseError(path, item.line, f"pose {name!r} sets no joints")
        order = [j for j in self.joint_names if j in q]
        gain = _number(entry.get("pose_gain", 1.0), path, entry.line_of("pose_gain"), name, None, "pose_gain",
                       nonneg=True)
        blend = entry.get("blend")
        if blend is not None:
            blend = _number(blend, path, entry.line_of("blend"), name, None, "blend", nonneg=True)
        return Pose(name=name, joints=tuple(order), q_rad=np.array([q[j] for j in order]),
                    ks=np.array([ks.get(j, math.nan) for j in order]),
                    kd=np.array([kd.get(j, math.nan) for j in order]),
                    pose_gain=gain, blend=blend, doc=str(entry.get("doc", "")),
                    source=f"{path}:{item.line}", base=None if base_name is None else str(base_name),
                    mirror_of=None if mirror_name is None else str(mirror_name))


_EXPONENT = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def _empty() -> LineDict:
    d = LineDict()
    d.lines = {}
    return d


def _number(value: Any, path: str, line: int | None, pose: str, joint: str | None, what: str,
            nonneg: bool = False) -> float:
    where = f"pose {pose!r}" + (f", joint {joint!r}" if joint else "")
    if isinstance(value, str) and _EXPONENT.match(value.strip()):
        value = float(value)  # YAML 1.1 reads `1e308` (no dot) as text; it is the number the writer meant
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PoseError(path, line, f"{where}: {what} must be a number, got {value!r}")
    try:
        value = float(value)
    except OverflowError:  # an integer beyond any float
        raise PoseError(path, line, f"{where}: {what} must be finite, got an integer of {len(str(value))} "
                        "digits") from None
    if not math.isfinite(value) and not (math.isnan(value) and what in ("ks", "kd")):
        raise PoseError(path, line, f"{where}: {what} must be finite, got {value!r}")
    if nonneg and value < 0:
        raise PoseError(path, line, f"{where}: {what} must be >= 0, got {value:g}")
    return value


def pose_to_yaml(name: str, angles_rad: dict[str, float], *, pose_gain: float | None = None,
                 doc: str = "", base: str | None = None, decimals: int = 2) -> str:
    """YAML text of one pose (degrees), in the format the loader reads."""
    entry: dict[str, Any] = {}
    if doc:
        entry["doc"] = doc
    if base:
        entry["base"] = base
    if pose_gain is not None:
        entry["pose_gain"] = float(pose_gain)
    entry["joints"] = {j: round(math.degrees(q), decimals) for j, q in angles_rad.items()}
    return yaml.safe_dump({name: entry}, sort_keys=False, default_flow_style=False)


# ---- a pose changed while the graph runs (the studio's save: docs/protocol.md, event `pose`) -------------
POSE_EVENT = "pose"
MAX_EVENT_JOINTS = 512          # a payload naming more joints than this is refused unread (no character has)
MAX_NAME_CHARS = 200


class PoseEventError(ValueError):
    """A `pose` event that cannot be applied: the message says why (the receiving node logs and counts it)."""


def pose_event_data(pose: Pose, character: str, file: str) -> dict[str, Any]:
    """The `pose` event's data for a saved pose: the pose fully resolved (no `base:` / `mirror_of:` left to
    look up), so every receiver applies the same angles whatever its own files say; degrees, as in a file."""
    joints: dict[str, Any] = {}
    for j, q, ks, kd in zip(pose.joints, pose.q_rad, pose.ks, pose.kd, strict=True):
        entry: dict[str, float] = {"angle": round(math.degrees(float(q)), 9)}
        if math.isfinite(ks):
            entry["ks"] = float(ks)
        if math.isfinite(kd):
            entry["kd"] = float(kd)
        joints[j] = entry if len(entry) > 1 else entry["angle"]
    out: dict[str, Any] = {"what": "changed", "name": pose.name, "character": character, "file": file,
                           "pose": {"joints": joints, "pose_gain": float(pose.pose_gain)}}
    if pose.blend is not None:
        out["pose"]["blend"] = float(pose.blend)
    return out


def pose_from_event(library: PoseLibrary, data: Any, character: str | None = None) -> Pose | None:
    """The pose a `pose` event's data defines, checked against ``library``'s joints and limits exactly as a
    pose file is (unknown joint, non-finite or out-of-range angle: refused, never clamped). None when the event
    is not a changed pose of this character (nothing to do); PoseEventError when it is one and is bad."""
    if not isinstance(data, dict) or data.get("what") != "changed":
        return None
    theirs = data.get("character")
    if character and isinstance(theirs, str) and theirs and Path(theirs).name != Path(character).name:
        return None
    name, body = data.get("name"), data.get("pose")
    if not isinstance(name, str) or not name or len(name) > MAX_NAME_CHARS or name in POSE_KEYS:
        raise PoseEventError(f"pose name must be a text of 1..{MAX_NAME_CHARS} characters (not a pose key),"
                             f" got {str(name)[:60]!r}")
    if not isinstance(body, dict) or not isinstance(body.get("joints"), dict):
        raise PoseEventError(f"pose {name!r}: `pose` must be a mapping with `joints:`")
    if len(body["joints"]) > MAX_EVENT_JOINTS:
        raise PoseEventError(f"pose {name!r}: {len(body['joints'])} joints (at most {MAX_EVENT_JOINTS})")
    extra = sorted(str(k) for k in set(body) - {"joints", "pose_gain", "blend", "doc"})
    if extra:
        raise PoseEventError(f"pose {name!r}: unknown keys {extra} (known: joints, pose_gain, blend, doc)")
    try:   # through YAML text: the one checker every pose file goes through (LineDicts, numbers, ranges)
        text = yaml.safe_dump({name: body}, default_flow_style=False, sort_keys=False)
    except yaml.YAMLError as exc:
        raise PoseEventError(f"pose {name!r}: not plain data ({exc})") from None
    one = PoseLibrary(list(library.joint_names), library.lo, library.hi, dict(library.mirror), strict=True,
                      aliases=dict(library.aliases))
    try:
        one.load_text(text, f"event pose {name!r}")
    except YamlError as exc:
        raise PoseEventError(str(exc)) from None
    return one.get(name)


def apply_pose_event(library: PoseLibrary, data: Any, character: str | None = None) -> tuple[Pose, Pose | None] | None:
    """Apply a `pose` event to ``library`` in place: (new pose, the pose it replaced or None); None when the
    event is not for this library; PoseEventError (library untouched) when it is bad."""
    pose = pose_from_event(library, data, character)
    if pose is None:
        return None
    old = library.poses.get(pose.name)
    library.poses[pose.name] = pose
    return pose, old
