"""Launch files: parse, validate every mistake before anything starts, and wire the graph.

A launch file (docs/launch.md) lists nodes with an ``id``, what to run (``node:`` a Python node
module, or ``exec:`` any executable that speaks docs/protocol.md), ``params``, extra ``inputs``,
a ``respawn`` policy and flags. Topics are global names; a node's inputs are wired to every node
that publishes that topic.
"""

from __future__ import annotations

import copy
import importlib
import json
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from gambol import params as params_mod
from gambol import yamlio
from gambol.runner import load_node_class, resolve_module
from gambol.yamlio import LineDict

IMPLICIT_OUTPUTS = ("events", "_hb")
NODE_KEYS = {"id", "node", "exec", "params", "inputs", "respawn", "lockstep", "gui", "doc", "args", "env", "ends_graph",
             "cpus", "standby", "character", "priority"}
TOP_KEYS = {"name", "description", "transport", "host", "curve", "duration", "lockstep", "nodes",
            "lockstep_timeout_s", "handshake_timeout_s", "heartbeat_s", "peer_timeout_s", "lockstep_cpus",
            "params_files"}
LOCKSTEP_CPUS = ("auto", "off")


class LaunchError(ValueError):
    """A mistake in a launch file, with ``file:line``."""


@dataclass
class Respawn:
    policy: str = "never"  # never | on-failure | always
    max_retries: int = 3
    backoff_s: float = 0.5


@dataclass
class NodeSpec:
    id: str
    argv: list[str]
    executable: str
    params: dict[str, Any]
    inputs: list[str]
    required_inputs: list[str]
    outputs: list[str]
    policies: dict[str, str]
    respawn: Respawn
    lockstep: bool
    gui: bool
    env: dict[str, str]
    line: int
    describe: dict[str, Any] = field(default_factory=dict)
    ends_graph: bool = False
    cpus: list[int] | None = None  # the CPUs its main thread runs on (launch file `cpus:`); None: the OS decides
    character: str = ""  # bound to one character of a multi-character sim (launch key `character:`, docs/multi.md)
    priority: str = "auto"  # scheduling (launch key `priority:`: auto | normal | realtime; gambol.node.apply_priority)


@dataclass
class Graph:
    name: str
    file: str
    nodes: list[NodeSpec]
    transport: str = "ipc"
    host: str = "127.0.0.1"
    curve: dict[str, Any] | None = None
    duration: float | None = None
    lockstep: bool = False
    settings: dict[str, float] = field(default_factory=dict)
    lockstep_cpus: str = "auto"  # auto: in lockstep, the sim's main thread on one CPU, the participants' on others

    def node(self, node_id: str) -> NodeSpec:
        for n in self.nodes:
            if n.id == node_id:
                return n
        raise KeyError(node_id)

    def publishers(self, topic: str) -> list[NodeSpec]:
        return [n for n in self.nodes if topic in n.outputs]


def _cpus(raw: Any, where: str) -> list[int]:
    """A node's `cpus:` list, checked against the CPUs this process may use (the nodes run on this machine)."""
    allowed = available_cpus()
    if not allowed:
        raise LaunchError(f"{where}: 'cpus' needs CPU affinity, which this system does not offer (Linux does)")
    if not isinstance(raw, list) or not raw or not all(isinstance(c, int) and not isinstance(c, bool) for c in raw):
        raise LaunchError(f"{where}: 'cpus' must be a non-empty list of CPU numbers, like [0] or [1, 2]")
    bad = [c for c in raw if c not in allowed]
    if bad:
        raise LaunchError(f"{where}: CPU {bad[0]} is not available here (CPUs: {', '.join(map(str, allowed))})")
    return sorted(set(raw))


def namespaced(topic: str, character: str) -> str:
    """A topic as a node bound to ``character`` has it on the wire: `state` -> `red/state` (docs/multi.md)."""
    from gambol import codec

    return f"{character}/{topic}" if topic in codec.character_topics() else topic


def _character_key(nd: LineDict) -> str:
    if "character" not in nd:
        return ""
    value = nd["character"]
    if not isinstance(value, str) or not value or not value.replace("_", "").isalnum() or not value[0].isalpha():
        raise LaunchError(f"{nd.where('character')}: 'character' names one of the sim's characters, like red, "
                          f"got {value!r}")
    if nd.get("id") == "sim":
        raise LaunchError(f"{nd.where('character')}: the sim holds every character (its `characters` list): "
                          "'character' binds a controller node to one of them, not the sim")
    return value


def _check_characters(specs: list[NodeSpec], nodes_raw: Any, file: Path) -> None:
    """The multi-character checks of the graph (docs/multi.md): a node bound to a character needs that character
    in the sim's `characters` list; a node publishes no other character's topics and no character's State (the
    sim's). The characters' entries themselves are the sim's params' check (gambol.sim.check)."""
    from gambol import codec
    from gambol.suggest import did_you_mean

    raw = {nd.get("id"): nd for nd in nodes_raw if isinstance(nd, LineDict)}
    sim = next((n for n in specs if n.id == "sim"), None)
    sim_nd = raw.get("sim")
    pmap = sim_nd.get("params") if isinstance(sim_nd, LineDict) else None
    chars = sim.params.get("characters") if sim is not None else None
    if isinstance(pmap, LineDict) and isinstance(pmap.get("characters"), list) and not pmap["characters"] \
            and not chars:
        raise LaunchError(f"{pmap.where('characters')}: node 'sim': 'characters' is an empty list: list the "
                          "characters ({id: red, ...}), or leave the key out for the single-character sim")
    ids = [str(c.get("id")) for c in (chars or []) if isinstance(c, dict)]
    for n in specs:
        nd = raw.get(n.id)
        where = nd.where("character") if isinstance(nd, LineDict) and "character" in nd else f"{file}:{n.line}"
        if n.character and n.character not in ids:
            known = f"the sim's characters: {', '.join(ids)}" if ids else \
                "the sim has no `characters` list" if sim is not None else "the graph has no sim node"
            raise LaunchError(f"{where}: node '{n.id}' is bound to character '{n.character}'"
                              f"{did_you_mean(n.character, ids)} ({known})")
        if n.id == "sim" or not ids:
            continue
        plain = [t for t in n.required_inputs if t in codec.character_topics()
                 and not any(t in o.outputs for o in specs if o.id != n.id)] if not n.character else []
        if plain:
            raise LaunchError(f"{file}:{n.line}: node '{n.id}' needs topic '{plain[0]}', which exists once per "
                              f"character here ({', '.join(f'{c}/{plain[0]}' for c in ids)}): bind the node to "
                              f"one with `character: {ids[0]}` (docs/multi.md)")
        for topic in n.outputs:
            ns, base = codec.split_character_topic(topic)
            if ns not in ids:
                continue
            if n.character and ns != n.character:
                raise LaunchError(f"{where}: node '{n.id}' is bound to character '{n.character}' but publishes "
                                  f"'{topic}', character {ns}'s topic: a bound node drives its own character only")


def _check_state_publishers(specs: list[NodeSpec], file: Path) -> None:
    """In a graph with a sim, only the sim publishes State (`state`, a character's `red/state`): another node's
    would reach every controller beside the sim's, two States a tick (a replay graph has no sim: its replay node
    publishes the recorded ones)."""
    from gambol import codec

    if not any(n.id == "sim" for n in specs):
        return
    for n in specs:
        for topic in n.outputs if n.id != "sim" else ():
            if codec.split_character_topic(topic)[1] == "state":
                raise LaunchError(f"{file}:{n.line}: node '{n.id}' publishes '{topic}': only the sim publishes "
                                  "State in a graph with a sim")


def available_cpus() -> list[int]:
    """The CPUs this process may run on; [] where the OS has no affinity calls (placement is then skipped)."""
    getaff = getattr(os, "sched_getaffinity", None)
    return sorted(getaff(0)) if getaff is not None else []


def _lockstep_cpus(doc: LineDict) -> str:
    value = doc.get("lockstep_cpus", "auto")
    if isinstance(value, bool):  # YAML 1.1 reads a bare `off` as false (and `on` as true)
        value = "auto" if value else "off"
    if value not in LOCKSTEP_CPUS:
        raise LaunchError(f"{doc.where('lockstep_cpus')}: lockstep_cpus is auto or off, not {value!r}")
    return str(value)


def place_lockstep(sim: str, participants: list[str], cpus: list[int]) -> dict[str, list[int]]:
    """Main-thread CPUs for a lockstep graph (lockstep_cpus: auto): the sim on the first CPU, the participants
    spread over the others. A lockstep tick is a relay (sim, then every participant, then the sim), and on a
    virtual machine the scheduler moving the relay's threads between CPUs, or stacking two on one, cost more
    than the work (docs/performance.md). Fewer than two CPUs, or no participants: no placement."""
    if len(cpus) < 2 or not participants:
        return {}
    out = {sim: [cpus[0]]}
    rest = cpus[1:]
    for i, p in enumerate(participants):
        out[p] = [rest[i % len(rest)]]
    return out


def _priority(nd: LineDict) -> str:
    """Launch key ``priority``: auto (real-time scheduling for the live input path in realtime graphs), normal,
    or realtime (docs/launch.md)."""
    value = nd.get("priority", "auto")
    if value not in ("auto", "normal", "realtime"):
        raise LaunchError(f"{nd.where('priority')}: 'priority' must be auto, normal or realtime, got {value!r}")
    return str(value)


def lockstep_io_cpus(cpus: list[int]) -> list[int]:
    """Where the lockstep graph's ZeroMQ I/O threads run: every CPU but the sim's. The sim does most of a tick's
    work (physics, the State); the participants mostly wait, and yield at every check while they do, so an
    I/O thread there runs at once and never preempts the physics."""
    return list(cpus[1:]) if len(cpus) >= 2 else []


def find_launch_file(name: str) -> Path:
    """A path, or the name of a shipped launch file (``stand`` or ``stand.yaml``)."""
    from gambol.project import find_in, launch_dir

    p = Path(name)
    if p.exists() and not p.is_dir():  # a folder of that name (./spar from a run) never hides the shipped demo
        return p
    mine = find_in(launch_dir(), p)  # the project folder's launch files come before the shipped ones
    if mine is not None:
        return mine
    stem = p.name if p.suffix else p.name + ".yaml"
    shipped = resources.files("gambol.launch").joinpath(stem)
    if shipped.is_file():
        return Path(str(shipped))
    if p.is_dir():
        raise LaunchError(f"{name}: a folder, not a launch file (shipped ones: {', '.join(shipped_launch_files())})")
    raise LaunchError(f"{name}: no such launch file (shipped ones: {', '.join(shipped_launch_files())})")


def shipped_launch_files() -> list[str]:
    return sorted(p.name for p in resources.files("gambol.launch").iterdir() if p.name.endswith(".yaml"))


def _standby_spec(primary: NodeSpec, nd: LineDict, seen: dict[str, int]) -> tuple[NodeSpec, str]:
    """`standby: 1`: a hot-standby replica of ``primary`` (same program, params, respawn), id ``<id>_standby``.
    The sim sends its targets to the standby rows of their layer (docs/reactive.md "Hot standby")."""
    where = nd.where("standby")
    if nd["standby"] not in (0, 1) or isinstance(nd["standby"], bool):
        raise LaunchError(f"{where}: standby is 0 or 1 (one hot-standby replica), not {nd['standby']!r}")
    if primary.id == "sim":
        raise LaunchError(f"{where}: the sim cannot have a standby")
    sid = f"{primary.id}_standby"
    if sid in seen:
        raise LaunchError(f"{where}: the standby's id '{sid}' is taken (line {seen[sid]})")
    seen[sid] = nd.line_of("standby")
    spec = NodeSpec(sid, list(primary.argv), primary.executable, copy.deepcopy(primary.params),
                    list(primary.inputs), list(primary.required_inputs), list(primary.outputs),
                    dict(primary.policies), Respawn(**vars(primary.respawn)), primary.lockstep, primary.gui,
                    dict(primary.env), seen[sid], dict(primary.describe), False, primary.cpus, primary.character,
                    primary.priority)
    return spec, where


def _raised_at(exc: BaseException) -> str:
    """``FILE:LINE: `` of where ``exc`` was raised (its innermost frame outside the import machinery)."""
    import traceback

    if isinstance(exc, SyntaxError) and exc.filename:
        return f"{exc.filename}:{exc.lineno or 0}: "
    frames = [f for f in traceback.extract_tb(exc.__traceback__) if not f.filename.startswith("<frozen")
              and "importlib" not in Path(f.filename).parts]
    return f"{frames[-1].filename}:{frames[-1].lineno}: " if frames else ""


def _load_node(modname: str, where: str) -> tuple[type, dict[str, Any]]:
    """The node class of ``modname`` and its description. Whatever its module does at import (raises, exits,
    recurses) is one line naming the module's file and line, never a traceback (``--debug`` shows it)."""
    from gambol.cli import debugging

    try:
        try:
            cls = load_node_class(modname)
        except ModuleNotFoundError as exc:
            missing = exc.name or ""
            target = resolve_module(modname)
            if not (missing and (target == missing or target.startswith(missing + "."))):
                raise
            # the node's module itself: a user's node next to the launch file or in the project's nodes/
            found = _user_node_dir(target.split(".")[0], where)
            if found is None:
                raise LaunchError(f"{where}: {_unknown_node(modname, target, where)}") from None
            if str(found) not in sys.path:
                sys.path.append(str(found))   # after the installed packages: a user's file never shadows them
            importlib.invalidate_caches()
            cls = load_node_class(modname)
        clash = _user_node_dir(modname.split(":")[0], where) if resolve_module(modname).startswith("gambol.nodes.") \
            else None
        if clash is not None:
            name = modname.split(":")[0]
            raise LaunchError(f"{where}: node '{name}' is a shipped node, and {clash / name}.py has its name: "
                              f"rename yours (node: my_{name}) to run it")
    except LaunchError:
        raise
    except ModuleNotFoundError as exc:
        if debugging():
            raise
        raise LaunchError(f"{where}: cannot load node '{modname}': {_raised_at(exc)}{exc}") from None
    except (ImportError, AttributeError) as exc:
        if debugging():
            raise
        raise LaunchError(f"{where}: cannot load node '{modname}': {exc}") from None
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 - the module's own code failed at import (SystemExit too)
        if debugging():
            raise
        text = " ".join(str(exc.msg if isinstance(exc, SyntaxError) else exc).split())
        text = text if len(text) <= 300 else text[:297] + "..."
        raise LaunchError(f"{where}: cannot load node '{modname}': {_raised_at(exc)}{type(exc).__name__}"
                          f"{': ' + text if text else ''}") from None
    params = getattr(cls, "PARAMS", None)
    if not isinstance(params, dict):
        raise LaunchError(f"{where}: node '{modname}': PARAMS must be a mapping NAME: Param(...), got "
                          f"{type(params).__name__}")
    for name, param in params.items():
        if not isinstance(name, str) or not isinstance(param, params_mod.Param):
            raise LaunchError(f"{where}: node '{modname}': PARAMS[{name!r}] must be a Param(type, default, doc), "
                              f"got {type(param).__name__} ({param!r:.60})")
    problem = _declaration_problem(cls)
    if problem:
        raise LaunchError(f"{where}: node '{modname}': {_class_at(cls)}{problem}")
    ctl = getattr(cls, "CONTROLLER", None)   # a controller_node(Controller class): its hooks too
    problem = _controller_hook_problem(ctl) if isinstance(ctl, type) else ""
    if problem:
        raise LaunchError(f"{where}: node '{modname}': {_class_at(ctl)}{problem}")
    try:
        desc = cls.describe()
    except Exception as exc:  # noqa: BLE001 - a node class of the user's that cannot describe itself
        if debugging():
            raise
        raise LaunchError(f"{where}: node '{modname}': cannot describe itself: {_raised_at(exc)}"
                          f"{type(exc).__name__}: {exc}") from None
    return cls, desc


# The fastest a node's update() may be asked to run (its RATE, Hz): more is a busy loop, not a rate.
MAX_NODE_RATE = 10000.0


def _user_node_dir(name: str, where: str) -> Path | None:
    """The folder holding a user's node module ``name`` (``name.py`` or a package ``name/``): the launch file's
    folder, then the project's ``nodes/`` (docs/nodes.md "Where a node goes"); None: neither has it."""
    from gambol.project import node_dir

    for folder in (Path(where.rsplit(":", 1)[0]).parent, node_dir()):
        if folder is not None and name and ((folder / f"{name}.py").is_file()
                                            or (folder / name / "__init__.py").is_file()):
            return folder.resolve()
    return None


def _unknown_node(modname: str, target: str, where: str) -> str:
    from gambol.project import node_dir
    from gambol.runner import shipped_nodes
    from gambol.suggest import did_you_mean

    top = target.split(".")[0]
    folders = [str(Path(where.rsplit(":", 1)[0]).parent)] + ([str(node_dir())] if node_dir() else [])
    if "." in modname.split(":")[0]:
        return (f"unknown node '{modname}': no module '{top}' where Python looks (sys.path), nor {top}.py or {top}/ "
                f"in {' or '.join(folders)}")
    mine = [f.stem for d in folders if Path(d).is_dir() for f in Path(d).glob("*.py") if f.stem.isidentifier()]
    return (f"unknown node '{modname}'{did_you_mean(top, [*shipped_nodes(), *mine])}: not a shipped node "
            f"({', '.join(shipped_nodes())}), nor {top}.py in {' or '.join(folders)}")


def _class_at(cls: type) -> str:
    """``FILE:LINE: `` of a class's definition (for a mistake in its declarations), or nothing."""
    import inspect

    try:
        return f"{inspect.getsourcefile(cls)}:{inspect.getsourcelines(cls)[1]}: "
    except (OSError, TypeError):
        return ""


def _declaration_problem(cls: type) -> str:
    """What is wrong with a node class's declarations (PARAMS, INPUTS, OUTPUTS, RATE, LOCKSTEP, TICKS), or ''."""
    from gambol.bus import LATEST, QUEUED
    from gambol.node import Node

    for name, param in cls.PARAMS.items():
        if param.type not in params_mod._TYPES:
            return f"PARAMS[{name!r}]: unknown type {param.type!r} (types: {', '.join(params_mod._TYPES)})"
        for bound in ("min", "max"):
            value = getattr(param, bound)
            if value is not None and (not _is_number(value) or not math.isfinite(value)):
                return f"PARAMS[{name!r}]: {bound} must be a finite number, got {value!r}"
        if param.min is not None and param.max is not None and param.min > param.max:
            return f"PARAMS[{name!r}]: min {param.min!r} is above max {param.max!r}"
        if param.choices is not None and not isinstance(param.choices, (tuple, list)):
            return f"PARAMS[{name!r}]: choices must be a list, got {type(param.choices).__name__}"
        if param.default is not None:
            try:
                param.check(name, param.default)
            except params_mod.ParamError as exc:
                return f"PARAMS[{name!r}]: its default does not pass its own declaration: {exc}"
            except TypeError as exc:   # a default that cannot be compared with its bounds
                return f"PARAMS[{name!r}]: its default does not pass its own declaration: {exc}"
    for attr, kind, values in (("INPUTS", "true (required) or false", (True, False)),
                               ("OUTPUTS", f"{LATEST!r} or {QUEUED!r} (LATEST or QUEUED)", (LATEST, QUEUED))):
        table = getattr(cls, attr, None)
        if not isinstance(table, dict):
            return f"{attr} must be a mapping TOPIC: {kind}, got {type(table).__name__}"
        for topic, value in table.items():
            if not isinstance(topic, str) or not topic:
                return f"{attr}: {topic!r} is not a topic name"
            if not any(value is v or (isinstance(value, str) and value == v) for v in values):
                return f"{attr}[{topic!r}] must be {kind}, got {value!r}"
    rate = getattr(cls, "RATE", None)
    if rate is not None and (not _is_number(rate) or not math.isfinite(rate) or not 0 < rate <= MAX_NODE_RATE):
        return f"RATE must be None or a number of Hz in (0, {MAX_NODE_RATE:g}], got {rate!r}"
    for flag in ("LOCKSTEP", "TICKS"):
        if not isinstance(getattr(cls, flag, None), bool):
            return f"{flag} must be True or False, got {getattr(cls, flag, None)!r}"
    if cls.TICKS and getattr(cls, "tick", None) is Node.tick:
        return "TICKS = True needs a tick() method (one control tick; False ends the run)"
    return _hook_problem(cls)


# The hooks a Python node overrides (gambol.node.Node) and how many arguments the runtime passes each.
NODE_HOOKS = {"configure": 0, "activate": 0, "on_message": 2, "on_state": 1, "update": 1, "tick": 0,
              "deactivate": 0, "shutdown": 0}
# What a C++ node (cpp/include/gambol/node.hpp) or a ros2_control controller calls the same hooks: a Python node
# with one of these and not the hook itself would never be called (a silent no-op).
OTHER_API_HOOKS = {"on_configure": "configure", "on_activate": "activate", "on_deactivate": "deactivate",
                   "on_shutdown": "shutdown", "on_cleanup": "shutdown", "on_init": "configure",
                   "on_timer": "update", "on_update": "update", "on_tick": "tick", "on_msg": "on_message",
                   "on_messages": "on_message", "on_states": "on_state"}


# The same for a Controller (gambol.control.Controller), which controller_node(cls) makes a node of.
CONTROLLER_HOOKS = {"prepare": 0, "activate": 1, "start": 2, "step": 2, "deactivate": 1, "report": 0,
                    "view_of": 1, "auto_condition": 1, "release": 1, "select": 3, "on_event": 2, "on_command": 2}
OTHER_API_CONTROLLER_HOOKS = {"on_step": "step", "update": "step", "on_update": "step", "tick": "step",
                              "on_state": "step", "on_activate": "activate", "on_deactivate": "deactivate",
                              "configure": "prepare", "on_configure": "prepare", "on_message": "on_event"}


def _hook_problem(cls: type) -> str:
    from gambol.node import Node

    return _hooks_problem(cls, Node, NODE_HOOKS, OTHER_API_HOOKS, "a Python node", "docs/nodes.md")


def _controller_hook_problem(cls: type) -> str:
    from gambol.control import Controller

    if not issubclass(cls, Controller):
        return ""
    return _hooks_problem(cls, Controller, CONTROLLER_HOOKS, OTHER_API_CONTROLLER_HOOKS, "a Controller",
                          "docs/controllers.md")


def _hooks_problem(cls: type, base: type, hooks: dict[str, int], other: dict[str, str], what: str,
                   doc: str) -> str:
    """A hook overridden with a signature the runtime cannot call, or a method named like a hook (another API's
    name, a near miss) where the hook itself is not overridden: either would fail or do nothing at run time."""
    import difflib
    import inspect

    # only what the user's classes define: gambol's own classes (the base, and subclasses with contracts of
    # their own, as the reactive controllers' configure) define hooks and helpers, never mistakes
    ours = [k for k in cls.__mro__ if k.__module__.split(".")[0] == "gambol" or k is object]
    known = {name for k in ours for name in vars(k)}
    own = {name: value for klass in reversed(cls.__mro__) if klass not in ours
           for name, value in vars(klass).items()}
    for hook, nargs in hooks.items():
        fn = own.get(hook)
        if fn is None or not callable(fn):
            continue
        try:
            inspect.signature(fn).bind(None, *range(nargs))
        except TypeError:
            args = ", ".join(inspect.signature(getattr(base, hook)).parameters)  # (the base's own names)
            return f"{hook}() must take ({args}): the runtime calls it with {nargs} argument(s) after self"
        except ValueError:  # a callable without a signature (a builtin): nothing to check
            continue
    for name, value in own.items():
        if name in hooks or name in known or name.startswith("__") or not callable(value):
            continue
        meant = other.get(name) or next(iter(difflib.get_close_matches(name, hooks, 1, 0.85)), None)
        if meant is not None and meant not in own:
            return (f"method {name}() is not a hook of {what} and would never be called: did you mean "
                    f"{meant}()? (hooks: {', '.join(hooks)}; {doc})")
    return ""


def _describe_exec(path: str, where: str) -> dict[str, Any]:
    try:
        out = subprocess.run([path, "--describe"], capture_output=True, text=True, timeout=20)
    except OSError as exc:
        hint = " (a script needs a first line like #!/bin/sh)" if exc.errno == 8 else ""   # ENOEXEC
        raise LaunchError(f"{where}: cannot run '{path}': {exc.strerror}{hint}") from None
    except subprocess.TimeoutExpired:
        raise LaunchError(f"{where}: '{path} --describe' did not answer in 20 s") from None
    except UnicodeDecodeError:
        raise LaunchError(f"{where}: '{path} --describe' printed bytes that are not UTF-8 text, not JSON") from None
    if out.returncode != 0:
        said = " ".join(out.stderr.split())[-300:]
        raise LaunchError(f"{where}: '{path} --describe' failed (exit code {out.returncode})"
                          f"{': ' + said if said else ''}")
    if len(out.stdout) > MAX_DESCRIBE_CHARS:
        raise LaunchError(f"{where}: '{path} --describe' printed {len(out.stdout)} characters, over the "
                          f"{MAX_DESCRIBE_CHARS} a description may take")
    try:
        desc = json.loads(out.stdout)
    except (json.JSONDecodeError, RecursionError):
        shown = " ".join(out.stdout.split())[:60]
        raise LaunchError(f"{where}: '{path} --describe' did not print JSON "
                          f"({'it printed ' + repr(shown) if shown else 'it printed nothing'})") from None
    problem = _describe_problem(desc)
    if problem:
        raise LaunchError(f"{where}: '{path} --describe': {problem} (docs/protocol.md)")
    return desc


# The longest answer to `--describe` taken (characters): a node's params, topics and doc fit in a few kB.
MAX_DESCRIBE_CHARS = 1 << 20


def _describe_problem(desc: Any) -> str:
    """What is wrong with the shape of an executable's `--describe` JSON, or ''."""
    if not isinstance(desc, dict):
        return f"expected a JSON object {{params, inputs, outputs, ...}}, got {type(desc).__name__}"
    params = desc.get("params") or {}
    if not isinstance(params, dict):
        return f"'params' must be an object NAME: {{type, default, doc}}, got {type(params).__name__}"
    for name, d in params.items():
        if not isinstance(d, dict):
            return f"params.{name} must be an object {{type, default, doc}}, got {type(d).__name__}"
        if d.get("type", "any") not in params_mod._TYPES:
            return f"params.{name}: unknown type {d.get('type')!r} (types: {', '.join(params_mod._TYPES)})"
        for bound in ("min", "max"):
            if d.get(bound) is not None and not (_is_number(d[bound]) and math.isfinite(d[bound])):
                return f"params.{name}: {bound} must be a finite number, got {d[bound]!r}"
        if d.get("choices") is not None and not isinstance(d["choices"], list):
            return f"params.{name}: choices must be a list, got {type(d['choices']).__name__}"
        n = d.get("length")
        if n is not None and (not isinstance(n, int) or isinstance(n, bool) or not 0 < n <= 1000):
            return f"params.{name}: length must be a whole number 1 to 1000, got {n!r:.40}"
        vals = d.get("values")
        if vals is not None:
            if not isinstance(vals, dict) or vals.get("type", "any") not in params_mod._TYPES:
                return f"params.{name}: values must be an object {{type, min, max}}, got {vals!r:.60}"
            for bound in ("min", "max"):
                if vals.get(bound) is not None and not (_is_number(vals[bound]) and math.isfinite(vals[bound])):
                    return f"params.{name}: values.{bound} must be a finite number, got {vals[bound]!r}"
    for key in ("inputs", "required_inputs", "outputs"):
        value = desc.get(key) or []
        if not isinstance(value, list) or not all(isinstance(t, str) and t for t in value):
            return f"'{key}' must be a list of topic names, got {value!r:.60}"
    if not isinstance(desc.get("policies") or {}, dict):
        return f"'policies' must be an object TOPIC: latest|queued, got {desc.get('policies')!r:.60}"
    if not isinstance(desc.get("lockstep", True), bool):
        return f"'lockstep' must be true or false, got {desc.get('lockstep')!r:.60}"
    return ""


def _resolve_exec(raw: str, launch_dir: Path) -> str | None:
    cands = (Path(raw), launch_dir / raw, Path.cwd() / raw, launch_dir.parent / raw)
    for cand in cands:
        if cand.is_file() and os.access(cand, os.X_OK):
            return str(cand.resolve())
    found = shutil.which(raw)
    if found is None:   # there, but not something to run: say so rather than "not found"
        for cand in cands:
            if cand.is_dir():
                raise LaunchError(f"executable '{raw}': {cand.resolve()} is a folder, not an executable")
            if cand.is_file():
                raise LaunchError(f"executable '{raw}': {cand.resolve()} is not executable "
                                  f"(chmod +x {cand.resolve()})")
    return found


def _param_spec_from_describe(desc: dict[str, Any]) -> dict[str, params_mod.Param]:
    spec = {}
    for name, d in (desc.get("params") or {}).items():
        vals = d.get("values")
        spec[name] = params_mod.Param(d.get("type", "any"), d.get("default"), d.get("doc", ""),
                                      tuple(d["choices"]) if d.get("choices") else None,
                                      min=d.get("min"), max=d.get("max"), required=bool(d.get("required")),
                                      length=d.get("length"),
                                      values=params_mod.Param(vals.get("type", "any"), min=vals.get("min"),
                                                              max=vals.get("max")) if vals else None)
    return spec


class Overrides(dict):
    """``--set`` overrides grouped by node; ``args[(node, param)]`` is the argument that gave each (for errors).

    A command that builds its launch file from its own options (gambol studio) passes them here with `add`,
    naming the option as the origin (``--port 99999``): a bad value is then blamed on that option, not on a
    line of a file the user never wrote."""

    def __init__(self) -> None:
        super().__init__()
        self.args: dict[tuple[str, str], str] = {}
        self.origins: dict[tuple[str, str], str] = {}

    def add(self, node_id: str, param: str, value: Any, origin: str) -> None:
        """Override ``node_id.param`` with ``value``; errors name ``origin`` (say, ``--port 99999``) verbatim."""
        self.setdefault(node_id, {})[param] = value
        self.origins[(node_id, param)] = origin

    def label(self, node_id: str, param: str) -> str:
        """How an error names the override of ``node_id.param``."""
        if (node_id, param) in self.origins:
            return self.origins[(node_id, param)]
        return f"--set {self.args.get((node_id, param), f'{node_id}.{param}=...')!r}"


def parse_set(items: list[str]) -> Overrides:
    """``--set NODE.PARAM=YAML_VALUE`` overrides, grouped by node."""
    out = Overrides()
    for item in items:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise LaunchError(f"--set {item!r}: expected NODE.PARAM=VALUE")
        key, raw = item.split("=", 1)
        node_id, pname = key.split(".", 1)
        if not node_id or not pname:
            raise LaunchError(f"--set {item!r}: expected NODE.PARAM=VALUE")
        try:
            value = yamlio.plain(yamlio.loads(raw, f"--set {key}"), f"--set {key}")
        except yamlio.YamlError as exc:
            raise LaunchError(f"--set {item!r}: not a YAML value: {exc}") from None
        out.setdefault(node_id, {})[pname] = value
        out.args[(node_id, pname)] = item
    return out


def kind_of(value: Any) -> str:
    """A value's kind in YAML words (for errors: a LineList is a list to the user)."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, list):
        return "a list"
    return type(value).__name__


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _finite_number(doc: LineDict, key: str, what: str, *, positive: bool = True) -> float:
    """A top-level number that must be finite (and > 0): `duration`, the timeouts."""
    value = doc[key]
    if not _is_number(value) or not math.isfinite(value) or (value <= 0 if positive else value < 0):
        bound = "> 0" if positive else ">= 0"
        raise LaunchError(f"{doc.where(key)}: {key} must be a finite number {bound} ({what}), got {value!r}")
    return float(value)


# The longest run a launch file's `duration:`, `--duration` or the sim's `duration` param may ask for: 1e6
# simulated seconds (11.6 days; at 500 Hz, 5e8 physics steps). More is a typo, or a number that would print
# with 300 digits in the run's summary.
MAX_DURATION = 1e6


def check_duration(value: float | None, where: str = "--duration") -> float | None:
    """A duration given on the command line: finite, > 0 and at most MAX_DURATION."""
    if value is not None and not (math.isfinite(value) and value > 0):
        raise LaunchError(f"{where} {value:g}: the duration must be a finite number of seconds > 0")
    if value is not None and value > MAX_DURATION:
        raise LaunchError(f"{where} {value:g}: the duration is at most {MAX_DURATION:g} simulated seconds")
    return value


# what an existing file must start with for a run to write over it: a log (msgpack, its header's format first
# among its first bytes) or a report (a JSON object); anything else is someone's file
_OVERWRITES = {"log": lambda head: b"gambol-log" in head, "report": lambda head: head.lstrip()[:1] == b"{"}


def check_output_path(path: str | Path, option: str, *, kind: str | None = None,
                      inputs: tuple[str | Path, ...] = ()) -> Path:
    """A file the run will write (``--record``, ``--report``): refused now, naming the option, if it cannot be
    written, rather than after the run. Creates missing parent folders (as the writers would). It may not be one
    of the run's ``inputs`` (the launch file), and with ``kind`` ("log", "report") an existing non-empty file is
    written over only if it is one of those (an earlier run's): a typo must not replace someone's file."""
    p = Path(path)
    try:
        if p.is_dir():
            raise LaunchError(f"{option} {path}: is a directory, not a file")
        if p.is_file() and p.stat().st_size > 0:
            for inp in inputs:
                if Path(inp).exists() and p.samefile(inp):
                    raise LaunchError(f"{option} {path}: is {inp}, which this run reads; give another path")
            if kind is not None:
                with open(p, "rb") as fh:
                    head = fh.read(64)
                if not _OVERWRITES[kind](head):
                    raise LaunchError(f"{option} {path}: exists and is not a gambol {kind} (it would be written "
                                      "over); give another path, or delete it first")
        p.parent.mkdir(parents=True, exist_ok=True)
        existed = p.exists()
        with open(p, "ab"):
            pass
        if not existed:
            p.unlink()
    except OSError as exc:
        raise LaunchError(f"{option} {path}: cannot write there: {exc.strerror or exc}") from None
    return p


def _line_at(params: Any, path: tuple[Any, ...], default: int) -> int:
    """The line of the value at ``path`` inside a node's params (as deep as the YAML has lines for it)."""
    line, node = default, params
    for step in path:
        if isinstance(node, LineDict) and step in node:
            line, node = node.line_of(step), node[step]
        elif isinstance(node, yamlio.LineList) and isinstance(step, int) and 0 <= step < len(node):
            line, node = node.line_of(step), node[step]
        else:
            break
    return line


def _blame(param: str | None, path: tuple[Any, ...], nd: LineDict, mine: dict[str, Any],
           labels: Overrides, file: Path) -> str:
    """Where a node's bad param came from: its `--set` argument (or the option that gave it), or its line in
    the launch file."""
    node_id, pmap = nd.get("id"), nd.get("params")
    if param in mine:
        return labels.label(str(node_id), param)
    if param is not None and isinstance(pmap, LineDict) and param in pmap:
        return f"{file}:{_line_at(pmap, (param, *path), nd.line_of('params'))}"
    return nd.where("params" if "params" in nd else "node")


def _culprit(check: Any, check_kw: dict[str, Any], spec: dict[str, params_mod.Param], base: dict[str, Any],
             mine: dict[str, Any]) -> str | None:
    """The override that makes a node's `check` fail, when the params without the overrides pass it (None:
    they fail alone, the file is to blame). Run only on the error path."""

    def fails(given: dict[str, Any]) -> bool:
        try:
            check(params_mod.resolve(spec, given), **check_kw)
        except params_mod.ParamError:
            return False     # not the check's failure (a required param only an override gives)
        except Exception:  # noqa: BLE001 - any failure of the check: what the launch error reported
            return True
        return False

    if fails(base):
        return None
    for name in mine:
        if fails({**base, name: mine[name]}):
            return name
    return next(iter(mine))     # only together: the first of them


def _takes(func: Any, keyword: str) -> bool:
    """``func`` accepts the keyword argument (a node's `check` may take `launch_file`, to find files relative
    to it)."""
    import inspect

    try:
        return keyword in inspect.signature(func).parameters
    except (TypeError, ValueError):
        return False


def _list_of_names(nd: LineDict, key: str, what: str) -> list[str]:
    raw = nd.get(key)
    if raw is None:
        return []
    if not isinstance(raw, list) or not all(isinstance(t, str) and t for t in raw):
        raise LaunchError(f"{nd.where(key)}: '{key}' must be a list of {what}, like [events], got {raw!r}")
    return list(raw)


def _env(nd: LineDict) -> dict[str, str]:
    raw = nd.get("env")
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise LaunchError(f"{nd.where('env')}: 'env' must be a mapping NAME: value, got {kind_of(raw)}")
    out = {}
    for k, v in raw.items():
        if not isinstance(k, str) or not k or "=" in k or "\0" in k:
            raise LaunchError(f"{raw.where(k)}: env: {k!r} is not an environment variable name")
        if isinstance(v, (dict, list)) or v is None:
            raise LaunchError(f"{raw.where(k)}: env {k}: the value must be a string or a number, got {v!r}")
        out[k] = str(v)
    return out


def _respawn(nd: LineDict) -> Respawn:
    rs = nd.get("respawn", "never")
    where = nd.where("respawn")
    usage = "respawn is never | on-failure | always or {policy, max_retries, backoff_s}"
    if isinstance(rs, str):
        rs = {"policy": rs}
    if not isinstance(rs, dict):
        raise LaunchError(f"{where}: {usage}")
    line = rs.where if isinstance(rs, LineDict) else (lambda _k: where)
    for key in rs:
        if key not in ("policy", "max_retries", "backoff_s"):
            raise LaunchError(f"{line(key)}: respawn: unknown key {key!r}; {usage}")
    policy = rs.get("policy", "never")
    if policy not in ("never", "on-failure", "always"):
        raise LaunchError(f"{line('policy')}: {usage}, not {policy!r}")
    retries = rs.get("max_retries", 3)
    if not isinstance(retries, int) or isinstance(retries, bool) or not 0 <= retries <= 1000:
        raise LaunchError(f"{line('max_retries')}: respawn max_retries must be a whole number 0..1000, "
                          f"got {retries!r}")
    backoff = rs.get("backoff_s", 0.5)
    if not _is_number(backoff) or not math.isfinite(backoff) or not 0 <= backoff <= 3600:
        raise LaunchError(f"{line('backoff_s')}: respawn backoff_s must be a number of seconds 0..3600, "
                          f"got {backoff!r}")
    return Respawn(str(policy), int(retries), float(backoff))


def _flag(nd: LineDict, key: str, default: bool) -> bool:
    value = nd.get(key, default)
    if not isinstance(value, bool):
        raise LaunchError(f"{nd.where(key)}: '{key}' must be true or false, got {value!r}")
    return value


def _params_files(doc: LineDict, file: Path) -> dict[str, dict[str, tuple[Any, str]]]:
    """`params_files: [tuned.params.yaml, ...]` (paths relative to the launch file; `gambol tune` writes one):
    each a mapping NODE: {PARAM: VALUE}, laid over the nodes' `params` in order, under `--set`. Returns
    {node: {param: (value, 'FILE:LINE')}}."""
    raw = doc.get("params_files")
    if raw is None:
        return {}
    if not isinstance(raw, list) or not all(isinstance(x, str) and x for x in raw):
        raise LaunchError(f"{doc.where('params_files')}: params_files is a list of file names, like "
                          "[tuned.params.yaml]")
    out: dict[str, dict[str, tuple[Any, str]]] = {}
    for i, name in enumerate(raw):
        p = Path(name) if Path(name).is_absolute() else file.parent / name
        if not p.is_file():
            raise LaunchError(f"{raw.where(i)}: params file {name} not found (looked in {p.parent})")
        try:
            pf = yamlio.load(p)
        except yamlio.YamlError as exc:
            raise LaunchError(str(exc)) from None
        if not isinstance(pf, LineDict):
            raise LaunchError(f"{p}:1: a params file is a mapping NODE: {{PARAM: VALUE}}")
        for node_id, pmap in pf.items():
            if not isinstance(pmap, LineDict):
                raise LaunchError(f"{pf.where(node_id)}: '{node_id}': expected a mapping PARAM: VALUE")
            for pname, value in pmap.items():
                where = pmap.where(pname)
                try:
                    value = yamlio.plain(value, f"{where}: {node_id}.{pname}")
                    out.setdefault(str(node_id), {})[str(pname)] = (value, where)
                except yamlio.YamlError as exc:
                    raise LaunchError(str(exc)) from None
    return out


def load(path: str | Path, overrides: dict[str, dict[str, Any]] | None = None,
         lockstep: bool | None = None) -> Graph:
    """Parse and validate a launch file; raise :class:`LaunchError` naming file and line."""
    file = Path(path)
    try:
        doc = yamlio.load(file)
    except yamlio.YamlError as exc:
        raise LaunchError(str(exc)) from None
    if not isinstance(doc, LineDict):
        raise LaunchError(f"{file}:1: a launch file is a mapping with a 'nodes' list")
    for key in doc:
        if key not in TOP_KEYS:
            raise LaunchError(f"{doc.where(key)}: unknown key '{key}' (known: {', '.join(sorted(TOP_KEYS))})")
    nodes_raw = doc.get("nodes")
    if not isinstance(nodes_raw, list) or not nodes_raw:
        raise LaunchError(f"{doc.where('nodes')}: 'nodes' must be a non-empty list")
    labels = Overrides()
    labels.args.update(getattr(overrides, "args", {}) or {})
    labels.origins.update(getattr(overrides, "origins", {}) or {})
    overrides = {k: dict(v) for k, v in (overrides or {}).items()}
    transport = doc.get("transport", "ipc")
    if transport not in ("ipc", "tcp"):
        raise LaunchError(f"{doc.where('transport')}: transport must be ipc or tcp, not {transport!r}")
    from_files = _params_files(doc, file)
    specs: list[NodeSpec] = []
    seen: dict[str, int] = {}
    standbys: list[tuple[NodeSpec, str]] = []
    for i, nd in enumerate(nodes_raw):
        where = f"{file}:{nodes_raw.line_of(i)}"
        if not isinstance(nd, LineDict):
            raise LaunchError(f"{where}: each node is a mapping with at least 'id' and 'node' or 'exec'")
        for key in nd:
            if key not in NODE_KEYS:
                raise LaunchError(f"{nd.where(key)}: unknown node key '{key}' (known: {', '.join(sorted(NODE_KEYS))})")
        node_id = nd.get("id")
        if not isinstance(node_id, str) or not node_id.replace("_", "").replace("-", "").isalnum():
            raise LaunchError(f"{nd.where('id')}: node 'id' must be a name like sim or balance_cpp")
        if node_id in seen:
            raise LaunchError(f"{nd.where('id')}: duplicate node id '{node_id}' (first at line {seen[node_id]})")
        seen[node_id] = nd.line_of("id")
        if ("node" in nd) == ("exec" in nd):
            raise LaunchError(f"{nd.where()}: node '{node_id}' needs exactly one of 'node' (Python) or 'exec'")
        for key in ("node", "exec", "doc"):
            if key in nd and not (isinstance(nd[key], str) and nd[key].strip()):
                raise LaunchError(f"{nd.where(key)}: '{key}' must be a non-empty string, got {nd[key]!r}")
        if "args" in nd and not (isinstance(nd["args"], list)
                                 and all(isinstance(a, (str, int, float)) for a in nd["args"])):
            raise LaunchError(f"{nd.where('args')}: 'args' must be a list of strings or numbers")
        if "node" in nd:
            modname = str(nd["node"])
            if not all(part.isidentifier() for part in modname.replace(":", ".").split(".")):
                raise LaunchError(f"{nd.where('node')}: node '{modname}' is not a module name like sim or "
                                  "my_pkg.my_node[:Class]")
            cls, desc = _load_node(modname, nd.where("node"))
            spec = cls.PARAMS
            argv = [sys.executable, "-m", "gambol.runner", modname if ":" in modname else resolve_module(modname)]
            executable = argv[-1]
        else:
            try:
                exe = _resolve_exec(str(nd["exec"]), file.parent)
            except LaunchError as exc:
                raise LaunchError(f"{nd.where('exec')}: {exc}") from None
            if exe is None:
                raise LaunchError(f"{nd.where('exec')}: executable '{nd['exec']}' not found "
                                  "(a C++ node: build it first with python3 cpp/tools/build.py in a gambol "
                                  "checkout or unpacked sdist, and launch from that folder; docs/cpp.md)")
            desc = _describe_exec(exe, nd.where("exec"))
            spec = _param_spec_from_describe(desc)
            argv = [exe, *[str(a) for a in (nd.get("args") or [])]]
            executable = exe
        pmap = nd.get("params")
        if pmap is not None and not isinstance(pmap, dict):
            raise LaunchError(f"{nd.where('params')}: 'params' must be a mapping, got {kind_of(pmap)}")
        given = dict(pmap or {})
        filed = from_files.pop(node_id, {})
        given.update({k: v for k, (v, _) in filed.items()})
        mine = overrides.pop(node_id, {})
        given.update(mine)

        def blame(param: str | None, path: tuple[Any, ...] = (), nd: LineDict = nd, mine: dict = mine,
                  filed: dict = filed) -> str:
            if param in filed and param not in mine:  # from a params file: its line
                return filed[param][1]
            return _blame(param, path, nd, mine, labels, file)

        try:
            resolved = params_mod.resolve(spec, given)
        except params_mod.ParamError as exc:
            raise LaunchError(f"{blame(exc.param)}: node '{node_id}': {exc}") from None
        check = getattr(cls, "check", None) if "node" in nd else None
        if callable(check):  # a node may validate its files (poses, sequences, mappings) before anything starts
            check_kw = {"launch_file": str(file)} if _takes(check, "launch_file") else {}
            try:
                check(resolved, **check_kw)
            except RecursionError:   # a nested param, or a file it names, deeper than the check can follow
                raise LaunchError(f"{blame(None)}: node '{node_id}': its check of the params and the files they name "
                                  "went too deep (a param or a file nested too deeply?)") from None
            except Exception as exc:
                path = tuple(getattr(exc, "path", ()) or ())
                if not (path and isinstance(path[0], str)):
                    path = ()
                if mine and (not path or path[0] not in mine):
                    # the check named no param, or one the overrides did not set: an override may still be the
                    # cause (a --set scene that breaks the world): the params without it tell
                    culprit = _culprit(check, check_kw, spec, {k: v for k, v in given.items() if k not in mine},
                                       mine)
                    if culprit is not None:
                        path = (culprit,)
                where = blame(path[0], path[1:]) if path else blame(None)
                message = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
                raise LaunchError(f"{where}: node '{node_id}': {message}") from None
        extra_inputs = _list_of_names(nd, "inputs", "topic names")
        inputs = list(dict.fromkeys([*desc.get("inputs", []), *extra_inputs]))
        required = [*desc.get("required_inputs", []), *extra_inputs]
        outputs = list(dict.fromkeys([*desc.get("outputs", []), *IMPLICIT_OUTPUTS]))
        wire = getattr(cls, "wire_topics", None) if "node" in nd else None
        if callable(wire) and wire(resolved) is not None:   # topics that depend on params (the sim's characters)
            w_in, w_out = wire(resolved)
            inputs = list(dict.fromkeys([*w_in, *extra_inputs]))
            required = [t for t in required if t in inputs]
            outputs = list(dict.fromkeys([*w_out, *IMPLICIT_OUTPUTS]))
        character = _character_key(nd)
        if character:   # docs/multi.md: a bound node's character topics are in its character's namespace
            inputs, required, outputs = ([namespaced(t, character) for t in ts] for ts in (inputs, required, outputs))
        respawn = _respawn(nd)
        env = _env(nd)
        cpus = _cpus(nd.get("cpus"), nd.where("cpus")) if "cpus" in nd else None
        priority = _priority(nd)
        specs.append(NodeSpec(node_id, argv, executable, resolved, inputs, required, outputs,
                              dict(desc.get("policies") or {}), respawn,
                              _flag(nd, "lockstep", bool(desc.get("lockstep", True))), _flag(nd, "gui", False),
                              env, nd.line, desc, _flag(nd, "ends_graph", node_id == "sim"), cpus, character,
                              priority))
        if nd.get("standby", 0):
            standbys.append(_standby_spec(specs[-1], nd, seen))
    specs += [sb for sb, _ in standbys]
    if standbys:
        sim = next((n for n in specs if n.id == "sim"), None)
        if sim is None:
            raise LaunchError(f"{standbys[0][1]}: 'standby' needs the sim node (id sim) in the graph")
        sim.params["standby"] = {**sim.params.get("standby", {}), **{sb.id: sb.id[:-len("_standby")]
                                                                      for sb, _ in standbys}}
    if from_files:
        bad = sorted(from_files)[0]
        where = next(iter(from_files[bad].values()))[1]
        raise LaunchError(f"{where}: params file: no node '{bad}' in {file} (nodes: {', '.join(seen)})")
    if overrides:
        bad = sorted(overrides)[0]
        raise LaunchError(f"{labels.label(bad, sorted(overrides[bad])[0])}: no node '{bad}' in {file} "
                          f"(nodes: {', '.join(seen)})")
    duration = None if doc.get("duration") is None else _finite_number(doc, "duration", "simulated seconds")
    if duration is not None and duration > MAX_DURATION:
        raise LaunchError(f"{doc.where('duration')}: duration is at most {MAX_DURATION:g} simulated seconds, "
                          f"got {duration:g}")
    settings = {k: _finite_number(doc, k, "wall seconds") for k in ("lockstep_timeout_s", "handshake_timeout_s",
                                                                  "heartbeat_s", "peer_timeout_s") if k in doc}
    for key in ("name", "description", "host"):
        if key in doc and not isinstance(doc[key], str):
            raise LaunchError(f"{doc.where(key)}: '{key}' must be a string, got {doc[key]!r}")
    graph = Graph(str(doc.get("name", file.stem)), str(file), specs, transport, str(doc.get("host", "127.0.0.1")),
                  doc.get("curve"), duration, _flag(doc, "lockstep", False) if lockstep is None else lockstep,
                  settings, _lockstep_cpus(doc))
    by_id = {n.id: n for n in specs}
    _check_characters(specs, nodes_raw, file)
    _check_state_publishers(specs, file)
    for n in specs:
        for topic in n.required_inputs:
            if not [p for p in specs if topic in p.outputs and p.id != n.id]:
                raise LaunchError(f"{file}:{n.line}: node '{n.id}' needs topic '{topic}' but no node publishes it")
    curve = doc.get("curve")
    if curve is not None and not (isinstance(curve, str) and curve
                                  or isinstance(curve, dict) and isinstance(curve.get("keys"), str)):
        raise LaunchError(f"{doc.where('curve')}: 'curve' is a keys folder (gambol keys DIR) or {{keys: DIR}}")
    if transport == "tcp" and graph.host not in ("127.0.0.1", "localhost", "::1") and not graph.curve:
        raise LaunchError(f"{doc.where('host')}: a tcp graph on {graph.host} must set 'curve' keys "
                          "(gambol keys DIR); unauthenticated remote peers are refused")
    del by_id
    return graph
