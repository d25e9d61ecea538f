"""Offscreen video of a recorded log: ``gambol render LOG --out run.mp4``.

The scene and character are rebuilt from the simulation node's params in the log header (the same
``gambol.sim.World`` the sim node built), every frame's pose comes from the `State` message at or just
before the frame's simulated time (joint angles by name, free bodies such as the root and the props
from their world poses), and frames are drawn by ``mujoco.Renderer`` (EGL offscreen) and encoded by
imageio-ffmpeg with libx264. The viewer node uses :func:`world_from_sim_params` and :class:`StatePoser`
to show live state the same way.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

log = logging.getLogger("gambol.render")

def _mujoco():
    """mujoco, imported with EGL as its GL when nothing chose one yet: offscreen pictures need no display.

    MuJoCo picks its GL once, at import, from MUJOCO_GL; the variable is set only around the import so the
    processes this one starts choose for themselves. Imported lazily: `gambol --help` stays fast.
    """
    if "mujoco" in sys.modules or os.environ.get("MUJOCO_GL"):
        import mujoco

        return mujoco
    os.environ["MUJOCO_GL"] = "egl"
    try:
        import mujoco
    finally:
        del os.environ["MUJOCO_GL"]
    return mujoco


# sim params that shape the model (the rest: pushes, claims, ... only matter while simulating)
_WORLD_PARAMS = ("scene", "character", "initial_pose", "seed")


def world_from_sim_params(params: dict[str, Any]):
    """The model as the sim node builds it from its params, posed in the initial pose: a
    ``gambol.sim.model.PosedModel`` (no settling simulation), or a ``gambol.sim.World`` when start-up physics
    modifiers (``modifiers``) are given, since some change what is drawn (ski feet) and they need the physics;
    one that fails is logged and skipped: a picture is still better than none.
    """
    physics_rate = float(params.get("physics_rate", 500.0))
    control_rate = float(params.get("control_rate", 100.0))
    kw = {k: params[k] for k in _WORLD_PARAMS if params.get(k) is not None}
    if not params.get("modifiers"):
        from gambol.sim.model import CharacterModel, PosedModel

        extra = {k: v for k, v in (params.get("world") or {}).items() if k in ("gravity", "strict_poses")}
        cm = CharacterModel(kw.get("scene", "flat"), kw.get("character", "humanoid"),
                            physics_dt=1.0 / physics_rate, **extra)
        pose = kw.get("initial_pose")
        return PosedModel(cm, None if pose is None else cm.pose_angles(pose))
    from gambol.sim.world import World

    world = World(physics_dt=1.0 / physics_rate, control_dt=1.0 / control_rate, **kw,
                  **(params.get("world") or {}))
    for cmd in params.get("modifiers") or []:
        try:
            world.modifiers.apply(cmd["op"], cmd.get("body", ""), cmd.get("args", {}))
        except Exception as exc:  # the picture does not depend on it
            log.warning("start-up modifier %s skipped for drawing: %s", cmd.get("op"), exc)
    return world


# several characters (docs/multi.md): each drawn in its own colour, so the pair can be told apart
CHARACTER_COLORS = ((0.85, 0.25, 0.2), (0.2, 0.4, 0.9), (0.2, 0.75, 0.3), (0.9, 0.75, 0.2))
CHARACTER_COLOR_NAMES = ("red", "blue", "green", "gold")


def scene_of_characters(params: dict[str, Any], tint: bool = True) -> tuple[Any, list[str]]:
    """The scene of a sim with several characters (`sim.characters`) as the sim builds it, each character placed
    in its start pose: a PosedModel viewed as the first character (its joint groups, its root), and the ids in
    order. ``tint``: each character's geoms in its colour of CHARACTER_COLORS (this copy of the model only)."""
    from gambol.sim.model import CharacterModel, PosedModel
    from gambol.sim.multi import build_scene, parse_characters

    entries = parse_characters(params.get("characters"))
    build = build_scene(params.get("scene", "flat"), entries, 1.0 / float(params.get("physics_rate", 500.0)))
    ids = [e.id for e in entries]
    posed = None
    for e in entries:
        cm = CharacterModel(shared=build, character_id=e.id)
        pose = e.initial_pose or params.get("initial_pose")
        angles = cm.pose_angles(pose) if pose else None
        if posed is None:
            posed = PosedModel(cm, angles)
        else:
            cm.stand_qpos(posed.data, angles or {})
    assert posed is not None
    if tint:
        m = posed.model
        for i, cid in enumerate(ids):
            bodies = {int(posed.character_model.body_id(b)) for b in build.comps[cid].character_bodies}
            for g in range(m.ngeom):
                if int(m.geom_bodyid[g]) in bodies and m.geom_rgba[g, 3] > 0:
                    m.geom_matid[g] = -1
                    m.geom_rgba[g, :3] = CHARACTER_COLORS[i % len(CHARACTER_COLORS)]
    return posed, ids


class StatePoser:
    """Writes a `State` message into an ``MjData``: joint angles by name, free bodies from their poses."""

    def __init__(self, model: Any, prefix: str = "") -> None:
        """``prefix``: the State of one character of several (docs/multi.md, `red/`): its joints and its own
        bodies are named without the prefix in its State, with it in the model."""
        self.mj = _mujoco()
        self.model = model
        self.prefix = prefix
        self._layout: tuple[tuple[str, ...], tuple[str, ...]] | None = None
        self._joint_dst = self._joint_src = np.zeros(0, dtype=int)
        self._free: list[tuple[int, int]] = []  # (state body index, qpos address of its free joint)

    def _build(self, joint_names: list[str], body_names: list[str]) -> None:
        m, mujoco = self.model, self.mj
        dst, src = [], []
        for i, name in enumerate(joint_names):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, self.prefix + name)
            # int(): a numpy int is not `in` a tuple of MuJoCo's enums (== says yes, `in` says no), which left
            # every hinge unposed (the picture showed the root moving, the limbs in the start pose)
            posable = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
            if jid >= 0 and int(m.jnt_type[jid]) in posable:
                dst.append(int(m.jnt_qposadr[jid]))
                src.append(i)
        self._joint_dst, self._joint_src = np.array(dst, dtype=int), np.array(src, dtype=int)
        self._free = []
        for i, name in enumerate(body_names):
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, self.prefix + name) if self.prefix else -1
            if bid < 0:
                bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid < 0 or (self.prefix and "/" in name):   # another character's: posed from its own State
                continue
            jnt = m.body_jntadr[bid]
            if jnt >= 0 and m.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE:
                self._free.append((i, int(m.jnt_qposadr[jnt])))
        self._layout = (tuple(joint_names), tuple(body_names))

    def apply(self, data: Any, state: dict[str, Any], kinematics: bool = True) -> None:
        layout = (tuple(state["joint_names"]), tuple(state["body_names"]))
        if layout != self._layout:
            self._build(list(layout[0]), list(layout[1]))
        q = np.asarray(state["q"])
        data.qpos[self._joint_dst] = q[self._joint_src]
        pos = np.asarray(state["body_pos"]).reshape(-1, 3)
        quat = np.asarray(state["body_quat"]).reshape(-1, 4)
        for i, adr in self._free:
            data.qpos[adr:adr + 3] = pos[i]
            data.qpos[adr + 3:adr + 7] = quat[i]
        if not kinematics:
            return
        m, mujoco = self.model, self.mj
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        mujoco.mj_camlight(m, data)


def make_renderer(model: Any, width: int, height: int, *, nice: bool = False) -> Any:
    """An offscreen ``mujoco.Renderer``; without ``nice``, shadows and reflections are off (~4x faster on llvmpipe)."""
    mujoco = _mujoco()
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_MUJOCO_GL", "egl") not in ("egl", "osmesa") and not os.environ.get("DISPLAY"):
        # mujoco was imported before MUJOCO_GL=egl could be set and there is no display for GLFW
        from mujoco.egl import GLContext

        gl_context.GLContext = GLContext
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    renderer = mujoco.Renderer(model, height=height, width=width)
    if not nice:
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    return renderer


@dataclass
class CameraSpec:
    """``track`` (follow the root body, default), ``fixed`` (look at where it started) or a model camera name."""

    mode: str = "track"
    azimuth: float = 135.0
    elevation: float = -12.0
    distance: float = 3.2
    height: float | None = None  # lookat height; default: 0.85 x the standing height of the root


def _heading_deg(world: Any, data: Any) -> float:
    """Heading (deg) of the character's forward role at the start; 0 for one facing +x."""
    cm = getattr(world, "character_model", None)
    if cm is None:
        return 0.0
    fwd = cm.forward_world(data)
    return math.degrees(math.atan2(float(fwd[1]), float(fwd[0])))


class Framer:
    """Poses a model from states and draws frames with a tracking (or fixed, or named) camera."""

    def __init__(self, world: Any, width: int, height: int, camera: CameraSpec | None = None,
                 nice: bool = False, characters: list[str] | None = None) -> None:
        """``characters``: the ids of a scene of several (scene_of_characters; frames then take a State per
        character, and the tracking camera follows the middle of their roots)."""
        mujoco = self.mj = _mujoco()
        self.world = world
        self.model = world.model
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = world.data.qpos
        self.poser = StatePoser(self.model)
        self.posers = {c: StatePoser(self.model, prefix=f"{c}/") for c in characters or []}
        self.renderer = make_renderer(self.model, width, height, nice=nice)
        self.spec = camera or CameraSpec()
        self.root_id = int(world.root_id)
        self.root_ids = [self.root_id]
        if characters:   # the first character's root is `red/Pelvis`: the others' are named alike
            own = self.model.body(self.root_id).name.split("/", 1)[-1]
            self.root_ids = [int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"{c}/{own}"))
                             for c in characters]
            self.root_ids = [r for r in self.root_ids if r >= 0] or [self.root_id]
        self.cam: Any  # an MjvCamera (track, fixed) or a model camera id
        mujoco.mj_kinematics(self.model, self.data)
        start = self._roots()
        self._lookat_z = self.spec.height if self.spec.height is not None else 0.85 * float(start[2])
        if self.spec.mode in ("track", "fixed"):
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.azimuth, cam.elevation, cam.distance = self.spec.azimuth, self.spec.elevation, self.spec.distance
            cam.azimuth += _heading_deg(world, self.data)   # azimuths are for a character facing +x
            cam.lookat[:] = [start[0], start[1], self._lookat_z]
            self.cam = cam
        else:
            cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, self.spec.mode)
            if cid < 0:
                names = [self.model.camera(i).name for i in range(self.model.ncam)]
                raise ValueError(f"--camera {self.spec.mode!r}: not track, fixed or a camera of the model "
                                 f"(cameras: {', '.join(names) or 'none'})")
            self.cam = cid

    def _roots(self) -> np.ndarray:
        return np.mean([self.data.xpos[r] for r in self.root_ids], axis=0)

    def frame(self, state: dict[str, Any] | None) -> np.ndarray:
        """An RGB frame (height, width, 3) of ``state`` (None: the model as it is); with several characters,
        ``state`` maps each id to its State (one missing: drawn where it was)."""
        if state is not None and self.posers:
            for cid, st in state.items():
                self.posers[cid].apply(self.data, st, kinematics=False)
            mj = self.mj
            mj.mj_kinematics(self.model, self.data)
            mj.mj_comPos(self.model, self.data)
            mj.mj_camlight(self.model, self.data)
        elif state is not None:
            self.poser.apply(self.data, state)
        if self.spec.mode == "track":
            root = self._roots()
            self.cam.lookat[:] = [root[0], root[1], self._lookat_z]  # height fixed: no bobbing with the hips
        self.renderer.update_scene(self.data, camera=self.cam)
        return self.renderer.render()

    def close(self) -> None:
        self.renderer.close()


# =================================================================================================
# frames of a log
# =================================================================================================
def state_index(reader: Any, source: str | None = None, start: float | None = None,
                end: float | None = None, topic: str = "state") -> list[tuple[float, int]]:
    """(sim time, byte offset) of every State record on ``topic`` (``red/state``: one character of several)
    from ``source`` (None: any) in [start, end]."""
    from gambol.recording import source_of

    out = []
    for rec in reader.records(topics=[topic], start=start, end=end):
        if source is None or source_of(rec.payload) == source:
            out.append((rec.stamp, rec.offset))
    return out


MAX_FPS = 1000.0        # frames per simulated second of `render` and `export`
MAX_FRAMES = 1_000_000  # frames of one render or export (9 hours at 30 fps)
MAX_SIZE = 8192         # pixels a side: MuJoCo's offscreen buffer (GL's renderbuffer) and H.264's largest level
VIDEO_FORMATS = (".mp4", ".m4v", ".mkv", ".mov", ".avi")  # containers ffmpeg writes H.264 into


def check_fps(fps: float, option: str = "--fps") -> float:
    """A frame rate from the command line (or a recorder's export_fps): finite, > 0 and at most MAX_FPS."""
    if not (math.isfinite(fps) and 0 < fps <= MAX_FPS):
        raise ValueError(f"{option} {fps:g}: must be a number > 0 and at most {MAX_FPS:g} frames per second")
    return fps


def check_span(start: float | None, end: float | None, first: str = "--start", last: str = "--end") -> None:
    """--start/--end (or --from/--to): finite, the start not after the end."""
    for option, v in ((first, start), (last, end)):
        if v is not None and not math.isfinite(v):
            raise ValueError(f"{option} {v:g}: must be a finite number of simulated seconds")
    if start is not None and end is not None and end < start:
        raise ValueError(f"{last} ({end:g}) is before {first} ({start:g})")


def frame_times(states: list[tuple[float, int]], fps: float, start: float | None,
                end: float | None) -> np.ndarray:
    if not states:
        return np.zeros(0)
    t0 = states[0][0] if start is None else max(start, states[0][0])
    t1 = states[-1][0] if end is None else min(end, states[-1][0])
    if t1 < t0:
        return np.zeros(0)
    span = (t1 - t0) * fps + 1e-9
    if not span < MAX_FRAMES:  # (also a log whose stamps are not finite)
        raise ValueError(f"{span:.0f} frames ({t1 - t0:g} s at {fps:g} fps): more than the {MAX_FRAMES} one file "
                         "takes; give a lower --fps or a shorter span")
    n = int(math.floor(span)) + 1
    return t0 + np.arange(n) / fps


def check_video_out(out: str | Path) -> Path:
    """The video file to write: a container ffmpeg puts H.264 in, not a folder; its folder is made."""
    p = Path(out)
    if p.is_dir():
        raise ValueError(f"--out {out}: is a directory; give the video's file name, like {p / 'run.mp4'}")
    if p.suffix.lower() not in VIDEO_FORMATS:
        raise ValueError(f"--out {out}: unknown video format {p.suffix or '(no extension)'!r}; give a file ending "
                         f"in {', '.join(VIDEO_FORMATS)}")
    return p


def check_out_file(out: Path, log: str | Path) -> None:
    """--out may replace an earlier file, never the log it is made from nor a FIFO, device or socket."""
    import stat

    try:
        st = out.stat()
    except OSError:
        return   # (not there yet: made; a folder that cannot be made or written is said when it is tried)
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"--out {out}: exists and is not a regular file; give a file name")
    try:
        same = os.path.samefile(out, log)
    except OSError:
        same = False
    if same:
        raise ValueError(f"--out {out}: is the log it is made from ({log}); give another file name")


def make_out_folder(out: Path) -> None:
    """The folder of --out, made when missing (one line naming --out when it cannot be)."""
    for up in out.parents:   # the nearest part of it that exists must be a folder
        if up.exists() or up.is_symlink():
            if not up.is_dir():
                raise ValueError(f"--out {out}: {up} is a file, not a folder")
            break
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"--out {out}: cannot make its folder {out.parent}: {exc.strerror or exc}") from None


def span_words(start: float | None, end: float | None) -> str:
    """' between 1 and 2 s', ' from 1 s on', ' up to 2 s' or '' (for a message about a span)."""
    if start is not None and end is not None:
        return f" between {start:g} and {end:g} s"
    if start is not None:
        return f" from {start:g} s on"
    return f" up to {end:g} s" if end is not None else ""


class BadState(ValueError):
    """A State record of a log that cannot be decoded; the message names the log, the time and the byte."""


def states_for_frames(reader: Any, states: list[tuple[float, int]], times: np.ndarray) -> Iterator[dict[str, Any]]:
    """The decoded state at or just before each frame time (BadState for one that does not decode)."""
    from gambol.codec import DecodeError

    stamps = np.array([s for s, _ in states])
    picks = np.clip(np.searchsorted(stamps, times + 1e-9, side="right") - 1, 0, len(states) - 1)
    cached: tuple[int, dict[str, Any]] | None = None
    for k in picks:
        if cached is None or cached[0] != k:
            stamp, offset = states[int(k)]
            try:
                cached = (int(k), reader.read_at(offset).decode())
            except DecodeError as exc:
                raise BadState(f"{reader.path}: the State at t = {stamp:.3f} s (byte {offset}) does not decode: "
                               f"{exc}") from None
        yield cached[1]


def _frames_of_characters(reader: Any, index: dict[str, list[tuple[float, int]]],
                          times: np.ndarray) -> Iterator[dict[str, dict[str, Any]]]:
    """Per frame time, each character's State at or just before it (a character without States: left out)."""
    streams = {c: states_for_frames(reader, st, times) for c, st in index.items() if st}
    for _ in range(len(times)):
        yield {c: next(it) for c, it in streams.items()}


class Progress:
    """frames done/total with an ETA on stderr: one updating line on a terminal, a line per 10 % otherwise."""

    def __init__(self, total: int, label: str = "render", stream: TextIO | None = None) -> None:
        self.total, self.label = total, label
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.monotonic()
        self._last_decile = -1

    def update(self, done: int) -> None:
        frac = done / self.total if self.total else 1.0
        elapsed = time.monotonic() - self.t0
        eta = elapsed / done * (self.total - done) if done else float("nan")
        bar = "#" * int(frac * 24)
        line = (f"{self.label} [{bar:<24}] {done}/{self.total} frames {frac * 100:3.0f}%  "
                f"{elapsed:.1f} s, ETA {eta:.1f} s")
        if self.tty:
            self.stream.write("\r" + line + ("\n" if done >= self.total else ""))
            self.stream.flush()
        elif int(frac * 10) > self._last_decile or done >= self.total:
            self._last_decile = int(frac * 10)
            self.stream.write(line + "\n")
            self.stream.flush()


def render_log(log_path: str | Path, out: str | Path, *, fps: float = 30.0, width: int = 640, height: int = 480,
               camera: CameraSpec | None = None, start: float | None = None, end: float | None = None,
               nice: bool = False, progress: bool = True,
               on_frame: Callable[[int, np.ndarray], None] | None = None) -> dict[str, Any]:
    """Render a log to an mp4 (libx264); returns {frames, seconds, ms_per_frame, ...}."""
    from gambol.media import require

    imageio_ffmpeg = require("imageio_ffmpeg", "gambol render")

    from gambol.recording import LogReader, named_model, sim_node

    check_fps(fps)
    check_span(start, end)
    if not (0 < width <= MAX_SIZE and 0 < height <= MAX_SIZE):
        raise ValueError(f"--width/--height {width}x{height}: each must be 1 to {MAX_SIZE} pixels (MuJoCo's "
                         "offscreen buffer)")
    if width % 2 or height % 2:
        raise ValueError(f"--width/--height must be even for H.264 (got {width}x{height})")
    out = check_video_out(out)
    check_out_file(out, log_path)
    mujoco = _mujoco()  # before gambol.sim imports it: EGL offscreen
    with LogReader(log_path) as reader:
        found = sim_node(reader.header)
        if found is None:
            raise ValueError(f"{log_path}: the log header names no simulation node (id 'sim'): cannot rebuild "
                             "the scene")
        sim_id, params = found
        ids: list[str] = []
        if params.get("characters"):   # several characters: the whole scene, each posed from its own State
            try:
                world, ids = scene_of_characters(params)
            except (ValueError, TypeError, KeyError) as exc:   # a damaged or forged header
                raise ValueError(f"{log_path}: cannot rebuild the scene from the log header: {exc}") from None
            index = {c: state_index(reader, sim_id, start, end, f"{c}/state") for c in ids}
            states = index[ids[0]]
        else:
            states = state_index(reader, sim_id, start, end)
        if not states:
            raise ValueError(f"{log_path}: no state messages from '{sim_id}'{span_words(start, end)}")
        times = frame_times(states, fps, start, end)
        if ids:
            frames: Iterator[Any] = _frames_of_characters(reader, index, times)
        else:
            try:
                world = world_from_sim_params(named_model(params, log_path, sim_id))
            except (ValueError, OSError) as exc:   # a character file gone since the run, a forged header
                if str(exc).startswith(f"{log_path}: "):
                    raise
                raise ValueError(f"{log_path}: cannot rebuild the scene from the log header: {exc}") from None
            frames = states_for_frames(reader, states, times)
        try:
            framer = Framer(world, width, height, camera, nice=nice, characters=ids)
        except mujoco.FatalError as exc:  # the GL of this machine takes less than MAX_SIZE
            raise ValueError(f"--width/--height {width}x{height}: MuJoCo cannot make an offscreen buffer that "
                             f"large here ({exc}); give a smaller size") from None
        make_out_folder(out)
        bar = Progress(len(times)) if progress else None
        # encoded under a hidden name beside --out (same extension: ffmpeg takes the container from it) and
        # renamed onto it once complete: a render that fails part way leaves no half-written video
        part = out.with_name(f".{out.stem}.render-{os.getpid()}{out.suffix}")
        try:
            try:   # made here first: a folder that cannot be written is one line, not ffmpeg's output and a broken pipe
                part.touch()
            except OSError as exc:
                raise ValueError(f"--out {out}: cannot write it: {exc.strerror or exc}") from None
            writer = imageio_ffmpeg.write_frames(str(part), (width, height), fps=fps, codec="libx264",
                                                 macro_block_size=2, quality=7)
            writer.send(None)
            t0 = time.monotonic()
            render_s = 0.0
            try:
                for i, st in enumerate(frames):
                    r0 = time.monotonic()
                    img = framer.frame(st)
                    render_s += time.monotonic() - r0
                    writer.send(np.ascontiguousarray(img))
                    if on_frame is not None:
                        on_frame(i, img)
                    if bar:
                        bar.update(i + 1)
            finally:
                writer.close()
            os.replace(part, out)
        finally:
            framer.close()
            part.unlink(missing_ok=True)
        damage = reader.damage
    wall = time.monotonic() - t0
    n = len(times)
    return {"out": str(out), "frames": n, "fps": fps, "width": width, "height": height,
            "sim_span": [float(times[0]), float(times[-1])], "wall_time": wall,
            "ms_per_frame": 1e3 * wall / max(1, n), "render_ms_per_frame": 1e3 * render_s / max(1, n),
            "log_damage": None if damage is None else str(damage)}


# =================================================================================================
# CLI
# =================================================================================================
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="a log written by 'gambol launch --record'")
    p.add_argument("--out", required=True, help=f"the video to write ({', '.join(VIDEO_FORMATS)}; H.264)")
    p.add_argument("--fps", type=float, default=30.0, help=f"frames per simulated second (at most {MAX_FPS:g})")
    p.add_argument("--width", type=int, default=640, help=f"pixels, even, at most {MAX_SIZE}")
    p.add_argument("--height", type=int, default=480, help=f"pixels, even, at most {MAX_SIZE}")
    p.add_argument("--camera", default="track",
                   help="track (follow the pelvis, default) | fixed | the name of a camera in the model")
    p.add_argument("--azimuth", type=float, default=135.0, help="camera azimuth (deg) for track/fixed")
    p.add_argument("--elevation", type=float, default=-12.0, help="camera elevation (deg)")
    p.add_argument("--distance", type=float, default=3.2, help="camera distance (m)")
    p.add_argument("--start", type=float, help="first simulated second")
    p.add_argument("--end", type=float, help="last simulated second")
    p.add_argument("--nice", action="store_true", help="shadows and reflections (several times slower)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from gambol.recording import LogError

    if args.width <= 0 or args.height <= 0:
        print("gambol render: --width and --height must be positive", file=sys.stderr)
        return 2
    for option, v in (("--azimuth", args.azimuth), ("--elevation", args.elevation), ("--distance", args.distance)):
        if not math.isfinite(v):
            print(f"gambol render: {option} {v:g}: must be a finite number", file=sys.stderr)
            return 2
    cam = CameraSpec(args.camera, args.azimuth, args.elevation, args.distance)
    try:
        res = render_log(args.log, args.out, fps=args.fps, width=args.width, height=args.height, camera=cam,
                         start=args.start, end=args.end, nice=args.nice, progress=not args.quiet)
    except (OSError, ValueError, LogError) as exc:
        print(f"gambol render: {exc}", file=sys.stderr)
        return 2
    print(f"gambol render: wrote {res['out']}: {res['frames']} frames {res['width']}x{res['height']} at "
          f"{res['fps']:g} fps, {res['ms_per_frame']:.1f} ms/frame ({res['render_ms_per_frame']:.1f} ms drawing)",
          file=sys.stderr)
    if res["log_damage"]:
        print(f"gambol render: log damaged, rendered up to it: {res['log_damage']}", file=sys.stderr)
    return 0
