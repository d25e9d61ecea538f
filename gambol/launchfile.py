"""Launch files: parse, validate every mistake before anything starts, and wire the graph.

A launch file (docs/launch.md) lists nodes with an ``id``, what to run (``node:`` a Python node
module, or ``exec:`` any executable that speaks docs/protocol.md), ``params``, extra ``inputs``,
a ``respawn`` policy and flags. Topics are global names; a node's inputs are wired to every node
that publishes that topic.
"""

from __future__ import annotations

import copy
import json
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
             "cpus", "standby"}
TOP_KEYS = {"name", "description", "transport", "host", "curve", "duration", "lockstep", "nodes",
            "lockstep_timeout_s", "handshake_timeout_s", "heartbeat_s", "peer_timeout_s", "lockstep_cpus"}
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


def lockstep_io_cpus(cpus: list[int]) -> list[int]:
    """Where the lockstep graph's ZeroMQ I/O threads run: every CPU but the sim's. The sim does most of a tick's
    work (physics, the State); the participants mostly wait, and yield at every check while they do, so an
    I/O thread there runs at once and never preempts the physics."""
    return list(cpus[1:]) if len(cpus) >= 2 else []


def find_launch_file(name: str) -> Path:
    """A path, or the name of a shipped launch file (``stand`` or ``stand.yaml``)."""
    p = Path(name)
    if p.exists():
        return p
    stem = p.name if p.suffix else p.name + ".yaml"
    shipped = resources.files("gambol.launch").joinpath(stem)
    if shipped.is_file():
        return Path(str(shipped))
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
                    dict(primary.env), seen[sid], dict(primary.describe), False, primary.cpus)
    return spec, where


def _describe_exec(path: str, where: str) -> dict[str, Any]:
    try:
        out = subprocess.run([path, "--describe"], capture_output=True, text=True, timeout=20)
    except OSError as exc:
        raise LaunchError(f"{where}: cannot run '{path}': {exc.strerror}") from None
    except subprocess.TimeoutExpired:
        raise LaunchError(f"{where}: '{path} --describe' did not answer in 20 s") from None
    if out.returncode != 0:
        raise LaunchError(f"{where}: '{path} --describe' failed: {out.stderr.strip()[-300:]}")
    try:
        return json.loads(out.stdout)
    except json.JSONDecodeError:
        raise LaunchError(f"{where}: '{path} --describe' did not print JSON") from None


def _resolve_exec(raw: str, launch_dir: Path) -> str | None:
    for cand in (Path(raw), launch_dir / raw, Path.cwd() / raw, launch_dir.parent / raw):
        if cand.is_file() and os.access(cand, os.X_OK):
            return str(cand.resolve())
    return shutil.which(raw)


def _param_spec_from_describe(desc: dict[str, Any]) -> dict[str, params_mod.Param]:
    spec = {}
    for name, d in (desc.get("params") or {}).items():
        spec[name] = params_mod.Param(d.get("type", "any"), d.get("default"), d.get("doc", ""),
                                      tuple(d["choices"]) if d.get("choices") else None,
                                      min=d.get("min"), max=d.get("max"), required=bool(d.get("required")))
    return spec


def parse_set(items: list[str]) -> dict[str, dict[str, Any]]:
    """``--set NODE.PARAM=YAML_VALUE`` overrides, grouped by node."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise LaunchError(f"--set {item!r}: expected NODE.PARAM=VALUE")
        key, raw = item.split("=", 1)
        node_id, pname = key.split(".", 1)
        try:
            value = yamlio.plain(yamlio.loads(raw, f"--set {key}"))
        except yamlio.YamlError as exc:
            raise LaunchError(f"--set {item!r}: not a YAML value: {exc}") from None
        out.setdefault(node_id, {})[pname] = value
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
    overrides = {k: dict(v) for k, v in (overrides or {}).items()}
    transport = doc.get("transport", "ipc")
    if transport not in ("ipc", "tcp"):
        raise LaunchError(f"{doc.where('transport')}: transport must be ipc or tcp, not {transport!r}")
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
        if "node" in nd:
            modname = str(nd["node"])
            try:
                cls = load_node_class(modname)
            except ModuleNotFoundError as exc:
                raise LaunchError(f"{nd.where('node')}: unknown node '{modname}' ({exc})") from None
            except (ImportError, AttributeError) as exc:
                raise LaunchError(f"{nd.where('node')}: cannot load node '{modname}': {exc}") from None
            desc = cls.describe()
            spec = cls.PARAMS
            argv = [sys.executable, "-m", "gambol.runner", modname if ":" in modname else resolve_module(modname)]
            executable = argv[-1]
        else:
            exe = _resolve_exec(str(nd["exec"]), file.parent)
            if exe is None:
                raise LaunchError(f"{nd.where('exec')}: executable '{nd['exec']}' not found "
                                  "(C++ nodes: build them first, see docs/cpp.md)")
            desc = _describe_exec(exe, nd.where("exec"))
            spec = _param_spec_from_describe(desc)
            argv = [exe, *[str(a) for a in (nd.get("args") or [])]]
            executable = exe
        given = dict(nd.get("params") or {})
        if not isinstance(nd.get("params") or {}, dict):
            raise LaunchError(f"{nd.where('params')}: 'params' must be a mapping")
        given.update(overrides.pop(node_id, {}))
        try:
            resolved = params_mod.resolve(spec, given)
        except params_mod.ParamError as exc:
            pmap = nd.get("params")
            bad = str(exc).split("'")[1] if "'" in str(exc) else None
            line = pmap.line_of(bad) if isinstance(pmap, LineDict) and bad in pmap else nd.line_of("params")
            raise LaunchError(f"{file}:{line}: node '{node_id}': {exc}") from None
        check = getattr(cls, "check", None) if "node" in nd else None
        if callable(check):  # a node may validate its files (poses, sequences, mappings) before anything starts
            try:
                check(resolved)
            except Exception as exc:
                where = nd.where("params" if "params" in nd else "node")
                raise LaunchError(f"{where}: node '{node_id}': {exc}") from None
        extra_inputs = [str(t) for t in (nd.get("inputs") or [])]
        inputs = list(dict.fromkeys([*desc.get("inputs", []), *extra_inputs]))
        required = [*desc.get("required_inputs", []), *extra_inputs]
        outputs = list(dict.fromkeys([*desc.get("outputs", []), *IMPLICIT_OUTPUTS]))
        rs = nd.get("respawn", "never")
        if isinstance(rs, str):
            rs = {"policy": rs}
        if not isinstance(rs, dict) or rs.get("policy", "never") not in ("never", "on-failure", "always"):
            raise LaunchError(f"{nd.where('respawn')}: respawn is never | on-failure | always "
                              "or {policy, max_retries, backoff_s}")
        respawn = Respawn(rs.get("policy", "never"), int(rs.get("max_retries", 3)), float(rs.get("backoff_s", 0.5)))
        env = {str(k): str(v) for k, v in (nd.get("env") or {}).items()}
        cpus = _cpus(nd.get("cpus"), nd.where("cpus")) if "cpus" in nd else None
        specs.append(NodeSpec(node_id, argv, executable, resolved, inputs, required, outputs,
                              dict(desc.get("policies") or {}), respawn,
                              bool(nd.get("lockstep", desc.get("lockstep", True))), bool(nd.get("gui", False)),
                              env, nd.line, desc, bool(nd.get("ends_graph", node_id == "sim")), cpus))
        if nd.get("standby", 0):
            standbys.append(_standby_spec(specs[-1], nd, seen))
    specs += [sb for sb, _ in standbys]
    if standbys:
        sim = next((n for n in specs if n.id == "sim"), None)
        if sim is None:
            raise LaunchError(f"{standbys[0][1]}: 'standby' needs the sim node (id sim) in the graph")
        sim.params["standby"] = {**sim.params.get("standby", {}), **{sb.id: sb.id[:-len("_standby")]
                                                                      for sb, _ in standbys}}
    if overrides:
        bad = sorted(overrides)[0]
        raise LaunchError(f"--set {bad}.…: no node '{bad}' in {file} (nodes: {', '.join(seen)})")
    graph = Graph(str(doc.get("name", file.stem)), str(file), specs, transport, str(doc.get("host", "127.0.0.1")),
                  doc.get("curve"), None if doc.get("duration") is None else float(doc["duration"]),
                  bool(doc.get("lockstep", False)) if lockstep is None else lockstep,
                  {k: float(doc[k]) for k in ("lockstep_timeout_s", "handshake_timeout_s", "heartbeat_s",
                                              "peer_timeout_s") if k in doc},
                  _lockstep_cpus(doc))
    by_id = {n.id: n for n in specs}
    for n in specs:
        for topic in n.required_inputs:
            if not [p for p in specs if topic in p.outputs and p.id != n.id]:
                raise LaunchError(f"{file}:{n.line}: node '{n.id}' needs topic '{topic}' but no node publishes it")
    if transport == "tcp" and graph.host not in ("127.0.0.1", "localhost", "::1") and not graph.curve:
        raise LaunchError(f"{doc.where('host')}: a tcp graph on {graph.host} must set 'curve' keys "
                          "(gambol keys DIR); unauthenticated remote peers are refused")
    del by_id
    return graph
