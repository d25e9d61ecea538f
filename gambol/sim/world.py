"""The physics engine of gambol: a scene, a character, PD pose control in layers, limit springs, pushes,
contacts, sensors and events. Plain Python over MuJoCo; the simulation node wraps it (docs/sim.md).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from gambol import codec
from gambol.suggest import did_you_mean

from . import attach, modifiers, simtick
from . import sensors as sensor_kinds
from .character import (
    CharacterError,
    limit_spring_params,
)
from .commands import BOUNDS, BoundsError, check_array, check_number, check_push, check_stamp
from .contacts import body_pair_contacts, convex_hull, support_points
from .layers import HOLD, STANDBY_AFTER, SYNCED, LayerStack
from .model import CharacterModel, UnknownBodyError
from .poses import Pose, UnknownPoseError

LAYERS = codec.layers()  # defined once, in messages/schema.yaml
FALL_FRACTION = 0.6      # fall: root below 60 % of the standing height (SPEC)
REARM_FRACTION = 0.8     # a fall re-arms when the root is back above 80 %
SENSOR_TEXT_PREFIX = "gambol_sensor_"
IMPACT_MIN_N = 1.0       # an `impact` (several characters) needs at least this normal force
INTERNAL_PREFIX = "gambol_"
_Q_LO, _Q_HI = BOUNDS["targets.q"].lo, BOUNDS["targets.q"].hi
_ARRAY_BOUNDS = {f: (BOUNDS[f].lo, BOUNDS[f].hi) for f in ("targets.ks", "targets.kd", "targets.tau")}
_F64 = np.dtype(np.float64)
_LAYER_INDEX = {name: i for i, name in enumerate(LAYERS)}


def _closed(field: str) -> tuple[float, float]:
    b = BOUNDS[field]
    assert not b.lo_open, field         # the inline checks in set_targets are for closed ranges
    return b.lo, b.hi


_BLEND, _EXPIRY, _POSE_GAIN = _closed("targets.blend"), _closed("targets.expiry"), _closed("targets.pose_gain")
_BAD_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
                 mujoco.mjtWarning.mjWARN_BADQVEL)


class UnknownJointError(KeyError):
    """A target names a joint the character does not have."""

    def __init__(self, joint: str, known: list[str], where: str = ""):
        self.joint = joint
        msg = f"unknown joint {joint!r}{where}{did_you_mean(joint, known)}; joints: {', '.join(known)}"
        super().__init__(msg)

    def __str__(self) -> str:
        return str(self.args[0])


class InstabilityError(RuntimeError):
    """tick() was called after the physics blew up under nan_policy='stop'."""


class _Push:
    __slots__ = ("body", "body_id", "force", "start", "end", "state")

    def __init__(self, body: str, body_id: int, force: np.ndarray, start: float, duration: float):
        self.body, self.body_id, self.force = body, body_id, force
        self.start, self.end = start, start + duration
        self.state = 0   # 0 pending, 1 active, 2 done


def exact_time_steps(dt: float) -> tuple[int, int]:
    """(N, limit): dt is N ns exactly (the double nearest N / 1e9), and below `limit` ticks round(tc * dt, 9)
    equals tc * N / 1e9 (an exact integer over 1e9, correctly rounded); (0, 0) when dt has more than 9 decimals.
    The limit keeps tc * N exact (< 2**53) and tc * dt's error (tc * ulp(dt) / 2 from dt, plus the product's own
    rounding) under ~1.3e-10 s, below the 0.5e-9 s that could move round()'s 9th decimal."""
    n = round(dt * 1e9)
    if n <= 0 or n / 1e9 != dt:
        return 0, 0
    return n, int(min(2 ** 53 // n, 1e-10 / (dt * 2.3e-16)))


def _as_slice(index: np.ndarray):
    """A slice when the indices are consecutive (views, cheaper than fancy indexing), else the array."""
    if len(index) and np.array_equal(index, np.arange(index[0], index[0] + len(index))):
        return slice(int(index[0]), int(index[0]) + len(index))
    return index


def settle_characters(m: mujoco.MjModel, d: mujoco.MjData, char_q: np.ndarray, steps: int) -> None:
    """Step ``steps`` times, then put every qpos outside ``char_q`` (the characters') back and start at rest:
    zero velocities, warm start, time and warnings (World._settle and MultiWorld._settle)."""
    q_other = d.qpos[~char_q].copy()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    d.qpos[~char_q] = q_other
    d.qvel[:] = 0.0
    d.qacc_warmstart[:] = 0.0
    d.time = 0.0
    for i in range(len(d.warning)):
        d.warning[i].number = 0
    mujoco.mj_forward(m, d)


class World:
    """Scene + character + PD pose control. See docs/sim.md for the contract."""

    layers = LAYERS

    def __init__(self, scene: str | Path = "flat", character: str | Path = "humanoid", *, physics_dt: float = 0.002,
                 control_dt: float = 0.01, ks_global: float = 1.0, seed: int = 0, limit_springs: bool = True,
                 hold_damping: float | None = None, hold_gain: float | None = None,
                 pushes: list[dict[str, Any]] | tuple = (), nan_policy: str = "stop",
                 initial_pose: str | None = None, max_speed: float = 1000.0, strict_poses: bool = False,
                 gravity: list[float] | None = None, settle: float | None = None, standby: bool = False,
                 standby_after: float = STANDBY_AFTER, shared: Any = None, character_id: str = ""):
        """``shared`` / ``character_id``: one character of a gambol.sim.multi.MultiWorld (its model and data are
        shared; the MultiWorld settles and steps them). Otherwise a scene with one character."""
        if nan_policy not in ("stop", "reset"):
            raise ValueError(f"nan_policy must be 'stop' or 'reset', not {nan_policy!r}")
        ratio = control_dt / physics_dt
        if physics_dt <= 0 or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(f"control_dt {control_dt} must be a whole multiple of physics_dt {physics_dt}")
        self.physics_dt = float(physics_dt)
        self.control_dt = float(control_dt)
        self.substeps = int(round(ratio))
        self._dt_ns, self._exact_ticks = exact_time_steps(self.control_dt)
        self.ks_global = float(ks_global)
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.nan_policy = nan_policy
        self.standby = bool(standby)      # a hot-standby row per layer (layers.py); the sim sets it for `standby:`
        if not (math.isfinite(standby_after) and standby_after > 0):
            raise ValueError(f"standby_after must be a finite number > 0, got {standby_after!r}")
        self.standby_after = float(standby_after)
        self._row_source: dict[int, str] = {}
        self.limit_springs_on = bool(limit_springs)
        self.max_speed = float(max_speed)
        self._max_speed2 = self.max_speed ** 2

        # ---- the model: composed, compiled, names, joint table, roles, poses (gambol.sim.model) ------------
        self.shared = shared
        self.character_id = character_id
        if shared is not None:
            cm = CharacterModel(physics_dt=self.physics_dt, strict_poses=strict_poses, shared=shared.build,
                                character_id=character_id)
        else:
            cm = CharacterModel(scene, character, physics_dt=self.physics_dt, gravity=gravity,
                                strict_poses=strict_poses)
        self.character_model = cm
        self.scene_path = cm.scene_path
        self.source = cm.source
        self.character_cfg: dict[str, Any] = cm.character_cfg
        self.load_warnings: list[str] = cm.load_warnings
        self.load_notes: list[str] = cm.load_notes
        self.spec = cm.spec
        self.model = cm.model
        self.roles = cm.roles
        self.data = mujoco.MjData(self.model) if shared is None else shared.data
        m = self.model

        # ---- names and ids --------------------------------------------------------------------------
        self.character_root: str = cm.character_root
        self.root_id = cm.root_id
        self.body_names: list[str] = cm.body_names
        self._body_ids = cm._body_ids
        self.character_bodies: list[str] = cm.character_bodies
        self.prop_bodies: list[str] = cm.prop_bodies
        self._char_mask = cm._char_mask
        # body class: 0 world, 1 character, 2 scene body (prop or static part of the scene)
        self._body_class = np.where(self._char_mask, 1, 2)
        self._body_class[0] = 0
        self._others: dict[int, str] = {}   # other characters' body ids -> their character (several in a scene)
        if shared is not None:
            for cid, comp in shared.build.comps.items():
                if cid != character_id:
                    for name in comp.character_bodies:
                        bid = self._body_id(name)
                        self._body_class[bid] = 3
                        self._others[bid] = cid
            self._body_name_by_id = [cm.view_name(self.model.body(i).name) for i in range(self.model.nbody)]
        self._impacts: dict[tuple[int, int], list[float]] = {}
        self._root_free_qadr = cm._root_free_qadr
        if self._root_free_qadr is not None:
            self._root_free_dadr = cm._root_free_dadr

        # ---- joints, gains, limits ------------------------------------------------------------------
        self.joints = cm.joints
        jt = self.joints
        self.joint_names: list[str] = cm.joint_names
        self._joint_index = cm._joint_index
        self._index_cache: dict[tuple, tuple[np.ndarray, tuple]] = {}   # names -> (joint indices, the names)
        self.n_joints = len(jt.names)
        m.actuator_forcerange[jt.act_ids] = np.stack([-jt.torque, jt.torque], axis=1)
        m.actuator_forcelimited[jt.act_ids] = 1
        self.spring = limit_spring_params(self.character_cfg)
        margin = math.radians(self.spring["margin_deg"]) if self.limit_springs_on else 0.0
        lim = jt.jnt_ids[jt.limited]
        m.jnt_range[lim, 0] = jt.lo[jt.limited] - margin     # MuJoCo's hard limit becomes the backstop
        m.jnt_range[lim, 1] = jt.hi[jt.limited] + margin
        self.mirror = cm.mirror
        self._qsel = _as_slice(jt.qadr)
        self._dsel = _as_slice(jt.dadr)
        with np.errstate(invalid="ignore"):     # unlimited joints: -inf + inf (not used: np.where picks 0)
            self._mid = np.where(jt.limited, 0.5 * (jt.lo + jt.hi), 0.0)
        self._half = np.where(jt.limited, 0.5 * (jt.hi - jt.lo), np.inf)
        a = jt.act_ids
        self._act = slice(int(a[0]), int(a[0]) + len(a)) if len(a) and np.array_equal(
            a, np.arange(a[0], a[0] + len(a))) else a

        # ---- poses and the initial state ------------------------------------------------------------
        self.poses = cm.poses
        pose_name = self.character_cfg.get("initial_pose") if initial_pose is None else initial_pose
        self.initial_pose_name = ""
        angles: dict[str, float] = {}
        if pose_name:
            if pose_name in self.poses:
                self.initial_pose_name = str(pose_name)
                angles = cm.pose_angles(str(pose_name))
            elif self.poses.poses:
                raise UnknownPoseError(str(pose_name), self.poses.names())
            else:
                self.load_warnings.append(f"initial pose {pose_name!r} skipped: {self.source.name} has no poses")
        cm.stand_qpos(self.data, angles)       # the same placement the preview tools show
        hold = self.character_cfg.get("hold") or {}
        self._hold_gain = float(hold.get("gain", 1.0) if hold_gain is None else hold_gain)
        self._hold_damping = float(hold.get("damping", 1.0) if hold_damping is None else hold_damping)
        # the tick's bookkeeping in C when built (gambol/sim/_simtick.c), decided once: a reset keeps the path
        self._c_tick = simtick.available()
        self.layer_stack = self._new_layer_stack()
        self._written = None
        self.gain_writes = 0
        self.layer_stack.update(0.0)
        self._write_actuators()
        self.settle_time = float(self.character_cfg.get("settle", 0.0) if settle is None else settle)
        if shared is not None:
            self._pending_pushes = pushes
            return          # the MultiWorld settles every character at once, then calls _finish_init
        if self.settle_time > 0:
            self._settle(self.settle_time)
        self._finish_init(pushes)

    def _finish_init(self, pushes: Any) -> None:
        """After the settle: standing height, the initial state, bookkeeping, modifiers and attachments."""
        m, cm = self.model, self.character_model
        measured = float(self.data.xpos[self.root_id, 2])
        self.measured_standing_height = measured
        # the standing height falls are measured against: character.yaml's, else the stand pose's root height
        # from kinematics (never the height after settling: a character that fell while settling would
        # otherwise stand "at full height" lying on the floor)
        configured = self.character_cfg.get("standing_height")
        self.standing_height = float(configured) if configured is not None else cm.stand_height()
        self._init_qpos = self.data.qpos.copy()
        self._init_qvel = self.data.qvel.copy()

        # ---- bookkeeping ----------------------------------------------------------------------------
        self.tick_count = 0
        self.step_count = 0
        self.halted = False
        self.halt_reason = ""
        self._events: list[dict[str, Any]] = []
        self._layer_live = [0] * len(LAYERS)     # live joints per layer (a list: read on every set_targets)
        self._layer_pose = [""] * len(LAYERS)
        self._pushes: list[_Push] = []
        self._watches: list[tuple[str, str, str]] = []
        self._watch_ids: list[tuple[int | None, int | None, str]] = []
        self._active_pairs: dict[tuple[int, int], str] = {}
        self._contacts_cache = None
        self._contacts_tick = -1
        # contact rows by body pair, per contact set seen (body_pair_contacts)
        self._pair_groups: dict[bytes, dict[tuple[int, int], list[int]]] = {}
        self._sensors: list[sensor_kinds.Sensor] = []
        self._geom_body = m.geom_bodyid.tolist()
        self._refresh_event_geoms()
        self._fallen = False
        self._warning_stats = [self.data.warning[i] for i in _BAD_WARNINGS]
        self._bad_count = self._bad_warnings()
        self._armed: list[list] = []
        self._armed_mask = np.zeros(self.n_joints, dtype=bool)
        self._arm_horizon = 2.0 * self.control_dt
        # the arming test and the stability check in C when built (gambol/sim/_simtick.c; the same answers)
        self._kernel = simtick.kernel(self) if self._c_tick else None
        self.tick_path = "python" if self._kernel is None else "c"
        self.tick_path_note = simtick.why_not()
        # every target angle inside its bounds, in one C pass (None: commands.check_array's numpy path)
        self._within = None if self._kernel is None else simtick.within
        self._stats = {"falls": 0, "min_root_height": measured, "max_limit_excess_deg": 0.0,
                       "stale_targets": 0, "instabilities": 0, "pushes": 0, "resets": 0}
        if measured < FALL_FRACTION * self.standing_height:
            # it fell while settling: that is a fall (t = 0 is not a standing rest state), reported as one
            self._fallen = True
            self._stats["falls"] += 1
            self._stats["fell_while_settling"] = True
            self.emit("fall", body=self.character_model.view_name(self.character_root), height=round(measured, 6),
                      threshold=round(FALL_FRACTION * self.standing_height, 6), during="settle")
            self.load_warnings.append(f"{self.source.name} fell while settling: root at {measured:.3f} m, "
                                      f"standing height {self.standing_height:.3f} m")
        for i, push in enumerate(pushes):
            self._schedule_push(i, push)
        self._add_scene_sensors()

        self.modifiers = modifiers.Modifiers(self)
        self.attachments = attach.Attachments(self)
        if self.shared is not None:
            self._bind_modifier_names()
        self._mod_before = getattr(self.modifiers, "before_substep", None)
        self._mod_after = getattr(self.modifiers, "after_substep", None)
        # True while the modifiers have no per-substep work (then tick() steps all substeps in one call)
        self._substep_hooks_idle = getattr(self.modifiers, "substep_hooks_idle",
                                           None if self._mod_before or self._mod_after else (lambda: True))

    # =============================================================================================
    # names
    # =============================================================================================
    def _bind_modifier_names(self) -> None:
        """One of several characters: physics commands name bodies as this character sees them (`RightFoot` is
        its own); the modifiers look bodies up in the model (`red/RightFoot`)."""
        mods = self.modifiers
        apply = mods.apply
        to_model = self.character_model.model_name

        others = self._others

        def own_or_scene(name: str) -> str:
            full = to_model(name)
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, full)
            if bid in others:
                raise modifiers.ModifierError(
                    f"physics command for character '{self.character_id}' names {name!r}, a body of character "
                    f"'{others[bid]}': a character's modifiers apply to its own bodies and the scene's")
            return full

        def apply_named(op: str, body: str = "", args: Any = None) -> None:
            if isinstance(body, str) and body:
                body = own_or_scene(body)
            if isinstance(args, dict):
                args = dict(args)
                if isinstance(args.get("body"), str) and args["body"]:
                    args["body"] = own_or_scene(args["body"])
                for key in ("by",):         # who may hit it: any body, another character's too
                    v = args.get(key)
                    if isinstance(v, str):
                        args[key] = to_model(v)
                    elif isinstance(v, list):
                        args[key] = [to_model(x) if isinstance(x, str) else x for x in v]
            apply(op, body, args)

        mods.apply = apply_named
    def _body_id(self, name: str, where: str = "") -> int:
        return self.character_model._body_id(name, where)  # the same compiled model (self.model is cm.model)

    def body_id(self, name: str) -> int:
        """Body id by name; character link aliases (`RightArm` -> RightHand) are NOT applied here."""
        return self._body_id(name)

    def link_body(self, link: str) -> str:
        """A character link name with its alias (character.yaml `link_aliases:`) or body role resolved."""
        return self.character_model.link_body(link)

    def joint_index(self, name: str) -> int:
        try:
            return self._joint_index[name]
        except KeyError:
            raise UnknownJointError(name, self.joint_names) from None

    @property
    def time(self) -> float:
        tc = self.tick_count
        if tc != self._time_tick:     # round(x, 9) costs ~0.6 us and the tick asks twice: once a tick
            self._time_tick = tc
            if tc < self._exact_ticks:
                # the same float, 5x cheaper: control_dt is N ns exactly, so round(tc * dt, 9) is the double
                # nearest tc * N / 1e9, which one correctly rounded division of exact integers gives
                # (tc * N < 2**53 and |tc * dt - tc * N / 1e9| far below 0.5 ns; tests/test_simtick.py checks)
                self._time_now = tc * self._dt_ns / 1e9
            else:
                self._time_now = round(tc * self.control_dt, 9)
        return self._time_now

    _time_tick = -1
    _time_now = 0.0
    _exact_ticks = 0        # ticks below which time is tc * _dt_ns / 1e9 (0: always round())
    _dt_ns = 0

    # =============================================================================================
    # set-up helpers
    # =============================================================================================
    def _place_on_ground(self) -> None:
        """Shift a free-floating character vertically so its lowest collision geom touches z = 0."""
        self.character_model.place_on_ground(self.data)

    def _settle(self, seconds: float) -> None:
        """Let the character sag into its PD equilibrium before t = 0, so it starts at rest: step the
        physics, then put every non-character joint back and zero all velocities. Deterministic."""
        m, d = self.model, self.data
        char_q = np.zeros(m.nq, dtype=bool)
        char_v = np.zeros(m.nv, dtype=bool)
        for j in range(m.njnt):
            if self._char_mask[m.jnt_bodyid[j]]:
                size_q = {0: 7, 1: 4}.get(int(m.jnt_type[j]), 1)
                size_v = {0: 6, 1: 3}.get(int(m.jnt_type[j]), 1)
                char_q[m.jnt_qposadr[j]:m.jnt_qposadr[j] + size_q] = True
                char_v[m.jnt_dofadr[j]:m.jnt_dofadr[j] + size_v] = True
        settle_characters(m, d, char_q, int(round(seconds / self.physics_dt)))

    def _add_scene_sensors(self) -> None:
        m = self.model
        for i in range(m.ntext):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_TEXT, i) or ""
            if not name.startswith(SENSOR_TEXT_PREFIX):
                continue
            text = m.text_data[m.text_adr[i]: m.text_adr[i] + m.text_size[i]].decode().rstrip("\0")
            params = sensor_kinds.parse_text_spec(text)
            self.add_sensor(name[len(SENSOR_TEXT_PREFIX):], params.pop("kind"), **params)

    def _new_layer_stack(self) -> LayerStack:
        jt = self.joints
        ls = LayerStack(
            LAYERS, self.n_joints, ks_joint=jt.ks, kd_joint=jt.kd, ks_global=self.ks_global,
            kd_scaling=str(self.character_cfg.get("kd_scaling", "none")), hold_gain=self._hold_gain,
            hold_damping=self._hold_damping, handback=float(self.character_cfg.get("handback_blend", 0.2)),
            q0=self.data.qpos[jt.qadr].copy(), standby=self.standby, standby_after=self.standby_after,
            fast=self._c_tick)
        if ls._rows_c is not None and isinstance(self._act, slice) and self.n_joints:
            # the streaming fast path writes ctrl too (what _write_actuators would write)
            ls._rows_c.bind_ctrl(self.data.ctrl[self._act])
        return ls

    # =============================================================================================
    # targets
    # =============================================================================================
    def _layer_index(self, layer: str) -> int:
        try:
            return LAYERS.index(layer)
        except ValueError:
            raise ValueError(f"unknown layer {layer!r}; layers: {', '.join(LAYERS)}") from None

    def _vector(self, value, n: int, field: str) -> np.ndarray | None:
        if value is None:
            return None
        if type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == 1:
            arr = value
        else:
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"{field}: a list of numbers (one per joint) is needed, got {value!r:.60}") from None
            if arr.ndim > 1:  # [[1]] for one joint is a mistake, not one value: say so rather than flatten it
                raise ValueError(f"{field}: a flat list of numbers (one per joint) is needed, got shape {arr.shape}")
            arr = arr.reshape(-1)
        if arr.size == 0:
            return None
        if arr.size != n:
            raise ValueError(f"{field}: {arr.size} values for {n} joints")
        return arr

    def set_targets(self, layer: str, joints: list[str], q, ks=None, kd=None, tau=None, pose_gain: float = 1.0,
                    blend: float = 0.0, expiry: float = 0.5, pose: str = "", release: bool = False,
                    stamp: float | None = None, source: str = "", standby: bool = False) -> None:
        """Targets (rad) for some joints on one layer (``standby``: from a hot-standby replica, into the layer's
        standby row; World(standby=True)). ks = ks_joint (N m/rad) per joint and kd (N m s/rad)
        replace the character's defaults (NaN: default); the final stiffness is ks*ks_global*pose_gain.
        `expiry` seconds after `stamp` (default: now) the targets lapse unless renewed; 0 = never."""
        li = _LAYER_INDEX.get(layer)
        if li is None:
            li = self._layer_index(layer)           # raises, naming the layers
        row = li
        if standby:
            if not self.standby:
                raise ValueError(f"targets from standby '{source}' but this World has no standby rows")
            row = li + len(LAYERS)
        if source and self._row_source.get(row) != source:
            self._row_source[row] = source
        # scalars first (a release carries a blend too): BOUNDS in commands.py, one table for every path
        # (inline: check_number's own fast path, a float inside the closed range, without the call)
        if not (type(blend) is float and _BLEND[0] <= blend <= _BLEND[1]):
            blend = check_number("targets.blend", blend)
        if release:
            stamp = None
        else:
            if not (type(expiry) is float and _EXPIRY[0] <= expiry <= _EXPIRY[1]):
                expiry = check_number("targets.expiry", expiry)
            if not (type(pose_gain) is float and _POSE_GAIN[0] <= pose_gain <= _POSE_GAIN[1]):
                pose_gain = check_number("targets.pose_gain", pose_gain)
            now = self._time_now if self.tick_count == self._time_tick else self.time
            if stamp is not None:
                stamp = check_stamp(stamp, now)
        key = tuple(joints)
        hit = self._index_cache.get(key)
        if hit is None:
            idx = np.empty(len(key), dtype=int)
            for k, name in enumerate(key):
                i = self._joint_index.get(name)
                if i is None:
                    raise UnknownJointError(name, self.joint_names, f" in targets for layer {layer!r}")
                idx[k] = i
            if len(self._index_cache) > 256:
                self._index_cache.clear()
            self._index_cache[key] = (idx, key)
        else:
            idx, key = hit      # the cached tuple itself: the layer stack's memos then match it by identity
        joints = key        # a tuple: the names for error messages and events
        if release:
            self.layer_stack.release(row, idx, float(blend))
            self._layer_activity(li, "released", joints)
            return
        n = len(joints)
        if type(q) is np.ndarray and q.dtype is _F64 and q.ndim == 1 and q.size == n and n:
            qv = q                                   # the common case of _vector, inline
        else:
            qv = self._vector(q, n, "q")
        if qv is None:
            if n == 0:
                return
            raise ValueError(f"q: 0 values for {n} joints")
        within = self._within
        if not (within is not None and within(qv, _Q_LO, _Q_HI)):    # C: one pass; else numpy
            check_array("targets.q", qv, joints)   # passes too when in range, or names the bad entry
        if ks is None and kd is None and tau is None:
            ksv = kdv = tauv = None             # the common case: the character's gains, no feed-forward
        else:
            ksv = None if ks is None else self._vector(ks, n, "ks")
            kdv = None if kd is None else self._vector(kd, n, "kd")
            tauv = None if tau is None else self._vector(tau, n, "tau")
            for field, arr in (("targets.ks", ksv), ("targets.kd", kdv), ("targets.tau", tauv)):
                if arr is not None and not (within is not None and within(arr, *_ARRAY_BOUNDS[field])):
                    check_array(field, arr, joints)  # NaN (a default ks / kd) or out of range: the full check
        t0 = now if stamp is None else stamp
        expire_at = t0 + expiry if expiry > 0 else math.inf
        if expire_at <= now:
            self._stats["stale_targets"] += 1
            return
        if type(pose) is not str:
            pose = str(pose)
        # (blend and pose_gain are floats in range here: float() and max(, 0.0) would return them unchanged)
        self.layer_stack.set(row, idx, qv, ksv, kdv, tauv, pose_gain, blend, expire_at, pose, key, now)
        if pose and pose != self._layer_pose[li]:
            self.emit("pose", layer=layer, pose=pose, source=source, joints=n)
        self._layer_pose[li] = pose
        if self._layer_live[li] <= 0:           # else already active: nothing to report
            self._layer_activity(li, "active", joints)

    def set_pose(self, layer: str, name: str, blend: float | None = None, expiry: float = 0.0,
                 pose_gain: float | None = None, source: str = "") -> Pose:
        """Apply a library pose on a layer (default: never expires; blend from the pose file or 0)."""
        pose = self.poses.get(name)
        self.set_targets(layer, list(pose.joints), pose.q_rad, ks=pose.ks, kd=pose.kd,
                         pose_gain=pose.pose_gain if pose_gain is None else pose_gain,
                         blend=(pose.blend or 0.0) if blend is None else blend, expiry=expiry, pose=name,
                         source=source)
        return pose

    def release(self, layer: str, joints: list[str] | None = None, blend: float = 0.0) -> None:
        """Give joints (default: all) of a layer back to the layers below."""
        self.set_targets(layer, self.joint_names if joints is None else joints, [], release=True, blend=blend)

    def _layer_activity(self, li: int, state: str, joints: list[str]) -> None:
        before = self._layer_live[li]
        if state == "active" and before > 0:
            return          # already active: nothing to report (the common case, keep it cheap)
        count = self.layer_stack.layer_live(li)
        self._layer_live[li] = count
        if state == "active" and count > 0:
            self.emit("layer", layer=LAYERS[li], state="active", joints=count)
        elif state != "active" and before > 0 and count == 0:
            self.emit("layer", layer=LAYERS[li], state=state, joints=len(joints))

    def _write_actuators(self) -> None:
        """Applied targets to ctrl; gains to the model (kp, -kp, -kv, feed-forward) only when they changed."""
        ap = self.layer_stack.applied
        m, a = self.model, self._act
        ctrl = self.__dict__.get("_ctrl")
        if ctrl is None:      # a view of mjData's ctrl, made once (d.ctrl builds a new array each time, ~0.3 us)
            ctrl = self._ctrl = self.data.ctrl
        ctrl[a] = ap.q
        ls = self.layer_stack
        if ls.gains_dirty:
            ls.gains_dirty = False
            w = self._written
            if w is not None and np.array_equal(w[0], ap.ks) and np.array_equal(w[1], ap.kd) \
                    and np.array_equal(w[2], ap.tau):
                return
            m.actuator_gainprm[a, 0] = ap.ks
            m.actuator_biasprm[a, 0] = ap.tau
            m.actuator_biasprm[a, 1] = -ap.ks
            m.actuator_biasprm[a, 2] = -ap.kd
            self._written = (ap.ks.copy(), ap.kd.copy(), ap.tau.copy())
            self.gain_writes += 1

    # =============================================================================================
    # pushes
    # =============================================================================================
    def push(self, body: str, force_xyz, duration: float, start: float | None = None) -> None:
        """Apply a world-frame force (N) at the body's centre of mass for `duration` s, from `start` (default:
        the next tick). Emits a `physics` event {kind: push} when it starts. This in-process call only asks for
        finite numbers (tests drive the instability path with it); pushes that come as commands or from
        `pushes=` are held to commands.BOUNDS first."""
        bid = self._body_id(self.link_body(body) if body not in self.body_names else body, " in push")
        force = np.asarray(force_xyz, dtype=float).reshape(-1)
        if force.size != 3 or not np.all(np.isfinite(force)):
            raise ValueError(f"push force must be three finite numbers, got {force_xyz!r}")
        if not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"push duration must be a finite number > 0, got {duration}")
        if start is not None and not math.isfinite(start):
            raise ValueError(f"push start must be finite, got {start}")
        t = self.time if start is None else max(float(start), self.time)
        self._pushes.append(_Push(self._names_by_id()[bid], bid, force, t, float(duration)))

    def _schedule_push(self, i: int, push: Any) -> None:
        """One entry of World(pushes=...) (the sim's `sim.pushes`): out of bounds or not finite, it is refused
        with an `error` event naming the field and the value, and the run goes on without it."""
        where = f"sim.pushes[{i}]"
        try:
            if not isinstance(push, dict):
                raise BoundsError(where, str(push)[:40], f"{where} must be a map {{t, body, force, duration}}")
            force, duration = check_push(push.get("force", [0, 0, 0]), push.get("duration", 0.2), where)
            start = check_number("sim.pushes.t", push.get("t", 0.0), f"{where}.t")
        except BoundsError as exc:
            self.emit("error", what="bounds", message=f"{exc}; push not scheduled", topic="sim.pushes",
                      field=exc.field, value=exc.value)
            return
        self.push(push.get("body", ""), force, duration, start=start)

    def _push_plan(self, now: float) -> dict[int, list[tuple[_Push, int]]]:
        """Substep index -> push starts (+1) and ends (-1) falling in the tick that begins at `now`."""
        plan: dict[int, list[tuple[_Push, int]]] = {}
        end_of_tick = now + self.control_dt - 1e-9
        dt = self.physics_dt
        for p in self._pushes:
            if p.state == 0 and p.start <= end_of_tick:
                k = max(0, math.ceil((p.start - now) / dt - 1e-6))
                plan.setdefault(k, []).append((p, 1))
                p.state = 1
                p.start = now + k * dt          # when it really starts
            if p.state == 1 and p.end <= end_of_tick + 2e-9:
                k_start = math.ceil((p.start - now) / dt - 1e-6)
                k = max(0, k_start + 1, math.ceil((p.end - now) / dt - 1e-6))   # at least one substep
                if k <= self.substeps:      # k == substeps: ends with this tick, cleared after its last step
                    plan.setdefault(k, []).append((p, -1))
                    p.state = 2
        self._pushes = [p for p in self._pushes if p.state != 2]
        return plan

    def _apply_push_changes(self, changes: list[tuple[_Push, int]], t: float) -> None:
        xf = self.data.xfrc_applied
        for p, sign in changes:
            xf[p.body_id, :3] += sign * p.force
            if sign > 0:
                self._stats["pushes"] += 1
                self._stats["max_push_N"] = max(self._stats.get("max_push_N", 0.0), float(np.linalg.norm(p.force)))
                self.emit("physics", op="push", body=p.body, force=[float(f) for f in p.force],
                          duration=round(p.end - p.start, 9), start=round(t, 9))

    # =============================================================================================
    # the loop
    # =============================================================================================
    def tick(self) -> None:
        """One control period: arbitrate layers, then control_dt/physics_dt physics substeps."""
        if self.shared is not None:
            raise RuntimeError("a character of a MultiWorld ticks with it: call MultiWorld.tick()")
        plan = self._tick_begin()
        m, d = self.model, self.data
        step = mujoco.mj_step
        after = self._mod_after
        hooks_idle = self._substep_hooks_idle
        quiet = not plan and (hooks_idle is None or hooks_idle())
        k = self._kernel
        if quiet and not self._armed:
            # nothing to do between substeps: one call runs them all (bit-identical to stepping one by one)
            step(m, d, self.substeps)
        elif quiet and k is not None:
            # only the limit springs between substeps (the idle hooks and an empty plan do nothing): in C
            springs = k.springs
            for _ in range(self.substeps):
                excess = springs()
                step(m, d)
            self._max_excess = excess
        else:
            for k in range(self.substeps):
                self._substep_before(k, plan)
                step(m, d)
                if after is not None:
                    after()
        self._tick_end(plan)

    def _tick_idle(self, plan: dict) -> bool:
        """True when no substep of this tick needs work between mj_step calls."""
        hooks_idle = self._substep_hooks_idle
        return not plan and not self._armed and (hooks_idle is None or hooks_idle())

    def _substep_before(self, k: int, plan: dict) -> None:
        if plan and k in plan:
            self._apply_push_changes(plan[k], self._tick_now + k * self.physics_dt)
        armed = self._armed
        if armed:
            self._limit_springs(armed)
        before = self._mod_before
        if before is not None:
            before()

    def _tick_end(self, plan: dict) -> None:
        if plan and self.substeps in plan:
            self._apply_push_changes(plan[self.substeps], self._tick_now + self.control_dt)
        self.step_count += self.substeps
        self.tick_count += 1
        if self._check_stability():
            self._after_tick()

    _tick_now = 0.0
    _within = None

    def _tick_begin(self) -> dict:
        """The per-tick work before the substeps: layers, actuators, the push plan, the limit springs."""
        if self.halted:
            raise InstabilityError(f"physics halted: {self.halt_reason}")
        now = self._tick_now = self.time
        ls = self.layer_stack
        changed, lapsed = ls.update(now)
        for row, joints in lapsed.items():
            self._layer_activity(row % len(LAYERS), "lapsed", [self.joint_names[j] for j in joints])
        if ls.standby and ls._failovers:
            for li, old_row, new_row in ls.take_failovers():
                self.emit("layer", layer=LAYERS[li], state="failover", to=self._row_source.get(new_row, ""),
                          **{"from": self._row_source.get(old_row, "")})
        if changed and (changed != SYNCED or ls.gains_dirty):    # SYNCED: the C fast path wrote ctrl
            self._write_actuators()
        plan = self._push_plan(now) if self._pushes else {}
        if self.limit_springs_on:
            k = self._kernel
            if k is None:
                self._arm_limit_springs_py()
            else:      # _arm_limit_springs, inline (once a tick)
                mask = k.arm(self._armed)
                if mask is not None:
                    self._rearm(np.frombuffer(mask, dtype=bool), in_c=True)
        return plan

    def _arm_limit_springs(self) -> None:
        """Once per tick, pick the joints that could pass a limit within two ticks; only those get the
        per-substep spring computation (cheap when nothing is near a limit)."""
        k = self._kernel
        if k is None:
            self._arm_limit_springs_py()
            return
        mask = k.arm(self._armed)       # None: nothing armed and nothing to arm, or the same mask as last tick
        if mask is not None:            # (the kernel took the leaving joints' spring torques out itself)
            self._rearm(np.frombuffer(mask, dtype=bool), in_c=True)

    def _arm_limit_springs_py(self) -> None:
        """The reference of _simtick.Kernel.arm (the same arithmetic in the same order)."""
        d = self.data
        q = d.qpos[self._qsel]
        pad = np.abs(d.qvel[self._dsel])
        pad *= self._arm_horizon
        pad += 0.02
        dist = np.abs(q - self._mid)
        dist += pad
        mask = dist > self._half
        if not self._armed and not np.count_nonzero(mask):  # count_nonzero: a C call, ndarray.any() is ~1 us
            return
        if np.array_equal(mask, self._armed_mask):
            return
        self._rearm(mask)

    def _rearm(self, mask: np.ndarray, in_c: bool = False) -> None:
        """The armed set becomes the joints of `mask` (a leaving joint's spring torque is taken back out; with
        ``in_c`` the C kernel did that and keeps the torques, entry[5] stays 0.0: a list for the tick's test)."""
        jt, d = self.joints, self.data
        keep = []
        for entry in self._armed:
            if mask[entry[0]]:
                keep.append(entry)
            elif not in_c:  # leaving the armed set: take its spring torque back out
                d.qfrc_applied[entry[2]] -= entry[5]
        have = {entry[0] for entry in keep}
        for i in np.nonzero(mask)[0]:
            i = int(i)
            if i not in have:
                keep.append([i, int(jt.qadr[i]), int(jt.dadr[i]), float(jt.lo[i]), float(jt.hi[i]), 0.0])
        self._armed[:] = keep
        self._armed_mask = mask

    def _limit_springs(self, armed: list[list]) -> None:
        """Paper eq. 4 for armed joints, once per substep: in C when built (the same arithmetic)."""
        k = self._kernel
        if k is not None:
            self._max_excess = k.springs()
            return
        self._limit_springs_py(armed)

    def _limit_springs_py(self, armed: list[list]) -> None:
        """Paper eq. 4 for armed joints: tau = -+ (kse*(exp(min(kse2*d, clip)) - 1)) - kde*dq once past a limit.
        The reference of _simtick.Kernel.springs."""
        qpos, qvel, qfrc = self.data.qpos, self.data.qvel, self.data.qfrc_applied
        sp = self.spring
        kse, kse2, kde, clip = sp["kse"], sp["kse2"], sp["kde"], sp["exp_clip"]
        exp = math.exp
        for entry in armed:
            q = qpos[entry[1]]
            if q > entry[4]:
                dist = q - entry[4]
                tau = -kse * (exp(min(kse2 * dist, clip)) - 1.0) - kde * qvel[entry[2]]
            elif q < entry[3]:
                dist = entry[3] - q
                tau = kse * (exp(min(kse2 * dist, clip)) - 1.0) - kde * qvel[entry[2]]
            else:
                dist = 0.0
                tau = 0.0
            if tau != entry[5]:
                qfrc[entry[2]] += tau - entry[5]
                entry[5] = tau
            if dist > self._max_excess:
                self._max_excess = dist

    _max_excess = 0.0

    def _bad_warnings(self) -> int:
        w = self._warning_stats
        return w[0].number + w[1].number + w[2].number

    def _check_stability(self) -> bool:
        k = self._kernel
        if k is not None and k.stable(self._bad_count, self._max_speed2) == -1:
            return True     # the common case, in C; anything else takes the Python path below to say why
        d = self.data
        bad = self._bad_warnings()
        reason = ""
        if bad != self._bad_count:
            self._bad_count = bad
            names = [mujoco.mjtWarning(i).name for i in _BAD_WARNINGS if d.warning[i].number > 0]
            reason = f"MuJoCo reported {', '.join(names)} (NaN/Inf or huge values; MuJoCo reset the state)"
        else:
            # one dot product checks both: NaN/Inf propagate into it, and it bounds the speed
            v2 = float(d.qvel @ d.qvel)
            if not math.isfinite(v2):
                reason = "NaN/Inf in the state"
            elif v2 > self._max_speed2:
                vmax = float(np.abs(d.qvel).max())
                if vmax > self.max_speed:
                    reason = f"velocity {vmax:.3g} exceeds max_speed {self.max_speed:g} (diverging)"
        if not reason:
            return True
        self._stats["instabilities"] += 1
        self.emit("error", what="instability", message=f"physics unstable at t={self.time:.3f}: {reason}",
                  policy=self.nan_policy)
        if self.nan_policy == "stop":
            self.halted = True
            self.halt_reason = reason
        else:
            self.reset(reason="instability")
        return False

    def _after_tick(self) -> None:
        if self._impacts:
            self._impact_track()
        if self._watch_ids or self._has_scene_pairs or self._active_pairs:
            self._contact_events()
        for s in self._sensors:
            on, value = sensor_kinds.evaluate(s, self)
            if on != s.active:
                s.active = on
                if on or s.on_exit:
                    if on:
                        s.fired += 1
                    self.emit(s.event, name=s.name, type=s.kind, body=s.body, value=round(value, 6), active=on)
        k = self._kernel
        z = self.root_height() if k is None or self._root_free_qadr is None else k.qpos(self._root_free_qadr + 2)
        if z < self._stats["min_root_height"]:
            self._stats["min_root_height"] = z
        if not self._fallen and z < FALL_FRACTION * self.standing_height:
            self._fallen = True
            self._stats["falls"] += 1
            self.emit("fall", body=self.character_model.view_name(self.character_root), height=round(z, 6),
                      threshold=round(FALL_FRACTION * self.standing_height, 6))
        elif self._fallen and z > REARM_FRACTION * self.standing_height:
            self._fallen = False

    @property
    def _has_scene_pairs(self) -> bool:
        return bool(self.prop_bodies) or bool(self._others)

    def root_height(self) -> float:
        if self._root_free_qadr is not None:
            k = self.__dict__.get("_kernel")
            if k is not None:
                return k.qpos(self._root_free_qadr + 2)      # no numpy view of qpos (~0.3 us)
            return float(self.data.qpos[self._root_free_qadr + 2])
        return float(self.data.xpos[self.root_id, 2])

    # =============================================================================================
    # reset
    # =============================================================================================
    def reset(self, reason: str = "command") -> None:
        """Back to the initial state and pose (time keeps running); active pushes are cancelled."""
        m, d = self.model, self.data
        t = d.time
        if self.shared is not None:
            # one of several characters: only its own coordinates and force rows go back (the others go on)
            cm = self.character_model
            q, v = cm.own_qpos(), cm.own_qvel()
            d.qpos[q] = self._init_qpos[q]
            d.qvel[v] = self._init_qvel[v]
            d.qacc_warmstart[v] = 0.0
        else:
            mujoco.mj_resetData(m, d)
            d.qpos[:] = self._init_qpos
            d.qvel[:] = self._init_qvel
        d.time = t
        for p in self._pushes:
            if p.state == 1:
                p.state = 2
        self._pushes = [p for p in self._pushes if p.state == 0]
        if self.shared is not None:
            d.qfrc_applied[self.character_model.own_qvel()] = 0.0
            d.xfrc_applied[self._char_mask] = 0.0
        else:
            d.qfrc_applied[:] = 0.0
            d.xfrc_applied[:] = 0.0
        self._armed.clear()
        self._armed_mask = np.zeros(self.n_joints, dtype=bool)
        if self._kernel is not None:
            self._kernel.clear()
        self.layer_stack = self._new_layer_stack()
        self.layer_stack.update(self.time)
        self._layer_live = [0] * len(LAYERS)
        self._layer_pose = [""] * len(LAYERS)
        self._written = None
        self.layer_stack.gains_dirty = True
        self._write_actuators()
        for obj in (self.modifiers, self.attachments):
            if hasattr(obj, "reset"):
                obj.reset()
        mujoco.mj_forward(m, d)
        self._bad_count = self._bad_warnings()
        self._fallen = False
        self._active_pairs.clear()
        self._contacts_tick = -1
        if self.shared is not None:     # mj_forward moved the shared contacts: no character reuses the old ones
            self.shared.resets += 1
        self._stats["resets"] += 1
        self.emit("physics", op="reset", reason=reason)

    # =============================================================================================
    # contacts, sensors
    # =============================================================================================
    def contacts(self) -> dict:
        """Body-pair contacts of the last physics step (cached per tick; with several characters, one mjData: the
        first character to ask computes them, the others of the same step take that result unless a reset came
        between: the same function of the same data, computed once)."""
        if self._contacts_tick != self.step_count:
            sh = self.shared
            if sh is not None:
                key = (self.step_count, sh.resets)
                if sh.contacts_key != key:
                    sh.contacts_cache = body_pair_contacts(self.model, self.data, self._pair_groups)
                    sh.contacts_key = key
                self._contacts_cache = sh.contacts_cache
            else:
                self._contacts_cache = body_pair_contacts(self.model, self.data, self._pair_groups)
            self._contacts_tick = self.step_count
        return self._contacts_cache

    def _resolve_watch_name(self, name: str) -> int | None:
        if name in ("*", ""):
            return None
        if name in ("@character", "skeleton"):
            return -2
        return self._body_id(self.link_body(name) if name not in self.body_names else name, " in watch_contact")

    def watch_contact(self, a: str, b: str, name: str | None = None) -> None:
        """Report contact_begin / contact_end for bodies a and b (`*` = any body, `skeleton` = any character
        body). Contacts of scene bodies with the character or with each other are reported anyway."""
        ia, ib = self._resolve_watch_name(a), self._resolve_watch_name(b)
        label = name or f"{a}|{b}"
        self._watches.append((a, b, label))
        self._watch_ids.append((ia, ib, label))
        self._refresh_event_geoms()

    def _match(self, want: int | None, body: int) -> bool:
        if want is None:
            return True
        if want == -2:
            return bool(self._char_mask[body])
        return want == body

    def _event_label(self, key: tuple[int, int]) -> str | None:
        a, b = key
        for ia, ib, label in self._watch_ids:
            if (self._match(ia, a) and self._match(ib, b)) or (self._match(ia, b) and self._match(ib, a)):
                return label
        ca, cb = self._body_class[a], self._body_class[b]
        if (ca == 2 and cb in (1, 2)) or (cb == 2 and ca in (1, 2)):
            return ""
        if (ca == 1 and cb == 3) or (ca == 3 and cb == 1):   # this character and another one
            return ""
        return None

    def _refresh_event_geoms(self) -> None:
        """Which geoms can be part of an event-worthy contact (scene bodies, watched bodies)."""
        m = self.model
        body_flag = self._body_class >= 2   # scene bodies (2) and other characters' bodies (3)
        for ia, ib, _label in self._watch_ids:
            for want, other in ((ia, ib), (ib, ia)):
                if want is None:
                    if other is None:
                        body_flag[:] = True
                    elif other == -2:
                        body_flag |= self._char_mask
                    else:
                        body_flag[other] = True
                elif want == -2:
                    body_flag |= self._char_mask
                else:
                    body_flag[want] = True
        self._geom_flag = body_flag[m.geom_bodyid].tolist()
        self._label_cache: dict[tuple[int, int], str | None] = {}

    # -- impacts (several characters): who hit which of this character's bodies, force and impulse ------------
    def _impact_parts(self, key: tuple[int, int]) -> tuple[int, int] | None:
        """(own body, other body) when the pair is this character and another body that is not the floor."""
        a, b = key
        ca, cb = self._body_class[a], self._body_class[b]
        if ca == 1 and cb >= 2:
            return a, b
        if cb == 1 and ca >= 2:
            return b, a
        return None

    def _impact_begin(self, key: tuple[int, int], c: Any) -> None:
        parts = self._impact_parts(key)
        if parts is None:
            return
        own, other = parts
        force = float(c.force)
        if force < IMPACT_MIN_N:    # a touch without force (contact flicker) is no impact
            return
        names = self._names_by_id()
        # the impulse of the first control tick (force sampled once a tick, docs/multi.md); the total follows
        # in impact_end
        self._impacts[key] = [force, force * self.control_dt, self.time]
        self.emit("impact", body=names[own], by=names[other], by_character=self._others.get(other, ""),
                  force=round(force, 6), impulse=round(force * self.control_dt, 6), pos=[round(float(v), 6)
                                                                                       for v in c.pos])

    def _impact_end(self, key: tuple[int, int]) -> None:
        peak, impulse, t0 = self._impacts.pop(key)
        own, other = self._impact_parts(key) or key
        names = self._names_by_id()
        self.emit("impact_end", body=names[own], by=names[other], by_character=self._others.get(other, ""),
                  peak_force=round(peak, 6), impulse=round(impulse, 6), duration=round(self.time - t0, 9))

    def _impact_track(self) -> None:
        """While impacts last: their impulse (force x control_dt per tick) and peak force."""
        pairs = self.contacts()
        for key, rec in self._impacts.items():
            c = pairs.get(key)
            if c is not None:
                f = float(c.force)
                rec[0] = max(rec[0], f)
                rec[1] += f * self.control_dt

    def _contact_events(self) -> None:
        d = self.data
        n = d.ncon
        current: dict[tuple[int, int], str] = {}
        if n:
            flags, gb, cache = self._geom_flag, self._geom_body, self._label_cache
            for g1, g2 in d.contact.geom[:n].tolist():
                if flags[g1] or flags[g2]:
                    b1, b2 = gb[g1], gb[g2]
                    key = (b1, b2) if b1 < b2 else (b2, b1)
                    if key in current:
                        continue
                    if key in cache:
                        label = cache[key]
                    else:
                        label = cache[key] = self._event_label(key)
                    if label is not None:
                        current[key] = label
        if current.keys() == self._active_pairs.keys():
            self._active_pairs = current
            return
        pairs = self.contacts()
        names = self._names_by_id()
        for key in sorted(set(current) - set(self._active_pairs)):
            c = pairs[key]
            data = {"a": names[key[0]], "b": names[key[1]],
                    "force": round(c.force, 6), "pos": [round(float(v), 6) for v in c.pos]}
            if current[key]:
                data["name"] = current[key]
            self.emit("contact_begin", **data)
            if self._others:
                self._impact_begin(key, c)
        for key in sorted(set(self._active_pairs) - set(current)):
            data = {"a": names[key[0]], "b": names[key[1]]}
            if self._active_pairs[key]:
                data["name"] = self._active_pairs[key]
            self.emit("contact_end", **data)
            if key in self._impacts:
                self._impact_end(key)
        self._active_pairs = current

    def bodies_touching(self, a: int | str | None, b: int | str | None) -> bool:
        """True if the bodies touch (None or `*` = any body, -2 / `skeleton` = any character body)."""
        ia = self._resolve_watch_name(a) if isinstance(a, str) else a
        ib = self._resolve_watch_name(b) if isinstance(b, str) else b
        for x, y in self.contacts():
            if (self._match(ia, x) and self._match(ib, y)) or (self._match(ia, y) and self._match(ib, x)):
                return True
        return False

    def body_contact_force(self, body: int | str) -> float:
        bid = self._body_id(body) if isinstance(body, str) else body
        return float(sum(c.force for (x, y), c in self.contacts().items() if bid in (x, y)))

    def add_sensor(self, name: str, kind: str, body: str = "", event: str = "sensor", on_exit: bool = False,
                   **params: Any) -> None:
        """A named sensor (see gambol.sim.sensors); raises ValueError naming what is wrong."""
        if kind not in sensor_kinds.KINDS:
            raise ValueError(f"sensor {name!r}: unknown kind {kind!r} (kinds: {', '.join(sensor_kinds.KINDS)})")
        s = sensor_kinds.Sensor(name=name, kind=kind, event=event, body=body, on_exit=bool(on_exit),
                                params=dict(params))
        where = f" in sensor {name!r}"
        if kind == "contact":
            if "a" not in params or "b" not in params:
                raise ValueError(f"sensor {name!r}: kind contact needs a and b")
            s.params["a_id"] = self._resolve_watch_name(str(params["a"]))
            s.params["b_id"] = self._resolve_watch_name(str(params["b"]))
        else:
            if not body:
                raise ValueError(f"sensor {name!r}: kind {kind} needs body")
            s.body_id = self._body_id(self.link_body(body) if body not in self.body_names else body, where)
        if kind in ("height_below", "height_above") and "height" not in params:
            raise ValueError(f"sensor {name!r}: kind {kind} needs height (m)")
        if kind == "region":
            if "site" in params:
                sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, str(params["site"]))
                if sid < 0:
                    raise ValueError(f"sensor {name!r}: unknown site {params['site']!r}")
                s.params["site_id"] = sid
                s.params["radius2"] = float(self.model.site_size[sid] @ self.model.site_size[sid])
            elif "lo" in params and "hi" in params:
                s.params["lo"] = np.asarray(params["lo"], dtype=float)
                s.params["hi"] = np.asarray(params["hi"], dtype=float)
            else:
                raise ValueError(f"sensor {name!r}: kind region needs site or lo and hi")
        self._sensors.append(s)

    # =============================================================================================
    # events
    # =============================================================================================
    def emit(self, kind: str, /, **data: Any) -> None:
        """Queue an event {event, t, data}; modifiers and attachments use this too."""
        self._events.append({"event": kind, "t": self.time, "data": data})

    def drain_events(self) -> list[dict[str, Any]]:
        events, self._events = self._events, []
        return events

    # =============================================================================================
    # state
    # =============================================================================================
    def _refresh_kinematics(self) -> None:
        """Positions, COM and velocities for the current qpos/qvel (mj_step leaves them one substep old).
        Does not change the trajectory: mj_step recomputes all of it."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_subtreeVel(m, d)

    def state(self) -> dict[str, Any]:
        """The fields of `State` in messages/schema.yaml (without header and barrier)."""
        self._refresh_kinematics()
        m, d, jt = self.model, self.data, self.joints
        ids = self._body_ids
        root = self.root_id
        if self._root_free_qadr is not None:
            # the free joint's linear velocity is in the world frame already; its angular one is in the body
            # frame, and mj_comVel has put it in the world frame as the first half of cvel
            a = self._root_free_dadr
            root_vel = np.concatenate((d.qvel[a:a + 3], d.cvel[root, :3]))
        else:
            root_vel = np.zeros(6)
        pts = support_points(m, d, self._char_mask)
        hull = convex_hull(pts) if len(pts) else np.zeros((0, 2))
        names = self._names_by_id()
        contacts = [{"a": names[a], "b": names[b], "force": float(c.force), "pos": c.pos.tolist()}
                    for (a, b), c in self.contacts().items()]
        return {
            "tick": self.tick_count,
            "time": self.time,
            "joint_names": list(self.joint_names),
            # indexing with an index array already copies (float64, like MuJoCo's arrays): no second copy
            "q": d.qpos[jt.qadr],
            "dq": d.qvel[jt.dadr],
            "target": self.layer_stack.applied.q.copy(),
            "owner": self.layer_stack.owner.tolist(),
            "layers": list(LAYERS),
            "body_names": list(self.body_names),
            "body_pos": d.xpos[ids].reshape(-1),
            "body_quat": d.xquat[ids].reshape(-1),
            "root_vel": root_vel,
            "com": d.subtree_com[root].copy(),
            "com_vel": d.subtree_linvel[root].copy(),
            "support": hull.reshape(-1),
            "contacts": contacts,
            "attachments": list(self.attachments.state()),
            "modifiers": dict(self.modifiers.state()),
            "standing_height": float(self.standing_height),
        }

    def state_message(self, seq: int, stamp: float, source: str, barrier: dict[str, Any],
                      refresh: bool = True) -> bytes:
        """The encoded `State` message: ``codec.encode("State", ...)`` of state() plus ``barrier``, packed in C
        straight from mjData when the extension is built (gambol/sim/statepack.py), the same bytes either way.
        ``refresh=False``: the kinematics are fresh already (StatePayload.pack; the Python path refreshes anyway)."""
        packer = self._state_packer
        if packer is None:
            packer = self._state_packer = self._make_state_packer()
        if packer is not False:
            payload = packer.pack(seq, stamp, source, barrier, refresh)
            if payload is not None:
                return payload
            self._stats["state_python_ticks"] = self._stats.get("state_python_ticks", 0) + 1
        st = self.state()
        st["barrier"] = barrier
        return codec.encode("State", seq, stamp, source, st)

    _state_packer: Any = None

    def hash_state(self, h: Any) -> None:
        """Feed the State's q, dq and body_pos (as of the last state_message or state()) into hashlib object h:
        the fingerprint two lockstep runs compare."""
        d, jt = self.data, self.joints
        h.update(d.qpos[jt.qadr].tobytes())
        h.update(d.qvel[jt.dadr].tobytes())
        h.update(d.xpos[self._body_ids].tobytes())

    def _make_state_packer(self) -> Any:
        from . import statepack

        self.state_path = "c" if statepack.available() else "python"
        if self.state_path == "python":
            self.state_path_note = statepack.why_not()
            return False
        return statepack.StatePayload(self)

    state_path = ""           # "c" or "python" once the first State message was built
    state_path_note = ""      # why not C

    def _names_by_id(self) -> list[str]:
        """Every body's name by id (fixed once compiled; m.body(i).name costs ~1 us a call)."""
        names = self.__dict__.get("_body_name_by_id")
        if names is None:
            names = self._body_name_by_id = [self.model.body(i).name for i in range(self.model.nbody)]
        return names

    def final_bodies(self) -> dict[str, list[float]]:
        """{body: [x, y, z]} for every named body of the character and the scene, now."""
        mujoco.mj_kinematics(self.model, self.data)
        return {name: [float(v) for v in self.data.xpos[i]] for name, i in zip(self.body_names, self._body_ids,
                                                                                  strict=True)}

    def measurements(self) -> dict[str, Any]:
        """Numbers worth a report: falls, lowest root height, deepest limit excursion, pushes, instabilities."""
        out = dict(self._stats)
        out["max_limit_excess_deg"] = math.degrees(self._max_excess)
        out["sensor_fired"] = {s.name: s.fired for s in self._sensors}
        # a halted run's falls and final pose say nothing (MuJoCo resets the state after a NaN): say it halted
        out["halted"] = self.halted
        out["halt_reason"] = self.halt_reason
        return out

    # =============================================================================================
    # convenience for controllers
    # =============================================================================================
    def joint_angles(self, joints: list[str] | None = None) -> dict[str, float]:
        q = self.data.qpos[self.joints.qadr]
        names = self.joint_names if joints is None else joints
        return {n: float(q[self.joint_index(n)]) for n in names}

    def body_position(self, name: str) -> np.ndarray:
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos[self._body_id(name)].copy()

    def site_position(self, name: str) -> np.ndarray:
        sid = self.character_model.site_id(name)
        if sid < 0:
            raise KeyError(f"unknown site {name!r}")
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[sid].copy()

    def set_velocity(self, body: str, linear, angular=(0.0, 0.0, 0.0)) -> None:
        """Set the world-frame velocity of a free body (e.g. throw the Ball)."""
        bid = self._body_id(body)
        jnt = self.model.body_jntadr[bid]
        if jnt < 0 or self.model.jnt_type[jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"body {body!r} has no free joint")
        dadr = self.model.jnt_dofadr[jnt]
        self.data.qvel[dadr:dadr + 3] = np.asarray(linear, dtype=float)
        rot = self.data.xmat[bid].reshape(3, 3)
        self.data.qvel[dadr + 3:dadr + 6] = rot.T @ np.asarray(angular, dtype=float)
        self.emit("physics", op="set_velocity", body=body, linear=[float(v) for v in linear])

    def effector(self, name: str) -> tuple[str, list[str]]:
        """(site or body, chain) of an effector: a name from character.yaml `effectors:`, a role, a link or
        its alias (`RightArm`), a site or a body name (chain: every joint between it and the root)."""
        return self.character_model.effector(name)

    def solve_ik(self, effector: str, target_xyz, joints: list[str] | None = None,
                 q: dict[str, float] | None = None, **options: Any) -> dict[str, float]:
        """IK from the current pose (or `q` overrides): {joint: rad} for the chain, within joint ranges."""
        qfull = self.data.qpos.copy()
        if q:
            for name, value in q.items():
                qfull[self.joints.qadr[self.joint_index(name)]] = value
        return self.character_model.solve_ik(effector, target_xyz, qfull, joints=joints, **options).angles

    def describe(self) -> dict[str, Any]:
        """Static facts: joints with limits (deg) and gains, bodies, layers."""
        jt = self.joints
        return {
            "character": self.source.name, "scene": self.scene_path.stem, "root": self.character_root,
            "mass": float(self.model.body_subtreemass[self.root_id]), "standing_height": self.standing_height,
            "joints": [{"name": n, "lo_deg": math.degrees(jt.lo[i]), "hi_deg": math.degrees(jt.hi[i]),
                        "ks": float(jt.ks[i]), "kd": float(jt.kd[i]), "torque": float(jt.torque[i])}
                       for i, n in enumerate(jt.names)],
            "character_bodies": self.character_bodies, "prop_bodies": self.prop_bodies, "layers": list(LAYERS),
        }


__all__ = ["World", "LAYERS", "UnknownJointError", "UnknownBodyError", "InstabilityError", "CharacterError",
           "HOLD"]
