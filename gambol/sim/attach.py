"""Dynamic attachments (paper section 5, appendix A: `attachLink("RightArm", "Ball")`).

An attachment is a weld equality between a character link and a prop, compiled inactive for every
(link, prop) pair World names and switched with data.eq_active. At the moment of attaching, the
weld's relative pose is set to the pose the two bodies have right then, so nothing teleports; the
prop then follows the link through the physics (its mass loads the arm), and detaching lets it go
with the velocity it has.

Link names may be aliases from character.yaml (`link_aliases`, e.g. RightArm -> RightHand, the
paper's "RightArm" palming the ball); without that key, the paper's names RightArm/LeftArm map to
RightHand/LeftHand when those bodies exist.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import mujoco
import numpy as np

from gambol.sim.modifiers import link_aliases
from gambol.sim.modifiers_base import (
    ATTACH_EQ_PREFIX,
    WELD_IDENTITY,
    WELD_SOLIMP,
    ModifierError,
    Poses,
    quat_conj,
    quat_mul,
    quat_to_mat,
)

__all__ = ["Attachments", "ModifierError", "prepare_spec", "eq_name"]

ATTACH_TIMECONST = 0.005  # s: stiff, the prop should stay within millimetres of where it was
PAPER_ALIASES = {"RightArm": "RightHand", "LeftArm": "LeftHand", "RightLeg": "RightFoot", "LeftLeg": "LeftFoot"}


def eq_name(link: str, obj: str) -> str:
    return f"{ATTACH_EQ_PREFIX}{link}:{obj}"


def prepare_spec(spec: mujoco.MjSpec, character_bodies: Iterable[str], prop_bodies: Iterable[str]) -> None:
    """Add an inactive weld for every (character body, prop) pair that may be attached."""
    links = [n for n in character_bodies if spec.body(n) is not None]
    props = [n for n in prop_bodies if spec.body(n) is not None]
    missing = [n for n in list(character_bodies) + list(prop_bodies) if spec.body(n) is None]
    if missing:
        raise ModifierError(f"attach.prepare_spec: no such bodies in the model: {', '.join(missing)}")
    for link in links:
        for obj in props:
            if link == obj or spec.equality(eq_name(link, obj)) is not None:
                continue
            eq = spec.add_equality(name=eq_name(link, obj), type=mujoco.mjtEq.mjEQ_WELD,
                                   objtype=mujoco.mjtObj.mjOBJ_BODY, name1=link, name2=obj, active=False,
                                   solref=[ATTACH_TIMECONST, 1.0], solimp=list(WELD_SOLIMP))
            eq.data = np.array(WELD_IDENTITY)


class Attachments:
    """attach / detach / is_attached for one World."""

    def __init__(self, world: Any):
        self.world = world
        self.model: mujoco.MjModel = world.model
        self.data: mujoco.MjData = world.data
        m = self.model
        self.pairs: dict[tuple[int, int], int] = {}  # (link body, prop body) -> equality id
        for e in range(m.neq):
            name = m.equality(e).name
            if name.startswith(ATTACH_EQ_PREFIX):
                self.pairs[(int(m.eq_obj1id[e]), int(m.eq_obj2id[e]))] = e
                self.data.eq_active[e] = 0
        self.links = sorted({lk for lk, _ in self.pairs})
        self.props = sorted({p for _, p in self.pairs})
        names = {m.body(b).name for b in self.links}
        aliases = link_aliases(getattr(world, "character_cfg", None))
        if not aliases:
            aliases = {k: v for k, v in PAPER_ALIASES.items() if v in names}
        self.aliases = {k: v for k, v in aliases.items() if v in names}
        self.poses = Poses(m)
        # What we switched on, tracked here too: World.reset runs mj_resetData (clearing eq_active)
        # before calling reset(), which still owes the detach events.
        self.attached: dict[tuple[int, int], str] = {}  # (link body, prop) -> link name as asked
        self.timeconst = max(ATTACH_TIMECONST, 2.0 * float(m.opt.timestep))

    def resolve_link(self, link: str) -> int:
        if not isinstance(link, str) or not link:
            raise ModifierError(f"attach: link must be a non-empty string, got {link!r}")
        name = self.aliases.get(link, link)
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid not in self.links:
            known = sorted({self.model.body(b).name for b in self.links} | set(self.aliases))
            raise ModifierError(f"attach: unknown link {link!r}; attachable links: {', '.join(known)}")
        return bid

    def resolve_obj(self, obj: str) -> int:
        if not isinstance(obj, str) or not obj:
            raise ModifierError(f"attach: obj must be a non-empty string, got {obj!r}")
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, obj)
        if bid not in self.props:
            known = [self.model.body(b).name for b in self.props]
            raise ModifierError(f"attach: unknown object {obj!r}; attachable objects: {', '.join(known) or 'none'}")
        return bid

    def _eq(self, link: str, obj: str) -> tuple[int, int, int]:
        lb, ob = self.resolve_link(link), self.resolve_obj(obj)
        eq = self.pairs.get((lb, ob))
        if eq is None:
            raise ModifierError(f"attach: {link!r} and {obj!r} cannot be attached (no weld compiled for the pair)")
        return lb, ob, eq

    def attach(self, link: str, obj: str, max_distance: float | None = None) -> bool:
        """Weld obj to link at their current relative pose. Returns False if already attached.
        max_distance (m): refuse if the two body origins are farther apart than that."""
        lb, ob, eq = self._eq(link, obj)
        if self.data.eq_active[eq]:
            return False
        self.poses.update(self.data)  # poses at the current qpos (data.xpos is one step old)
        p1, q1 = self.poses.pos(lb), self.poses.quat(lb)
        p2, q2 = self.poses.pos(ob), self.poses.quat(ob)
        distance = float(np.linalg.norm(p2 - p1))
        if max_distance is not None and distance > max_distance:
            raise ModifierError(f"attach: {obj!r} is {distance:.3f} m from {link!r}, more than {max_distance:g} m")
        data = np.array(WELD_IDENTITY)
        data[0:3] = 0.0  # in obj's frame: its origin ...
        data[3:6] = quat_to_mat(q1).T @ (p2 - p1)  # ... sits here in link's frame
        data[6:10] = quat_mul(quat_conj(q1), q2)  # link * rel = obj
        self.model.eq_data[eq] = data
        self.model.eq_solref[eq, 0] = self.timeconst
        self.data.eq_active[eq] = 1
        self.attached[(lb, ob)] = link
        self._emit("attach", link=link, obj=obj, body=self.model.body(lb).name, distance=round(distance, 4))
        return True

    def detach(self, link: str, obj: str) -> bool:
        """Switch the weld off. Returns False if it was not attached."""
        lb, ob, eq = self._eq(link, obj)
        if not self.data.eq_active[eq] and (lb, ob) not in self.attached:
            return False
        self.data.eq_active[eq] = 0
        self.attached.pop((lb, ob), None)
        self._emit("detach", link=link, obj=obj, body=self.model.body(lb).name)
        return True

    def is_attached(self, link: str, obj: str) -> bool:
        _, _, eq = self._eq(link, obj)
        return bool(self.data.eq_active[eq])

    def detach_all(self) -> None:
        """Every attachment off, each with its detach event."""
        for (lb, ob), eq in self.pairs.items():
            if self.data.eq_active[eq] or (lb, ob) in self.attached:
                self.detach(self.attached.get((lb, ob), self.model.body(lb).name), self.model.body(ob).name)

    def reset(self) -> None:
        """World.reset: every attachment off (detach events included)."""
        self.detach_all()

    def state(self) -> list[dict]:
        m = self.model
        return [{"link": m.body(lb).name, "obj": m.body(ob).name}
                for (lb, ob), eq in self.pairs.items() if self.data.eq_active[eq]]

    def _emit(self, kind: str, **data: Any) -> None:
        emit = getattr(self.world, "emit", None)
        if emit is not None:
            emit(kind, **data)
