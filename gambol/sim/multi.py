"""Several characters in one world (docs/multi.md).

The scene is composed once with every character attached under its own frame (position and heading) with
its id as a name prefix (MjSpec.attach(prefix="red/")): one MjModel, one MjData, real contacts between the
characters. Each character then gets its own `World` over that shared model and data (``World(shared=...)``):
its own layers, claims, expiry, pushes, modifiers, sensors, events and State, its names seen from itself (its
own bodies unprefixed, `Head`; the others prefixed, `blue/Head`), so every single-character controller runs
unchanged bound to one character. `MultiWorld.tick()` runs every character's per-tick work, then the physics
substeps once for all, then every character's after-tick work.

A single-character World never comes here: its path (and its lockstep state_hash) is unchanged.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from . import modifiers
from .character import (
    CharacterError,
    CharacterSource,
    Composition,
    _body_tree_names,
    _load_character,
    _quiet_mujoco,
    compile_spec,
    resolve_character,
    resolve_scene,
)
from .model import _modifier_cfg

CHARACTER_ID = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
ENTRY_KEYS = ("id", "character", "pos", "heading_deg", "initial_pose", "pushes", "claims", "sensors", "watch",
              "modifiers")
MAX_CHARACTERS = 25     # collision bits 6 .. 30 (_collide_with_others)
OVERLAP_M = 0.01        # two characters whose geoms interpenetrate deeper than this at the start are refused


class EntryError(ValueError):
    """A bad `sim.characters` entry; ``path`` is where in the sim's params it is (``("characters", 1, "pos")``),
    for the launch file's line (gambol.sim.check)."""

    def __init__(self, path: tuple[Any, ...], message: str) -> None:
        super().__init__(message)
        self.path = path


@dataclass
class CharacterEntry:
    """One character of a launch file's `sim.characters` list."""

    id: str
    character: str = "humanoid"
    pos: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = 0.0
    initial_pose: str | None = None
    pushes: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def parse(cls, raw: Any, i: int) -> CharacterEntry:
        where = f"sim.characters[{i}]"
        if not isinstance(raw, dict):
            raise EntryError(("characters", i),
                             f"{where}: a map {{id, character, pos, heading_deg, initial_pose}} is needed")
        bad = sorted((k for k in raw if k not in ENTRY_KEYS), key=str)
        if bad:
            from gambol.suggest import did_you_mean

            raise EntryError(("characters", i, bad[0]), f"{where}: unknown key {bad[0]!r}"
                             f"{did_you_mean(str(bad[0]), ENTRY_KEYS)} (keys: {', '.join(sorted(ENTRY_KEYS))})")
        cid = raw.get("id")
        if not isinstance(cid, str) or not CHARACTER_ID.match(cid):
            raise EntryError(("characters", i, "id"),
                             f"{where}.id: a lower-case name like 'red' is needed, got {cid!r}")
        pos = raw.get("pos", [0.0, 0.0])
        try:
            xy = tuple(float(v) for v in pos)
        except (TypeError, ValueError):
            raise EntryError(("characters", i, "pos"), f"{where}.pos: [x, y] in metres, got {pos!r}") from None
        if len(xy) != 2 or not all(math.isfinite(v) and abs(v) < 1e4 for v in xy):
            raise EntryError(("characters", i, "pos"),
                             f"{where}.pos: [x, y] in metres (finite, within 10 km), got {pos!r}")
        heading = raw.get("heading_deg", 0.0)
        if not isinstance(heading, int | float) or not math.isfinite(heading):
            raise EntryError(("characters", i, "heading_deg"),
                             f"{where}.heading_deg: a number of degrees, got {heading!r}")
        pushes = raw.get("pushes", [])
        if not isinstance(pushes, list):
            raise EntryError(("characters", i, "pushes"), f"{where}.pushes: a list of {{t, body, force, duration}}")
        return cls(cid, str(raw.get("character", "humanoid")), (xy[0], xy[1]), float(heading),
                   raw.get("initial_pose"), list(pushes))


def parse_characters(raw: Any) -> list[CharacterEntry]:
    if not isinstance(raw, list) or not raw:
        raise ValueError("sim.characters: a non-empty list of {id, character, pos, heading_deg} is needed")
    if len(raw) > MAX_CHARACTERS:
        raise ValueError(f"sim.characters: {len(raw)} characters; at most {MAX_CHARACTERS} share a scene (one "
                         "collision bit each)")
    entries = [CharacterEntry.parse(r, i) for i, r in enumerate(raw)]
    seen: set[str] = set()
    for i, e in enumerate(entries):
        if e.id in seen:
            raise EntryError(("characters", i, "id"), f"sim.characters[{i}].id: {e.id!r} is used twice")
        seen.add(e.id)
    return entries


@dataclass
class SceneBuild:
    """The scene with every character compiled in once."""

    scene_path: Path
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    sources: dict[str, CharacterSource]
    comps: dict[str, Composition]
    order: list[str]
    all_character_bodies: list[str]
    warnings: list[str]


CHARACTER_BIT0 = 6     # collision bits 64, 128, ...: one per character (1, 2, 4, 8, 16, 32 are the humanoid's)


def _collide_with_others(char: mujoco.MjSpec, index: int, count: int) -> None:
    """Characters collide with each other (a character file keeps itself from self-collision: the humanoid's
    bodies are type 2 and do not take 2): every colliding geom gets this character's bit as its type and every
    other character's bit as its affinity, so red touches blue and never red. Dormant geoms (affinity 0: the
    skis) stay out."""
    if count < 2:
        return
    if CHARACTER_BIT0 + count > 31:
        raise CharacterError(f"at most {31 - CHARACTER_BIT0} characters share a scene (collision bits)")
    own = 1 << (CHARACTER_BIT0 + index)
    others = sum(1 << (CHARACTER_BIT0 + i) for i in range(count) if i != index)
    for geom in char.geoms:
        if geom.contype and geom.conaffinity:
            geom.contype |= own
            geom.conaffinity |= others


def _heading_quat(deg: float) -> list[float]:
    half = math.radians(deg) / 2.0
    return [math.cos(half), 0.0, 0.0, math.sin(half)]


@dataclass
class _CharSpec:
    """What gambol.sim.model._modifier_cfg reads of a composition: one character's own spec and root body."""

    spec: mujoco.MjSpec
    root_body: str


def _compile_scene(spec: mujoco.MjSpec, scene_path: Path, entries: list[CharacterEntry],
                   sources: dict[str, CharacterSource]) -> tuple[mujoco.MjModel, list[str]]:
    """compile_spec with the scene and every character file named in an error; when the error is one
    character's own (a missing mesh or texture: that file does not compile alone either), that character's."""
    what = f"scene {scene_path.name} with characters " + ", ".join(f"{e.id} ({sources[e.id].mjcf})" for e in entries)
    try:
        return compile_spec(spec, what)
    except CharacterError:
        # the error path only: each character file read again and compiled alone, to name the culprit (an
        # attached spec cannot be compiled on its own)
        for e in entries:
            alone, _ = _quiet_mujoco(mujoco.MjSpec.from_file, str(scene_path))
            char, *_ = _load_character(alone, sources[e.id], [])
            try:
                _quiet_mujoco(char.compile)
            except ValueError as exc:
                text = " ".join(str(exc).split())
                raise CharacterError(f"{sources[e.id].mjcf}: MuJoCo could not compile character {e.id} of "
                                     f"the scene {scene_path.name}: {text}") from None
        raise


def build_scene(scene: str | Path, entries: list[CharacterEntry], physics_dt: float = 0.002,
                gravity: list[float] | None = None) -> SceneBuild:
    """Compose the scene and every character (prefix `id/`, placed at pos with heading), compile once."""
    scene_path = resolve_scene(scene)
    messages: list[str] = []
    spec, msg = _quiet_mujoco(mujoco.MjSpec.from_file, str(scene_path))
    messages += msg
    scene_bodies = [name for body in spec.worldbody.bodies for name in _body_tree_names(body)]
    sources: dict[str, CharacterSource] = {}
    comps: dict[str, Composition] = {}
    all_bodies: list[str] = []
    for e in entries:
        source = resolve_character(e.character)
        char_msgs: list[str] = []
        char_notes: list[str] = []
        char, root, bodies, hinges, pd = _load_character(spec, source, char_msgs, char_notes)
        # the run-time switches' machinery (planar rail, hold welds, dormant skis) per character, inside its own
        # spec: attached with its prefix (`red/gambol_rail`), so planar mode and force cuts apply to one character
        # a character fixed to the world (no free joint) has them told its root, as one alone (model.py)
        modifiers.prepare_spec(char, _modifier_cfg(_CharSpec(char, root), source.cfg))
        prefix = f"{e.id}/"
        _collide_with_others(char, entries.index(e), len(entries))
        frame = spec.worldbody.add_frame(pos=[e.pos[0], e.pos[1], 0.0], quat=_heading_quat(e.heading_deg))
        _, msg = _quiet_mujoco(spec.attach, char, prefix=prefix, frame=frame)
        char_msgs += [m for m in msg if "Attach conflict" not in m]
        full = [prefix + b for b in bodies if b]
        clash = sorted(set(full) & set(scene_bodies))
        if clash:
            raise CharacterError(f"body names used by both scene {scene_path.name} and character {e.id}: {clash}")
        sources[e.id] = source
        comps[e.id] = Composition(spec=spec, character_bodies=full, prop_bodies=scene_bodies,
                                  root_body=prefix + root, hinge_joints=hinges, pd_actuators=pd,
                                  warnings=list(char_msgs), notes=char_notes,   # MultiWorld says whose
                                  prefix=prefix)
        all_bodies += full
    spec.option.timestep = physics_dt
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if gravity is not None:
        spec.option.gravity = list(map(float, gravity))
    model, msgs = _compile_scene(spec, scene_path, entries, sources)
    messages += msgs
    return SceneBuild(scene_path, spec, model, sources, comps, [e.id for e in entries], all_bodies, messages)


class _blaming:
    """Marks an error raised while one character's World is made with that character's id (and the entry key it
    comes from: `initial_pose`, `pushes`), for check_entries to name the line; the error itself is unchanged."""

    def __init__(self, entry: CharacterEntry, key: str = "") -> None:
        self.entry, self.key = entry, key

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind: Any, exc: BaseException | None, tb: Any) -> bool:
        if exc is not None and not hasattr(exc, "gambol_character"):
            try:
                exc.gambol_character = (self.entry.id, self.key)  # type: ignore[attr-defined]
            except AttributeError:
                pass
        return False


def _overlaps(mw: MultiWorld) -> list[tuple[str, str, float]]:
    """Pairs of characters whose geoms interpenetrate deeper than OVERLAP_M in the start pose: (a, b, depth)."""
    m, d = mw.model, mujoco.MjData(mw.model)
    d.qpos[:] = mw.data.qpos
    mujoco.mj_forward(m, d)
    owner = []
    for b in range(m.nbody):
        head = m.body(b).name.split("/", 1)[0]
        owner.append(head if head in mw.worlds and "/" in m.body(b).name else "")
    deepest: dict[tuple[str, str], float] = {}
    for i in range(d.ncon):
        c = d.contact[i]
        a, b = owner[m.geom_bodyid[c.geom1]], owner[m.geom_bodyid[c.geom2]]
        if a and b and a != b and -c.dist > OVERLAP_M:
            key = (a, b) if mw.order.index(a) < mw.order.index(b) else (b, a)
            deepest[key] = max(deepest.get(key, 0.0), -float(c.dist))
    return [(a, b, depth) for (a, b), depth in deepest.items()]


def check_entries(p: dict[str, Any]) -> None:
    """The sim's configure of several characters (gambol.sim.simnode), before anything starts (its params' check,
    gambol.sim.check): every character's World built as the sim builds it, without settling; each entry's
    initial pose, pushes, claims, watches, sensors and modifiers applied to its own World; the top-level pushes to
    the character they name; characters placed inside each other refused. Raises check.ParamProblem, its path
    where in the sim's params the value is (``("characters", 1, "initial_pose")``)."""
    from .check import ParamProblem, check_claim_globs, check_world_setup, error_words
    from .poses import UnknownPoseError

    chars = p["characters"]
    raw = [{k: v for k, v in c.items() if k in ("id", "character", "pos", "heading_deg", "initial_pose", "pushes")}
           for c in chars]
    index = {str(c.get("id")): i for i, c in enumerate(chars)}
    try:
        mw = MultiWorld(str(p["scene"]), raw, physics_dt=1.0 / float(p["physics_rate"]),
                        control_dt=1.0 / float(p["control_rate"]), ks_global=p["ks_global"], seed=p["seed"],
                        nan_policy=p["nan_policy"], initial_pose=p["initial_pose"], **{**p["world"], "settle": 0.0})
    except (ValueError, KeyError, TypeError) as exc:
        message = error_words(exc)
        cid, key = getattr(exc, "gambol_character", ("", ""))
        if not cid:
            raise ParamProblem(("characters",), message) from None
        i = index[cid]
        if not key and isinstance(exc, UnknownPoseError):   # the entry's own initial_pose, else the sim's
            key = "initial_pose" if "initial_pose" in chars[i] else ""
            if not key:
                raise ParamProblem(("initial_pose",), f"character {cid}: {message}") from None
        path: tuple[Any, ...] = ("characters", i, key) if key else ("characters", i)
        raise ParamProblem(path, f"character {cid}: {message}") from None
    for i, c in enumerate(chars):
        w, at, who = mw[c["id"]], ("characters", i), f"character {c['id']}: "
        check_claim_globs(c.get("claims") or {}, list(w.joint_names), at, who)
        check_world_setup(w, c.get("watch") or [], c.get("sensors") or [], c.get("modifiers") or [], at, who)
    for k, push in enumerate(p.get("pushes") or []):     # top level: `blue/Torso`, the character's own World
        cid, _, body = str(push.get("body", "")).partition("/")
        if cid not in mw.worlds:
            raise ParamProblem(("pushes", k, "body"), f"push {k + 1}: body {push.get('body')!r}: with several "
                               f"characters name it CHARACTER/BODY ({', '.join(mw.order)}), or put the push in "
                               "the character's entry")
        try:
            mw[cid]._schedule_push(0, {**push, "body": body})
        except (ValueError, KeyError, TypeError) as exc:
            message = error_words(exc)
            raise ParamProblem(("pushes", k, "body"), f"push {k + 1}: character {cid}: {message}") from None
    for a, b, depth in _overlaps(mw):
        ea, eb = mw.entries[mw.order.index(a)], mw.entries[mw.order.index(b)]
        raise ParamProblem(("characters", index[b], "pos"), f"characters {a} and {b} start inside each other "
                           f"({depth * 100:.0f} cm deep; pos {list(ea.pos)} and {list(eb.pos)}): place them "
                           "further apart")


def character_model(scene: str | Path, characters: Any, character_id: str, **kwargs: Any):
    """The CharacterModel of one character of a multi-character scene (tools, the script mirror, the
    sequencer's catalog): names as that character sees them."""
    from .model import CharacterModel

    entries = parse_characters(characters)
    if character_id not in [e.id for e in entries]:
        raise ValueError(f"no character {character_id!r} in sim.characters (characters: "
                         f"{', '.join(e.id for e in entries)})")
    build = build_scene(scene, entries, **kwargs)
    return CharacterModel(shared=build, character_id=character_id)


class MultiWorld:
    """Several characters' Worlds over one model and data; ``worlds[id]`` is each one's World."""

    def __init__(self, scene: str | Path, characters: Any, *, physics_dt: float = 0.002, control_dt: float = 0.01,
                 gravity: list[float] | None = None, settle: float | None = None, **world_kwargs: Any):
        from .world import World

        self.entries = parse_characters(characters)
        self.build = build_scene(scene, self.entries, physics_dt, gravity)
        self.model = self.build.model
        self.data = mujoco.MjData(self.model)
        self.physics_dt = float(physics_dt)
        self.control_dt = float(control_dt)
        self.load_warnings = list(self.build.warnings)
        # the scene's body-pair contacts of one step, shared by the characters (World.contacts): keyed by the step
        # and the number of character resets so far (a reset's mj_forward changes them within a step)
        self.resets = 0
        self.contacts_key: tuple[int, int] | None = None
        self.contacts_cache: Any = None
        self.worlds: dict[str, World] = {}
        for e in self.entries:
            kwargs = dict(world_kwargs)
            if e.initial_pose is not None:
                kwargs["initial_pose"] = e.initial_pose
            with _blaming(e):
                self.worlds[e.id] = World(physics_dt=physics_dt, control_dt=control_dt, shared=self,
                                          character_id=e.id, **kwargs)
        self.order = [e.id for e in self.entries]
        self._events: list[dict[str, Any]] = []
        first = self.worlds[self.order[0]]
        self.substeps = first.substeps
        self.settle_time = max(float(w.character_cfg.get("settle", 0.0)) for w in self.worlds.values()) \
            if settle is None else float(settle)
        if self.settle_time > 0:
            self._settle(self.settle_time)
        for e in self.entries:
            with _blaming(e, "pushes"):
                self.worlds[e.id]._finish_init(e.pushes)
        for cid in self.order:
            self.load_warnings += [f"{cid}: {w}" for w in self.worlds[cid].load_warnings]
        self.load_notes = [f"{cid}: {n}" for cid in self.order for n in self.worlds[cid].load_notes]

    def __getitem__(self, cid: str):
        return self.worlds[cid]

    @property
    def time(self) -> float:
        return self.worlds[self.order[0]].time

    @property
    def tick_count(self) -> int:
        return self.worlds[self.order[0]].tick_count

    @property
    def halted(self) -> bool:
        return any(w.halted for w in self.worlds.values())

    @property
    def halt_reason(self) -> str:
        return "; ".join(f"{c}: {w.halt_reason}" for c, w in self.worlds.items() if w.halted)

    def _settle(self, seconds: float) -> None:
        """As World._settle, for every character at once: step, then put the non-character joints back, zero
        the velocities."""
        m, d = self.model, self.data
        char_q = np.zeros(m.nq, dtype=bool)
        for w in self.worlds.values():
            char_q[w.character_model.own_qpos()] = True
        from .world import settle_characters  # world imports this module: not at its top

        settle_characters(m, d, char_q, int(round(seconds / self.physics_dt)))

    def tick(self) -> None:
        """One control period for everyone: each character's layers, actuators, pushes and springs; the
        substeps (one mj_step call when no one has per-substep work); then each one's contacts, sensors, falls."""
        worlds = [self.worlds[c] for c in self.order]
        plans = [w._tick_begin() for w in worlds]
        m, d = self.model, self.data
        if all(w._tick_idle(p) for w, p in zip(worlds, plans, strict=True)):
            mujoco.mj_step(m, d, self.substeps)
        else:
            for k in range(self.substeps):
                for w, p in zip(worlds, plans, strict=True):
                    w._substep_before(k, p)
                mujoco.mj_step(m, d)
                for w in worlds:
                    if w._mod_after is not None:
                        w._mod_after()
        for w, p in zip(worlds, plans, strict=True):
            w._tick_end(p)

    def emit(self, kind: str, /, **data: Any) -> None:
        """An event of the scene, not of one character (the sim's own: pacing, lockstep)."""
        self._events.append({"event": kind, "t": self.time, "data": data})

    @property
    def step_count(self) -> int:
        return self.worlds[self.order[0]].step_count

    @property
    def standing_height(self) -> dict[str, float]:
        return {cid: float(self.worlds[cid].standing_height) for cid in self.order}

    @property
    def state_path(self) -> str:
        return ",".join(sorted({self.worlds[c].state_path for c in self.order}))

    @property
    def state_path_note(self) -> str:
        return self.worlds[self.order[0]].state_path_note

    def drain_events(self) -> list[dict[str, Any]]:
        """The scene's own events, then every character's, in character order, each with data.character."""
        out, self._events = self._events, []
        for cid in self.order:
            for ev in self.worlds[cid].drain_events():
                ev["data"] = {"character": cid, **ev["data"]}
                out.append(ev)
        return out

    def hash_state(self, h: Any) -> None:
        for cid in self.order:
            self.worlds[cid].hash_state(h)

    def measurements(self) -> dict[str, Any]:
        per = {cid: self.worlds[cid].measurements() for cid in self.order}
        return {"characters": per, "falls": sum(int(v.get("falls", 0)) for v in per.values()),
                "halted": self.halted, "halt_reason": self.halt_reason}

    def final_bodies(self) -> dict[str, list[float]]:
        mujoco.mj_kinematics(self.model, self.data)
        out: dict[str, list[float]] = {}
        for i in range(1, self.model.nbody):
            name = self.model.body(i).name
            if name and not name.split("/")[-1].startswith("gambol_"):
                out[name] = [float(v) for v in self.data.xpos[i]]
        return out

    def root_height(self, cid: str) -> float:
        return self.worlds[cid].root_height()


__all__ = ["MultiWorld", "CharacterEntry", "SceneBuild", "build_scene", "parse_characters", "character_model",
           "check_entries", "EntryError"]
