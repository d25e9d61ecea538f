"""An animator's project folder, layered over the shipped library (docs/studio.md "Project folders").

    my_project/
      poses/<character>/*.yaml    poses of that character: a pose named like a shipped one overrides it
      sequences/*.yaml            sequence files, found by name before the shipped ones
      launch/*.yaml               launch files, found by name before the shipped ones
      nodes/*.py                  Python nodes: `node: my_node` runs nodes/my_node.py (docs/nodes.md)

The folder is the `GAMBOL_PROJECT` environment variable, which `gambol --project DIR ...` and `gambol studio`
set; the supervisor's nodes inherit it, so every tool (gambol launch, gambol pose, the sequencer, the sim)
sees the same layers. Nothing is ever written inside the installed package: the studio saves here.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV = "GAMBOL_PROJECT"


def project_dir() -> Path | None:
    """The project folder in force, or None (the shipped library alone)."""
    raw = os.environ.get(ENV, "").strip()
    return Path(raw).expanduser().resolve() if raw else None


def use_project(folder: str | Path | None) -> Path | None:
    """Put a project in force for this process and the nodes it starts (None or "": none)."""
    if not folder:
        os.environ.pop(ENV, None)
        return None
    path = Path(folder).expanduser().resolve()
    os.environ[ENV] = str(path)
    return path


LAYER_DIRS = ("poses", "sequences", "launch", "nodes")


def check_project(folder: str | Path, origin: str, must_exist: bool = True) -> Path:
    """A project folder named by the user (``origin``: `--project DIR` or `GAMBOL_PROJECT=DIR`), resolved.
    Raises ValueError, naming the origin, for a folder that does not exist (unless ``must_exist`` is false: the
    studio makes it when it first saves), a file, or a `poses`, `sequences`, `launch` or `nodes` in it that is not a
    folder: a mistyped path would otherwise leave the project silently out."""
    path = Path(folder).expanduser().resolve()
    if not path.exists():
        if must_exist:
            raise ValueError(f"{origin}: no such folder")
        return path
    if not path.is_dir():
        raise ValueError(f"{origin}: not a folder (a project folder holds {'/, '.join(LAYER_DIRS)}/)")
    for name in LAYER_DIRS:
        sub = path / name
        if sub.exists() and not sub.is_dir():
            raise ValueError(f"{origin}: {sub} is not a folder (the project's {name} live in a folder of that name)")
    return path


def pose_dir(character: str, project: Path | None = None) -> Path | None:
    """Where the project keeps the poses of ``character`` (it may not exist yet)."""
    root = project or project_dir()
    return None if root is None else root / "poses" / str(character)


def sequence_dir(project: Path | None = None) -> Path | None:
    root = project or project_dir()
    return None if root is None else root / "sequences"


def launch_dir(project: Path | None = None) -> Path | None:
    root = project or project_dir()
    return None if root is None else root / "launch"


def node_dir(project: Path | None = None) -> Path | None:
    """Where the project keeps its Python nodes (``nodes/my_node.py``: `node: my_node` in a launch file)."""
    root = project or project_dir()
    return None if root is None else root / "nodes"


def find_in(folder: Path | None, name: str | Path, suffixes: tuple[str, ...] = (".yaml", ".yml")) -> Path | None:
    """``name`` (a bare stem or stem.yaml) as a file of ``folder``, or None."""
    if folder is None or not folder.is_dir():
        return None
    p = Path(name)
    if p.parent != Path("."):
        return None
    stems = [p.name] if p.suffix in suffixes else [p.name + s for s in suffixes]
    for stem in stems:
        if (folder / stem).is_file():
            return folder / stem
    return None


def names_in(folder: Path | None) -> list[str]:
    if folder is None or not folder.is_dir():
        return []
    return sorted({p.stem for p in folder.iterdir() if p.suffix in (".yaml", ".yml") and p.is_file()})
