"""Finding characters and scenes, and reading character.yaml: the part of gambol.sim.character that needs no
MuJoCo, so that a node that only wants a character's files (a controller's pose library) does not import the
physics engine (~175 ms cold, glfw included). gambol.sim.character re-exports all of it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gambol.yamlio import LineDict, YamlError
from gambol.yamlio import load as load_yaml_file

ASSETS = Path(__file__).resolve().parent.parent / "assets"
CHARACTERS_DIR = ASSETS / "characters"
SCENES_DIR = ASSETS / "scenes"

# Keys of character.yaml with their meaning; anything else is reported as an error with its line.
CONFIG_KEYS = {
    "name", "mjcf", "root", "standing_height", "initial_pose", "settle", "poses", "kd_scaling", "defaults", "joints",
    "link_aliases", "effectors", "mirror", "feet", "hands", "skis", "collision", "limit_springs", "hold",
    "handback_blend", "notes", "roles",
}
JOINT_KEYS = {"ks", "kd", "torque", "limb"}


def yaml_error(path: str | Path | None, line: int | None, message: str) -> YamlError:
    """A YamlError whose message starts with `file:line:`."""
    where = f"{path}:{line}" if line else f"{path}"
    return YamlError(f"{where}: {message}")


class CharacterError(ValueError):
    """A character, scene or character.yaml cannot be used; the message says which file and why."""


@dataclass
class CharacterSource:
    """Where a character comes from: its MJCF and (optionally) its character.yaml."""

    name: str
    mjcf: Path
    cfg: dict[str, Any] = field(default_factory=dict)
    cfg_path: Path | None = None

    @property
    def poses_dir(self) -> Path | None:
        rel = self.cfg.get("poses")
        if rel is None:
            guess = self.mjcf.parent / "poses"
            return guess if guess.is_dir() and self.cfg_path is not None else None
        base = self.cfg_path.parent if self.cfg_path is not None else self.mjcf.parent
        return (base / str(rel)).resolve()


def resolve_scene(scene: str | Path) -> Path:
    """A scene name (`flat`, `dunk`, ...) or a path to an MJCF file."""
    path = Path(scene)
    if path.suffix == ".xml" or path.exists():
        if not path.is_file():
            raise CharacterError(f"scene file not found: {path}")
        return path.resolve()
    candidate = SCENES_DIR / f"{scene}.xml"
    if not candidate.is_file():
        known = sorted(p.stem for p in SCENES_DIR.glob("*.xml"))
        raise CharacterError(f"unknown scene {scene!r}; shipped scenes: {', '.join(known)}")
    return candidate


def resolve_character(character: str | Path) -> CharacterSource:
    """A shipped character name (`humanoid`), a folder holding character.yaml, a character.yaml, or an MJCF file.

    An MJCF file gets the character.yaml next to it only if that yaml names it in `mjcf:`.
    """
    path = Path(character)
    if path.suffix in (".yaml", ".yml"):
        return _source_from_yaml(path)
    if path.suffix == ".xml":
        if not path.is_file():
            raise CharacterError(f"character file not found: {path}")
        sibling = path.parent / "character.yaml"
        if sibling.is_file():
            cfg = _load_config(sibling)
            if _mjcf_path(sibling, cfg, cfg.get("mjcf", "")) == path.resolve():
                return _source_from_yaml(sibling, cfg)
        return CharacterSource(name=path.stem, mjcf=path.resolve())
    folder = path if path.is_dir() else CHARACTERS_DIR / str(character)
    yaml_path = folder / "character.yaml"
    if not yaml_path.is_file():
        known = sorted(p.name for p in CHARACTERS_DIR.iterdir() if (p / "character.yaml").is_file())
        raise CharacterError(f"unknown character {character!r}; shipped characters: {', '.join(known)}")
    return _source_from_yaml(yaml_path)


def _source_from_yaml(yaml_path: Path, cfg: dict[str, Any] | None = None) -> CharacterSource:
    cfg = cfg if cfg is not None else _load_config(yaml_path)
    mjcf_rel = cfg.get("mjcf")
    if not mjcf_rel:
        raise yaml_error(yaml_path, None, "character.yaml needs `mjcf:` (the MJCF file of the character)")
    mjcf = _mjcf_path(yaml_path, cfg, mjcf_rel)
    if not mjcf.is_file():
        raise yaml_error(yaml_path, _line(cfg, "mjcf"), f"mjcf file not found: {mjcf}")
    return CharacterSource(name=str(cfg.get("name", yaml_path.parent.name)), mjcf=mjcf, cfg=cfg,
                           cfg_path=yaml_path.resolve())


def _mjcf_path(yaml_path: Path, cfg: dict[str, Any], mjcf: Any) -> Path:
    """`mjcf: file.xml` (relative to the yaml) or `mjcf: {package: dm_control, path: suite/humanoid.xml}`: a
    file inside an installed Python package, read from there at run time (never copied)."""
    if not isinstance(mjcf, dict):
        return (yaml_path.parent / str(mjcf)).resolve()
    line = _line(cfg, "mjcf")
    unknown = set(mjcf) - {"package", "path"}
    if unknown or "package" not in mjcf or "path" not in mjcf:
        raise yaml_error(yaml_path, line, "`mjcf:` must be a file name or {package: NAME, path: FILE}")
    import importlib.util

    try:
        spec = importlib.util.find_spec(str(mjcf["package"]))
    except (ImportError, ValueError):
        spec = None
    if spec is None or not spec.submodule_search_locations:
        raise yaml_error(yaml_path, line, f"mjcf: Python package {mjcf['package']!r} is not installed "
                         f"(pip install {mjcf['package']})")
    return (Path(list(spec.submodule_search_locations)[0]) / str(mjcf["path"])).resolve()


def _line(cfg: Any, key: Any) -> int | None:
    return cfg.line_of(key) if isinstance(cfg, LineDict) else None


def _load_config(yaml_path: Path) -> dict[str, Any]:
    cfg = load_yaml_file(yaml_path)
    if not isinstance(cfg, dict):
        raise yaml_error(yaml_path, getattr(cfg, "line", 1), "character.yaml must be a mapping")
    for key in cfg:
        if key not in CONFIG_KEYS:
            raise yaml_error(yaml_path, _line(cfg, key),
                            f"unknown key {key!r} (known: {', '.join(sorted(CONFIG_KEYS))})")
    joints = cfg.get("joints") or {}
    if not isinstance(joints, dict):
        raise yaml_error(yaml_path, _line(cfg, "joints"), "`joints:` must map joint names to settings")
    for name, settings in joints.items():
        if not isinstance(settings, dict):
            raise yaml_error(yaml_path, _line(joints, name), f"joint {name!r}: expected a mapping of settings")
        for key, value in settings.items():
            if key not in JOINT_KEYS:
                raise yaml_error(yaml_path, _line(settings, key), f"joint {name!r}: unknown setting {key!r}")
            if key != "limb" and (not isinstance(value, (int, float)) or value < 0):
                raise yaml_error(yaml_path, _line(settings, key),
                                f"joint {name!r}: {key} must be a number >= 0, got {value!r}")
    if cfg.get("kd_scaling", "none") not in ("none", "sqrt"):
        raise yaml_error(yaml_path, _line(cfg, "kd_scaling"), "kd_scaling must be `none` or `sqrt`")
    return cfg


def mirror_map(cfg: dict[str, Any], joint_names: list[str]) -> dict[str, tuple[str, float]]:
    """joint -> (mirrored joint, sign). Built from `mirror: {swap: [[a, b]], negate: [...], map: {...}}`."""
    mirror = cfg.get("mirror") or {}
    swaps = [tuple(pair) for pair in mirror.get("swap", [["right_", "left_"]])]
    negate = set(mirror.get("negate", []))
    out: dict[str, tuple[str, float]] = {}
    for name in joint_names:
        other = name
        for a, b in swaps:
            if name.startswith(a):
                other = b + name[len(a):]
                break
            if name.startswith(b):
                other = a + name[len(b):]
                break
        if other not in joint_names:
            other = name
        out[name] = (other, -1.0 if name in negate else 1.0)
    for name, value in (mirror.get("map") or {}).items():
        other, sign = value
        out[name] = (str(other), float(sign))
    return out
