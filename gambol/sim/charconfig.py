"""Finding characters and scenes, and reading character.yaml: the part of gambol.sim.character that needs no
MuJoCo, so that a node that only wants a character's files (a controller's pose library) does not import the
physics engine (~175 ms cold, glfw included). gambol.sim.character re-exports all of it.
"""

from __future__ import annotations

import math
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
GAIN_KEYS = ("ks", "kd", "torque")                                       # `defaults:` and each joint's gains
LIMIT_SPRING_KEYS = ("kse", "kse2", "kde", "exp_clip", "margin_deg")     # `limit_springs:`
HOLD_KEYS = ("gain", "damping")                                          # `hold:`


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
    if path.exists() and not path.is_file() and not path.is_dir():
        raise CharacterError(f"character {path}: not a regular file (a FIFO, device or socket); give an MJCF "
                             f".xml file, a character.yaml or a folder holding one")
    if path.suffix in (".yaml", ".yml"):
        if not path.is_file():
            raise CharacterError(f"character file not found: {path}")
        return _source_from_yaml(path)
    if path.suffix.lower() == ".urdf":
        raise CharacterError(f"character {path}: a URDF file; gambol reads MJCF (.xml): convert it first "
                             f"(m = mujoco.MjModel.from_xml_path('{path.name}'); "
                             f"mujoco.mj_saveLastXML('{path.stem}.xml', m)) and add a free joint to its root")
    if path.suffix == ".xml":
        if not path.is_file():
            raise CharacterError(f"character file not found: {path}")
        sibling = path.parent / "character.yaml"
        if sibling.is_file():
            cfg = _load_config(sibling)
            if _mjcf_path(sibling, cfg, cfg.get("mjcf", "")) == path.resolve():
                return _source_from_yaml(sibling, cfg)
        return CharacterSource(name=path.stem, mjcf=path.resolve())
    if path.is_dir():
        if not (path / "character.yaml").is_file():
            raise CharacterError(f"character {path}: a folder without character.yaml; give the MJCF .xml file "
                                 f"itself, or add a character.yaml naming it in `mjcf:` (docs/character.md)")
        return _source_from_yaml(path / "character.yaml")
    if path.is_file():
        raise CharacterError(f"character {path}: not a character file ({path.suffix or 'no suffix'}); give an "
                             f"MJCF .xml file, a character.yaml or a folder holding one")
    known = sorted(p.name for p in CHARACTERS_DIR.iterdir() if (p / "character.yaml").is_file())
    name = str(character)
    if not name or "/" in name or "\\" in name or name.startswith("."):
        raise CharacterError(f"character not found: {name!r} (no such file or folder); shipped characters: "
                             f"{', '.join(known)}")
    yaml_path = CHARACTERS_DIR / name / "character.yaml"
    if not yaml_path.is_file():
        from gambol.suggest import did_you_mean

        raise CharacterError(f"unknown character {name!r}{did_you_mean(name, known)}; shipped characters: "
                             f"{', '.join(known)}; or give a path to an MJCF .xml file")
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
            if key != "limb" and not _number_at_least(value, 0.0):
                raise yaml_error(yaml_path, _line(settings, key),
                                f"joint {name!r}: {key} must be a finite number >= 0, got {value!r}")
    for section, keys in (("defaults", GAIN_KEYS), ("limit_springs", LIMIT_SPRING_KEYS), ("hold", HOLD_KEYS)):
        table = cfg.get(section)
        if table is None:
            continue
        if not isinstance(table, dict):
            raise yaml_error(yaml_path, _line(cfg, section), f"`{section}:` must be a mapping of {', '.join(keys)}")
        for key, value in table.items():
            if key not in keys:
                raise yaml_error(yaml_path, _line(table, key),
                                 f"{section}: unknown key {key!r} (known: {', '.join(keys)})")
            if not _number_at_least(value, 0.0):
                raise yaml_error(yaml_path, _line(table, key),
                                 f"{section}: {key} must be a finite number >= 0, got {value!r}")
    for key, low, what in (("settle", 0.0, ">= 0 (seconds)"), ("handback_blend", 0.0, ">= 0 (seconds)"),
                           ("standing_height", None, "> 0 (metres)")):
        if key in cfg and not _number_at_least(cfg[key], low):
            raise yaml_error(yaml_path, _line(cfg, key), f"{key} must be a finite number {what}, got {cfg[key]!r}")
    for key in ("name", "root", "initial_pose", "poses"):
        if key in cfg and not isinstance(cfg[key], str):
            raise yaml_error(yaml_path, _line(cfg, key), f"{key} must be a name, got {cfg[key]!r}")
    if cfg.get("kd_scaling", "none") not in ("none", "sqrt"):
        raise yaml_error(yaml_path, _line(cfg, "kd_scaling"), "kd_scaling must be `none` or `sqrt`")
    _check_mirror_shape(yaml_path, cfg)
    if "poses" in cfg and not (yaml_path.parent / cfg["poses"]).is_dir():
        raise yaml_error(yaml_path, _line(cfg, "poses"),
                         f"poses: folder not found: {(yaml_path.parent / cfg['poses']).resolve()}")
    return cfg


def _check_mirror_shape(yaml_path: Path, cfg: dict[str, Any]) -> None:
    """`mirror: {swap: [[a, b]], negate: [joint, ...], map: {joint: [joint, sign]}}` (names checked at load)."""
    mirror = cfg.get("mirror")
    if mirror is None:
        return
    line = _line(cfg, "mirror")
    if not isinstance(mirror, dict):
        raise yaml_error(yaml_path, line, "`mirror:` must be a mapping {swap, negate, map}")
    for key in mirror:
        if key not in ("swap", "negate", "map"):
            raise yaml_error(yaml_path, _line(mirror, key), f"mirror: unknown key {key!r} (known: swap, negate, map)")
    swap = mirror.get("swap", [])
    if not isinstance(swap, list) or not all(isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p)
                                             for p in swap):
        raise yaml_error(yaml_path, _line(mirror, "swap"), "mirror: swap must be a list of name prefix pairs, "
                         "like [[right_, left_]]")
    negate = mirror.get("negate", [])
    if not isinstance(negate, list) or not all(isinstance(x, str) for x in negate):
        raise yaml_error(yaml_path, _line(mirror, "negate"), "mirror: negate must be a list of joint names")
    table = mirror.get("map") or {}
    if not isinstance(table, dict):
        raise yaml_error(yaml_path, _line(mirror, "map"), "mirror: map must map joint -> [joint, sign]")
    for name, value in table.items():
        if not (isinstance(value, list) and len(value) == 2 and isinstance(value[0], str)
                and value[1] in (1, -1) and not isinstance(value[1], bool)):
            raise yaml_error(yaml_path, _line(table, name), f"mirror: map: {name!r} must be [joint, 1] or "
                             f"[joint, -1], got {value!r}")


def check_mirror_names(source: CharacterSource, joint_names: list[str]) -> None:
    """Every joint `mirror: negate/map` names is an actuated joint of the character (else file:line)."""
    mirror = source.cfg.get("mirror") or {}
    known = set(joint_names)
    path = source.cfg_path or source.mjcf
    table = mirror.get("map") or {}
    named = [(n, _line(mirror, "negate"), "negate") for n in mirror.get("negate", [])]
    named += [(n, _line(table, n), "map") for n in table] + [(v[0], _line(table, n), "map") for n, v in table.items()]
    for name, line, key in named:
        if name not in known:
            raise yaml_error(path, line, f"mirror: {key}: {name!r} is not an actuated joint of {source.mjcf.name}")


def _number_at_least(value: Any, low: float | None) -> bool:
    """A finite int or float (not a bool) >= low; None: > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return False
    return value > 0 if low is None else value >= low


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
