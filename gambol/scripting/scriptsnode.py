"""The script host node's wiring (nodes/scripts.py; `scripts` in launch files): runs Python controller
scripts with the paper's API.

    - id: scripts
      node: scripts
      params:
        controllers:                       # started when the graph starts
          - {file: controllers/dunk.py, class: DunkController, character: humanoid}
        library:                           # known, started on `select` (command, action or a script)
          - {file: controllers/jump.py, class: JumpToDunk}

Paths are relative to the launch file, the package root or gambol/controllers/. The scene and character
default to the sim node's (the runtime hands every node the sim's params: config key `sim_params`).
See docs/scripting.md.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

from gambol.control import SELECT_FROM_ACTIONS, ControllerNode
from gambol.node import QUEUED, Param
from gambol.scripting.host import ControllerSpec, ScriptHost, controllers_dir, resolve_script
from gambol.scripting.loader import ScriptError
from gambol.scripting.mirror import ModelMirror

SPEC_KEYS = {"file", "class", "character", "name", "params", "active"}
SPEC_TYPES = {"class": (str, "a class name"), "character": (str, "a character name"), "name": (str, "a name"),
              "params": (dict, "a mapping NAME: VALUE"), "active": (bool, "true or false")}


class SpecError(ValueError):
    """A bad controller entry; ``path`` is where it is in the params (`gambol launch` names its line)."""

    def __init__(self, message: str, path: tuple[Any, ...]) -> None:
        super().__init__(message)
        self.path = path


def _top_level_names(tree: ast.Module) -> set[str] | None:
    """Names a script binds at module level (classes, assignments, imports); None when a `from x import *`
    makes that unknowable."""
    names: set[str] = set()

    def visit(node: ast.AST) -> bool:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
                names.add(child.name)
                continue
            if isinstance(child, ast.Lambda):
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                for alias in child.names:
                    if alias.name == "*":
                        return False
                    names.add((alias.asname or alias.name).split(".")[0])
            elif isinstance(child, ast.Name) and isinstance(child.ctx, ast.Store):
                names.add(child.id)
            if not visit(child):
                return False
        return True

    return names if visit(tree) else None


def _check_class(path: Path, cls: str, where: str, at: tuple[Any, ...]) -> None:
    """`class:` names a class the script defines: checked from its text, without running it (a script that does
    not parse is left to the host, which reports it and loads it once it is fixed)."""
    from gambol.scripting.loader import MAX_SCRIPT_BYTES

    try:
        if path.stat().st_size > MAX_SCRIPT_BYTES:   # refused by the host when it loads it, not parsed here
            return
        tree = ast.parse(path.read_bytes(), str(path))
    except (SyntaxError, ValueError, OSError, RecursionError, MemoryError):
        return
    names = _top_level_names(tree)
    if names is not None and cls not in names:
        classes = sorted(n.name for n in tree.body if isinstance(n, ast.ClassDef))
        raise SpecError(f"{where}: no class {cls!r} in {path} (classes: {', '.join(classes) or 'none'})",
                        (*at, "class"))


def controller_specs(entries: list[Any], key: str, bases: list[Path], active: bool,
                     check_classes: bool = False) -> list[ControllerSpec]:
    """The `controllers` / `library` entries as specs; SpecError (a ValueError) names the first bad one."""
    out = []
    for i, raw in enumerate(entries):
        where = f"param '{key}'[{i}]"
        if isinstance(raw, str):
            raw = {"file": raw}
        if not isinstance(raw, dict) or "file" not in raw:
            raise SpecError(f"{where}: each controller is {{file, class, character, name, params}}, got {raw!r}",
                            (key, i))
        unknown = sorted(set(raw) - SPEC_KEYS, key=str)
        if unknown:
            raise SpecError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(SPEC_KEYS))})",
                            (key, i, unknown[0]))
        if not isinstance(raw["file"], str) or not raw["file"]:
            raise SpecError(f"{where}: 'file' must be a script path, got {raw['file']!r}", (key, i, "file"))
        for k, (typ, what) in SPEC_TYPES.items():
            if raw.get(k) is not None and not isinstance(raw[k], typ):
                raise SpecError(f"{where}: '{k}' must be {what}, got {raw[k]!r}", (key, i, k))
        try:
            path = resolve_script(raw["file"], bases)
        except ScriptError as exc:
            raise SpecError(f"{where}: {exc}", (key, i, "file")) from None
        if path.is_dir():
            raise SpecError(f"{where}: controller script {raw['file']!r} is a folder, not a script file",
                            (key, i, "file"))
        if not path.is_file():
            raise SpecError(f"{where}: controller script {raw['file']!r} not found", (key, i, "file"))
        if check_classes and raw.get("class"):
            _check_class(path, raw["class"], where, (key, i))
        out.append(ControllerSpec(path, raw.get("class"), str(raw.get("character", "")), str(raw.get("name", "")),
                                  dict(raw.get("params") or {}), bool(raw.get("active", active)), where))
    return out


class ScriptsNode(ControllerNode):
    """Runs controller scripts (start/step) on the script layer; hot-reloads them when their files change."""

    PARAMS = {
        "controllers": Param("list", [], "controllers started at launch: [{file, class, character, name, params}]"),
        "select_from_actions": SELECT_FROM_ACTIONS,
        "library": Param("list", [], "controllers started only when selected: same format"),
        "scene": Param("str", "", "scene the host mirrors for IK and sites (default: the sim node's)"),
        "character": Param("str", "", "character (default: the sim node's)"),
        "world": Param("dict", None, "World keyword arguments of the mirror (default: the sim node's `world`)"),
        "rate": Param("float", 0.0, "step() calls per simulated second (0: every state message)", min=0.0),
        "expiry": Param("float", 0.3, "seconds the script layer's targets live unless renewed", min=0.0),
        "step_budget_ms": Param("float", 10.0, "a start()/step() longer than this is reported; off lockstep the host "
                                "waits no longer for it (0: no budget)", min=0.0),
        "reload_check_s": Param("float", 0.5, "wall seconds between checks of the script files (0: no reload)",
                                min=0.0),
        "threads": Param("str", "auto", "run each controller in a worker thread so an overrun does not stall the "
                         "host: auto = off in lockstep, on otherwise", choices=("auto", "on", "off")),
        "default_blend": Param("float", 0.1, "seconds to blend into a pose that sets no blend of its own", min=0.0),
        "release_blend": Param("float", 0.2, "seconds over which released joints go back to lower layers",
                               min=0.0),
        "ik_gravity": Param("bool", True, "setIKTarget adds gravity feed-forward while the character is supported"),
        "ik_rate": Param("float", 3.0, "setIKTarget moves joint targets at most this fast toward the solution "
                         "(rad/s; 0: at once)", min=0.0),
        "search": Param("list", [], "extra folders to look for controller scripts in"),
    }
    INPUTS = {"state": True, "events": False, "commands": False, "actions": False}
    OUTPUTS = {"targets": QUEUED, "physics": QUEUED, "attach": QUEUED, "commands": QUEUED}

    @classmethod
    def check(cls, params: dict[str, Any], launch_file: str | None = None) -> None:
        """Before anything starts (gambol launch): each controller entry's shape, that its script exists and
        that the class it names is defined there."""
        bases = cls._bases_for(launch_file, params["search"])
        for key, active in (("controllers", True), ("library", False)):
            controller_specs(params[key], key, bases, active, check_classes=True)

    @staticmethod
    def _bases_for(launch: str | None, search: list[Any]) -> list[Path]:
        bases: list[Path] = []
        if launch:
            bases += [Path(launch).resolve().parent, Path(launch).resolve().parent.parent]
        bases += [Path(str(p)) for p in search]
        bases += [controllers_dir(), controllers_dir().parent, Path.cwd()]
        return bases

    def _sim_params(self) -> dict[str, Any]:
        return dict(self.config.get("sim_params") or {})

    def _bases(self) -> list[Path]:
        return self._bases_for(self.config.get("launch_file"), self.params["search"])

    def _specs(self, key: str, active: bool) -> list[ControllerSpec]:
        return controller_specs(self.params[key], key, self._bases(), active)

    def make_controller(self) -> ScriptHost:
        p = self.params
        sim = self._sim_params()
        scene = p["scene"] or sim.get("scene") or "flat"
        character = p["character"] or sim.get("character") or "humanoid"
        world = p["world"] if p["world"] is not None else sim.get("world") or {}
        bound = str(self.config.get("character") or "")   # several characters: the one this host drives
        mirror = ModelMirror(scene, character, world, characters=sim.get("characters") if bound else None,
                             character_id=bound)
        threads = p["threads"] == "on" or (p["threads"] == "auto" and not self.lockstep)
        try:
            host = ScriptHost(mirror, self._specs("controllers", True), library=self._specs("library", False),
                              host_id=self.id, rate=p["rate"], expiry=p["expiry"], step_budget_ms=p["step_budget_ms"],
                              reload_check_s=p["reload_check_s"], synchronous=not threads,
                              default_blend=p["default_blend"], release_blend=p["release_blend"],
                              ik_gravity=p["ik_gravity"], ik_rate=p["ik_rate"], search=self._bases(),
                              logger=self.log, graph_nodes=self.config.get("graph_nodes"))
        except ScriptError as exc:
            raise ValueError(str(exc)) from None
        return host

    def on_state(self, msg: dict[str, Any]) -> None:
        super().on_state(msg)
        if msg.get("tick", 0) % 100 == 0:
            self.report.update(self.controller.report())

    def deactivate(self) -> None:
        # a script hung in step() off lockstep: said before the host ends, naming its file and line (its worker
        # is a daemon thread, so the host's process still ends), and that controller failed
        for message, data in self.controller.fail_hung():
            self.error(message, **data)
            self.event("controller", controller=data["controller"], what="failed", reason="hung",
                       file=data["file"], where=data["where"])
        self.report.update(self.controller.report())
        self.controller.shutdown()

