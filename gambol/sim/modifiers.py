"""Physics modifiers (paper section 4): change the rules of physics while the simulation runs.

World calls, in this order:
  prepare_spec(spec, character_cfg)   before compiling: adds the planar rail, the hold welds and,
                                      if the character has none, dormant ski geoms
  Modifiers(world)                    after compiling
  before_substep() / after_substep()  around every mj_step (near-free while nothing is active)
  apply(op, body, args)               a PhysicsCommand; raises ModifierError on bad input
  state()                             active modifiers by name, msgpack-friendly

Ops and their args are documented in docs/physics.md.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import mujoco
import numpy as np

from gambol.sim.modifiers_base import (
    INTERNAL_PREFIX,
    Args,
    ModifierError,
    Poses,
    body_lookup,
    is_internal_name,
    short_repr,
)
from gambol.sim.modifiers_forces import (
    DEFAULT_RELEASE,
    AxisScale,
    ContactForces,
    CutForces,
    add_hold_welds,
)
from gambol.sim.modifiers_geometry import DEFAULT_BLEND, VARIANTS, Geometry, add_skis
from gambol.sim.modifiers_planar import Planar, add_rail

__all__ = ["OPS", "ModifierError", "Modifiers", "prepare_spec", "is_internal_name", "INTERNAL_PREFIX",
           "character_root_name", "link_aliases"]

OPS = ("planar", "axis_scale", "cut_forces", "geometry", "gravity", "mass_scale", "push", "reset")
SOURCES = ("applied", "contacts", "ground")


# --- reading character.yaml defensively (its keys belong to the character's author) ---------------

def _cfg(cfg: Any, *paths: str) -> Any:
    """First value found at one of the dotted paths, else None."""
    if not isinstance(cfg, Mapping):
        return None
    for path in paths:
        node: Any = cfg
        for key in path.split("."):
            if not isinstance(node, Mapping) or key not in node:
                node = None
                break
            node = node[key]
        if node is not None:
            return node
    return None


def character_root_name(spec_or_model: mujoco.MjSpec | mujoco.MjModel, cfg: Any) -> str | None:
    """The character's root body: character.yaml's root if it names a body, else the free-joint
    body with the largest subtree (props have free joints too, but no children)."""
    named = _cfg(cfg, "root", "root_body", "bodies.root", "character.root")
    if isinstance(spec_or_model, mujoco.MjSpec):
        spec = spec_or_model
        if isinstance(named, str) and spec.body(named) is not None:
            return named
        best, size = None, -1
        for body in spec.bodies:
            if any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in body.joints):
                n = len(body.find_all(mujoco.mjtObj.mjOBJ_BODY))
                if n > size and not is_internal_name(body.name):
                    best, size = body.name, n
        return best
    model = spec_or_model
    if isinstance(named, str) and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, named) >= 0:
        return named
    best, size = None, -1
    for j in range(model.njnt):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            b = int(model.jnt_bodyid[j])
            n = int(np.sum(model.body_rootid == b))
            if n > size and not is_internal_name(model.body(b).name):
                best, size = model.body(b).name, n
    return best


def link_aliases(cfg: Any) -> dict[str, str]:
    """Alias -> body from character.yaml (e.g. RightArm -> RightHand for palming a ball)."""
    value = _cfg(cfg, "link_aliases", "aliases", "links.aliases", "attach.aliases")
    if isinstance(value, Mapping):
        return {str(k): str(v) for k, v in value.items()}
    return {}


def _forward_axis(cfg: Any) -> np.ndarray:
    value = _cfg(cfg, "forward", "facing", "root_forward")
    try:
        vec = np.asarray(value, dtype=float).reshape(3)
        if np.linalg.norm(vec) > 1e-9:
            return vec
    except (TypeError, ValueError):
        pass
    return np.array([1.0, 0.0, 0.0])  # the shipped character faces +x in its root frame


def _subtree_names(spec: mujoco.MjSpec, root: str) -> list[str]:
    body = spec.body(root)
    return [root] + [b.name for b in body.find_all(mujoco.mjtObj.mjOBJ_BODY) if b.name]


def prepare_spec(spec: mujoco.MjSpec, character_cfg: dict | None) -> None:
    """Add what the run-time switches need (before compiling): the planar rail and its weld to the
    root, one inactive hold weld per character body, dormant ski geoms if the character has none."""
    cfg = character_cfg or {}
    root = character_root_name(spec, cfg)
    if root is None:
        raise ModifierError("prepare_spec: no character root body found (no free-joint body and "
                            "character.yaml names no root)")
    add_rail(spec, root)
    add_hold_welds(spec, [n for n in _subtree_names(spec, root) if not is_internal_name(n)])
    add_skis(spec, cfg)


# --- run time ------------------------------------------------------------------------------------

def _body_id(model: mujoco.MjModel, value: Any) -> int:
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, str):
        bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, value)
        if bid >= 0:
            return bid
    raise ModifierError(f"unknown character root {short_repr(value)}")


class Modifiers:
    """The physics modifiers of one World (see the module doc and docs/physics.md)."""

    def __init__(self, world: Any):
        self.world = world
        self.model: mujoco.MjModel = world.model
        self.data: mujoco.MjData = world.data
        m = self.model
        cfg = getattr(world, "character_cfg", None) or {}
        root = getattr(world, "character_root", None)
        if root is None or root == "":
            root = character_root_name(m, cfg)
        self.root = _body_id(m, root)
        names = getattr(world, "character_bodies", None)
        if names:
            self.character = {_body_id(m, n) for n in names}
        else:
            self.character = {b for b in range(m.nbody) if m.body_rootid[b] == self.root}
        self.character.add(self.root)
        self.poses = Poses(m)
        cm = getattr(world, "character_model", None)
        self.planar = Planar(m, self.data, self.root, _forward_axis(cfg), getattr(cm, "prefix", "") or "")
        self.contacts = ContactForces(m, self.data, self.character)
        self.axis = AxisScale(self.contacts, np.asarray(m.body_parentid))
        self.cut = CutForces(self.contacts, self.poses, self._emit)
        self.geometry = Geometry(m, self.data, self.character, cfg)
        self.gravity0 = m.opt.gravity.copy()
        self.gravity_scale = 1.0
        self.mass0 = m.body_mass.copy()
        self.inertia0 = m.body_inertia.copy()
        self.mass_scales: dict[int, float] = {}
        self._pre: list = []  # per-substep tasks; empty while nothing needs per-step work
        self._post: list = []

    # -- the two per-substep hooks: one truthiness test each when idle --
    def before_substep(self) -> None:
        if self._pre:
            for task in tuple(self._pre):
                task()

    def after_substep(self) -> None:
        if self._post:
            for task in tuple(self._post):
                task()

    def substep_hooks_idle(self) -> bool:
        """True while neither hook has work (World then runs a tick's substeps in one mj_step call)."""
        return not self._pre and not self._post

    def _emit(self, kind: str, **data: Any) -> None:
        emit = getattr(self.world, "emit", None)
        if emit is not None:
            emit(kind, **data)

    def _schedule(self) -> None:
        pre, post = [], []
        if self.planar.available and self.planar.ramping():
            pre.append(self._tick_planar)
        if self.geometry.fade is not None:
            pre.append(self._tick_geometry)
        if self.cut.active():
            pre.append(self._tick_cut)
            post.append(self.cut.after_substep)
        if self.axis.active():
            post.append(self.axis.after_substep)
        self._pre, self._post = pre, post

    def _tick_planar(self) -> None:
        if not self.planar.tick():
            self._schedule()

    def _tick_geometry(self) -> None:
        if not self.geometry.tick():
            self._emit("physics", op="geometry", phase="done", variant=self.geometry.variant)
            self._schedule()

    def _tick_cut(self) -> None:
        self.cut.before_substep()
        if not self.cut.active():
            self._schedule()

    # -- commands --
    def apply(self, op: str, body: str = "", args: Mapping[str, Any] | None = None) -> None:
        """Run one PhysicsCommand. Raises ModifierError (a ValueError) on bad input; the state is
        unchanged then."""
        if op not in OPS:
            raise ModifierError(f"unknown physics op {short_repr(op)}; known: {', '.join(OPS)}")
        if body is None:
            body = ""
        if not isinstance(body, str):
            raise ModifierError(f"{op}: body must be a string, got {short_repr(body)}")
        a = Args(op, args)
        if a.has("body"):
            inner = a.raw("body")
            if body and inner != body:
                raise ModifierError(f"{op}: body {short_repr(body)} and args.body {short_repr(inner)} disagree")
            if not isinstance(inner, str):
                raise ModifierError(f"{op}: args.body must be a string, got {short_repr(inner)}")
            body = inner
        handler = getattr(self, "_op_" + op)
        settings = handler(body, a)
        self._schedule()
        event = {"op": op}
        if body:
            event["body"] = body
        if settings:
            event.update(settings)
        self._emit("physics", **event)

    def _character_body(self, op: str, body: str, default_root: bool = True) -> int:
        if not body:
            if default_root:
                return self.root
            raise ModifierError(f"{op}: body is required")
        return body_lookup(self.model, body, what=f"{op} body", allowed=sorted(self.character))

    def _op_planar(self, body: str, a: Args) -> dict:
        if body and self._character_body("planar", body) != self.root:
            raise ModifierError(f"planar: applies to the character root {self.model.body(self.root).name!r} only")
        on = a.boolean("on")
        normal = a.vector("normal")
        ramp = a.number("ramp", None, 0.0, 10.0) if a.has("ramp") else None
        a.finish()
        if not on:
            was = self.planar.available and self.planar.on
            self.planar.switch_off()
            return {"on": False, "was_on": bool(was)}
        out = self.planar.switch_on(normal, ramp)
        return {"on": True, **out}

    def _op_axis_scale(self, body: str, a: Args) -> dict:
        b = self._character_body("axis_scale", body)
        if a.has("on") and not a.boolean("on") and not a.has("axes"):
            a.finish()
            self.axis.remove(b)
            return {"on": False}
        axes_raw = a.raw("axes")
        if axes_raw is None:
            raise ModifierError("axis_scale: args.axes is required ('xyz' subset or [x, y, z])")
        if isinstance(axes_raw, str):
            axes: Any = axes_raw
            AxisScale.projector(axes)  # validates the letters
        else:
            a.used.discard("axes")
            axes = a.vector("axes")
        scale = a.number("scale", 0.0, 0.0, 1.0)
        if a.has("on") and not a.boolean("on"):
            scale = 1.0
        subtree = a.boolean("subtree", True)
        sources = a.raw("sources", ["applied", "contacts"])
        if isinstance(sources, str):
            sources = [sources]
        if not isinstance(sources, list | tuple) or not sources or any(s not in SOURCES for s in sources):
            raise ModifierError(f"axis_scale: args.sources must be a list from {', '.join(SOURCES)}, "
                                f"got {short_repr(sources)}")
        a.finish()
        return self.axis.set(b, axes, scale, subtree, list(sources))

    def _op_cut_forces(self, body: str, a: Args) -> dict:
        b = self._character_body("cut_forces", body)
        if a.has("on") and not a.boolean("on"):
            a.finish()
            self.cut._end(b, quiet=True)
            return {"on": False}
        duration = a.number("duration", 0.3, 0.0, 60.0, lo_open=True)
        mode = a.choice("mode", ("hold", "impulse"), "hold")
        release = a.number("release", DEFAULT_RELEASE, 0.0, 5.0)
        impact = a.raw("on_impact")
        by, min_force, armed = None, 0.0, False
        if impact is not None:
            if not isinstance(impact, Mapping):
                raise ModifierError(f"cut_forces: args.on_impact must be a map {{by, min_force}}, "
                                    f"got {short_repr(impact)}")
            sub = Args("cut_forces.on_impact", impact)
            by_name = sub.raw("by")
            if by_name is not None:
                by = body_lookup(self.model, by_name, what="cut_forces.on_impact.by body")
                if by in self.character:
                    raise ModifierError(f"cut_forces: on_impact.by {short_repr(by_name)} is part of the character")
            min_force = sub.number("min_force", 1.0, 0.0)
            sub.finish()
            armed = True
        by_top = a.raw("by")
        if by_top is not None:
            if by is not None:
                raise ModifierError("cut_forces: give 'by' either in args or in args.on_impact, not both")
            by = body_lookup(self.model, by_top, what="cut_forces.by body")
            if by in self.character:
                raise ModifierError(f"cut_forces: by {short_repr(by_top)} is part of the character")
        a.finish()
        return self.cut.set(b, duration, mode, by, min_force, armed, release)

    def _op_geometry(self, body: str, a: Args) -> dict:
        variant = a.choice("variant", VARIANTS)
        blend = a.number("blend", DEFAULT_BLEND, 0.0, 5.0)
        a.finish()
        return self.geometry.switch(variant, blend)

    def _op_gravity(self, body: str, a: Args) -> dict:
        scale = a.number("scale", None, -10.0, 10.0)
        a.finish()
        self.model.opt.gravity[:] = self.gravity0 * scale
        self.gravity_scale = scale
        return {"scale": scale, "gravity": [float(x) for x in self.model.opt.gravity]}

    def _op_mass_scale(self, body: str, a: Args) -> dict:
        if not body:
            raise ModifierError("mass_scale: body is required")
        b = body_lookup(self.model, body, what="mass_scale body")
        if b == 0:
            raise ModifierError("mass_scale: the world body has no mass")
        scale = a.number("scale", None, 0.0, 100.0, lo_open=True)
        a.finish()
        self._set_mass(b, scale)
        return {"scale": scale, "mass": float(self.model.body_mass[b])}

    def _set_mass(self, b: int, scale: float) -> None:
        m = self.model
        m.body_mass[b] = self.mass0[b] * scale
        m.body_inertia[b] = self.inertia0[b] * scale  # same shape, denser: the inertia scales too
        if scale == 1.0:
            self.mass_scales.pop(b, None)
        else:
            self.mass_scales[b] = scale
        self._set_const()

    def _set_const(self) -> None:
        # mj_setConst recomputes the derived constants (subtree masses, invweights, actuator_acc0,
        # ...) but runs kinematics at qpos0 on the data it is given: use a scratch MjData.
        mujoco.mj_setConst(self.model, mujoco.MjData(self.model))

    def _op_push(self, body: str, a: Args) -> dict:
        raise ModifierError("push: pushes are applied by World (sim.pushes or its push API), not by Modifiers")

    def _op_reset(self, body: str, a: Args) -> dict:
        a.finish()
        self.reset()
        return {}

    def reset(self) -> None:
        """Every modifier off: 3D, no scaling or cuts, normal feet, gravity and masses as compiled."""
        self.planar.switch_off()
        self.axis.clear()
        self.cut.clear()
        self.geometry.reset()
        self.model.opt.gravity[:] = self.gravity0
        self.gravity_scale = 1.0
        if self.mass_scales:
            self.model.body_mass[:] = self.mass0
            self.model.body_inertia[:] = self.inertia0
            self.mass_scales.clear()
            self._set_const()
        self._schedule()

    def state(self) -> dict:
        """Active modifiers by name with their settings (plain types)."""
        out: dict[str, Any] = {}
        if self.planar.available and self.planar.on:
            out["planar"] = self.planar.settings()
        if self.axis.active():
            out["axis_scale"] = self.axis.settings()
        if self.cut.active():
            out["cut_forces"] = self.cut.settings()
        if self.geometry.variant != "normal" or self.geometry.fade is not None:
            out["geometry"] = self.geometry.settings()
        if self.gravity_scale != 1.0:
            out["gravity"] = {"scale": self.gravity_scale}
        if self.mass_scales:
            out["mass_scale"] = [{"body": self.model.body(b).name, "scale": s,
                                  "mass": float(self.model.body_mass[b])} for b, s in self.mass_scales.items()]
        return out

    def internal_bodies(self) -> Iterable[str]:
        """Names of the helper bodies prepare_spec added (World leaves them out of reports)."""
        return [self.model.body(b).name for b in range(self.model.nbody)
                if is_internal_name(self.model.body(b).name)]
