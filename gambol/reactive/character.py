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
