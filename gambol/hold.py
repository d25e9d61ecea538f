"""Hold a named pose on one layer: the simplest controller (nodes/hold.py runs it; benchmarks, tests, a base
layer), and the pose library a controller reads without MuJoCo."""

from __future__ import annotations

import logging
from functools import cache
from typing import TYPE_CHECKING, Any

import numpy as np

from gambol.control import Controller, Outbox

log = logging.getLogger(__name__)

if TYPE_CHECKING:  # the pose modules are imported when the controller prepares, not with the node class
    from gambol.sim.poses import PoseFile


@cache
def _character_source(character: str):
    """The character's files and character.yaml, found and read once per process: prepare() and start() both
    need them, and start() runs inside the first control tick."""
    from gambol.sim.charconfig import resolve_character  # not gambol.sim.character: that imports MuJoCo

    return resolve_character(character)


def read_pose_library(character: str) -> list[PoseFile]:
    """The character's pose files, read and parsed: the slow part of a pose library (YAML), done before the
    joints are known. Never raises for what a file holds, nor for an unknown character: that is reported when
    the library is loaded (`load_pose_library`), where it always was."""
    from gambol.sim.poses import PoseFile, pose_files_in, project_pose_files, read_pose_files

    try:
        src = _character_source(character)
    except Exception as exc:  # reported by load_pose_library, on the first state, as before
        return [PoseFile(str(character), error=exc)]
    shipped = [] if src.poses_dir is None else read_pose_files(pose_files_in(src.poses_dir))
    return shipped + project_pose_files(src.name)  # an animator's project poses (gambol.project) on top


def load_pose_library(character: str, joint_names: list[str], files: list[PoseFile] | None = None):
    """The character's pose library, resolved against the joints the sim reports (no MuJoCo model needed).
    ``files`` are what `read_pose_library` returned (at configure time); without them the files are read now."""
    from gambol.sim.charconfig import mirror_map
    from gambol.sim.poses import PoseLibrary

    if files is None:
        files = read_pose_library(character)
    n = len(joint_names)
    try:  # mirrored poses (LeftPunch: mirror_of RightPunch) need the character's mirror map, as in the World
        mirror = mirror_map(_character_source(character).cfg, list(joint_names))
    except Exception:  # an unknown character: the files' error says so below
        mirror = {}
    lib = PoseLibrary(list(joint_names), np.full(n, -np.inf), np.full(n, np.inf), mirror)
    return lib.load_parsed(files)


def check_hold_params(params: dict[str, Any]) -> None:
    """Before anything starts (gambol launch): the character's pose files read and `pose` among their poses.
    Only the names are checked (the joints are the sim's, known at the first state); a pose file that cannot be
    read, or an unknown character, is refused with its own words. Raises ValueError with ``path`` (the param)."""
    from gambol.sim.poses import PoseLibrary, UnknownPoseError

    files = read_pose_library(str(params["character"]))
    names: set[str] = set()
    for f in files:
        if f.error is not None:
            raise _HoldParamError(("character",), str(f.error))
    for layer in sorted({f.layer for f in files}):
        lib, raw = PoseLibrary([], np.zeros(0), np.zeros(0), {}), {}   # names only: no joints needed
        try:
            for f in (f for f in files if f.layer == layer):
                lib._collect(f.data, f.path, raw)
        except ValueError as exc:
            raise _HoldParamError(("character",), str(exc)) from None
        names.update(raw)
    if params["pose"] not in names:
        if not files:   # a bare MJCF, or a character.yaml without `poses:`: there is no library at all
            raise _HoldParamError(("pose",), f"pose {params['pose']!r}: character {params['character']!r} has no "
                                  f"poses; give it a character.yaml with `poses:` (a folder of pose files, "
                                  f"docs/character.md, docs/poses.md)")
        raise _HoldParamError(("pose",), str(UnknownPoseError(str(params["pose"]), sorted(names))))


class _HoldParamError(ValueError):
    def __init__(self, path: tuple[str, ...], message: str) -> None:
        super().__init__(message)
        self.path = path


class HoldPose(Controller):
    name = "hold"

    def __init__(self, character: str, pose: str, layer: str, expiry: float, every: int) -> None:
        self.character, self.pose_name, self.layer, self.expiry, self.every = character, pose, layer, expiry, every
        self.ticks = 0
        self.pose_files: list[PoseFile] | None = None
        self.library: Any = None
        self.poses_changed = self.poses_refused = 0

    def prepare(self) -> None:
        # A lockstep graph waits for every controller's first tick: importing the pose modules (MuJoCo with
        # them, ~175 ms, when the character was found through gambol.sim.character) and parsing the pose files
        # there made tick 0 some 200 times a normal tick.
        self.pose_files = read_pose_library(self.character)

    def activate(self, reason: str) -> None:
        # Only the resolution against the sim's joints (self.joints: it claims them all) is left for the first
        # state; an error in a pose file (file:line) is raised here, a fault the runtime reports.
        from gambol.sim.poses import PoseError, UnknownJointInPoseError

        try:
            self.library = load_pose_library(self.character, self.joints, self.pose_files)
        except UnknownJointInPoseError as exc:
            # the usual cause: the sim was given another character (--set sim.character=...) and this node
            # still reads the pose library of its own `character:` param (default humanoid)
            raise PoseError(exc.path, exc.line, f"{exc.detail}; this node reads the poses of character "
                            f"{self.character!r} (its `character:` param): if the sim runs another character, "
                            f"give this node the same (--set NODE.character=...)") from None
        self.pose = self.library.get(self.pose_name)

    def on_event(self, event: dict[str, Any], out: Outbox) -> None:
        """A pose saved in the studio (event `pose`): the library takes it; the held pose is re-sent now."""
        from gambol.sim.poses import POSE_EVENT, PoseEventError, apply_pose_event

        if event.get("event") != POSE_EVENT or self.library is None:
            return
        try:
            applied = apply_pose_event(self.library, event.get("data"), self.character)
        except PoseEventError as exc:
            self.poses_refused += 1
            log.warning("events: pose event from %r refused: %s", event.get("source"), exc)
            return
        if applied is not None:
            self.poses_changed += 1
            if applied[0].name == self.pose_name:
                self.pose = applied[0]
                self.ticks = 0      # the next tick sends it, whatever `every` is

    def report(self) -> dict[str, Any]:
        return {"poses_changed": self.poses_changed, "poses_refused": self.poses_refused}

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        if self.ticks % self.every == 0:
            out.target(self.layer, list(self.pose.joints), self.pose.q_rad, pose_gain=self.pose.pose_gain,
                       expiry=self.expiry, pose=self.pose_name)
        self.ticks += 1
