"""Roles: what a controller calls a part of a character (pelvis, right_foot, the right leg's knee flexion,
forward) mapped to the model's own body, site and joint names by character.yaml `roles:`.

Needs no MuJoCo, so controllers read it too. A controller asks for the roles it needs once, at configure
(`Roles.require`); a missing one is a RoleError naming the character file and the role, never a KeyError in
the middle of a run. Joint roles carry a sign: `knee_flexion: -right_knee` means the model's `right_knee`
turns the other way from anatomical flexion (+ = flexion after the sign is applied).

    roles:
      forward: +x            # the root body's axis the character faces
      up: +z
      bodies: {pelvis: Pelvis, torso: Torso, head: Head, right_foot: RightFoot, ...}
      sites:  {right_hand: right_hand_site, ...}        # optional: IK effectors and sole centres
      chains:
        right_leg: {hip_flexion: right_hip_y, hip_abduction: right_hip_x, knee_flexion: right_knee, ...}
        spine: {flexion: waist_y, lateral: waist_x, rotation: waist_z}
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gambol.sim.charconfig import CharacterError, CharacterSource, _line, yaml_error

ROLE_KEYS = {"forward", "up", "bodies", "sites", "chains"}
BODY_ROLES = ("pelvis", "torso", "head", "right_hand", "left_hand", "right_foot", "left_foot", "right_thigh",
              "left_thigh", "right_shin", "left_shin", "right_upper_arm", "left_upper_arm", "right_forearm",
              "left_forearm")
CHAIN_ROLES = {
    "right_leg": ("hip_flexion", "hip_abduction", "hip_rotation", "knee_flexion", "ankle_flexion", "ankle_inversion"),
    "left_leg": ("hip_flexion", "hip_abduction", "hip_rotation", "knee_flexion", "ankle_flexion", "ankle_inversion"),
    "right_arm": ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion"),
    "left_arm": ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation", "elbow_flexion"),
    "spine": ("flexion", "lateral", "rotation"),
    "neck": ("flexion", "lateral"),
}
_AXES = {"x": 0, "y": 1, "z": 2}
SIDES = ("right", "left")


class RoleError(CharacterError):
    """A controller or script needs a role the character file does not map."""


def _axis(text: Any, path: Any, line: int | None, key: str) -> np.ndarray:
    s = str(text).strip().lower()
    sign = -1.0 if s.startswith("-") else 1.0
    s = s.lstrip("+-")
    if s not in _AXES:
        raise yaml_error(path, line, f"roles: {key} must be one of +x, -x, +y, -y, +z, -z, got {text!r}")
    v = np.zeros(3)
    v[_AXES[s]] = sign
    return v


def _signed(value: Any) -> tuple[str, float]:
    s = str(value).strip()
    if s.startswith("-"):
        return s[1:], -1.0
    return s.lstrip("+"), 1.0


@dataclass
class Roles:
    """The roles of one character (empty when its file maps none)."""

    path: Path | str
    character: str
    bodies: dict[str, str] = field(default_factory=dict)
    sites: dict[str, str] = field(default_factory=dict)
    chains: dict[str, dict[str, tuple[str, float]]] = field(default_factory=dict)
    forward: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    lines: dict[str, int | None] = field(default_factory=dict)
    declared: bool = False

    @classmethod
    def from_source(cls, source: CharacterSource) -> Roles:
        path = source.cfg_path or source.mjcf
        cfg = source.cfg.get("roles")
        out = cls(path=path, character=source.name)
        if cfg is None:
            return out
        if not isinstance(cfg, dict):
            raise yaml_error(path, _line(source.cfg, "roles"), "`roles:` must be a mapping")
        out.declared = True
        for key in cfg:
            if key not in ROLE_KEYS:
                raise yaml_error(path, _line(cfg, key), f"roles: unknown key {key!r} (known: "
                                 f"{', '.join(sorted(ROLE_KEYS))})")
        if "forward" in cfg:
            out.forward = _axis(cfg["forward"], path, _line(cfg, "forward"), "forward")
        if "up" in cfg:
            out.up = _axis(cfg["up"], path, _line(cfg, "up"), "up")
        for kind in ("bodies", "sites"):
            table = cfg.get(kind) or {}
            if not isinstance(table, dict):
                raise yaml_error(path, _line(cfg, kind), f"roles: `{kind}:` must map role -> name")
            for role, name in table.items():
                getattr(out, kind)[str(role)] = str(name)
                out.lines[f"{kind}.{role}"] = _line(table, role)
        chains = cfg.get("chains") or {}
        if not isinstance(chains, dict):
            raise yaml_error(path, _line(cfg, "chains"), "roles: `chains:` must map chain -> {role: joint}")
        for chain, table in chains.items():
            if not isinstance(table, dict):
                raise yaml_error(path, _line(chains, chain), f"roles: chain {chain!r} must map role -> joint")
            known = CHAIN_ROLES.get(str(chain))
            out.chains[str(chain)] = {}
            for role, joint in table.items():
                if known is not None and role not in known:
                    raise yaml_error(path, _line(table, role), f"roles: chain {chain!r}: unknown role {role!r} "
                                     f"(known: {', '.join(known)})")
                out.chains[str(chain)][str(role)] = _signed(joint)
                out.lines[f"chains.{chain}.{role}"] = _line(table, role)
        return out

    # -- validation against the compiled model ------------------------------------------------------------
    def check_names(self, bodies: list[str], joints: list[str], sites: list[str]) -> None:
        """Every mapped name exists in the model: else an error naming the file, line and role."""
        bset, jset, sset = set(bodies), set(joints), set(sites)
        for role, name in self.bodies.items():
            if name not in bset:
                raise yaml_error(self.path, self.lines.get(f"bodies.{role}"),
                                 f"roles: bodies.{role}: {name!r} is not a body of the character")
        for role, name in self.sites.items():
            if name not in sset:
                raise yaml_error(self.path, self.lines.get(f"sites.{role}"),
                                 f"roles: sites.{role}: {name!r} is not a site of the model")
        for chain, table in self.chains.items():
            for role, (joint, _) in table.items():
                if joint not in jset:
                    raise yaml_error(self.path, self.lines.get(f"chains.{chain}.{role}"),
                                     f"roles: chains.{chain}.{role}: {joint!r} is not an actuated joint")

    # -- lookups -------------------------------------------------------------------------------------------
    def _missing(self, what: str, who: str = "") -> RoleError:
        by = f" (needed by {who})" if who else ""
        return RoleError(f"{self.path}: character {self.character!r} maps no role {what!r}{by}; add it under "
                         f"`roles:` (see docs/character.md)")

    def has_body(self, role: str) -> bool:
        return role in self.bodies

    def has_site(self, role: str) -> bool:
        return role in self.sites

    def body(self, role: str, who: str = "") -> str:
        try:
            return self.bodies[role]
        except KeyError:
            raise self._missing(f"bodies.{role}", who) from None

    def site(self, role: str, who: str = "") -> str:
        try:
            return self.sites[role]
        except KeyError:
            raise self._missing(f"sites.{role}", who) from None

    def joint(self, chain: str, role: str, who: str = "") -> tuple[str, float]:
        """(joint name, sign) of a joint role: + after the sign means the anatomical motion of the role."""
        try:
            return self.chains[chain][role]
        except KeyError:
            raise self._missing(f"chains.{chain}.{role}", who) from None

    def require(self, names: list[str], who: str) -> None:
        """Check once (at configure) that every role in `names` is mapped: `bodies.pelvis`,
        `sites.right_hand`, `chains.right_leg.knee_flexion`. Raises RoleError naming file and role."""
        for name in names:
            kind, _, rest = name.partition(".")
            if kind == "bodies":
                self.body(rest, who)
            elif kind == "sites":
                self.site(rest, who)
            elif kind == "chains":
                chain, _, role = rest.partition(".")
                self.joint(chain, role, who)
            else:
                raise ValueError(f"not a role path: {name!r}")

    def body_roles(self) -> list[str]:
        return list(self.bodies)

    def joint_aliases(self) -> dict[str, tuple[str, float]]:
        """Names a pose file may use for joint roles: `right_knee_flexion`, `spine_flexion`, ... ->
        (joint, sign)."""
        out: dict[str, tuple[str, float]] = {}
        for chain, table in self.chains.items():
            side = chain.split("_", 1)[0]
            prefix = f"{side}_" if side in SIDES else f"{chain}_"
            for role, value in table.items():
                out[prefix + role] = value
        return out

    def forward_axis(self) -> np.ndarray:
        return self.forward.copy()

    def up_axis(self) -> np.ndarray:
        return self.up.copy()

    def side_bodies(self, part: str) -> dict[str, str]:
        """{side: body} of a paired part (`foot`, `hand`, ...) for the sides the file maps."""
        return {s: self.bodies[f"{s}_{part}"] for s in SIDES if f"{s}_{part}" in self.bodies}


def roles_of(character: str | Path) -> Roles:
    """The roles of a character by name or path (reads its character.yaml; no MuJoCo)."""
    from gambol.sim.charconfig import resolve_character

    return Roles.from_source(resolve_character(character))


__all__ = ["Roles", "RoleError", "roles_of", "BODY_ROLES", "CHAIN_ROLES"]
