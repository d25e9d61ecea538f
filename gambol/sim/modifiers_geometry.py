"""Collision geometry variants switched at run time (paper section 4, figure 4: long ski feet).

Both variants are compiled into the model; a switch only rewrites geom_contype/geom_conaffinity
(a geom compiled with contype = conaffinity = 0 would be left out of the collision tree for good,
so dormant geoms carry a spare contype bit and conaffinity 0: they collide with nothing).

To switch without popping, the change is a cross-fade over `blend` seconds: the geoms coming in
collide at once but start with a soft contact time constant that stiffens to their own, the geoms
going out soften and are switched off at the end. Load moves over gradually (measured on the gambol
humanoid standing still: peak total contact force 1.94x body weight for an instant switch to skis,
1.03x with the default 0.2 s blend), and a geom that comes in embedded is pushed out gently.
"""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np

from gambol.sim.modifiers_base import ModifierError, log_blend, short_repr

SKI_NAMES = ("right_ski", "left_ski")
SOFT_TIMECONST = 0.2  # s, contact time constant at the soft end of a cross-fade
DEFAULT_BLEND = 0.2  # s
SKI_MIN_LENGTH = 0.9  # m
SKI_THICKNESS = 0.02  # m
VARIANTS = ("normal", "ski")


def _is_ski_name(name: str) -> bool:
    low = name.lower()
    return low.endswith("_ski") or low.startswith("ski_") or low == "ski"


def _used_bits(model: mujoco.MjModel) -> int:
    bits = 0
    for g in range(model.ngeom):
        bits |= int(model.geom_contype[g]) | int(model.geom_conaffinity[g])
    return bits


def spare_bit(model: mujoco.MjModel) -> int:
    """A collision bit no geom uses (dormant geoms carry it as contype, with conaffinity 0)."""
    used = _used_bits(model)
    for k in range(3, 31):
        if not used & (1 << k):
            return 1 << k
    return 1 << 30


def _foot_bodies(spec: mujoco.MjSpec, cfg: dict) -> list[str]:
    names = []
    for key in ("feet", "foot_bodies"):
        value = cfg.get(key) if isinstance(cfg, dict) else None
        if isinstance(value, list | tuple):
            names = [str(v) for v in value]
            break
        if isinstance(value, dict):
            names = [str(v) for v in value.values()]
            break
    if names:
        return [n for n in names if spec.body(n) is not None]
    found = []
    for body in spec.bodies:
        if "foot" in body.name.lower() and any(True for _ in body.geoms):
            found.append(body.name)
    return found


def add_skis(spec: mujoco.MjSpec, cfg: dict) -> list[str]:
    """If the model has no ski geoms, add one dormant box under each foot. Returns their names.

    The ski is sized from the foot's collision geoms at the reference pose (qpos0, standing):
    bottom flush with the sole, as wide as the foot, centred on it, at least SKI_MIN_LENGTH long
    (3.5 foot lengths), along the world x axis (the facing direction at qpos0), mass 0.
    """
    if any(_is_ski_name(g.name) for g in spec.geoms):
        return []
    feet = _foot_bodies(spec, cfg)
    if len(feet) == 0:
        return []
    model = spec.copy().compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    collision = cfg.get("collision") if isinstance(cfg, dict) else None
    spare = collision.get("spare") if isinstance(collision, dict) else None
    bit = int(spare) if isinstance(spare, int) and spare > 0 else spare_bit(model)
    added = []
    for foot in feet:
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, foot)
        corners = []
        for g in range(model.ngeom):
            if model.geom_bodyid[g] != b or not (model.geom_contype[g] or model.geom_conaffinity[g]):
                continue
            center, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
            rot = data.geom_xmat[g].reshape(3, 3)
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        corners.append(data.geom_xpos[g] + rot @ (center + half * np.array([sx, sy, sz])))
        if not corners:
            continue
        pts = np.array(corners)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        length = max(SKI_MIN_LENGTH, 3.5 * (hi[0] - lo[0]))
        width = hi[1] - lo[1]
        center = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] + SKI_THICKNESS / 2])
        rot = data.xmat[b].reshape(3, 3)
        local = rot.T @ (center - data.xpos[b])
        quat = np.empty(4)
        mujoco.mju_negQuat(quat, data.xquat[b])  # world-aligned box in the foot's frame
        side = "left" if "left" in foot.lower() else "right" if "right" in foot.lower() else foot
        name = f"{side}_ski" if side in ("left", "right") else f"{foot}_ski"
        geom = spec.body(foot).add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX,
                                        size=[length / 2, width / 2, SKI_THICKNESS / 2], pos=local, quat=quat,
                                        contype=bit, conaffinity=0, mass=0.0, group=3,
                                        rgba=[0.9, 0.5, 0.1, 0.8])
        geom.condim = 3
        added.append(name)
    return added


class Geometry:
    """Run-time switch between the "normal" and "ski" collision geometry."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, character: Iterable[int], cfg: dict):
        self.model, self.data = model, data
        chars = set(character)
        self.variant = "normal"
        self.fade: dict | None = None
        collision = cfg.get("collision") if isinstance(cfg, dict) else None
        spare = collision.get("spare") if isinstance(collision, dict) else None
        bit = int(spare) if isinstance(spare, int) and spare > 0 else spare_bit(model)
        self.skis: list[int] = []
        self.replaced: dict[int, list[int]] = {}  # ski -> foot geoms it stands in for
        names = self._configured_skis(cfg)
        for g in range(model.ngeom):
            name = model.geom(g).name.rsplit("/", 1)[-1]   # several characters: `red/right_ski` (docs/multi.md)
            if model.geom_bodyid[g] not in chars:
                continue
            if (names is not None and name in names) or (names is None and _is_ski_name(name)):
                self.skis.append(g)
        self.dormant: dict[int, tuple[int, int]] = {}
        self.active_bits: dict[int, tuple[int, int]] = {}
        for s in self.skis:
            compiled = (int(model.geom_contype[s]), int(model.geom_conaffinity[s]))
            self.dormant[s] = compiled if compiled[1] == 0 and compiled[0] else (bit, 0)
            feet = [g for g in range(model.ngeom)
                    if model.geom_bodyid[g] == model.geom_bodyid[s] and g not in self.skis
                    and model.geom_conaffinity[g] != 0]
            self.replaced[s] = feet
            src = feet[0] if feet else None
            self.active_bits[s] = ((int(model.geom_contype[src]), int(model.geom_conaffinity[src]))
                                   if src is not None else (1, 1))
            for f in feet:
                self.active_bits[f] = (int(model.geom_contype[f]), int(model.geom_conaffinity[f]))
                self.dormant[f] = (bit, 0)
        involved = set(self.active_bits)
        self.nominal_solref = {g: float(model.geom_solref[g, 0]) for g in involved}
        self.nominal_margin = {g: float(model.geom_margin[g]) for g in involved}
        self.rgba = {g: model.geom_rgba[g].copy() for g in involved}
        self.group = {g: int(model.geom_group[g]) for g in involved}
        for s in self.skis:  # make sure the compiled state is the dormant one
            self._set_enabled(s, False)

    @staticmethod
    def _configured_skis(cfg: dict) -> set[str] | None:
        """Ski geom names from character.yaml: `skis: {Foot: geom}` or `skis: [geoms]`, or
        `geometry: {ski: [geoms]}`; None = find them by name (*_ski)."""
        skis = cfg.get("skis") if isinstance(cfg, dict) else None
        if isinstance(skis, dict):
            return {str(v) for v in skis.values()}
        if isinstance(skis, list | tuple):
            return {str(v) for v in skis}
        geometry = cfg.get("geometry") if isinstance(cfg, dict) else None
        if isinstance(geometry, dict):
            ski = geometry.get("ski")
            if isinstance(ski, dict):
                ski = ski.get("geoms", ski.get("enable"))
            if isinstance(ski, list | tuple):
                return {str(x) for x in ski}
        value = cfg.get("ski_geoms") if isinstance(cfg, dict) else None
        if isinstance(value, list | tuple):
            return {str(x) for x in value}
        return None

    def _set_enabled(self, g: int, on: bool) -> None:
        m = self.model
        m.geom_contype[g], m.geom_conaffinity[g] = self.active_bits[g] if on else self.dormant[g]
        if g in self.skis:  # the visual follows the skis; feet stay visible
            rgba = self.rgba[g].copy()
            if on:
                rgba[3] = rgba[3] if rgba[3] > 0 else 0.8
                feet = self.replaced.get(g) or []
                m.geom_group[g] = self.group[feet[0]] if feet else self.group[g]
            else:
                rgba[3] = 0.0
                m.geom_group[g] = self.group[g]
            m.geom_rgba[g] = rgba

    def switch(self, variant: str, blend: float) -> dict:
        if not self.skis:
            raise ModifierError("geometry: this character has no ski geoms (right_ski/left_ski); "
                                "call gambol.sim.modifiers.prepare_spec before compiling to add them")
        if variant not in VARIANTS:
            raise ModifierError(f"geometry: args.variant {short_repr(variant)} is not one of {', '.join(VARIANTS)}")
        self._finish()
        if variant == self.variant:
            return {"variant": variant, "blend": 0.0}
        feet = [f for s in self.skis for f in self.replaced[s]]
        incoming, outgoing = (self.skis, feet) if variant == "ski" else (feet, self.skis)
        offsets = self._sink_plan(incoming, outgoing) if blend > 0 else {}
        for g in incoming:
            self._set_enabled(g, True)
        self.variant = variant
        if blend <= 0:
            for g in outgoing:
                self._set_enabled(g, False)
            return {"variant": variant, "blend": 0.0}
        self.fade = {"in": list(incoming), "out": list(outgoing), "t0": float(self.data.time), "blend": blend,
                     "offsets": offsets}
        self.tick()
        embedded = max((start for start, _ in offsets.values()), default=0.0)
        return {"variant": variant, "blend": blend, "embedded_mm": round(1000 * embedded, 2)}

    def _sink_plan(self, incoming: list[int], outgoing: list[int]) -> dict[int, tuple[float, float]]:
        """How far each geom's contact surface is sunk in, at the start and end of the fade, in m.

        Done with a negative geom_margin (MuJoCo pushes at dist < margin, so margin -s moves the
        surface s inward; measured: a resting box settles exactly s lower; geom_gap has no such
        effect in MuJoCo 4.0). An incoming geom that starts embedded by p is sunk p -> 0: its
        surface rises into place. An outgoing geom whose incoming partner on the same body hovers
        c above its support is sunk 0 -> c + 1 mm: it lets the body down onto the new geom, so
        switching it off at the end drops nothing."""
        m = self.model
        plan: dict[int, tuple[float, float]] = {}
        clearance: dict[int, float] = {}
        for g in incoming:
            dist = self.distance(g)
            plan[g] = (max(0.0, -dist), 0.0)
            body = int(m.geom_bodyid[g])
            clearance[body] = min(clearance.get(body, np.inf), dist)
        for g in outgoing:
            c = clearance.get(int(m.geom_bodyid[g]), 0.0)
            plan[g] = (0.0, max(0.0, float(c)) + 0.001 if np.isfinite(c) else 0.0)
        return plan

    def distance(self, g: int, distmax: float = 0.05) -> float:
        """Signed distance from geom g (as if enabled) to the nearest thing it would collide with
        (negative: embedded), capped at distmax."""
        m, d = self.model, self.data
        ctype, caff = self.active_bits[g]
        body = m.geom_bodyid[g]
        nearest = distmax
        for other in range(m.ngeom):
            if m.geom_bodyid[other] == body or other in self.active_bits:
                continue
            if not ((ctype & m.geom_conaffinity[other]) or (m.geom_contype[other] & caff)):
                continue
            nearest = min(nearest, mujoco.mj_geomDistance(m, d, g, other, distmax, None))
        return float(nearest)

    def _finish(self) -> None:
        if self.fade is None:
            return
        for g in self.fade["out"]:
            self._set_enabled(g, False)
        for g in self.fade["in"] + self.fade["out"]:
            self.model.geom_solref[g, 0] = self.nominal_solref[g]
            self.model.geom_margin[g] = self.nominal_margin[g]
        self.fade = None

    def tick(self) -> bool:
        """Before a substep during a cross-fade; returns False when it is complete."""
        fade = self.fade
        if fade is None:
            return False
        x = (self.data.time - fade["t0"]) / fade["blend"]
        if x >= 1.0:
            self._finish()
            return False
        solref = self.model.geom_solref
        for g in fade["in"]:
            if self.nominal_solref[g] > 0:
                solref[g, 0] = log_blend(SOFT_TIMECONST, self.nominal_solref[g], x)
        smooth = x * x * (3.0 - 2.0 * x)  # surfaces start and stop moving gently
        for g, (start, end) in fade["offsets"].items():
            self.model.geom_margin[g] = self.nominal_margin[g] - (start + (end - start) * smooth)
        for g in fade["out"]:
            if self.nominal_solref[g] > 0:
                solref[g, 0] = log_blend(self.nominal_solref[g], SOFT_TIMECONST, x)
        return True

    def reset(self) -> None:
        self._finish()
        if self.variant != "normal" and self.skis:
            self.switch("normal", 0.0)

    def settings(self) -> dict:
        return {"variant": self.variant, "blending": self.fade is not None,
                "geoms": [self.model.geom(g).name for g in self.skis]}
