"""In-process composition: a launch file's Python nodes in one process (ROS 2's component container idea).

``gambol launch FILE --in-process`` and :func:`run` start the same graph the supervisor starts, wired the same
way (the same node configs, endpoints and lockstep barrier), but every Python node runs in this process on a
greenlet of one thread, over `gambol.inprocess_bus.LocalBus` instead of ZeroMQ sockets. A C++ node built with its
shared-object twin is loaded into the same thread (`gambol.inprocess_cpp`); other ``exec:`` nodes stay processes
and talk to the in-process nodes over their ipc endpoints. Lockstep runs give the same ``state_hash`` as the
multi-process graph (tests/test_inprocess.py).

The run report has the fields of a multi-process run (gambol.supervisor.Supervisor.report), plus
``in_process: true``.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from gambol import launchfile
from gambol.bus import Bus
from gambol.inprocess_bus import Hub, LocalBus, _Task
from gambol.inprocess_cpp import LinkedNode, twin_of, why_not_loadable
from gambol.launchfile import Graph, NodeSpec
from gambol.node import DEFAULT_SPIN_US, RUN_ID_ENV, spin_setting, thread_failed_line
from gambol.supervisor import SUPERVISOR_ID, Child, Supervisor, make_run_dir

__all__ = ["run", "run_graph", "InProcessSupervisor", "python_module"]

log = logging.getLogger("gambol.inprocess")


def _thread_failed(args: Any) -> None:
    if args.exc_type is not SystemExit:
        log.error("%s", thread_failed_line(args))


def python_module(spec: NodeSpec) -> str | None:
    """The node module a spec runs with ``python -m gambol.runner MODULE`` (None: an executable of its own)."""
    argv = spec.argv
    if len(argv) >= 4 and argv[0] == sys.executable and argv[1:3] == ["-m", "gambol.runner"] and not spec.env:
        return argv[3]
    return None


class _TaskProc:
    """A node's greenlet seen through the few `subprocess.Popen` calls the supervisor makes."""

    def __init__(self, hub: Hub, task: _Task, node: Any) -> None:
        self.hub = hub
        self.task = task
        self.node = node
        self.pid = os.getpid()

    @property
    def returncode(self) -> int | None:
        return self.task.returncode

    def poll(self) -> int | None:
        return self.task.returncode

    def send_signal(self, sig: int) -> None:
        """SIGTERM/SIGINT: what the node's own handler does (end the loop; before it is active, end at once)."""
        if self.task.done:
            return
        if self.node is None or getattr(self.node, "_status", "") == "configuring":
            self.task.kill_requested = sig
        else:
            self.node.stop()

    def kill(self) -> None:
        if not self.task.done:
            self.task.kill_requested = signal.SIGKILL

    def wait(self, timeout: float | None = None) -> int | None:
        """From the supervisor's greenlet: let the hub run the node until it has ended."""
        end = time.monotonic() + (timeout if timeout is not None else 30.0)
        while not self.task.done and time.monotonic() < end:
            self.hub.wait(None, 0.01)
        return self.task.returncode


class _ErrorLines(logging.Handler):
    """Keeps each in-process node's last ERROR line (the report's `error` of a failed node), as the supervisor's
    reader of a child's output does."""

    def __init__(self, sup: InProcessSupervisor) -> None:
        super().__init__(logging.ERROR)
        self.sup = sup

    def emit(self, record: logging.LogRecord) -> None:
        ch = self.sup.children.get(record.name)
        if ch is not None:
            try:
                ch.last_error = f"ERROR {record.name}: {record.getMessage()}"[-500:]
            except Exception:  # noqa: BLE001 - a bad log call must not break the run
                pass


class InProcessSupervisor(Supervisor):
    """The supervisor, with its Python nodes as greenlets of this process (see the module doc)."""

    def __init__(self, graph: Graph, run_dir: Path, **kw: Any) -> None:
        super().__init__(graph, run_dir, **kw)
        self.hub = Hub()
        self.modules: dict[str, str] = {}
        self.linked: dict[str, Path] = {}  # C++ nodes loaded as shared objects: id -> the twin
        self.not_linked: dict[str, str] = {}  # C++ nodes whose twin could not be loaded: id -> why

    # -- wiring: the supervisor's, then the in-process keys in each Python node's config -------------
    def _wire(self) -> None:
        super()._wire()
        self.linked = self._linkable()
        external = {cid for cid, ch in self.children.items()
                    if python_module(ch.spec) is None and cid not in self.linked}
        if self.graph.lockstep and external:
            # every in-process node waits on a process at times (the lockstep acks of a C++ controller): the
            # hub spins on those sockets as a node of a multi-process graph would (GAMBOL_SPIN_US sets it)
            self.hub.set_spin(spin_setting({}, DEFAULT_SPIN_US))
        for cid, ch in self.children.items():
            mod = python_module(ch.spec)
            if mod is None:
                continue
            self.modules[cid] = mod
            self.hub.local_endpoints.add(self.endpoints[cid])
        for cid in self.linked:
            self.hub.local_endpoints.add(self.endpoints[cid])
        # which in-process nodes a process subscribes to (their LocalBus binds a real XPUB for it)
        self.served: set[str] = set()
        for cid in external:
            cfg = json.loads(self.children[cid].config_path.read_text())
            for eps in cfg.get("subscribe", {}).values():
                for ep in eps:
                    for pid, pep in self.endpoints.items():
                        if pep == ep and (pid in self.modules or pid in self.linked):
                            self.served.add(pid)
        for cid in [*self.modules, *self.linked]:
            path = self.children[cid].config_path
            cfg = json.loads(path.read_text())
            # one thread runs them all: no CPU placement, no spinning (a spin would keep the awaited node from
            # running); the supervisor's signal handlers stay
            cfg.update({"in_process": True, "cpus": None, "io_cpus": None, "spin_us": 0})
            path.write_text(json.dumps(cfg, indent=1))

    def _linkable(self) -> dict[str, Path]:
        """The C++ nodes to load in process: those with a twin whose publishers are all in this process."""
        cands = {cid: so for cid, ch in self.children.items() if python_module(ch.spec) is None
                 and (so := twin_of(ch.spec.argv, ch.spec.env)) is not None}
        for cid, so in list(cands.items()):
            why = why_not_loadable(so, Path(self.children[cid].spec.argv[0]))
            if why is not None:  # said, and the node runs as the process it always was
                del cands[cid]
                self.not_linked[cid] = why
                self._say(f"[supervisor] node '{cid}' is not loaded in process: {why}; it runs as a process")
        local_ids = {cid for cid, ch in self.children.items() if python_module(ch.spec) is not None}
        subscribed: dict[str, set[str]] = {}
        for cid in cands:
            cfg = json.loads(self.children[cid].config_path.read_text())
            eps = {ep for eps in (cfg.get("subscribe") or {}).values() for ep in eps}
            subscribed[cid] = {pid for pid, pep in self.endpoints.items() if pep in eps} | (
                {"?"} if eps - set(self.endpoints.values()) else set())  # an endpoint of no node: a process
        while True:  # a candidate that listens to a process is one itself, and so on
            gone = {cid for cid in cands if not subscribed[cid] <= local_ids | cands.keys()}
            if not gone:
                return cands
            for cid in gone:
                del cands[cid]

    def _make_bus(self, subscribe: dict[str, list[str]], peers: dict[str, str]) -> Bus:
        if self.curve:
            raise launchfile.LaunchError(f"{self.graph.file}: --in-process runs no CURVE graph (its nodes share a "
                                         "process: there is no wire to encrypt); run it without --in-process")
        return LocalBus(self.hub, SUPERVISOR_ID, None, subscribe, peers=peers, strict_kinds=True)  # as Supervisor's

    # -- processes ----------------------------------------------------------------------------------
    def _start(self, ch: Child) -> None:
        mod = self.modules.get(ch.spec.id)
        if ch.spec.id in self.linked:
            self._start_linked(ch)
            return
        if mod is None:
            super()._start(ch)
            return
        from gambol.runner import load_node_class

        cfg = json.loads(ch.config_path.read_text())
        cls = load_node_class(mod)
        holder: dict[str, Any] = {}

        def life() -> int:
            from gambol.params import ParamError

            try:
                node = cls(cfg)
            except ParamError as exc:
                logging.getLogger(cfg["id"]).error("bad params: %s", exc)
                return 2
            holder["node"] = node
            proc.node = node
            node._make_bus = lambda: self._node_bus(node)  # type: ignore[method-assign]
            try:
                return node.run()
            finally:  # a node that crashed out of its loop: its queues leave the graph with it
                if node.bus is not None:
                    node.bus.close()

        task = self.hub.spawn(ch.spec.id, life)
        proc = _TaskProc(self.hub, task, None)
        ch.proc = proc  # type: ignore[assignment]
        ch.status = "running"
        ch.started = time.monotonic()
        ch.exit_code = None
        ch.reader = None

    def _start_linked(self, ch: Child) -> None:
        cfg = json.loads(ch.config_path.read_text())
        node = LinkedNode(self.hub, self.linked[ch.spec.id], ch.config_path, cfg, ch.spec.policies,
                          external_subscribers=ch.spec.id in self.served, say=self._say)
        node.task = self.hub.spawn(ch.spec.id, node.life)
        ch.proc = _TaskProc(self.hub, node.task, node)  # type: ignore[assignment]
        ch.status = "running"
        ch.started = time.monotonic()
        ch.exit_code = None
        ch.reader = None

    def _node_bus(self, node: Any) -> LocalBus:
        cfg = node.config
        policies = node.bus_policies()
        return LocalBus(self.hub, node.id, cfg.get("bind"), cfg.get("subscribe") or {}, policies=policies,
                        peers=cfg.get("peers") or {}, strict_kinds=True, external_subscribers=node.id in self.served,
                        namespace=str(cfg.get("character") or ""), publishes=node.bus_publishes(policies),
                        sink=node.bus_sink())

    def _stop_all(self, bus: Bus, grace_s: float = 5.0) -> None:
        super()._stop_all(bus, grace_s)
        # a greenlet killed (grace over) ends at its next switch: let the hub get there
        for _ in range(100):
            if all(t.done for t in self.hub.tasks if t.name != SUPERVISOR_ID):
                break
            self.hub.wait(None, 0.01)

    def run(self) -> int:  # type: ignore[override]
        """The supervisor's loop on a greenlet of its own, beside the nodes' greenlets; then the hub ends."""
        out: dict[str, int] = {}
        handler = _ErrorLines(self)
        root = logging.getLogger()
        root.addHandler(handler)
        saved = {k: os.environ.get(k) for k in (RUN_ID_ENV, "MUJOCO_GL")}
        os.environ[RUN_ID_ENV] = self.run_id
        if self.headless or not os.environ.get("DISPLAY"):
            os.environ.setdefault("MUJOCO_GL", "egl")

        def supervise() -> int:
            try:
                out["rc"] = Supervisor.run(self)
            finally:  # whatever ended the supervisor, no node outlives it (as the parent-death signal ensures)
                for t in self.hub.tasks:
                    if not t.done and t.name != SUPERVISOR_ID:
                        t.kill_requested = signal.SIGKILL
            return 0

        # a thread a node started that raised: one line, not a traceback (whose node it was cannot be told in one
        # process; a refused publish from it is counted by its node, gambol.node.ForeignThreadPublish)
        saved_hook = threading.excepthook
        threading.excepthook = _thread_failed
        try:
            self.hub.spawn(SUPERVISOR_ID, supervise)
            self.hub.run()
        finally:
            threading.excepthook = saved_hook
            root.removeHandler(handler)
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
            self.hub.close()
        sup = next(t for t in self.hub.tasks if t.name == SUPERVISOR_ID)
        if sup.error is not None:
            raise sup.error
        return out.get("rc", 1)

    def report(self) -> dict[str, Any]:
        rep = super().report()
        rep["in_process"] = True
        rep["in_process_nodes"] = sorted([*self.modules, *self.linked])
        rep["in_process_linked"] = sorted(self.linked)  # C++ nodes loaded as shared objects
        if self.not_linked:
            rep["in_process_not_linked"] = dict(self.not_linked)
        if self.hub.spin is not None:
            # the hub's idle spin on the sockets of nodes that are processes: how often, how often it paid
            rep["in_process_spin"] = {**self.hub.spin.report(), "spins": self.hub.spins,
                                      "spin_hits": self.hub.spin_hits}
        return rep


def run_graph(graph: Graph, run_dir: Path, **kw: Any) -> tuple[int, dict[str, Any]]:
    """As gambol.supervisor.run_graph, in one process."""
    sup = InProcessSupervisor(graph, run_dir, **kw)
    try:
        rc = sup.run()
        return rc, sup.report()
    finally:
        sup.release()


def run(launch_path: str | Path, overrides: list[str] | None = None, duration: float | None = None,
        report_path: str | Path | None = None, *, lockstep: bool = True, headless: bool = True,
        run_dir: str | Path | None = None, quiet: bool = True, echo_logs: bool = False) -> dict[str, Any]:
    """Run a launch file in this process (lockstep and headless unless told otherwise); return its report.

    ``launch_path``: a path or the name of a shipped launch file; ``overrides``: ``NODE.PARAM=YAML`` strings, as
    ``--set``; ``duration``: simulated seconds (None: the launch file's). The report is the dict a multi-process
    run writes with ``--report`` (``measurements.state_hash`` and the rest), plus ``exit_code``; with
    ``report_path`` it is written there too. Bad input raises `gambol.launchfile.LaunchError` or ValueError with
    one clear message. Safe to call many times in one process, one run at a time (each run has its own hub and
    run dir; the run id is in os.environ while it runs). The nodes log through `logging` (level: GAMBOL_LOG,
    default INFO, set up once if nothing else configured logging).
    """
    from gambol.runner import setup_logging

    path = launchfile.find_launch_file(str(launch_path))
    graph = launchfile.load(path, launchfile.parse_set(list(overrides or [])), lockstep=True if lockstep else None)
    launchfile.check_duration(duration)
    setup_logging("gambol")
    rd = make_run_dir(str(run_dir) if run_dir is not None else None)
    rc, report = run_graph(graph, rd, headless=headless, duration=duration, quiet=quiet, echo_logs=echo_logs)
    report["exit_code"] = rc
    if report_path is not None:
        Path(report_path).parent.mkdir(parents=True, exist_ok=True)
        Path(report_path).write_text(json.dumps(report, indent=1, default=_jsonable))
    return report


def _jsonable(o: Any) -> Any:
    return o.tolist() if hasattr(o, "tolist") else str(o)
