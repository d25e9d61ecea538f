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

from pathlib import Path
from typing import Any

from gambol.control import SELECT_FROM_ACTIONS, ControllerNode
from gambol.node import QUEUED, Param
from gambol.scripting.host import ControllerSpec, ScriptHost, controllers_dir, resolve_script
from gambol.scripting.loader import ScriptError
from gambol.scripting.mirror import ModelMirror

SPEC_KEYS = {"file", "class", "character", "name", "params", "active"}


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

    def _sim_params(self) -> dict[str, Any]:
        return dict(self.config.get("sim_params") or {})

    def _bases(self) -> list[Path]:
        bases: list[Path] = []
        launch = self.config.get("launch_file")
        if launch:
            bases += [Path(launch).resolve().parent, Path(launch).resolve().parent.parent]
        bases += [Path(p) for p in self.params["search"]]
        bases += [controllers_dir(), controllers_dir().parent, Path.cwd()]
        return bases

    def _specs(self, key: str, active: bool) -> list[ControllerSpec]:
        out = []
        bases = self._bases()
        for i, raw in enumerate(self.params[key]):
            where = f"param '{key}'[{i}]"
            if isinstance(raw, str):
                raw = {"file": raw}
            if not isinstance(raw, dict) or "file" not in raw:
                raise ValueError(f"{where}: each controller is {{file, class, character, name, params}}, got {raw!r}")
            unknown = sorted(set(raw) - SPEC_KEYS)
            if unknown:
                raise ValueError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(sorted(SPEC_KEYS))})")
            try:
                path = resolve_script(raw["file"], bases)
            except ScriptError as exc:
                raise ValueError(f"{where}: {exc}") from None
            out.append(ControllerSpec(path, raw.get("class"), str(raw.get("character", "")), str(raw.get("name", "")),
                                      dict(raw.get("params") or {}), bool(raw.get("active", active)), where))
        return out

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
                              logger=self.log)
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

