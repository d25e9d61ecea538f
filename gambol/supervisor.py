"""Start a validated graph, supervise it (respawn, heartbeats, events), stop it cleanly, report.

Children run in their own process group (a terminal Ctrl-C reaches the supervisor, which then
stops them in order) and get SIGTERM from the kernel if the supervisor itself dies
(PR_SET_PDEATHSIG), so no node outlives its graph.
"""

from __future__ import annotations

import ctypes
import fcntl
import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zmq

from gambol import codec, launchfile
from gambol.bus import Bus, CurveConfig
from gambol.launchfile import Graph, NodeSpec
from gambol.rundirs import (  # noqa: F401 (KEEP_RUN_DIRS, clean_run_dirs, default_run_base re-exported)
    KEEP_RUN_DIRS,
    LOCK_NAME,
    bounded_copy,
    clean_run_dirs,
    default_run_base,
)

# What the supervisor keeps of an event another process sent (docs/cli.md, "the report"): nested at most this
# deep, lists and maps of at most this many entries, strings of at most this many characters (marked where cut)
EVENT_MAX_DEPTH = 32
EVENT_MAX_ITEMS = 10000
EVENT_MAX_STR = 65536
REPORT_MAX_DEPTH = 64  # the whole report (the node files it holds included)

log = logging.getLogger("gambol.supervisor")
SUPERVISOR_ID = "_supervisor"
# A node's exit code for "a mistake in what was asked" (docs/cli.md): its configure refused its params, character
# or files. The supervisor never respawns it: the same input would be refused again (docs/nodes.md, `respawn`).
REFUSED_INPUT_EXIT = 2


def make_run_dir(run_dir: str | None) -> Path:
    if run_dir:
        p = Path(run_dir)
    else:
        base = default_run_base()
        base.mkdir(parents=True, exist_ok=True, mode=0o700)
        clean_run_dirs(base, KEEP_RUN_DIRS - 1)  # with the new one: the last KEEP_RUN_DIRS
        p = base / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    p.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(p, 0o700)
    (p / "stats").mkdir(exist_ok=True)
    if not run_dir:
        latest = p.parent / "latest"
        try:
            if latest.is_symlink() or latest.exists():
                latest.unlink()
            latest.symlink_to(p.name)
        except OSError:
            pass
    return p


class RunDirBusy(RuntimeError):
    """The run dir is locked by another graph's supervisor."""


# What a run leaves in its run dir, cleared when a dir is reused: a report must never show an earlier run's files
# (the sim killed before writing its final state left the last run's sim_final.json in place, reported as ours).
RUN_OUTPUTS = ("sim_final.json", "graph.json", "*.config.json", "stats/*.json", "stats/.*.json.tmp",
               ".sim_final.json.tmp", ".graph.json.tmp")


def lock_run_dir(run_dir: Path) -> int:
    """Take the run dir for this process (an flock on RUN_DIR/.lock, held for the whole run; the kernel lets go
    when the process ends, kill -9 included). Another graph on the same dir: `RunDirBusy` naming the holder."""
    run_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd = os.open(run_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
    try:
        # a few tries over 0.2 s: `gambol topic echo` and the rest test the lock by taking it shared for an
        # instant (gambol.rundirs.run_dir_locked); another graph holds it for its whole run
        for _ in range(20):
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                time.sleep(0.01)
        else:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
        os.close(fd)
        raise RunDirBusy(f"run dir {run_dir} is in use by another graph (supervisor pid {holder}); "
                         "wait for it to end or pass another --run-dir") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    return fd


def clear_run_outputs(run_dir: Path) -> list[str]:
    """Remove what an earlier run left (run dir locked by the caller); return the names removed."""
    gone = []
    for pattern in RUN_OUTPUTS:
        for f in run_dir.glob(pattern):
            try:
                f.unlink()
                gone.append(str(f.relative_to(run_dir)))
            except OSError:
                pass
    return gone


def _free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _pdeathsig() -> None:
    """In the child: die with the parent (Linux)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def safe_path_argv(argv: list[str], env: dict[str, str] | None = None) -> list[str]:
    """`python -m/-c ...` with -P: the working directory is not put on sys.path, so a folder named
    `gambol` next to where the user stands (the clone itself) cannot shadow the installed package.

    A node module from outside the package (`node: mypkg.mynode`) is found where this process found it when
    it validated the launch file: that folder goes on the child's PYTHONPATH (in `env`), and nothing else."""
    if not (len(argv) > 1 and argv[0] == sys.executable and argv[1] in ("-m", "-c")):
        return list(argv)
    if env is not None and len(argv) > 3 and argv[1:3] == ["-m", "gambol.runner"]:
        top = sys.modules.get(argv[3].split(":")[0].split(".")[0])
        if top is not None and top.__name__ != "gambol":
            where = getattr(top, "__file__", None)
            if where:  # a module or a regular package: the folder holding it
                base = Path(where).parent.parent if Path(where).name == "__init__.py" else Path(where).parent
            else:  # a namespace package (a folder without __init__.py)
                base = Path(list(top.__path__)[0]).parent
            env["PYTHONPATH"] = os.pathsep.join(p for p in (str(base), env.get("PYTHONPATH", "")) if p)
    return [argv[0], "-P", *argv[1:]]


@dataclass
class Child:
    spec: NodeSpec
    config_path: Path
    proc: subprocess.Popen | None = None
    restarts: int = 0
    exit_code: int | None = None
    status: str = "pending"
    respawn_at: float | None = None
    reader: threading.Thread | None = None
    started: float = 0.0
    history: list[int] = field(default_factory=list)
    last_error: str = ""          # the node's last ERROR/error line, for the report when it fails


class Supervisor:
    def __init__(self, graph: Graph, run_dir: Path, *, headless: bool = False, quiet: bool = False,
                 duration: float | None = None, echo_logs: bool = True) -> None:
        self.graph = graph
        self.run_dir = run_dir
        self.headless = headless
        self.duration = duration if duration is not None else graph.duration
        self.quiet = quiet
        self.echo_logs = echo_logs
        self.events: list[dict[str, Any]] = []
        self._event_seq: list[int] = []  # the reporter's seq of each event, for a canonical order
        self.children: dict[str, Child] = {}
        self.sim_time = 0.0
        self.stopping = False
        self.interrupted = False
        self.endpoints: dict[str, str] = {}
        self.log_lock = threading.Lock()
        self.log_lines: list[str] = []
        self.started_wall = 0.0
        self.heartbeats: dict[str, dict[str, Any]] = {}
        self.silent: set[str] = set()
        # written into every file the nodes leave in the run dir (GAMBOL_RUN_ID): the report reads only these
        self.run_id = uuid.uuid4().hex
        self._lock_fd: int | None = None
        self._locked_at = float("inf")
        self.bad_events = 0  # events that could not be taken (said on stderr, counted in the report)

    def lock(self) -> None:
        """Take the run dir (refused at once if another graph holds it) and clear an earlier run's files."""
        if self._lock_fd is None:
            self._lock_fd = lock_run_dir(self.run_dir)
            self._locked_at = time.time() - 1.0  # file times may be a tick coarser than this clock
            (self.run_dir / "stats").mkdir(exist_ok=True)
            clear_run_outputs(self.run_dir)

    def release(self) -> None:
        """Let go of the run dir (after the report is assembled)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def _ours(self, path: Path) -> dict[str, Any] | None:
        """A JSON file this run's nodes wrote, or None (absent, unreadable, or another run's)."""
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError, RecursionError):  # RecursionError: a file nested too deep to read
            return None
        if not isinstance(data, dict):
            return None
        if "run_id" in data and data["run_id"] is not None:
            return data if data["run_id"] == self.run_id else None
        # a node that writes no run id (an executable built against an older docs/protocol.md): its file
        # counts only if written since this run took the dir (an earlier run's files were cleared then)
        try:
            return data if path.stat().st_mtime >= self._locked_at else None
        except OSError:
            return None

    # -- wiring ------------------------------------------------------------------------------------
    def _active_nodes(self) -> list[NodeSpec]:
        return [n for n in self.graph.nodes if not (self.headless and n.gui)]

    def _wire(self) -> None:
        nodes = self._active_nodes()
        for n in nodes:
            if self.graph.transport == "tcp":
                self.endpoints[n.id] = f"tcp://{self.graph.host}:{_free_port(self.graph.host)}"
            else:
                ep = f"ipc://{self.run_dir}/{n.id}.pub"
                if len(ep) - 6 > 100:
                    raise RuntimeError(f"run dir path too long for ipc sockets ({ep}); "
                                       "use --run-dir with a shorter path")
                self.endpoints[n.id] = ep
        # a node bound to a character (docs/multi.md) takes `red/state`: a participant too
        participants = [n.id for n in nodes if self.graph.lockstep and n.lockstep and n.id != "sim"
                        and any(codec.split_character_topic(t)[1] == "state" for t in n.inputs)]
        subscribers: dict[tuple[str, str], int] = {}
        for n in nodes:
            subs: dict[str, list[str]] = {}
            for topic in n.inputs:
                eps = [self.endpoints[p.id] for p in nodes if topic in p.outputs and p.id != n.id]
                if eps:
                    subs[topic] = eps
            if n.id == "sim" and self.graph.lockstep:
                subs["_ack"] = [self.endpoints[p] for p in participants]
            peers = sorted({p.id for p in nodes for t in subs if t in p.outputs and p.id != n.id}
                           | ({p for p in participants} if n.id == "sim" else set()))
            if peers:
                subs["_hb"] = [self.endpoints[p] for p in peers]
            for topic, eps in subs.items():
                for p in nodes:
                    if self.endpoints[p.id] in eps:
                        subscribers[(p.id, topic)] = subscribers.get((p.id, topic), 0) + 1
            n._subs = subs  # type: ignore[attr-defined]
            n._peers = peers  # type: ignore[attr-defined]
        for n in nodes:  # the supervisor listens to events and heartbeats of everyone
            subscribers[(n.id, "events")] = subscribers.get((n.id, "events"), 0) + 1
            subscribers[(n.id, "_hb")] = subscribers.get((n.id, "_hb"), 0) + 1
        curve = self._curve()
        self.curve = curve      # the supervisor's own SUB must be a CURVE client too, or every node refuses it
        placement: dict[str, list[int]] = {}
        io_cpus: list[int] = []
        if self.graph.lockstep and self.graph.lockstep_cpus == "auto":
            allowed = launchfile.available_cpus()
            placement = launchfile.place_lockstep("sim", participants, allowed)
            if placement:
                io_cpus = launchfile.lockstep_io_cpus(allowed)
        for n in nodes:
            if n.cpus is not None:
                placement[n.id] = n.cpus
        self.placement = placement
        # the sim's params go to every node (a script host mirrors its scene), so none reads another's config
        sim_params = next((dict(n.params) for n in nodes if n.id == "sim"), None) or next(
            (dict(n.params) for n in nodes if str(n.executable).endswith("gambol.nodes.sim")), {})
        live_input = any(str(m.executable).endswith("gambol.nodes.input") for m in nodes)
        for n in nodes:
            expect = {t: c for (pid, t), c in subscribers.items() if pid == n.id}
            params = dict(n.params)
            if n.id == "sim" and self.duration is not None and "duration" in n.describe.get("params", {}):
                params["duration"] = self.duration
            cfg = {
                "id": n.id, "run_dir": str(self.run_dir), "launch_file": str(Path(self.graph.file).resolve()),
                "params": params, "bind": self.endpoints[n.id],
                "publishes": n.outputs, "subscribe": n._subs, "peers": {p: self.endpoints[p] for p in n._peers},  # type: ignore[attr-defined]
                "expect": expect, "lockstep": self.graph.lockstep, "lockstep_participant": n.id in participants,
                "lockstep_participants": participants if n.id == "sim" else [], "policies": n.policies,
                "headless": self.headless, "curve": curve, "cpus": placement.get(n.id), "sim_params": sim_params,
                "graph_nodes": [m.id for m in nodes],
                **({"character": n.character} if getattr(n, "character", "") else {}),  # docs/multi.md
                "priority": getattr(n, "priority", "auto"),
                # a pad's input node in the graph: the live path's nodes ask for real-time scheduling (gambol.node)
                "live_input": live_input,
                "io_cpus": io_cpus if n.id in placement and n.cpus is None else None,
                **{k: v for k, v in self.graph.settings.items()},
            }
            path = self.run_dir / f"{n.id}.config.json"
            path.write_text(json.dumps(cfg, indent=1))
            os.chmod(path, 0o600)
            self.children[n.id] = Child(n, path)

    def _curve(self) -> dict[str, Any] | None:
        c = self.graph.curve
        if not c:
            return None
        keys_dir = Path(c["keys"]) if isinstance(c, dict) and "keys" in c else Path(str(c))
        if not keys_dir.is_absolute():
            keys_dir = Path(self.graph.file).parent / keys_dir
        from gambol.keys import load_curve_config

        try:
            return load_curve_config(keys_dir)
        except ValueError as exc:   # missing, malformed or not private: one line naming the key file
            raise launchfile.LaunchError(f"{self.graph.file}: curve: {exc}") from None

    # -- graph.json ----------------------------------------------------------------------------------
    def write_graph(self) -> None:
        nodes = {}
        topics: dict[str, dict[str, Any]] = {}
        for cid, ch in self.children.items():
            cfg = json.loads(ch.config_path.read_text())
            nodes[cid] = {
                "pid": ch.proc.pid if ch.proc else None, "executable": ch.spec.executable,
                "argv": ch.spec.argv, "status": ch.status, "restarts": ch.restarts, "exit_code": ch.exit_code,
                "publishes": {t: cfg["bind"] for t in ch.spec.outputs}, "subscribes": cfg["subscribe"],
            }
            for t in ch.spec.outputs:
                topics.setdefault(t, {"publishers": [], "subscribers": [], "endpoints": []})
                topics[t]["publishers"].append(cid)
                topics[t]["endpoints"].append(cfg["bind"])
            for t in cfg["subscribe"]:
                topics.setdefault(t, {"publishers": [], "subscribers": [], "endpoints": []})
                topics[t]["subscribers"].append(cid)
        data = {"launch": self.graph.file, "name": self.graph.name, "run_dir": str(self.run_dir),
                "supervisor_pid": os.getpid(), "lockstep": self.graph.lockstep,
                "transport": self.graph.transport, "nodes": nodes, "topics": topics}
        tmp = self.run_dir / ".graph.json.tmp"
        tmp.write_text(json.dumps(data, indent=1))
        tmp.replace(self.run_dir / "graph.json")

    # -- processes -----------------------------------------------------------------------------------
    def _say(self, line: str) -> None:
        with self.log_lock:
            self.log_lines.append(line)
            del self.log_lines[:-2000]
        if self.echo_logs:
            print(line, file=sys.stderr, flush=True)

    def _read_output(self, cid: str, stream: Any) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode(errors="replace").rstrip()
            if " ERROR " in line or line.startswith("ERROR"):
                self.children[cid].last_error = line[-500:]
            self._say(f"[{cid}] {line}")
        stream.close()

    def _start(self, ch: Child) -> None:
        env = dict(os.environ)
        env.update(ch.spec.env)
        env["GAMBOL_NODE_CONFIG"] = str(ch.config_path)
        env["GAMBOL_RUN_DIR"] = str(self.run_dir)
        env["GAMBOL_RUN_ID"] = self.run_id
        env["GAMBOL_SUPERVISOR_PID"] = str(os.getpid())  # a node whose parent is no longer this pid ends
        env.setdefault("PYTHONUNBUFFERED", "1")
        if self.headless or not env.get("DISPLAY"):
            env.setdefault("MUJOCO_GL", "egl")
        argv = safe_path_argv(ch.spec.argv, env)
        ch.proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, process_group=0,
                                   preexec_fn=_pdeathsig)
        ch.status = "running"
        ch.started = time.monotonic()
        ch.exit_code = None
        ch.reader = threading.Thread(target=self._read_output, args=(ch.spec.id, ch.proc.stdout), daemon=True)
        ch.reader.start()

    def _event(self, kind: str, **data: Any) -> None:
        ev = {"t": self.sim_time, "kind": kind, "source": SUPERVISOR_ID, **data}
        self.events.append(ev)
        self._event_seq.append(len(self.events))

    def _check_children(self) -> None:
        now = time.monotonic()
        for cid, ch in self.children.items():
            if ch.proc is not None and ch.status == "running":
                rc = ch.proc.poll()
                if rc is None:
                    continue
                ch.exit_code = rc
                ch.history.append(rc)
                failed = rc != 0
                ch.status = "failed" if failed else "exited"
                self._event("node", node=cid, what="exited", exit_code=rc)
                if not self.stopping:
                    self._say(f"[supervisor] node '{cid}' exited with code {rc}")
                pol = ch.spec.respawn
                wants = pol.policy == "always" or (failed and pol.policy == "on-failure")
                if not self.stopping and cid != "sim" and wants:
                    if rc == REFUSED_INPUT_EXIT:
                        self._event("node", node=cid, what="gave_up", restarts=ch.restarts,
                                    reason="refused its input (exit code 2)")
                        self._say(f"[supervisor] node '{cid}' refused its input (exit code 2, its error above); "
                                  "not respawning it: a restart would be refused the same way")
                    elif ch.restarts < pol.max_retries:
                        ch.respawn_at = now + pol.backoff_s * (2 ** ch.restarts)
                        ch.status = "respawning"
                    else:
                        self._event("node", node=cid, what="gave_up", restarts=ch.restarts)
                        self._say(f"[supervisor] node '{cid}' failed {ch.restarts + 1} times; not respawning")
                self.write_graph()
            elif ch.status == "respawning" and ch.respawn_at is not None and now >= ch.respawn_at:
                ch.restarts += 1
                ch.respawn_at = None
                self._start(ch)
                self._event("node", node=cid, what="respawned", restarts=ch.restarts, pid=ch.proc.pid)
                self._say(f"[supervisor] respawned '{cid}' (restart {ch.restarts})")
                self.write_graph()

    def _collect(self, bus: Bus, timeout_ms: float) -> None:
        for topic, msg in bus.poll(timeout_ms):
            if msg["stamp"] > self.sim_time and msg["source"] == "sim":
                self.sim_time = msg["stamp"]
            if topic == "events":
                try:
                    self._take_event(msg)
                except Exception as exc:  # noqa: BLE001 - one odd event must not end the graph
                    self.bad_events += 1
                    if self.bad_events <= 5 or self.bad_events % 1000 == 0:  # counted in the report; said sparingly
                        self._say(f"[supervisor] an event from '{msg.get('source')}' could not be taken: "
                                  f"{type(exc).__name__}: {str(exc)[:200]} ({self.bad_events} so far)")
            elif topic == "_hb":
                node = msg["source"]  # checked by the bus against the connection it came on; `node` is a claim
                self.heartbeats[node] = {"status": msg["status"], "topics": msg["topics"], "pid": msg["pid"],
                                         "heard": time.monotonic()}
                if node in self.silent:
                    self.silent.discard(node)
                    self._event("node", node=node, what="heard_again")
                    self._say(f"[supervisor] node '{msg['node']}' is answering again")

    def _take_event(self, msg: dict[str, Any]) -> None:
        """Keep an `events` message as a report entry and say the notable ones. What it keeps is a bounded,
        JSON-safe copy (bounded_copy: depth, sizes, bytes, NaN), so a hostile or broken sender cannot stop the
        supervisor or spoil the report."""
        data = bounded_copy(dict(msg["data"]), max_depth=EVENT_MAX_DEPTH, max_items=EVENT_MAX_ITEMS,
                            max_str=EVENT_MAX_STR)
        if "source" in data:  # who caused it (e.g. the node that sent a pose) vs who reported it
            data["by"] = data.pop("source")
        t = msg["t"]
        ev = {"t": t if math.isfinite(t) else None, "kind": msg["event"], "source": msg["source"], **data}
        self.events.append(ev)
        self._event_seq.append(msg["seq"])
        said = ev["kind"] in ("error", "fall", "score", "node", "controller", "sim") or (
            ev["kind"] == "physics" and ev.get("op") == "reset")  # a reset is seen; pushes are many
        if not self.quiet and said:
            detail = {k: v for k, v in ev.items() if k not in ("t", "kind", "source", "traceback")}
            when = f"{ev['t']:.3f}" if isinstance(ev["t"], (int, float)) else str(ev["t"])[:40]
            self._say(f"[{msg['source']}] t={when} {ev['kind']} {json.dumps(detail)[:300]}")

    def _make_bus(self, subscribe: dict[str, list[str]], peers: dict[str, str]) -> Bus:
        """The supervisor's own bus (events and heartbeats of every node); gambol.inprocess makes a local one."""
        # strict kinds: a message of another kind on `events` or `_hb` (a rogue's) is malformed, counted, dropped
        return Bus(SUPERVISOR_ID, None, subscribe, peers=peers, strict_kinds=True,
                   curve=CurveConfig.from_dict(self.curve) if getattr(self, "curve", None) else None)

    def run(self) -> int:
        """Run until the sim ends (duration), every node ended, or SIGINT/SIGTERM. Returns exit code."""
        self.lock()
        self._wire()
        self.started_wall = time.monotonic()
        sup_bus = self._make_bus({
            "events": [self.endpoints[c] for c in self.children],
            "_hb": [self.endpoints[c] for c in self.children]}, {c: self.endpoints[c] for c in self.children})
        # signal handlers can be set from the main thread only (a run started from a worker thread keeps none)
        main = threading.current_thread() is threading.main_thread()
        prev = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)} if main else {}

        def on_signal(*_: Any) -> None:
            self.interrupted = True
            self.stopping = True

        for s in prev:
            signal.signal(s, on_signal)
        try:
            for ch in self.children.values():
                self._start(ch)
                self._event("node", node=ch.spec.id, what="started", pid=ch.proc.pid)
            self.write_graph()
            print(f"gambol: graph '{self.graph.name}' running, run dir {self.run_dir}", file=sys.stderr, flush=True)
            next_progress = time.monotonic() + 5.0
            while not self.stopping:
                self._collect(sup_bus, 50)
                self._check_children()
                self._check_silence()
                if not self.quiet and time.monotonic() >= next_progress:
                    next_progress += 5.0
                    self._progress()
                if any(c.spec.ends_graph and c.status in ("exited", "failed") for c in self.children.values()):
                    break
                if all(c.status in ("exited", "failed") for c in self.children.values()):
                    break
            self.stopping = True
            self._stop_all(sup_bus)
        finally:
            for s, h in prev.items():
                signal.signal(s, h)
            self._collect(sup_bus, 0)
            self.supervisor_stats = sup_bus.topic_stats()
            sup_bus.close()
        self.wall_time = time.monotonic() - self.started_wall
        sim = self.children.get("sim")
        failed = [c for c in self.children.values() if c.exit_code not in (0, None, -signal.SIGTERM)]
        # a sim ended by the supervisor's own SIGTERM after a Ctrl-C (e.g. still starting up) did not fail
        if sim is not None and sim.exit_code not in (0, None) and not (
                self.interrupted and sim.exit_code == -signal.SIGTERM):
            return 1
        if self.failed_controllers():  # a controller that faulted mid-run: the graph went on, the run failed
            return 1
        return 0 if not failed or self.interrupted else 1

    def failed_controllers(self) -> list[dict[str, Any]]:
        """Every `controller` event with `what: failed` (the runtime's fault report), in arrival order."""
        return [{"controller": e.get("controller", e.get("source", "")), "node": e.get("source", ""),
                 "t": e.get("t"), "reason": e.get("reason", "")}
                for e in self.events if e.get("kind") == "controller" and e.get("what") == "failed"]

    def _check_silence(self) -> None:
        """A node that is alive but sends no heartbeat (hung, blocked) is reported once, within peer_timeout."""
        limit = float(self.graph.settings.get("peer_timeout_s", 1.0))
        now = time.monotonic()
        for cid, ch in self.children.items():
            hb = self.heartbeats.get(cid)
            if ch.status != "running" or hb is None or cid in self.silent or hb.get("pid") != ch.proc.pid:
                continue
            if hb.get("status") == "finalizing":  # its last heartbeat said it is ending: writing files, exiting
                continue
            if now - hb["heard"] > limit:
                self.silent.add(cid)
                self._event("node", node=cid, what="silent", seconds=round(now - hb["heard"], 3))
                self._say(f"[supervisor] node '{cid}' sent no heartbeat for {now - hb['heard']:.1f} s")

    def _progress(self) -> None:
        """A status line every few seconds on long runs: sim time, speed, nodes."""
        wall = time.monotonic() - self.started_wall
        total = f"/{self.duration:g}" if self.duration else ""
        running = sum(c.status == "running" for c in self.children.values())
        self._say(f"[supervisor] t={self.sim_time:.1f}{total} s simulated in {wall:.0f} s wall "
                  f"({self.sim_time / wall:.2f}x), {running}/{len(self.children)} nodes running")

    def _stop_all(self, bus: Bus, grace_s: float = 5.0) -> None:
        order = [c for c in self.children.values() if c.spec.id != "sim"]
        if "sim" in self.children:
            order.insert(0, self.children["sim"])  # the sim first: it writes the final state
        for ch in order:
            if ch.proc is not None and ch.proc.poll() is None:
                try:
                    ch.proc.send_signal(signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and any(c.proc is not None and c.proc.poll() is None for c in order):
            self._collect(bus, 20)
        for ch in order:
            if ch.proc is not None and ch.proc.poll() is None:
                line = f"[supervisor] node '{ch.spec.id}' did not stop in {grace_s} s; killing it"
                self._say(line)
                ch.proc.kill()
                ch.proc.wait()
                if ch.reader is not None:
                    ch.reader.join(timeout=2)   # its last lines first: the report's error is why it ended
                ch.last_error = line.split("] ", 1)[1] + (f" (its last error: {ch.last_error})" if ch.last_error
                                                           else "")
            if ch.proc is not None:
                rc = ch.proc.returncode
                if ch.status == "running":
                    ch.exit_code = rc
                    ch.status = "stopped" if rc in (0, -signal.SIGTERM) else "failed"
            if ch.reader is not None:
                ch.reader.join(timeout=2)
        self.write_graph()

    # -- the report ------------------------------------------------------------------------------------
    def report(self) -> dict[str, Any]:
        final = self._ours(self.run_dir / "sim_final.json") or {}
        topics: dict[str, dict[str, int]] = {}
        per_node: dict[str, Any] = {}
        for cid in self.children:
            last_hb = self.heartbeats.get(cid, {}).get("topics", {})
            stats = self._ours(self.run_dir / "stats" / f"{cid}.json") or {"topics": last_hb}
            if not isinstance(stats.get("topics", {}), dict):  # a node's file or heartbeat is the node's word
                stats = {**stats, "topics": {}}
            per_node[cid] = stats
            for topic, st in stats.get("topics", {}).items():
                if not isinstance(st, dict):
                    continue
                agg = topics.setdefault(topic, {"published": 0, "received": 0, "dropped": 0})
                for k in agg:
                    agg[k] += _count(st.get(k, 0))
        for topic, st in getattr(self, "supervisor_stats", {}).items():
            agg = topics.setdefault(topic, {"published": 0, "received": 0, "dropped": 0})
            agg["received"] += st["received"]
            agg["dropped"] += st["dropped"]
        # what this run should have written but did not (a node killed before it wrote): said, never filled in
        # from an earlier run's files
        missing = []
        if "sim" in self.children and not final:
            missing.append("sim_final.json: the sim's final state (the sim ended before writing it)")
        sim_time = float(final.get("sim_time", self.sim_time))
        wall = getattr(self, "wall_time", time.monotonic() - self.started_wall)
        # A canonical order (time, then reporter, then its own sequence), not arrival order: events of
        # different nodes at the same simulated time must not swap between two runs of a lockstep graph.
        order = sorted(range(len(self.events)), key=lambda i: (_event_time(self.events[i]),
                                                               str(self.events[i].get("source", "")),
                                                               self._event_seq[i]))
        events = [self.events[i] for i in order]
        # strict JSON whatever the nodes sent or wrote (bounded_copy: NaN/inf -> null, bytes, depth; docs/cli.md)
        return bounded_copy({
            "launch": self.graph.file, "name": self.graph.name, "run_dir": str(self.run_dir),
            "lockstep": self.graph.lockstep, "headless": self.headless,
            "sim_time": sim_time, "wall_time": wall, "steps": int(final.get("steps", 0)),
            "ticks": int(final.get("ticks", 0)),
            # simulated seconds per wall second of the sim's own loop (startup excluded); total wall above
            "realtime_factor": sim_time / (final.get("wall_time") or wall) if wall > 0 else 0.0,
            # the whole run's: sim_time / wall_time, start-up (imports, model load) and shutdown included
            "sim_per_wall": sim_time / wall if wall > 0 else 0.0,
            "nodes": {cid: {"status": c.status, "restarts": c.restarts, "exit_code": c.exit_code,
                            **({"error": c.last_error} if c.status == "failed" and c.last_error else {})}
                      for cid, c in self.children.items()},
            "topics": topics,
            "topic_stats_by_node": {cid: s.get("topics", {}) for cid, s in per_node.items()},
            "bodies": final.get("bodies", {}),
            "measurements": final.get("measurements", {}),
            "node_reports": {cid: s.get("report") for cid, s in per_node.items() if s.get("report")},
            # where each node's main thread ran (lockstep placement, launch file cpus) and its spin policy
            "node_runtime": {cid: {"cpus": s.get("cpus"), "io_cpus": s.get("io_cpus"), "spin": s.get("spin"),
                                   "priority": s.get("priority", "normal")}
                             for cid, s in per_node.items() if "cpus" in s or "spin" in s},
            "events": events,
            "missing": missing,
            # controllers that faulted while the graph ran (their `error` events hold the message)
            "failed_controllers": self.failed_controllers(),
            **({"bad_events": self.bad_events} if self.bad_events else {}),
        }, max_depth=REPORT_MAX_DEPTH)


def _count(v: Any) -> int:
    """A counter from a node's stats (its own word): a number, else 0."""
    try:
        return int(v)
    except (TypeError, ValueError, OverflowError):
        return 0


def _event_time(ev: dict[str, Any]) -> float:
    """An event's time for the report's order; one without a usable time (null, a string) sorts as 0."""
    t = ev.get("t", 0.0)
    return float(t) if isinstance(t, (int, float)) and math.isfinite(t) else 0.0


def report_text(report: dict[str, Any]) -> str:
    """The run report (Supervisor.report, plus what the caller added) as `--report` writes it: strict JSON
    (RFC 8259: no NaN/Infinity, which jq and JavaScript refuse; report() wrote them as null). allow_nan=False:
    a non-finite number that got past report() is an error here, never a file a strict parser refuses."""
    return json.dumps(report, indent=1, allow_nan=False,
                      default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def run_graph(graph: Graph, run_dir: Path, **kw: Any) -> tuple[int, dict[str, Any]]:
    sup = Supervisor(graph, run_dir, **kw)
    try:
        rc = sup.run()
        return rc, sup.report()
    finally:
        sup.release()


def zmq_version() -> str:
    return zmq.zmq_version()
