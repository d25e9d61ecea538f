"""Constants of the character the controllers may use (from its character.yaml, never from MuJoCo)."""

from __future__ import annotations

from functools import lru_cache


@lru_cache(maxsize=8)
def joint_gains(character: str = "humanoid") -> dict[str, tuple[float, float]]:
    """{joint: (ks_joint N m/rad, kd N m s/rad)} from character.yaml `joints:` (with its `defaults:`)."""
    from gambol.sim.character import resolve_character

    cfg = resolve_character(character).cfg or {}
    defaults = cfg.get("defaults") or {}
    out: dict[str, tuple[float, float]] = {}
    for name, spec in (cfg.get("joints") or {}).items():
        spec = spec or {}
        out[str(name)] = (float(spec.get("ks", defaults.get("ks", 300.0))),
                          float(spec.get("kd", defaults.get("kd", 30.0))))
    return out


# The gambol humanoid's joint suffixes (what the controllers' pose tables are written in) and the roles
# they stand for: `right_` + `hip_y` is the right leg's hip flexion on any character that maps that role.
SUFFIX_ROLES: dict[str, tuple[str, str]] = {
    "shoulder_y": ("arm", "shoulder_flexion"), "shoulder_x": ("arm", "shoulder_abduction"),
    "shoulder_z": ("arm", "shoulder_rotation"), "elbow": ("arm", "elbow_flexion"),
    "hip_y": ("leg", "hip_flexion"), "hip_x": ("leg", "hip_abduction"), "hip_z": ("leg", "hip_rotation"),
    "knee": ("leg", "knee_flexion"), "ankle_y": ("leg", "ankle_flexion"), "ankle_x": ("leg", "ankle_inversion"),
}
CENTRAL_ROLES: dict[str, tuple[str, str]] = {
    "waist_y": ("spine", "flexion"), "waist_x": ("spine", "lateral"), "waist_z": ("spine", "rotation"),
    "neck_y": ("neck", "flexion"), "neck_x": ("neck", "lateral"),
}


def role_joint(roles, name: str) -> tuple[str, float] | None:
    """(joint, sign) on a character for a gambol-humanoid joint name used as a role (`right_hip_y` -> the
    right leg's hip_flexion role, `waist_y` -> the spine's flexion), None when its file does not map it."""
    if name in CENTRAL_ROLES:
        chain, role = CENTRAL_ROLES[name]
    else:
        side, _, suffix = name.partition("_")
        if side not in ("right", "left") or suffix not in SUFFIX_ROLES:
            return None
        limb, role = SUFFIX_ROLES[suffix]
        chain = f"{side}_{limb}"
    return (roles.chains.get(chain) or {}).get(role)


def by_roles(roles, q: dict[str, float]) -> dict[str, float]:
    """Targets written in the gambol humanoid's joint names, moved to a character's own joints through its
    roles (value times the role's sign); joints whose role the file does not map are left out. Order kept."""
    out: dict[str, float] = {}
    for name, value in q.items():
        found = role_joint(roles, name)
        if found is not None:
            out[found[0]] = found[1] * value
    return out
