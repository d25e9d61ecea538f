"""The controller-script API of the paper (section 5, appendix A).

Every controller script gets these globals in its module namespace:

- ``skeleton``: its character (:class:`Skeleton`): target poses, IK, attachments, joints, gains, sensors;
- module functions: ``getPosition``, ``isColliding``, time, input actions, events, physics modifiers,
  sequence and controller selection (see :func:`build_namespace`).

The paper's camelCase names are the primary ones; each has a snake_case twin (the same function, with
its docstring): ``skeleton.setTargetPose`` is ``skeleton.set_target_pose``. Everything a script asks for
becomes a bus message sent after its ``start()``/``step()`` returns: joint targets on the ``script``
layer, ``PhysicsCommand``, ``Attach``, ``ControllerCommand``, ``Event``.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Callable, Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from gambol.vec import norm

from .targets import TargetBook

if TYPE_CHECKING:  # pragma: no cover
    from .mirror import IKSolution, ModelMirror

WORLD_BODY = "world"

# ------------------------------------------------------------------------------------------------------
# camelCase <-> snake_case twins
# ------------------------------------------------------------------------------------------------------
_TWIN_ATTR = "_gambol_camel"


def twin(camel: str) -> Callable:
    """Mark a snake_case method or function with its camelCase (paper) name."""

    def mark(fn: Callable) -> Callable:
        setattr(fn, _TWIN_ATTR, camel)
        return fn

    return mark


# what a script may call at import (module level): facts of the character that need no State
STATIC_API = frozenset({"getPoseNames", "getPoseAngles"})


def _guarded(fn: Callable, camel: str) -> Callable:
    """fn, refusing calls made while the script's module is being imported (no State yet: positions, angles and
    time would be made up, targets set before the controller exists)."""
    import functools

    @functools.wraps(fn)
    def call(self, *args: Any, **kwargs: Any) -> Any:
        if self._ctx.phase == "import":
            raise ScriptAPIError(f"{camel}: called while the script loads (at module level or in __init__), "
                                 "before the controller runs: call it in start() or step()")
        try:
            return fn(self, *args, **kwargs)
        except TypeError as exc:
            # arguments that do not fit the function (getTime(3), a misspelt keyword): said with its signature
            # instead of the method's internal name
            import inspect

            try:
                sig = inspect.signature(fn)
                sig.bind(self, *args, **kwargs)
            except TypeError as bad:
                empty = inspect.Parameter.empty
                shown = str(sig.replace(parameters=[q.replace(annotation=empty) for q in sig.parameters.values()
                                                    if q.name != "self"], return_annotation=empty))
                raise ScriptAPIError(f"{camel}{shown}: {bad}") from None
            except ValueError:
                pass
            raise exc from None

    return call


def with_twins(cls: type) -> type:
    """Class decorator: bind every method marked with @twin under its camelCase name too (guarded against calls
    at import time, but for STATIC_API)."""
    for name, fn in list(vars(cls).items()):
        camel = getattr(fn, _TWIN_ATTR, None)
        if camel:
            if camel not in STATIC_API:
                fn = _guarded(fn, camel)
                setattr(cls, name, fn)
            setattr(cls, camel, fn)
    return cls


def twin_pairs(cls: type) -> list[tuple[str, str]]:
    """(camelCase, snake_case) names of a class's API, for docs and tests."""
    return sorted((getattr(fn, _TWIN_ATTR), name) for name, fn in vars(cls).items()
                  if getattr(fn, _TWIN_ATTR, None) and (name != getattr(fn, _TWIN_ATTR) or name.islower()))


class ScriptAPIError(ValueError):
    """A script called the API with something it cannot do (unknown name, bad value)."""


def _short(value: Any) -> str:
    """A bounded repr for error messages (a 10 MB string or a cyclic dict must not become the message)."""
    from gambol.sim.commands import short_repr

    return short_repr(value)


def _name(value: Any, what: str, kind: str = "name") -> str:
    """A name argument: a non-empty string (a number, a list or None is an error naming the argument)."""
    if isinstance(value, str) and value:
        return value
    article = "an" if kind[:1] in "aeiou" else "a"
    raise ScriptAPIError(f"{what}: expected {article} {kind} (a string), got {_short(value)} "
                         f"({type(value).__name__})")


def _unknown(what: str, kind: str, name: str, known: Iterable[str], listed: str = "") -> ScriptAPIError:
    """'unknown KIND NAME (did you mean ...?); KNOWN: ...' as a ScriptAPIError."""
    from gambol.suggest import did_you_mean

    known = list(known)
    return ScriptAPIError(f"{what}: unknown {kind} {name!r}{did_you_mean(name, known)}; "
                          f"{listed or kind + 's'}: {', '.join(known) or 'none'}")


def _number(value: Any, what: str, lo: float = -math.inf, hi: float = math.inf, unit: str = "") -> float:
    """A number argument: int, float or a numpy scalar (not a string, a bool, None or a list), finite, in [lo, hi]."""
    if type(value) is float and lo <= value <= hi and -math.inf < value < math.inf:   # the common case, cheap
        return value
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ScriptAPIError(f"{what}: expected a number, got {_short(value)} ({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v) or v < lo or v > hi:
        rng = f" in [{lo:g}, {hi:g}]" if math.isfinite(hi) else f" >= {lo:g}" if math.isfinite(lo) else ""
        raise ScriptAPIError(f"{what}: expected a finite number{rng}{' ' + unit if unit else ''}, got {v!r}")
    return v


# the bounds the sim puts on what the script layer sends (gambol.sim.commands BOUNDS): checked at the call, so a
# bad value is the script's error at its line, not every target of the layer refused by the sim tick after tick
MAX_BLEND_S = 60.0       # targets.blend
MAX_KS = 1e5             # targets.ks (N m/rad)
MAX_KD = 1e4             # targets.kd (N m s/rad)
MAX_POSE_GAIN = 100.0    # targets.pose_gain
MAX_COORD_M = 1e6        # a position farther than this is a mistake (and its squares overflow)


def _blend(value: Any, what: str) -> float:
    return _number(value, f"{what} blend", 0.0, MAX_BLEND_S, "s")


def _vec3(value: Any, what: str, limit: float = MAX_COORD_M) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ScriptAPIError(f"{what}: expected three numbers [x, y, z], got {_short(value)}") from None
    # finiteness per item on plain floats: the same answer as np.all(np.isfinite(arr)), a few us cheaper a call
    if arr.size != 3 or not all(map(math.isfinite, arr.tolist())):
        raise ScriptAPIError(f"{what}: expected three finite numbers [x, y, z], got {_short(value)}")
    if not all(abs(v) <= limit for v in arr.tolist()):
        raise ScriptAPIError(f"{what}: {_short(value)} is beyond {limit:g} in a coordinate")
    return arr


_LIMITS: dict[str, tuple[int, int]] = {}


def _limits(topic: str) -> tuple[int, int]:
    """(burst, max_bytes) of a topic (messages/schema.yaml): the most messages a script may send on it in one
    call, and the largest one (the bus drops more, and bigger ones)."""
    lim = _LIMITS.get(topic)
    if lim is None:
        from gambol import codec

        try:
            spec = codec.topic(topic)
            lim = (max(int(spec.burst), 1), int(spec.max_bytes))
        except (KeyError, ValueError):
            lim = (1000, 65536)
        _LIMITS[topic] = lim
    return lim


# ------------------------------------------------------------------------------------------------------
# the per-controller context
# ------------------------------------------------------------------------------------------------------
class ScriptContext:
    """What one controller sees and sends. The host fills `state`, `events` and `actions` before each
    call and takes `outgoing` after it."""

    PENDING_TICKS = 3   # an attach/detach a script sent counts until a State this many ticks later denies it

    def __init__(self, name: str, character: str, mirror: ModelMirror, host_id: str = "scripts",
                 default_blend: float = 0.1, ik_gravity: bool = True, ik_rate: float = 3.0,
                 graph_nodes: frozenset[str] | None = None):
        self.name = name
        self.graph_nodes = graph_nodes   # the graph's node ids (None: not known): commands' targets are checked
        self.character = character
        self.mirror = mirror
        self.host_id = host_id
        self.default_blend = float(default_blend)
        self.ik_gravity = bool(ik_gravity)
        self.ik_rate = float(ik_rate)
        self.book = TargetBook(len(mirror.joint_names))
        self.state: dict[str, Any] = {}
        self.prev_time: float | None = None
        self.events: list[dict[str, Any]] = []        # events since the previous step
        self.actions: list[dict[str, Any]] = []       # actions since the previous step
        self.action_values: dict[str, float] = {}
        self.began: set[frozenset[str]] = set()       # body pairs whose contact began since the previous step
        self.outgoing: list[tuple[str, str, dict[str, Any]]] = []
        self.local_commands: list[dict[str, Any]] = []  # controller selection inside this host
        self.pending: dict[tuple[str, str], tuple[bool, int]] = {}   # (link body, obj) -> (attached?, tick)
        self.ik_targets: dict[str, tuple[np.ndarray, str]] = {}      # effector -> (target, site)
        self.last_ik: IKSolution | None = None
        self.phase = "step"                           # start | step | reload: what the host is calling
        self.prev_positions: dict[str, tuple[float, np.ndarray]] = {}   # getVelocity's last samples
        self.script_path = ""                         # the script file (set by the host): file:line of a call
        self.sent_now: dict[str, int] = {}            # messages per topic in this call (capped at the topic's burst)
        self.warned: set[tuple[str, str]] = set()     # (what, joint) a warning was given for (once each)
        self.skeleton = Skeleton(self)

    # ---- the host's side ---------------------------------------------------------------------------
    def begin(self, state: dict[str, Any]) -> None:
        if self.state:
            self.prev_time = float(self.state.get("time", 0.0))
        self.state = state
        tick = int(state.get("tick", 0))
        live = {(a.get("link", ""), a.get("obj", "")) for a in state.get("attachments") or ()}
        for key, (want, sent) in list(self.pending.items()):
            if (key in live) == want or tick - sent >= self.PENDING_TICKS:
                del self.pending[key]

    def end_step(self) -> None:
        self.events.clear()
        self.actions.clear()
        self.began.clear()
        self.sent_now.clear()

    def add_event(self, ev: dict[str, Any]) -> None:
        mine = self.mirror.character_id
        if mine:    # several characters: another character's events (its contacts, its impacts) are not ours
            who = (ev.get("data") or {}).get("character")
            if who and who != mine:
                return
        self.events.append(ev)
        if ev.get("event") == "contact_begin":
            data = ev.get("data") or {}
            self.began.add(frozenset((str(data.get("a", "")), str(data.get("b", "")))))

    def add_action(self, action: dict[str, Any]) -> None:
        self.actions.append(action)
        self.action_values[str(action.get("name", ""))] = float(action.get("value", 1.0))

    def send(self, topic: str, kind: str, **fields: Any) -> None:
        if topic != "log":   # (a log line is written by the host itself)
            n = self.sent_now.get(topic, 0) + 1
            self.sent_now[topic] = n
            limit, max_bytes = _limits(topic)
            if n > limit:     # more would be dropped by the bus (its queue, the topic's burst): an error, not a loss
                raise ScriptAPIError(f"{self.calling()}: more than {limit} messages on topic {topic!r} in one "
                                     f"{self.phase}() call (the topic's burst); the rest would be lost")
            import msgpack

            size = len(msgpack.packb(fields))
            if size > max_bytes - 1024:     # (room for the envelope: source, seq, stamp)
                raise ScriptAPIError(f"{self.calling()}: a message of {size} bytes, more than topic {topic!r} "
                                     f"carries ({max_bytes} bytes); it would be dropped")
        self.outgoing.append((topic, kind, fields))

    def warn(self, key: tuple[str, str], message: str) -> None:
        """A `warning` event (once per key for this controller) naming the script's file:line."""
        if key in self.warned:
            return
        self.warned.add(key)
        where = self.where()
        self.outgoing.append(("events", "Event", {"event": "warning", "t": self.now, "data": {
            "controller": self.name, "message": message + (f" at {where}" if where else ""), "where": where}}))

    @property
    def now(self) -> float:
        return float(self.state.get("time", 0.0))

    @property
    def tick(self) -> int:
        return int(self.state.get("tick", 0))

    def applied_targets(self) -> np.ndarray | None:
        t = self.state.get("target")
        if t is None or len(t) != len(self.mirror.joint_names):
            return None
        return np.asarray(t, dtype=float)

    # ---- names ---------------------------------------------------------------------------------------
    def joint(self, name: str, what: str = "") -> int:
        i = self.mirror.joint_index.get(name) if isinstance(name, str) else None
        if i is None:
            what = what or self.calling()
            _name(name, what, "joint name")
            raise _unknown(what, "joint", name, self.mirror.joint_names)
        return i

    def joints_matching(self, pattern: str | Iterable[str], what: str = "") -> np.ndarray:
        what = what or self.calling()
        if isinstance(pattern, str):
            pats = [pattern]
        elif isinstance(pattern, list | tuple | set | frozenset) and pattern:
            pats = [_name(p, what, "joint name or glob pattern") for p in pattern]
        else:
            raise ScriptAPIError(f"{what}: expected a joint name, a glob pattern ('right_*') or a list of them, got "
                                 f"{_short(pattern)} ({type(pattern).__name__})")
        idx = [i for i, n in enumerate(self.mirror.joint_names) if any(fnmatch.fnmatchcase(n, p) for p in pats)]
        if not idx:
            from gambol.suggest import did_you_mean

            hint = did_you_mean(pats[0], self.mirror.joint_names) if len(pats) == 1 else ""
            raise ScriptAPIError(f"{what}: no joint matches {pattern!r}{hint}; joints: "
                                 f"{', '.join(self.mirror.joint_names)}")
        return np.array(idx, dtype=int)

    @staticmethod
    def calling() -> str:
        """The API function the script called (for an error message): the outermost API frame of the calls in
        this module that lead here (the walk stops at the first frame outside it: a few frames, not the stack)."""
        import inspect

        frame = inspect.currentframe()
        f, name = frame.f_back if frame is not None else None, ""
        while f is not None and f.f_code.co_filename == __file__:
            name = _API_NAMES.get(f.f_code.co_name, name)
            f = f.f_back
        return name or "script API"

    def where(self) -> str:
        """file:line of the innermost frame in the script that is calling (empty if none is on the stack)."""
        import inspect

        frame = inspect.currentframe()
        f = frame.f_back if frame is not None else None
        while f is not None:
            if self.script_path and f.f_code.co_filename == self.script_path:
                return f"{self.script_path}:{f.f_lineno}"
            f = f.f_back
        return ""

    def attach_body(self, link: str, what: str = "link") -> str:
        """The body an attachment link names (aliases first, as the sim resolves them, then body roles such
        as `right_hand`). A name that is no body of the character is a ScriptAPIError here and now, not a
        message the simulation rejects later."""
        if not isinstance(link, str) or not link:
            raise ScriptAPIError(f"{what}: link must be a body name, got {_short(link)}")
        body = self.mirror.world.link_body(link)
        if body not in self.mirror.character_set:
            from gambol.suggest import did_you_mean

            cm = self.mirror.world
            aliases = sorted(cm.character_cfg.get("link_aliases") or {})
            hint = did_you_mean(link, [*self.mirror.character_bodies, *aliases, *cm.roles.body_roles()])
            raise ScriptAPIError(
                f"{what}: {link!r} is not a link of character {cm.source.name!r}{hint} (links: "
                f"{', '.join(self.mirror.character_bodies)}; aliases: {', '.join(aliases) or 'none'}; roles: "
                f"{', '.join(cm.roles.body_roles()) or 'none'})")
        return body

    def attach_check(self, link: str, obj: Any, what: str) -> tuple[str, str]:
        """(body, name to send) for attach/detach, with the object checked against the mirror model's
        welds (the same model the sim compiled): unknown objects fail in the script, at once."""
        body = self.attach_body(link, what)
        if not isinstance(obj, str) or not obj:
            raise ScriptAPIError(f"{what}: obj must be a body name, got {_short(obj)}")
        import mujoco

        from gambol.sim.attach import eq_name
        from gambol.suggest import did_you_mean

        if mujoco.mj_name2id(self.mirror.model, mujoco.mjtObj.mjOBJ_EQUALITY, eq_name(body, obj)) < 0:
            why = " (a link cannot be attached to itself)" if self.mirror.world.link_body(obj) == body else \
                did_you_mean(obj, self.mirror.prop_bodies)
            raise ScriptAPIError(f"{what}: {obj!r} cannot be attached to {link!r}{why} (attachable objects: "
                                 f"{', '.join(self.mirror.prop_bodies) or 'none'})")
        aliases = self.mirror.world.character_cfg.get("link_aliases") or {}
        # the sim resolves bodies and link_aliases itself; a role name it would not know goes as the body
        return body, (link if link == body or link in aliases else body)

    def body_set(self, who: Any, what: str) -> tuple[set[str] | None, set[int]]:
        """(body names or None for any body, geom ids) named by a skeleton, a body, a link alias or a geom."""
        if isinstance(who, Skeleton):
            return set(self.mirror.character_bodies), set()
        if not isinstance(who, str) or not who:
            raise ScriptAPIError(f"{what}: expected a body name, a geom name or skeleton, got {_short(who)}")
        if who in ("*", "any"):
            return None, set()
        m = self.mirror
        if who in m.others:         # another character's id: all its bodies (`isColliding(skeleton, "blue")`)
            return set(m.others[who]), set()
        if m.body_id(who) >= 0:
            return {who}, set()
        gid = m.geom_id(who)
        if gid >= 0:
            return set(), {gid}
        alias = m.world.link_body(who)
        if alias != who and m.body_id(alias) >= 0:
            return {alias}, set()
        raise _unknown(what, "body or geom", who, m.known_names(), "bodies")

    # ---- queries used by the API -----------------------------------------------------------------------
    def contacts(self) -> list[dict[str, Any]]:
        return list(self.state.get("contacts") or ())

    def body_pos(self, name: str) -> np.ndarray:
        return self.mirror.position(self.state, name)

    def position(self, name: Any, what: str) -> np.ndarray:
        """body_pos of a name a script gave: a name that is no string, or no body, site or geom, is a
        ScriptAPIError naming the call (with the closest names)."""
        _name(name, what, "body or site name")
        try:
            return self.mirror.position(self.state, name)
        except KeyError:
            raise _unknown(what, "body or site", name, self.mirror.known_names(), "bodies and sites") from None

    def supported(self) -> bool:
        """The character stands or lies on the ground (the world body: floor), or stands on a fixed part
        of the scene (a contact well below its centre of mass: a box, not a rim it grabs). A loose object
        such as a held ball never counts. (State.support counts any contact that pushes up, a held ball
        included, so it is not used here.)"""
        mine = self.mirror.character_set
        free = self.mirror.free_bodies
        com_z = float(np.asarray(self.state.get("com", (0, 0, 0)), dtype=float)[2])
        for c in self.state.get("contacts") or ():
            a, b = str(c.get("a")), str(c.get("b"))
            if (a in mine) == (b in mine):
                continue
            other = b if a in mine else a
            if other == WORLD_BODY:
                return True
            pos = c.get("pos") or (0.0, 0.0, com_z)
            if other not in free and float(pos[2]) < com_z - 0.3:
                return True
        return False


# ------------------------------------------------------------------------------------------------------
# the skeleton
# ------------------------------------------------------------------------------------------------------
@with_twins
class Skeleton:
    """The character a controller drives (the paper's ``skeleton`` global)."""

    def __init__(self, ctx: ScriptContext):
        self._ctx = ctx

    def __repr__(self) -> str:
        return f"<skeleton {self._ctx.character}>"

    @property
    def name(self) -> str:
        """The character's name (e.g. humanoid)."""
        return self._ctx.character

    @property
    def joints(self) -> list[str]:
        """Names of the actuated joints."""
        return list(self._ctx.mirror.joint_names)

    @property
    def bodies(self) -> list[str]:
        """Names of the character's bodies (links)."""
        return list(self._ctx.mirror.character_bodies)

    # ---- poses -----------------------------------------------------------------------------------------
    @twin("setTargetPose")
    def set_target_pose(self, name: str, blend: float | None = None, gain: float | None = None) -> None:
        """Make the named pose (from the character's pose library) the target of every joint it lists.

        blend: seconds to ramp from the current targets (default: the pose file's blend, else the host's
        default_blend). gain: ks_pose (default: the pose file's pose_gain)."""
        ctx = self._ctx
        poses = ctx.mirror.world.poses
        if not isinstance(name, str) or name not in poses:
            _name(name, "setTargetPose", "pose name")
            raise _unknown("setTargetPose", "pose", name, poses.names())
        pose = poses.get(name)
        idx = np.array([ctx.joint(j) for j in pose.joints], dtype=int)
        if gain is None:
            pg = float(pose.pose_gain)
        else:
            pg = float(_number(gain, "setTargetPose gain", 0.0, MAX_POSE_GAIN))
        if blend is not None:
            _blend(blend, "setTargetPose")
        m = ctx.mirror
        ks_j = np.where(np.isnan(pose.ks), m.ks_joint[idx], pose.ks)
        kd_j = np.where(np.isnan(pose.kd), m.kd_joint[idx], pose.kd)
        kd = np.array([m.final_kd(int(i), float(k), pg) for i, k in zip(idx, kd_j, strict=True)])
        b = pose.blend if blend is None else blend
        b = ctx.default_blend if b is None else float(b)
        ctx.book.set(idx, pose.q_rad, ks_j * pg, kd, ctx.now, b, ctx.applied_targets())
        ctx.book.name_pose(name, ctx.now)
        for eff in [e for e, (_t, _s) in ctx.ik_targets.items()]:
            _site, chain = m.world.effector(eff)
            if set(chain) & set(pose.joints):
                del ctx.ik_targets[eff]

    @twin("getPoseNames")
    def get_pose_names(self) -> list[str]:
        """Names of the poses in the character's library."""
        return self._ctx.mirror.world.poses.names()

    @twin("getPoseAngles")
    def get_pose_angles(self, name: str, degrees: bool = False) -> dict[str, float]:
        """{joint: angle} of a pose in the library (radians, or degrees)."""
        poses = self._ctx.mirror.world.poses
        if not isinstance(name, str) or name not in poses:
            _name(name, "getPoseAngles", "pose name")
            raise _unknown("getPoseAngles", "pose", name, poses.names())
        angles = poses.get(name).as_dict()
        return {j: math.degrees(v) for j, v in angles.items()} if degrees else angles

    @twin("getTargetPose")
    def get_target_pose(self) -> str:
        """Name of the pose last set by this controller ('' if none)."""
        return self._ctx.book.pose

    @twin("releaseJoints")
    def release_joints(self, joints: str | Iterable[str] | None = None) -> None:
        """Stop driving joints (glob patterns; default: all) so the layers below take them back."""
        ctx = self._ctx
        idx = None if joints is None else ctx.joints_matching(joints, "releaseJoints")
        ctx.book.release(idx)

    # ---- IK --------------------------------------------------------------------------------------------
    @twin("setIKTarget")
    def set_ik_target(self, position: Any, effector: str = "RightHand", chain: list[str] | None = None,
                      blend: float = 0.0, gravity: bool | None = None) -> float:
        """Solve IK so the effector (a link like RightHand, an effector from character.yaml, or a site)
        reaches `position`, from the current pose, and make the solution the target of the chain's joints.

        gravity: add the torques that hold the chain against gravity (and the weight of attached objects)
        while the character is supported (default: the host's ik_gravity). Returns the remaining distance
        (m) of the solution in the host's model: > 0 when the target is out of reach (the chain ends
        stretched toward it)."""
        ctx = self._ctx
        target = _vec3(position, "setIKTarget position")
        _name(effector, "setIKTarget effector", "effector name")
        if isinstance(chain, str):
            chain = [chain]          # one joint
        if chain is not None:
            if not isinstance(chain, list | tuple) or not chain:
                raise ScriptAPIError(f"setIKTarget: chain must be a non-empty list of joint names, got "
                                     f"{_short(chain)}")
            chain = [self._ctx.mirror.joint_names[ctx.joint(j, "setIKTarget chain")] for j in chain]
        blend = _blend(blend, "setIKTarget")
        try:
            sol = ctx.mirror.solve_ik(ctx.state, effector, target, chain=chain)
        except KeyError as exc:
            raise _effector_error(ctx, "setIKTarget", effector, exc) from None
        idx = np.array([ctx.joint(j) for j in sol.chain], dtype=int)
        q = np.array([sol.angles[j] for j in sol.chain])
        book, m = ctx.book, ctx.mirror
        if ctx.ik_rate > 0:
            # move the targets toward the solution at most ik_rate rad/s: a reach, not a jerk
            applied = ctx.applied_targets()
            now_q = book.values(ctx.now)[idx]
            if applied is not None:
                now_q = np.where(book.driven[idx], now_q, applied[idx])
            dt = ctx.now - ctx.prev_time if ctx.prev_time is not None else 0.0
            step = ctx.ik_rate * max(dt, 1e-3)
            q = now_q + np.clip(q - now_q, -step, step)
        ks = np.where(book.driven[idx], book.ks[idx], m.ks_joint[idx])
        kd = np.where(book.driven[idx], book.kd[idx], m.kd_joint[idx])
        tau = None
        use_gravity = ctx.ik_gravity if gravity is None else bool(gravity)
        if use_gravity and ctx.supported():
            loads = []
            for a in ctx.state.get("attachments") or ():
                loads.append((str(a.get("link", "")), str(a.get("obj", ""))))
            scale = float((ctx.state.get("modifiers") or {}).get("gravity", {}).get("scale", 1.0))
            tau = m.gravity_torques(ctx.state, sol.chain, sol.angles, scale, loads)
        book.set(idx, q, ks, kd, ctx.now, blend, ctx.applied_targets(), tau)
        ctx.ik_targets[effector] = (target, sol.site)
        ctx.last_ik = sol
        return float(sol.error)

    @twin("getIKError")
    def get_ik_error(self, effector: str = "RightHand") -> float:
        """Distance (m) in the live simulation from the effector to its last IK target (nan: no target)."""
        ctx = self._ctx
        entry = ctx.ik_targets.get(effector) if isinstance(effector, str) else None
        if entry is None:
            _name(effector, "getIKError", "effector name")
            try:                 # a name that is no effector is an error; a known one without a target: nan
                ctx.mirror.world.effector(effector)
            except KeyError as exc:
                raise _effector_error(ctx, "getIKError", effector, exc) from None
            return math.nan
        target, site = entry
        return norm(ctx.mirror.position(ctx.state, site) - target)

    # ---- attachments -----------------------------------------------------------------------------------
    @twin("attachLink")
    def attach_link(self, link: str, obj: str) -> None:
        """Attach the object to the link with a dynamic weld at their current relative pose (palming a
        ball): the object then moves with the link through the physics, its weight loads the link."""
        ctx = self._ctx
        body, name = ctx.attach_check(link, obj, "attachLink")
        ctx.send("attach", "Attach", op="attach", link=name, obj=str(obj))
        ctx.pending[(body, str(obj))] = (True, ctx.tick)

    @twin("detachLink")
    def detach_link(self, link: str, obj: str) -> None:
        """Switch the attachment off; the object keeps the velocity it has."""
        ctx = self._ctx
        body, name = ctx.attach_check(link, obj, "detachLink")
        ctx.send("attach", "Attach", op="detach", link=name, obj=str(obj))
        ctx.pending[(body, str(obj))] = (False, ctx.tick)

    @twin("isLinkAttached")
    def is_link_attached(self, link: str, obj: str) -> bool:
        """True if the object is attached to the link (as the simulation reports it, or as this controller
        asked for it in the last few ticks)."""
        ctx = self._ctx
        key = (ctx.attach_check(link, obj, "isLinkAttached")[0], str(obj))
        if key in ctx.pending:
            return ctx.pending[key][0]
        return any((a.get("link"), a.get("obj")) == key for a in ctx.state.get("attachments") or ())

    @twin("getAttachments")
    def get_attachments(self) -> list[tuple[str, str]]:
        """(link body, object) of every active attachment."""
        return [(str(a.get("link")), str(a.get("obj"))) for a in self._ctx.state.get("attachments") or ()]

    # ---- joints and gains ------------------------------------------------------------------------------
    @twin("getJointAngle")
    def get_joint_angle(self, name: str, degrees: bool = False) -> float:
        """Current angle of a joint (radians, or degrees)."""
        ctx = self._ctx
        v = float(np.asarray(ctx.state.get("q"), dtype=float)[ctx.joint(name, "getJointAngle")])
        return math.degrees(v) if degrees else v

    @twin("getJointAngles")
    def get_joint_angles(self, degrees: bool = False) -> dict[str, float]:
        """{joint: current angle} for every joint (radians, or degrees)."""
        q = np.asarray(self._ctx.state.get("q"), dtype=float)
        f = math.degrees if degrees else float
        return {n: f(float(v)) for n, v in zip(self._ctx.mirror.joint_names, q, strict=False)}

    @twin("getJointVelocity")
    def get_joint_velocity(self, name: str) -> float:
        """Current angular velocity of a joint (rad/s)."""
        ctx = self._ctx
        return float(np.asarray(ctx.state.get("dq"), dtype=float)[ctx.joint(name, "getJointVelocity")])

    @twin("getJointTarget")
    def get_joint_target(self, name: str, degrees: bool = False) -> float:
        """The target the simulation applies to a joint now (whichever layer drives it)."""
        ctx = self._ctx
        t = ctx.applied_targets()
        if t is None:
            raise ScriptAPIError("getJointTarget: the state carries no targets")
        v = float(t[ctx.joint(name, "getJointTarget")])
        return math.degrees(v) if degrees else v

    @twin("setJointAngle")
    def set_joint_angle(self, name: str, angle: float, degrees: bool = False, blend: float = 0.0) -> None:
        """Set the target angle of one joint (radians, or degrees)."""
        _name(name, "setJointAngle", "joint name")
        self.set_joint_angles({name: angle}, degrees=degrees, blend=blend)

    @twin("setJointAngles")
    def set_joint_angles(self, angles: dict[str, float], degrees: bool = False, blend: float = 0.0) -> None:
        """Set target angles {joint: angle} (radians, or degrees); other joints keep their targets."""
        ctx = self._ctx
        what = ctx.calling()
        if not isinstance(angles, dict) or not angles:
            raise ScriptAPIError(f"{what}: expected {{joint: angle}}, got {_short(angles)}")
        idx = np.array([ctx.joint(j, what) for j in angles], dtype=int)
        q = np.array([_checked_angle(v, j, what) for j, v in angles.items()])
        blend = _blend(blend, what)
        if degrees:
            q = np.radians(q)
        m, book = ctx.mirror, ctx.book
        raw = q
        q = np.clip(q, m.lo[idx], m.hi[idx])
        if (q != raw).any():   # (NaN cannot be here: the angles were checked finite)
            _warn_clamped(ctx, what, idx, raw, degrees)
        ks = np.where(book.driven[idx], book.ks[idx], m.ks_joint[idx])
        kd = np.where(book.driven[idx], book.kd[idx], m.kd_joint[idx])
        book.set(idx, q, ks, kd, ctx.now, blend, ctx.applied_targets())

    @twin("setJointOffsets")
    def set_joint_offsets(self, offsets: dict[str, float], degrees: bool = False) -> None:
        """Add {joint: angle} on top of this controller's targets (poses, blends and IK go on underneath):
        what a feedback loop should use, so its corrections never pile up. A joint this controller does not
        drive yet is taken at the target it has now. clearJointOffsets() removes them."""
        ctx = self._ctx
        if not isinstance(offsets, dict):
            raise ScriptAPIError(f"setJointOffsets: expected {{joint: angle}}, got {_short(offsets)}")
        idx = np.array([ctx.joint(j, "setJointOffsets") for j in offsets], dtype=int)
        d = np.array([_checked_angle(v, j, "setJointOffsets", "offset") for j, v in offsets.items()], dtype=float)
        if degrees:
            d = np.radians(d)
        book, m = ctx.book, ctx.mirror
        # an offset wider than the joint's whole range cannot mean anything, and on top of the target it leaves
        # the range the sim takes (every target of the layer refused): an error here, at the call
        span = m.hi[idx] - m.lo[idx]
        over = np.nonzero(np.abs(d) > span + 1e-9)[0]
        if len(over):
            k = int(over[0])
            j, unit = int(idx[k]), ("deg" if degrees else "rad")
            conv = math.degrees if degrees else float
            raise ScriptAPIError(
                f"setJointOffsets: offset {list(offsets.values())[k]!r} {unit} for {m.joint_names[j]!r} is outside "
                f"what its range [{conv(m.lo[j]):.4g}, {conv(m.hi[j]):.4g}] {unit} allows (at most "
                f"+-{conv(span[k]):.4g} {unit})")
        fresh = idx[~book.driven[idx]]
        if len(fresh):
            applied = ctx.applied_targets()
            base = applied[fresh] if applied is not None else np.asarray(ctx.state.get("q"), dtype=float)[fresh]
            book.set(fresh, base, m.ks_joint[fresh], m.kd_joint[fresh], ctx.now, 0.0, None)
        book.offset[idx] = d

    @twin("clearJointOffsets")
    def clear_joint_offsets(self, joints: str | Iterable[str] | None = None) -> None:
        """Remove joint offsets (glob patterns; default: all)."""
        ctx = self._ctx
        idx = np.arange(len(ctx.mirror.joint_names)) if joints is None else \
            ctx.joints_matching(joints, "clearJointOffsets")
        ctx.book.offset[idx] = 0.0

    @twin("setGain")
    def set_gain(self, joints: str | Iterable[str], ks: float | None = None, kd: float | None = None) -> None:
        """Override ks_joint (N m/rad) and/or kd (N m s/rad) of joints (glob patterns like 'right_*') for
        this controller's targets; None leaves that gain alone. Use resetGains() to go back."""
        ctx = self._ctx
        idx = ctx.joints_matching(joints, "setGain")
        for what, v, top, unit in (("ks", ks, MAX_KS, "N m/rad"), ("kd", kd, MAX_KD, "N m s/rad")):
            if v is not None:
                _number(v, f"setGain {what}", 0.0, top, unit)
        if ks is not None:
            ctx.book.ks_override[idx] = float(ks)
        if kd is not None:
            ctx.book.kd_override[idx] = float(kd)

    @twin("getGain")
    def get_gain(self, joint: str) -> tuple[float, float]:
        """(ks, kd) this controller sends for a joint (its pose's gains, overrides, times the pose gain)."""
        ctx = self._ctx
        i = ctx.joint(joint, "getGain")
        b = ctx.book
        ks = b.ks[i] if b.driven[i] else ctx.mirror.ks_joint[i]
        kd = b.kd[i] if b.driven[i] else ctx.mirror.kd_joint[i]
        ks = ks if np.isnan(b.ks_override[i]) else b.ks_override[i]
        kd = kd if np.isnan(b.kd_override[i]) else b.kd_override[i]
        return float(ks) * b.gain_scale, float(kd)

    @twin("setPoseGain")
    def set_pose_gain(self, scale: float) -> None:
        """Scale the stiffness of all this controller's targets (ks_pose of paper eq. 3; 1 = as posed)."""
        s = float(_number(scale, "setPoseGain", 0.0, MAX_POSE_GAIN))
        self._ctx.book.gain_scale = s

    @twin("resetGains")
    def reset_gains(self) -> None:
        """Drop every setGain override and the pose gain scale."""
        b = self._ctx.book
        b.ks_override[:] = np.nan
        b.kd_override[:] = np.nan
        b.gain_scale = 1.0

    # ---- sensors ----------------------------------------------------------------------------------------
    @twin("getLinkPosition")
    def get_link_position(self, link: str) -> np.ndarray:
        """World position [x, y, z] of a link (body) of the character, or of one of its sites."""
        return self._ctx.position(link, "getLinkPosition")

    @twin("getLinkOrientation")
    def get_link_orientation(self, link: str) -> np.ndarray:
        """World orientation of a link as a quaternion [w, x, y, z]."""
        ctx = self._ctx
        names = list(ctx.state.get("body_names") or ())
        _name(link, "getLinkOrientation", "link name")
        body = link if link in names else ctx.mirror.world.link_body(link)
        if body not in names:
            raise _unknown("getLinkOrientation", "link", link, names or ctx.mirror.character_bodies, "bodies")
        i = names.index(body)
        return np.asarray(ctx.state["body_quat"], dtype=float)[4 * i:4 * i + 4].copy()

    @twin("getLimbPositions")
    def get_limb_positions(self) -> dict[str, np.ndarray]:
        """{link: [x, y, z]} for every body of the character (the paper's limb locations)."""
        ctx = self._ctx
        return {b: ctx.body_pos(b) for b in ctx.mirror.character_bodies}

    @twin("getCOM")
    def get_com(self) -> np.ndarray:
        """Centre of mass of the character [x, y, z]."""
        return np.asarray(self._ctx.state.get("com"), dtype=float).copy()

    @twin("getCOMVelocity")
    def get_com_velocity(self) -> np.ndarray:
        """Velocity of the centre of mass [vx, vy, vz] (m/s)."""
        return np.asarray(self._ctx.state.get("com_vel"), dtype=float).copy()

    @twin("getRootHeight")
    def get_root_height(self) -> float:
        """Height of the root (pelvis) above z = 0 (m)."""
        return float(self._ctx.body_pos(self._ctx.mirror.root)[2])

    @twin("getStandingHeight")
    def get_standing_height(self) -> float:
        """Root height when standing (m), as the simulation reports it."""
        return float(self._ctx.state.get("standing_height") or self._ctx.mirror.world.standing_height)

    @twin("hasFallen")
    def has_fallen(self) -> bool:
        """True while the root is below 60 % of the standing height (the `fall` criterion)."""
        return self.get_root_height() < 0.6 * self.get_standing_height()

    @twin("getSupportPolygon")
    def get_support_polygon(self) -> np.ndarray:
        """Support polygon in the ground plane, an (n, 2) array of x, y vertices (empty in the air)."""
        return np.asarray(self._ctx.state.get("support", ()), dtype=float).reshape(-1, 2).copy()

    @twin("isOnGround")
    def is_on_ground(self) -> bool:
        """True if the character stands or lies on the ground, or stands on a fixed part of the scene
        (not when it only holds on to something above, like a rim, or touches a loose object)."""
        return self._ctx.supported()

    @twin("isTouching")
    def is_touching(self, link: str, other: str = "*") -> bool:
        """True if a link of the character is in contact with `other` (a body name, '*' = anything)."""
        return is_colliding_impl(self._ctx, link, other)

    @twin("getImpacts")
    def get_impacts(self, min_force: float = 0.0) -> list[dict[str, Any]]:
        """Contacts of the character with other objects or characters (not the ground): a list of
        {link, by, force (N), pos}, strongest first."""
        ctx = self._ctx
        min_force = _number(min_force, "getImpacts min_force", 0.0)
        mine = ctx.mirror.character_set
        out = []
        for c in ctx.contacts():
            a, b = str(c.get("a")), str(c.get("b"))
            if (a in mine) == (b in mine):
                continue
            link, other = (a, b) if a in mine else (b, a)
            if other == WORLD_BODY:
                continue
            f = float(c.get("force", 0.0))
            if f >= min_force:
                out.append({"link": link, "by": other, "force": f, "pos": list(c.get("pos", ()))})
        out.sort(key=lambda e: -e["force"])
        return out

    @twin("impactedBy")
    def impacted_by(self, min_force: float = 1.0) -> list[dict[str, Any]]:
        """Impacts that began since the previous step (the sim's `impact` events, docs/multi.md): who hit which
        body, with what force and impulse: [{body, by, by_character, force (N), impulse (N s), pos, t}],
        strongest first. `by_character` is "" for an object of the scene."""
        min_force = _number(min_force, "impactedBy min_force", 0.0)
        out = []
        events = self._ctx.events
        if not any(ev.get("event") == "impact" for ev in events):
            # a scene with one character reports no `impact` events: a contact that began between the character
            # and a scene object is one (force from contact_begin; the impulse is not known then: None)
            mine = self._ctx.mirror.character_set
            for ev in events:
                d = ev.get("data") or {}
                a, b = str(d.get("a", "")), str(d.get("b", ""))
                if ev.get("event") != "contact_begin" or (a in mine) == (b in mine) or WORLD_BODY in (a, b):
                    continue
                own, other = (a, b) if a in mine else (b, a)
                if float(d.get("force", 0.0)) >= min_force:
                    out.append({"body": own, "by": other, "by_character": "", "force": float(d.get("force", 0.0)),
                                "impulse": None, "pos": list(d.get("pos") or ()), "t": float(ev.get("t", 0.0))})
        for ev in events:
            if ev.get("event") != "impact":
                continue
            d = ev.get("data") or {}
            if float(d.get("force", 0.0)) >= min_force:
                out.append({"body": d.get("body", ""), "by": d.get("by", ""), "by_character": d.get("by_character", ""),
                            "force": float(d.get("force", 0.0)), "impulse": float(d.get("impulse", 0.0)),
                            "pos": list(d.get("pos") or ()), "t": float(ev.get("t", 0.0))})
        out.sort(key=lambda e: -e["force"])
        return out

    @twin("isImpacted")
    def is_impacted(self, by: str | None = None, min_force: float = 1.0) -> bool:
        """True if another object or character (`by`: a body name, default any) pushes on the character
        with at least `min_force` newtons."""
        if by is not None:
            self._ctx.body_set(by, "isImpacted by")
        return any(by is None or e["by"] == by for e in self.get_impacts(min_force))

    @twin("getImpactForce")
    def get_impact_force(self, by: str | None = None) -> float:
        """Total normal force (N) other objects (or `by`) exert on the character now."""
        if by is not None:
            self._ctx.body_set(by, "getImpactForce by")
        return float(sum(e["force"] for e in self.get_impacts() if by is None or e["by"] == by))

    @twin("getFacing")
    def get_facing(self) -> np.ndarray:
        """Unit vector of the root's forward axis (character.yaml `roles: forward`, default +x) projected on
        the ground, [x, y, 0]."""
        qw, qx, qy, qz = self.get_link_orientation(self._ctx.mirror.root)
        axis = self._ctx.mirror.world.roles.forward
        k = int(np.argmax(np.abs(axis)))
        sign = float(axis[k])
        if k == 0:
            fwd = np.array([1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy + qw * qz), 0.0])
        elif k == 1:
            fwd = np.array([2 * (qx * qy - qw * qz), 1 - 2 * (qx * qx + qz * qz), 0.0])
        else:
            fwd = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 0.0])
        fwd = fwd * sign
        n = norm(fwd)
        return fwd / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


# ------------------------------------------------------------------------------------------------------
# module functions
# ------------------------------------------------------------------------------------------------------
def _effector_error(ctx: ScriptContext, what: str, name: str, exc: KeyError) -> ScriptAPIError:
    """The world's 'unknown effector' (or chain) error for a script, with the closest names."""
    from gambol.suggest import did_you_mean

    text = str(exc.args[0]) if exc.args else str(exc)
    w = ctx.mirror.world
    known = [*(w.character_cfg.get("effectors") or {}), *w.roles.body_roles(), *ctx.mirror.character_bodies,
             *(w.character_cfg.get("link_aliases") or {})]
    hint = did_you_mean(name, known) if text.startswith("unknown effector") else ""
    if hint:
        text = text.replace(f"unknown effector {name!r}", f"unknown effector {name!r}{hint}", 1)
    return ScriptAPIError(f"{what}: {text}")


def _checked_angle(value: Any, joint: str, what: str, kind: str = "angle") -> float:
    """An angle (or offset) a script gave for a joint: a number, finite."""
    if type(value) is float and -math.inf < value < math.inf:   # the common case, cheap (NaN fails it)
        return value
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ScriptAPIError(f"{what}: the {kind} for {joint!r} must be a number, got {_short(value)} "
                             f"({type(value).__name__})")
    v = float(value)
    if not math.isfinite(v):
        raise ScriptAPIError(f"{what}: {kind}s must be finite, got {v!r} for {joint!r}")
    return v


def _warn_clamped(ctx: ScriptContext, what: str, idx: np.ndarray, raw: np.ndarray, degrees: bool) -> None:
    """A target outside the joint's range is held at its limit (as before); the script is told once per joint,
    with a hint when the value reads as degrees given as radians."""
    m = ctx.mirror
    for k, j in enumerate(idx.tolist()):
        v, lo, hi = float(raw[k]), float(m.lo[j]), float(m.hi[j])
        if lo <= v <= hi:
            continue
        name = m.joint_names[j]
        unit, conv = ("deg", math.degrees) if degrees else ("rad", float)
        given = math.degrees(v) if degrees else v
        hint = ""
        if not degrees and lo <= math.radians(v) <= hi and abs(v) > 2 * math.pi:
            hint = f" (degrees? pass degrees=True: {v:g} deg is inside the range)"
        ctx.warn((what, name), f"{what}: {given:g} {unit} for {name!r} is outside its range "
                              f"[{conv(lo):.4g}, {conv(hi):.4g}] {unit}: held at the limit{hint}")


def is_colliding_impl(ctx: ScriptContext, a: Any, b: Any) -> bool:
    bodies_a, geoms_a = ctx.body_set(a, "isColliding")
    bodies_b, geoms_b = ctx.body_set(b, "isColliding")
    if not geoms_a and not geoms_b:
        def hit(x: str, y: str) -> bool:
            return ((bodies_a is None or x in bodies_a) and (bodies_b is None or y in bodies_b)) or \
                ((bodies_a is None or y in bodies_a) and (bodies_b is None or x in bodies_b))

        for c in ctx.contacts():
            if hit(str(c.get("a")), str(c.get("b"))):
                return True
        for pair in ctx.began:      # a contact that began (and maybe ended) since the previous step
            x, *rest = tuple(pair)
            y = rest[0] if rest else x
            if hit(x, y):
                return True
        return False
    m = ctx.mirror
    model = m.model

    def geoms_of(bodies: set[str] | None, geoms: set[int]) -> set[int] | None:
        if bodies is None:
            return None
        ids = {m.body_id(n) for n in bodies}
        return set(geoms) | {g for g in range(model.ngeom) if int(model.geom_bodyid[g]) in ids}

    ga, gb = geoms_of(bodies_a, geoms_a), geoms_of(bodies_b, geoms_b)
    def inside(g: int, group: set[int] | None) -> bool:
        return group is None or g in group

    for g1, g2 in m.geom_contacts(ctx.state):
        if (inside(g1, ga) and inside(g2, gb)) or (inside(g2, ga) and inside(g1, gb)):
            return True
    return False


class _Functions:
    """Module-level API functions bound to one controller's context (see build_namespace)."""

    def __init__(self, ctx: ScriptContext):
        self._ctx = ctx

    # ---- world queries ---------------------------------------------------------------------------------
    @twin("getPosition")
    def get_position(self, name: str) -> np.ndarray:
        """World position [x, y, z] of any body or site, of the character or the scene (e.g. "Rim")."""
        return self._ctx.position(name, "getPosition")

    @twin("getVelocity")
    def get_velocity(self, name: str) -> np.ndarray:
        """Linear velocity [vx, vy, vz] of a body: its displacement since this function last looked at it,
        over the time between (zeros the first time)."""
        ctx = self._ctx
        p = ctx.position(name, "getVelocity")
        last = ctx.prev_positions.get(name)
        ctx.prev_positions[name] = (ctx.now, p)
        if last is None or ctx.now <= last[0]:
            return np.zeros(3)
        return (p - last[1]) / (ctx.now - last[0])

    @twin("isColliding")
    def is_colliding(self, a: Any, b: Any) -> bool:
        """True if a and b touch now (or began touching since the previous step). Each may be a body
        name, a geom name or `skeleton` (any body of the character); '*' means anything."""
        return is_colliding_impl(self._ctx, a, b)

    @twin("getContacts")
    def get_contacts(self, name: Any = "*") -> list[dict[str, Any]]:
        """Active contacts {a, b, force (N), pos} involving `name` (a body or skeleton; '*' = all)."""
        ctx = self._ctx
        bodies, _ = ctx.body_set(name, "getContacts")
        return [dict(c) for c in ctx.contacts()
                if bodies is None or str(c.get("a")) in bodies or str(c.get("b")) in bodies]

    @twin("isPresent")
    def is_present(self, name: str, within: float | None = None, of: Any = None) -> bool:
        """True if the scene has a body called `name` and, with `within` (m), it is that close to `of`
        (a body name, default the character's root)."""
        ctx = self._ctx
        _name(name, "isPresent", "body name")
        if within is not None:
            within = _number(within, "isPresent within", 0.0, unit="m")
        ref = ctx.mirror.root if of is None or isinstance(of, Skeleton) else _name(of, "isPresent of", "body name")
        if name not in (ctx.state.get("body_names") or ()):
            return False
        if within is None:
            return True
        return norm(ctx.body_pos(name) - ctx.position(ref, "isPresent of")) <= within

    @twin("getNearbyObjects")
    def get_nearby_objects(self, radius: float = 1.0, of: Any = None) -> list[str]:
        """Scene bodies (not the character) whose origin is within `radius` m of `of` (default: any
        body of the character), nearest first."""
        ctx = self._ctx
        radius = _number(radius, "getNearbyObjects radius", 0.0, unit="m")
        mine = ctx.mirror.character_set
        if of is None or isinstance(of, Skeleton):
            refs = [ctx.body_pos(b) for b in ctx.mirror.character_bodies]
        else:
            refs = [ctx.position(of, "getNearbyObjects of")]
        out = []
        for n in ctx.state.get("body_names") or ():
            if n in mine:
                continue
            p = ctx.body_pos(n)
            d = min(norm(p - r) for r in refs)
            if d <= radius:
                out.append((d, n))
        return [n for _d, n in sorted(out)]

    @twin("getDistance")
    def get_distance(self, a: str, b: str) -> float:
        """Distance (m) between two bodies or sites."""
        return norm(self._ctx.position(a, "getDistance") - self._ctx.position(b, "getDistance"))

    # ---- time, input, events ---------------------------------------------------------------------------
    @twin("getTime")
    def get_time(self) -> float:
        """Simulation time (s)."""
        return self._ctx.now

    @twin("getTimeStep")
    def get_time_step(self) -> float:
        """Simulated seconds since the previous step (0 on the first)."""
        ctx = self._ctx
        return 0.0 if ctx.prev_time is None else ctx.now - ctx.prev_time

    @twin("getAction")
    def get_action(self, name: str) -> float:
        """Latest value of an input action (1/0 for buttons, [-1, 1] for axes; 0 if never seen)."""
        _name(name, "getAction", "action name")
        return float(self._ctx.action_values.get(name, 0.0))

    @twin("wasActionPressed")
    def was_action_pressed(self, name: str) -> bool:
        """True if the action arrived with a value >= 0.5 since the previous step."""
        _name(name, "wasActionPressed", "action name")
        return any(a.get("name") == name and float(a.get("value", 1.0)) >= 0.5 for a in self._ctx.actions)

    @twin("getActions")
    def get_actions(self) -> list[dict[str, Any]]:
        """Actions {name, value, args} that arrived since the previous step."""
        return [{"name": a.get("name"), "value": a.get("value"), "args": dict(a.get("args") or {})}
                for a in self._ctx.actions]

    @twin("getEvents")
    def get_events(self, kind: str | None = None) -> list[dict[str, Any]]:
        """Events {kind, t, ...} (contacts, sensors, score, pose, ...) since the previous step."""
        if kind is not None:
            _name(kind, "getEvents", "event kind")
        out = []
        for e in self._ctx.events:
            if kind is None or e.get("event") == kind:
                out.append({"kind": e.get("event"), "t": e.get("t"), "source": e.get("source", ""),
                            **(e.get("data") or {})})
        return out

    @twin("emitEvent")
    def emit_event(self, kind: str, **data: Any) -> None:
        """Publish an event of your own (it lands in the run report). Its data: numbers, strings, bools, None,
        lists, dicts and numpy arrays (anything else is a ScriptAPIError naming the field); `controller` is
        set to this controller's name."""
        ctx = self._ctx
        kind = _name(kind, "emitEvent", "event kind")
        if kind in RESERVED_EVENTS:
            raise ScriptAPIError(f"emitEvent: kind {kind!r} is the host's own (controller starts, stops and "
                                 f"faults: what the run's failed_controllers are made of); use another kind")
        if "controller" in data:
            raise ScriptAPIError(f"emitEvent: 'controller' is set by the host (to {ctx.name!r}); name the field "
                                 "otherwise")
        ctx.send("events", "Event", event=kind, t=ctx.now,
                 data={"controller": ctx.name, **_plain(data, "emitEvent")})

    # ---- physics modifiers (paper section 4) ----------------------------------------------------------
    @twin("setPlanar")
    def set_planar(self, on: bool = True, ramp: float | None = None, normal: Any = None) -> None:
        """Constrain the character to its sagittal plane (2D) or release it (3D)."""
        if not isinstance(on, bool | np.bool_) and on not in (0, 1):
            raise ScriptAPIError(f"setPlanar: on must be True or False, got {_short(on)} ({type(on).__name__})")
        args: dict[str, Any] = {"on": bool(on)}
        if ramp is not None:
            args["ramp"] = _number(ramp, "setPlanar ramp", 0.0, MAX_BLEND_S, "s")
        if normal is not None:
            args["normal"] = [float(v) for v in _vec3(normal, "setPlanar normal")]
        self._physics("planar", "", args)

    @twin("cutForces")
    def cut_forces(self, body: str = "Pelvis", duration: float = 0.3, **args: Any) -> None:
        """Eliminate the forces that impact a body (default the root) for `duration` s (figure 3)."""
        self._physics("cut_forces", self._body(body, "cutForces"),
                      {"duration": _duration(duration, "cutForces"), **args})

    @twin("swapGeometry")
    def swap_geometry(self, variant: str = "ski", blend: float | None = None) -> None:
        """Change the collision geometry: 'ski' (long feet) or 'normal' (figure 4)."""
        args: dict[str, Any] = {"variant": _name(variant, "swapGeometry", "variant ('ski' or 'normal')")}
        if blend is not None:
            args["blend"] = _blend(blend, "swapGeometry")
        self._physics("geometry", "", args)

    @twin("setGravity")
    def set_gravity(self, scale: float) -> None:
        """Scale gravity (1 = normal, 0.5 = half); applies to the whole scene."""
        self._physics("gravity", "", {"scale": _number(scale, "setGravity", -10.0, 10.0)})

    @twin("scaleMass")
    def scale_mass(self, body: str, scale: float) -> None:
        """Scale the mass (and inertia) of a body."""
        self._physics("mass_scale", self._body(body, "scaleMass"), {"scale": _number(scale, "scaleMass scale")})

    @twin("scaleAxis")
    def scale_axis(self, body: str, axes: str, scale: float = 0.0, **args: Any) -> None:
        """Reduce (0..1) the accelerations of a body along some axes ('xyz' letters), e.g. sideways."""
        self._physics("axis_scale", self._body(body, "scaleAxis"),
                      {"axes": axes, "scale": _number(scale, "scaleAxis scale"), **args})

    @twin("push")
    def push(self, body: str, force: Any, duration: float = 0.2) -> None:
        """Push a body with a world-frame force [fx, fy, fz] (N) for `duration` s."""
        f = _vec3(force, "push force")
        if norm(f) > MAX_PUSH_N:
            raise ScriptAPIError(f"push: force {_short(force)} is {norm(f):.4g} N, more than {MAX_PUSH_N:g} N")
        self._physics("push", self._body(body, "push"),
                      {"force": [float(v) for v in f], "duration": _duration(duration, "push")})

    @twin("resetPhysics")
    def reset_physics(self) -> None:
        """Switch every physics modifier off (3D, normal feet, normal gravity and masses)."""
        self._physics("reset", "", {})

    @twin("physics")
    def physics(self, op: str, body: str = "", **args: Any) -> None:
        """Any PhysicsCommand (docs/physics.md): physics("cut_forces", "Pelvis", duration=0.5)."""
        self._physics(_name(op, "physics", "op"), self._body(body, "physics") if body else "", args)

    def _body(self, body: Any, what: str) -> str:
        """A body a physics modifier names: a body of the scene (or a link alias), checked here (the sim would
        refuse it a tick later, without the script's line)."""
        m = self._ctx.mirror
        _name(body, what, "body name")
        if m.body_id(body) >= 0 or m.body_id(m.world.link_body(body)) >= 0:
            return body
        bodies = [n for n in m.known_names() if m.body_id(n) >= 0]
        raise _unknown(what, "body", body, bodies, "bodies")

    def _physics(self, op: str, body: str, args: dict[str, Any]) -> None:
        self._ctx.send("physics", "PhysicsCommand", op=str(op), body=str(body or ""),
                       args=_plain(args, self._ctx.calling()))

    # ---- sequences and controllers ---------------------------------------------------------------------
    @twin("playSequence")
    def play_sequence(self, name: str, target: str = "sequencer", **args: Any) -> None:
        """Start a pose sequence on the sequencer node (ControllerCommand select)."""
        self._ctx.send("commands", "ControllerCommand", target=self._target(target, "playSequence"),
                       op="select", name=_name(name, "playSequence", "sequence name"),
                       args=_plain(args, "playSequence"))

    @twin("stopSequence")
    def stop_sequence(self, name: str = "", target: str = "sequencer") -> None:
        """Stop a pose sequence (or the running one) on the sequencer node."""
        if name != "":
            _name(name, "stopSequence", "sequence name")
        self._ctx.send("commands", "ControllerCommand", target=self._target(target, "stopSequence"),
                       op="deactivate", name=name, args={})

    def _target(self, target: Any, what: str) -> str:
        """The node a command goes to: one of the graph's nodes (or '*', every node). A command to a node the
        graph does not have would be published to no one, silently."""
        target = _name(target, f"{what} target", "node id")
        nodes = self._ctx.graph_nodes
        if nodes is None or target == "*" or target in nodes:
            return target
        raise _unknown(f"{what} target", "node", target, sorted(nodes), "the graph's nodes")

    @twin("sendCommand")
    def send_command(self, target: str, op: str, name: str = "", **args: Any) -> None:
        """Any ControllerCommand {target, op, name, args} to another node (or '*')."""
        ctx = self._ctx
        target, op = self._target(target, "sendCommand"), _name(op, "sendCommand op", "op")
        if name != "":
            _name(name, "sendCommand", "name")
        if target == ctx.host_id and op in ("select", "activate", "deactivate", "toggle"):
            ctx.local_commands.append({"op": op, "name": str(name), "args": _plain(args, "sendCommand"),
                                       "by": ctx.name})
            return
        ctx.send("commands", "ControllerCommand", target=str(target), op=str(op), name=str(name),
                 args=_plain(args, "sendCommand"))

    @twin("selectController")
    def select_controller(self, name: str, keep: bool = False, below: bool = False, **args: Any) -> None:
        """Apply another controller of this host (a class name, a file name or a library entry) to this
        character. keep=False stops the character's other controllers (this one too); keep=True runs it
        alongside them, and on joints both drive the newer one wins, unless below=True (then this
        controller keeps the last word on the joints it sets)."""
        _name(name, "selectController", "controller name")
        self._ctx.local_commands.append({"op": "activate" if keep else "select", "name": str(name),
                                         "args": {**_plain(args, "selectController"), "below": bool(below)},
                                         "by": self._ctx.name})

    @twin("stopController")
    def stop_controller(self, name: str | None = None) -> None:
        """Stop a controller of this host (default: this one); its targets are released."""
        if name is not None:
            _name(name, "stopController", "controller name")
        self._ctx.local_commands.append({"op": "deactivate", "name": name or self._ctx.name, "args": {},
                                         "by": self._ctx.name})

    @twin("log")
    def log(self, *parts: Any) -> None:
        """Write a line to the host's log (shown by gambol launch; at most MAX_LOG_CHARS characters)."""
        text = " ".join(str(p) for p in parts)
        if len(text) > MAX_LOG_CHARS:
            text = f"{text[:MAX_LOG_CHARS]}... ({len(text) - MAX_LOG_CHARS} more characters)"
        self._ctx.send("log", "", text=text)


RESERVED_EVENTS = frozenset({"controller"})   # kinds the host (and the run's failed_controllers) own
MAX_PUSH_N = 1e4          # physics.push.force
MAX_LOG_CHARS = 10_000    # a log line longer than this is cut (a 10 MB string would flood the console)
MAX_DEPTH = 32            # event data nested deeper than this (a cyclic dict) is refused


def _duration(value: Any, what: str) -> float:
    v = _number(value, f"{what} duration", unit="s")
    if not 0.0 < v <= MAX_BLEND_S:
        raise ScriptAPIError(f"{what} duration: expected a number in (0, {MAX_BLEND_S:g}] s, got {v!r}")
    return v


def _plain(value: Any, what: str = "", path: str = "", depth: int = 0) -> Any:
    """msgpack-friendly copy: numpy arrays and scalars become lists and floats. Anything a message cannot carry
    (an object, a set, a cycle, an integer beyond 64 bits) is a ScriptAPIError naming where it is."""
    if value is None or isinstance(value, bool | str | float | bytes):
        return value
    if isinstance(value, int):
        if not -(2 ** 63) <= value < 2 ** 64:
            raise ScriptAPIError(f"{what}: {path or 'value'} = {_short(value)} does not fit in 64 bits")
        return value
    if depth >= MAX_DEPTH:
        raise ScriptAPIError(f"{what}: {path or 'value'} is nested more than {MAX_DEPTH} levels deep (a dict or "
                             "list that contains itself?)")
    if isinstance(value, dict):
        return {str(k): _plain(v, what, f"{path}[{k!r}]" if path else str(k), depth + 1) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v, what, f"{path}[{i}]", depth + 1) for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return [_plain(v, what, f"{path}[{i}]", depth + 1) for i, v in enumerate(value.tolist())]
    if isinstance(value, np.generic):
        item = value.item()
        if not isinstance(item, np.generic):
            return _plain(item, what, path, depth + 1)
    raise ScriptAPIError(f"{what}: {path or 'value'} is a {type(value).__name__} ({_short(value)}), which a "
                         "message cannot carry: use numbers, strings, bools, None, lists, dicts or numpy arrays")


with_twins(_Functions)


# snake_case method name -> the camelCase name a script calls (ScriptContext.calling names it in errors)
_API_NAMES = {snake: camel for camel, snake in twin_pairs(Skeleton) + twin_pairs(_Functions)}


def function_names() -> list[tuple[str, str]]:
    """(camelCase, snake_case) of the module functions scripts get."""
    return twin_pairs(_Functions)


def build_namespace(ctx: ScriptContext) -> dict[str, Any]:
    """The globals injected into a controller script's module."""
    fns = _Functions(ctx)
    ns: dict[str, Any] = {"skeleton": ctx.skeleton}
    for camel, snake in twin_pairs(_Functions):
        bound = getattr(fns, snake)
        ns[camel] = bound
        ns[snake] = bound
    return ns
