"""The node runtime: lifecycle, loop, heartbeats, lockstep participation, clean shutdown.

A node is a small class with one job::

    class Echo(Node):
        PARAMS = {"gain": Param("float", 1.0, "how much")}
        INPUTS = {"state": True}            # topic -> required
        OUTPUTS = {"targets": QUEUED}       # topic -> policy

        def on_state(self, msg):            # or on_message(topic, msg) for anything
            self.publish("targets", "PoseTarget", layer="script", joints=[...], q=[...])

The lifecycle follows ros2_control's controllers: ``configure`` (params validated before it runs),
``activate`` (after the bus handshake), callbacks / ``update`` while active, ``deactivate`` and
``shutdown`` on SIGINT/SIGTERM. ``main()`` is in :mod:`gambol.runner`.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

from gambol import params as params_mod
from gambol import trace
from gambol.bus import LATEST, QUEUED, Bus, CurveConfig
from gambol.debug import debugging, one_line, raised_at
from gambol.params import Param
from gambol.rundirs import GraphWatch

__all__ = ["Node", "Param", "LATEST", "QUEUED", "NodeConfig", "DEFAULT_SPIN_US", "Spin", "Placement", "spin_setting"]


# Microseconds a lockstep wait (the sim waiting for acks, a participant for the next state) keeps checking for
# its message without blocking, while that pays off (see Spin and docs/performance.md): the other side answers
# within a few hundred microseconds, and a blocked receiver pays a thread wake-up. Other waits do not spin by
# default. Config key spin_us, or the GAMBOL_SPIN_US environment variable, sets it for a node (0: never spin).
DEFAULT_SPIN_US = 500.0
SPIN_ENV = "GAMBOL_SPIN_US"
# Lockstep: messages held for a later State (stamped at or after the current one's time) at most; an honest graph
# holds a few per tick. The same limit in cpp/include/gambol/node.hpp (kPendingLimit).
PENDING_LIMIT = 4096
# A handshake still short of subscribers after this long says once what it waits for (a node slow to configure).
HANDSHAKE_SAY_S = 2.0


def spin_setting(config: dict[str, Any], default: float) -> float:
    """``spin_us`` from the node config, else the GAMBOL_SPIN_US environment variable, else ``default``."""
    raw = config.get("spin_us")
    where = "config key spin_us"
    if raw is None:
        raw, where = os.environ.get(SPIN_ENV), f"environment variable {SPIN_ENV}"
    if raw is None or raw == "":
        return default
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a number of microseconds, got {raw!r}") from None
    if not 0.0 <= value <= 1e6:
        raise ValueError(f"{where} must be between 0 and 1000000 microseconds, got {value:g}")
    return value


class Spin:
    """When to busy-poll before blocking: up to ``budget_us`` per wait, only while it pays off.

    Spinning saves a thread wake-up (~50-100 us when the core the receiver sleeps on is idle) when the answer
    comes within the budget, but it costs CPU, and on a machine whose cores are all busy with other processes
    it takes CPU from the very process that is to answer. So every ``window_s`` two measurements decide the
    next window:

    - contention: of the time this thread wanted a CPU in the window (Linux /proc/thread-self/schedstat: time
      on a CPU plus time runnable but waiting for one), the share it waited; above ``max_contention`` (half)
      the cores are taken by others and spinning pauses. Not lower: a spin yields the CPU at every miss
      (Bus._spin), so it costs others little, and on two CPUs much of the waiting is the graph's own ZeroMQ
      I/O threads delivering the very message awaited. At 10 % it paused in 2 of 5 windows of a quiet lockstep
      run, and the graph ran ~25 % slower (docs/performance.md);
    - usefulness: if fewer than half of the last window's spins got their message while spinning, spinning
      pauses, and is tried again after 1, 2, 4 ... 16 windows (a node fed at 100 Hz never spins for long).

    Spinning is on from the first wait (a short lockstep run should not pay a window of wake-ups); the first
    window's measurements decide the second. Without schedstat (not Linux) only usefulness decides.
    """

    SCHEDSTAT = "/proc/thread-self/schedstat"

    def __init__(self, budget_us: float, window_s: float = 0.25, max_contention: float = 0.5,
                 clock: Callable[[], float] = time.perf_counter) -> None:
        self.budget_us = float(budget_us)
        self.clock = clock
        self.window_s = float(window_s)
        self.max_contention = float(max_contention)
        self.on = True
        self.windows_on = 0
        self.windows_contended = 0
        self.windows_useless = 0
        self.contention_max = 0.0
        self._next = 0.0
        self._last: tuple[tuple[int, int] | None, int, int] | None = None
        self._backoff = 0      # windows to sit out before trying again
        self._useless_run = 0  # consecutive windows in which spinning did not pay
        self.placement: Placement | None = None  # told each window's contention (lockstep CPU placement)

    @staticmethod
    def _schedstat() -> tuple[int, int] | None:
        """(ns on a CPU, ns runnable but waiting for a CPU) of this thread so far."""
        try:
            with open(Spin.SCHEDSTAT, "rb") as fh:
                fields = fh.read().split()
            return int(fields[0]), int(fields[1])
        except (OSError, ValueError, IndexError):
            return None

    def us(self, bus: Bus) -> float:
        """The spin budget for the next wait on ``bus`` (0: block at once)."""
        if self.budget_us <= 0.0 and self.placement is None:
            return 0.0
        now = self.clock()
        if now >= self._next:
            self._decide(now, bus)
        return self.budget_us if self.on and self.budget_us > 0.0 else 0.0

    def _decide(self, now: float, bus: Bus) -> None:
        self._next = now + self.window_s
        sched = self._schedstat()
        last, self._last = self._last, (sched, bus.spins, bus.spin_hits)
        if last is None:
            return
        if sched is not None and last[0] is not None:
            ran, waited = sched[0] - last[0][0], sched[1] - last[0][1]
            share = waited / (ran + waited) if ran + waited > 0 else 0.0
            self.contention_max = max(self.contention_max, share)
            if self.placement is not None:
                self.placement.window(share)
            if share > self.max_contention:
                self.on = False
                self.windows_contended += 1
                return
        spins, hits = bus.spins - last[1], bus.spin_hits - last[2]
        if self.on and spins and 2 * hits < spins:
            self._useless_run += 1
            self._backoff = min(2 ** (self._useless_run - 1), 16)
        elif self.on and spins:
            self._useless_run = 0
        if self._backoff > 0:
            self._backoff -= 1
            self.on = False
            self.windows_useless += 1
            return
        self.on = True
        self.windows_on += 1

    def rebase(self, bus: Bus) -> None:
        """Start measuring afresh from now, spinning: called when the ticks begin. A participant ready long before
        the sim spun in vain while the sim was still configuring, and the first window then judged spinning
        useless and switched it off for the first ticks."""
        if self.budget_us <= 0.0:
            return
        self.on = True
        self._backoff = self._useless_run = 0
        self._last = (self._schedstat(), bus.spins, bus.spin_hits)
        self._next = self.clock() + self.window_s

    def report(self) -> dict[str, Any]:
        out = {"budget_us": self.budget_us, "windows_on": self.windows_on,
               "windows_contended": self.windows_contended, "windows_useless": self.windows_useless,
               "contention_max": round(self.contention_max, 3)}
        if self.placement is not None:
            out["placement"] = self.placement.report()
        return out


class Placement:
    """The lockstep CPU placement (`lockstep_cpus: auto`), stepping aside while the machine is oversubscribed.

    On a quiet machine pinning the relay's threads (the sim on one CPU, participants and ZeroMQ's I/O threads on
    the others) keeps the scheduler from moving or stacking them (docs/performance.md). On a machine whose CPUs
    are taken by other processes it does the opposite: a woken thread pinned to one CPU waits for that CPU
    although the other may be free first, and a lockstep tick is a chain of such wake-ups. Measured at load
    average ~21 on 2 CPUs, `launch/hold.yaml` in lockstep ran 0.04-0.16 of bare physics pinned, 0.14-0.33
    unpinned. So each window of Spin's contention measurement decides: past ``unpin_over`` (the share of its
    runnable time the main thread waited for a CPU) every thread of the process may run anywhere it was allowed
    to; after ``repin_after`` windows in a row under ``repin_under`` the placement is taken back.
    """

    def __init__(self, cpus: list[int], io_cpus: list[int], allowed: list[int], unpin_over: float = 0.5,
                 repin_under: float = 0.25, repin_after: int = 8) -> None:
        self.cpus = sorted(cpus)
        self.io_cpus = sorted(io_cpus)
        self.allowed = sorted(allowed)
        self.unpin_over = unpin_over
        self.repin_under = repin_under
        self.repin_after = repin_after
        self.pinned = True
        self.unpins = 0
        self.repins = 0
        self._quiet = 0
        self.main_tid = threading.get_native_id()

    def window(self, share: float) -> None:
        if self.pinned:
            if share > self.unpin_over:
                self._apply(False)
                self.unpins += 1
            return
        self._quiet = self._quiet + 1 if share < self.repin_under else 0
        if self._quiet >= self.repin_after:
            self._quiet = 0
            self._apply(True)
            self.repins += 1

    def _apply(self, pinned: bool) -> None:
        self.pinned = pinned
        try:
            os.sched_setaffinity(self.main_tid, set(self.cpus if pinned else self.allowed))
            for tid in self._other_threads():  # ZeroMQ's I/O threads (and any other of this process)
                try:
                    os.sched_setaffinity(tid, set(self.io_cpus if pinned and self.io_cpus else self.allowed))
                except OSError:  # a thread that ended meanwhile
                    pass
        except OSError:  # a CPU gone offline: keep what there is
            pass

    def _other_threads(self) -> list[int]:
        try:
            return [int(t) for t in os.listdir("/proc/self/task") if int(t) != self.main_tid]
        except OSError:
            return []

    def report(self) -> dict[str, Any]:
        return {"unpins": self.unpins, "repins": self.repins, "pinned_at_end": self.pinned}


PR_SET_PDEATHSIG = 1
# Scheduling priority (issue 20). On a busy machine a woken process waits for a CPU behind whatever runs there;
# a pad press crosses three processes (input, director, sim), each such wait is on the path, and the path's p99
# grew 7-17x while a bare pyzmq hop grew 2-3x (docs/performance.md). Measured at load 14 on 2 CPUs (others'
# CPU-bound work at nice 19), a pyzmq ping-pong every 2 ms: p99 4.3-33 ms at normal priority (nice -10 no
# better), 0.5 ms under SCHED_RR. So the nodes on the live input path ask for round-robin real-time scheduling
# in realtime graphs with a pad's input node, as ros2_control's controller manager asks for SCHED_FIFO, and
# fall back to normal priority with one line where the system does not allow it. Without an input node there
# is no pad to be fast for, and a real-time sim beside normal controllers would keep its clock on a busy
# machine while they fall behind and lapse (the likely cause of tests/test_multi.py's lapse test failing twice
# under load; not reproduced here). Lockstep graphs
# run flat out and keep normal priority (real-time classes there would starve the rest of the machine).
PRIORITY_ENV = "GAMBOL_PRIORITY"   # auto | normal | realtime, for every node of a run (overrides launch files)
PRIORITIES = ("auto", "normal", "realtime")
RT_PRIORITY = 10  # SCHED_RR priority: above every normal process, below the kernel's own real-time threads


def priority_setting(config: dict[str, Any]) -> str:
    """The node's wanted priority: GAMBOL_PRIORITY, else config key ``priority`` (launch file), else auto. A
    GAMBOL_PRIORITY that is none of PRIORITIES is ignored (Node.apply_priority says so)."""
    env = os.environ.get(PRIORITY_ENV)
    value = env if env in PRIORITIES else config.get("priority") or "auto"
    return value if value in PRIORITIES else "auto"


def set_realtime_priority(priority: int = RT_PRIORITY) -> str:
    """SCHED_RR for every thread of this process (threads made later inherit it). Returns "realtime", or
    "normal (why)" when the system refuses (no CAP_SYS_NICE or RLIMIT_RTPRIO; not Linux)."""
    if not hasattr(os, "sched_setscheduler"):
        return "normal (no real-time scheduling on this system)"
    param = os.sched_param(priority)
    try:
        os.sched_setscheduler(0, os.SCHED_RR, param)
    except OSError as exc:
        return f"normal (real-time scheduling refused: {exc.strerror}; allow it with rtprio in limits.conf)"
    _every_thread(os.SCHED_RR, param)  # ZeroMQ's I/O threads carry every message: they wait for a CPU too
    return "realtime"


def set_normal_priority() -> None:
    """Back to normal scheduling (SCHED_OTHER) for every thread of this process."""
    if hasattr(os, "sched_setscheduler"):
        _every_thread(os.SCHED_OTHER, os.sched_param(0))


def _every_thread(policy: int, param: os.sched_param) -> None:
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setscheduler(tid, policy, param)
        except OSError:  # a thread that ended meanwhile
            pass


SUPERVISOR_PID_ENV = "GAMBOL_SUPERVISOR_PID"
RUN_ID_ENV = "GAMBOL_RUN_ID"  # written into the files a node leaves in the run dir: the report takes only its run's


def die_with_parent() -> None:
    """End this process when the supervisor that started it dies, whatever phase it is in (Linux).

    The kernel sends SIGTERM at the parent's death (PR_SET_PDEATHSIG, set here again in case the node was not
    started through the supervisor's preexec hook); a parent that died before the call is caught by comparing
    getppid with the pid the supervisor put in the environment. Elsewhere: a no-op."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if parent_gone():
        end_by_sigterm()


def end_by_sigterm() -> None:
    """End now as a process killed by SIGTERM (what the supervisor counts as stopped, not failed): nothing is
    owed before the node is active, and the kernel closes its sockets."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    os.kill(os.getpid(), signal.SIGTERM)
    os._exit(128 + signal.SIGTERM)  # not reached where the signal is delivered at once (Linux)


def parent_gone() -> bool:
    """Whether the supervisor named by GAMBOL_SUPERVISOR_PID is no longer this process's parent."""
    want = os.environ.get(SUPERVISOR_PID_ENV)
    return bool(want) and want.isdigit() and os.getppid() != int(want)


_PACKAGE_DIR = str(Path(__file__).resolve().parent)


def _failure(exc: BaseException) -> str:
    """``Type: message (at FILE:LINE)`` (gambol.debug.one_line), and where the node's own code called in when the
    error was raised inside gambol (a bad publish raises in the codec): the line the user has to look at."""
    text = one_line(exc)
    frames = traceback.extract_tb(exc.__traceback__)
    if frames and frames[-1].filename.startswith(_PACKAGE_DIR):
        mine = [f for f in frames if not f.filename.startswith(_PACKAGE_DIR)]
        if mine:
            text += f" (called from {mine[-1].filename}:{mine[-1].lineno})"
    return text


class ForeignThreadPublish(RuntimeError):
    """A node's publish from a thread other than the one that runs its loop (refused: ZeroMQ sockets are not
    thread-safe); counted as a callback error of the node when it is raised."""


def thread_failed_line(args: Any) -> str:
    """One line for threading.excepthook's ``args`` (the traceback only with --debug)."""
    exc = args.exc_value
    line = f"thread '{getattr(args.thread, 'name', '?')}' raised {_failure(exc) if exc else args.exc_type.__name__}"
    if debugging():
        line += "\n" + "".join(traceback.format_exception(args.exc_type, exc, args.exc_traceback))
    return line


class NodeConfig(dict):
    """The JSON config the supervisor writes for a node (docs/protocol.md section 3)."""

    @classmethod
    def load(cls, path: str | Path) -> NodeConfig:
        return cls(json.loads(Path(path).read_text()))


class Node:
    PARAMS: ClassVar[dict[str, Param]] = {}
    INPUTS: ClassVar[dict[str, bool]] = {}
    OUTPUTS: ClassVar[dict[str, str]] = {}
    RATE: ClassVar[float | None] = None  # Hz of update() on the wall clock; None: event-driven only
    LOCKSTEP: ClassVar[bool] = True  # takes part in lockstep when it subscribes to `state`
    TICKS: ClassVar[bool] = False  # drives its own clock: the loop calls tick() instead of polling (the sim)
    DOC: ClassVar[str] = ""

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = config
        self.id: str = config["id"]
        self.log = logging.getLogger(self.id)
        self.run_dir = Path(config.get("run_dir") or ".")
        self.params: dict[str, Any] = params_mod.resolve(self.PARAMS, config.get("params") or {}, self.id)
        self.lockstep: bool = bool(config.get("lockstep")) and bool(config.get("lockstep_participant"))
        self.spin = Spin(spin_setting(config, DEFAULT_SPIN_US if self.lockstep else 0.0))
        self.sim_time = 0.0
        self.bus: Bus | None = None
        self._running = True
        self._status = "configuring"
        self._callback_errors = 0
        self._callback_seen: dict[tuple[str, str, str], int] = {}  # (callback, type, where) -> times
        self._pending: list[tuple[str, dict[str, Any]]] = []
        self.held_dropped = 0  # messages dropped from _pending over PENDING_LIMIT (_drop_far_ahead)
        self._given_up: dict[tuple[str, str], int] = {}  # lockstep barrier keys given up on, at which seq
        self.report: dict[str, Any] = {}  # node-specific results, copied into the run report

    # -- the lifecycle hooks a node overrides ----------------------------------------------------
    def configure(self) -> None:
        """Params are validated; build what the node needs. Raise to refuse the config."""

    def activate(self) -> None:
        """The bus is connected and every expected subscriber is there."""

    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        """Any message on a subscribed topic other than `state`."""

    def on_state(self, msg: dict[str, Any]) -> None:
        """A `State` message (control tick). In lockstep the runtime acks it after this returns."""

    def update(self, now: float) -> None:
        """Called at RATE Hz on the wall clock (monotonic seconds), when RATE is set."""

    def tick(self) -> bool:
        """The tick hook of a node with ``TICKS = True`` (the sim): the runtime's loop calls it over and over
        instead of polling the bus (it waits as it needs, e.g. for lockstep acks) and keeps the heartbeats
        between calls. Return False to end the run (then deactivate, as after a stop)."""
        raise NotImplementedError(f"{type(self).__name__} sets TICKS but has no tick()")

    def deactivate(self) -> None:
        """Stop acting; flush what the node owes."""

    def shutdown(self) -> None:
        """Release resources."""

    # -- services for nodes ------------------------------------------------------------------------
    @classmethod
    def describe(cls) -> dict[str, Any]:
        return {
            "params": {k: p.describe() for k, p in cls.PARAMS.items()},
            "inputs": list(cls.INPUTS),
            "required_inputs": [t for t, req in cls.INPUTS.items() if req],
            "outputs": list(cls.OUTPUTS),
            "policies": dict(cls.OUTPUTS),
            "lockstep": cls.LOCKSTEP,
            "doc": cls.DOC or (cls.__doc__ or "").strip().split("\n")[0],
        }

    def publish(self, topic: str, kind: str, stamp: float | None = None, **fields: Any) -> int:
        if topic not in self._may_publish or threading.get_ident() != self._thread:
            self._check_topic(topic)
        return self.bus.publish(topic, kind, self.sim_time if stamp is None else stamp, fields)  # type: ignore[union-attr]

    _may_publish: frozenset[str] = frozenset()   # the topics it publishes (_check_topic fills it at the first publish)
    _thread: int | None = None                   # the thread that publishes (the one that runs its loop)

    def _check_topic(self, topic: str) -> None:
        """A publish on a topic not seen yet: refused before the bus exists (configure), or on a topic the node
        does not declare (nobody is wired to it: the message would be lost without a word)."""
        if self.bus is None:
            raise RuntimeError(f"publish on '{topic}' before the node is connected (in configure?): publish from "
                               "activate() on")
        if self._thread is None:
            self._thread = threading.get_ident()
        elif threading.get_ident() != self._thread:   # ZeroMQ sockets are not thread-safe: it would garble the wire
            exc = ForeignThreadPublish(f"publish on '{topic}' from another thread than the node's own: a node "
                                       "publishes from its callbacks (hand a thread's results to update() or "
                                       "on_state(), e.g. by a queue)")
            # counted here, by the node it was refused to: in process, a thread's exception never reaches the node
            self._callback_errors += 1
            self._last_error = f"{type(exc).__name__}: {exc}, in thread '{threading.current_thread().name}'"
            self._first_error = self._first_error or self._last_error
            raise exc
        self._may_publish = frozenset({*self.bus_publishes(self.bus_policies()), "events", "_hb", "_ack"})
        if topic not in self._may_publish:
            from gambol.suggest import did_you_mean

            declared = sorted(self.OUTPUTS)
            raise RuntimeError(f"publish on topic {topic!r}{did_you_mean(str(topic), declared)}, which the node does "
                               f"not declare in OUTPUTS (no node would get it; OUTPUTS: {', '.join(declared) or '-'})")

    def event(self, kind: str, t: float | None = None, /, **data: Any) -> None:
        """Publish an `Event` (topic `events`); the supervisor puts it in the run report. ``t``: when it
        happened (default the node's sim time now; a script's event made during a long step keeps the time
        of the State that step was called with)."""
        if self.bus is None or self.bus.pub is None:
            self.log.info("event %s %s", kind, data)
            return
        when = self.sim_time if t is None else t
        self.publish("events", "Event", event=kind, t=when, data={"node": self.id, **data})

    def error(self, message: str, **data: Any) -> None:
        self.log.error("%s", message)
        self.event("error", message=message, **data)

    def stop(self) -> None:
        self._running = False

    def _on_signal(self, signum: int, _frame: Any = None) -> None:
        """SIGINT/SIGTERM: end the loop. Before the node is active (configure, the handshake: SIGTERM from the
        supervisor, or from the kernel at the supervisor's death) there is nothing to flush, so it leaves at
        once rather than sit out a handshake whose peers are gone (it waited up to handshake_timeout_s). A node
        already in its handshake writes its stats first: the report still says where it ran, at what priority
        and what it received (a short realtime run can end while a starved node is still in its handshake)."""
        self._running = False
        if self._status == "configuring":
            if self.bus is not None:
                try:
                    self.write_stats()
                except OSError:  # a run dir gone with its supervisor: nothing to write to, leave all the same
                    pass
            end_by_sigterm()

    # -- the loop --------------------------------------------------------------------------------
    def bus_policies(self) -> dict[str, str]:
        """Its topics' delivery policies: what it declares, then the launch file's."""
        policies = dict(self.OUTPUTS)
        policies.update(self.config.get("policies") or {})
        return policies

    def bus_publishes(self, policies: dict[str, str]) -> set[str]:
        """What its XPUB takes subscriptions to: what it declares and what the graph wires from it (the same
        for a process's Bus and an in-process LocalBus: gambol.inprocess)."""
        cfg = self.config
        return {*self.OUTPUTS, *policies, *(cfg.get("publishes") or ()), *(cfg.get("expect") or {})}

    def bus_sink(self) -> Callable[[str, bytes, dict[str, Any]], None] | None:
        """A callable handed (topic, payload, message) of every message its bus accepts (the recorder's log),
        whichever bus the node runs on (a process's Bus, an in-process LocalBus), or None."""
        return None

    def _make_bus(self) -> Bus:
        cfg = self.config
        curve = CurveConfig.from_dict(cfg["curve"]) if cfg.get("curve") else None
        policies = self.bus_policies()
        # peers: who binds each endpoint, so the bus knows a message's real sender by its connection
        return Bus(self.id, cfg.get("bind"), cfg.get("subscribe") or {}, policies=policies, curve=curve,
                   io_cpus=cfg.get("io_cpus"), peers=cfg.get("peers") or {}, strict_kinds=True,
                   namespace=str(cfg.get("character") or ""),  # bound to one character (docs/multi.md)
                   publishes=self.bus_publishes(policies))

    def _heartbeat(self) -> None:
        if self.bus is not None and self.bus.pub is not None:
            self.bus.publish("_hb", "Heartbeat", self.sim_time, {
                "node": self.id, "pid": os.getpid(), "status": self._status,
                "topics": self.bus.topic_stats()})
        if self.bus is not None:
            self.bus.check_connections()  # a connection ZeroMQ closed for good is counted and made again
        now = time.monotonic()
        last, self._hb_last = self._hb_last, now
        if last and now - last > self._peer_timeout + self._hb_period:
            # this node's own loop was late (it was stopped, SIGSTOP, or starved): it was the silent one, so
            # its peers get peer_timeout_s from now before they are called silent
            self._peers_from = now
            self.log.info("this node's own loop was %.1f s late (stopped or starved): peers not blamed for it",
                          now - last)
        self._next_hb = now + self._hb_period

    _next_hb = 0.0
    _hb_period = 0.2
    _hb_last = 0.0

    def _check_peers(self, now: float) -> None:
        """At a heartbeat: log a peer not heard from for peer_timeout_s, once (until it is heard again); not
        counting the time this node's own loop was stopped (_heartbeat)."""
        assert self.bus is not None
        timeout = self._peer_timeout
        lost = self._lost_peers
        for peer, heard in self.bus.peer_last_heard.items():
            if now - heard <= timeout:
                lost.discard(peer)
            elif now - max(heard, self._peers_from) > timeout and peer not in lost:
                lost.add(peer)
                self.log.warning("peer '%s' silent for %.1f s", peer, now - heard)

    _peer_timeout = 1.0
    _peers_from = 0.0

    def _dispatch(self, topic: str, msg: dict[str, Any]) -> None:
        try:
            if topic == "state":
                self.sim_time = msg["time"]
                self.on_state(msg)
            elif topic == "_hb":
                return
            else:
                self.on_message(topic, msg)
        except Exception as exc:  # a node's bug must not kill the graph: report it and go on
            self._callback_failed(f"callback on topic '{topic}'", exc, "", topic=topic)
        except BaseException as exc:  # sys.exit in a callback, a KeyboardInterrupt its code raised
            self._callback_ended(f"callback on topic '{topic}'", exc, "", topic=topic)

    def _callback_ended(self, what: str, exc: BaseException, prefix: str, **data: Any) -> None:
        """A callback raised what is not an Exception. ``sys.exit(N)``: the node ends as it asked, through
        deactivate and shutdown, with exit code N (one line says which callback). A KeyboardInterrupt is its own
        code's (Ctrl-C reaches a node as a signal, its handler's, never as this; in-process, the supervisor's):
        a callback error. Anything else (a kill in the in-process harness: GreenletExit) goes on up."""
        if isinstance(exc, SystemExit):
            arg = exc.code
            code = arg if isinstance(arg, int) and not isinstance(arg, bool) else (0 if arg is None else 1)
            at = f" (at {raised_at(exc)})" if raised_at(exc) else ""
            (self.log.info if code == 0 else self.log.error)("%s called sys.exit(%s)%s: the node ends (exit code %d)",
                                                             what, "" if arg is None else repr(arg)[:80], at, code)
            self.exit_code = self.exit_code or code
            self._running = False
            return
        if isinstance(exc, KeyboardInterrupt):
            self._callback_failed(what, exc, prefix, **data)   # type: ignore[arg-type]
            return
        raise exc

    def _hook(self, name: str, hook: Callable[[], Any]) -> None:
        """Run a lifecycle hook (activate, deactivate, shutdown): an exception in it is a callback error (one line,
        an `error` event, the node fails at the end), sys.exit in it ends the node; the rest of the life goes on."""
        try:
            hook()
        except Exception as exc:
            self._callback_failed(name, exc, f"{name}: ")
        except BaseException as exc:
            self._callback_ended(name, exc, f"{name}: ")

    def _thread_failed(self, args: Any) -> None:
        """threading.excepthook: a thread the node started raised. Counted as a callback error (the node fails at
        the end), one line (the traceback with --debug); no event: only the node's own thread publishes."""
        if args.exc_type is SystemExit:
            return
        exc = args.exc_value
        if not isinstance(exc, ForeignThreadPublish):   # that one was counted where it was refused
            self._callback_errors += 1
            failure = _failure(exc) if exc else args.exc_type.__name__
            self._last_error = f"{failure}, in thread '{getattr(args.thread, 'name', '?')}'"
            self._first_error = self._first_error or self._last_error
        self.log.error("%s", thread_failed_line(args))

    def _callback_failed(self, what: str, exc: Exception, prefix: str, **data: Any) -> None:
        """A callback raised: counted; one log line for each distinct error (its type and where it was raised),
        then one per 1000 repeats (the same bug raises every tick); the traceback in the log only with --debug,
        in the `error` event each of those lines is (the first 20: the run report keeps them) always."""
        self._callback_errors += 1
        tb = traceback.format_exc()
        key = (what, type(exc).__name__, raised_at(exc))  # the same bug, whatever its message says this time
        n = self._callback_seen[key] = self._callback_seen.get(key, 0) + 1
        if n == 1 or n % 1000 == 0:
            again = f" ({n} times)" if n > 1 else ""
            # the run's last line about this node (the report's `error`) names the first and the last distinct one
            self._last_error = f"{_failure(exc)}, in {what}"
            self._first_error = self._first_error or self._last_error
            self.log.error("%s raised %s%s%s", what, _failure(exc), again, "\n" + tb if debugging() else "")
            self._error_events += 1
            if self._error_events <= 20:   # (the same bug every tick is one event, as it is one line)
                self.event("error", message=f"{prefix}{type(exc).__name__}: {exc}", traceback=tb[-2000:],
                           **({"times": n} if n > 1 else {}), **data)

    _error_events = 0
    _first_error = ""
    _last_error = ""

    def _drop_far_ahead(self) -> None:
        """More messages held for later States than any honest graph makes: the ones stamped furthest ahead (a
        sender stamping far in the future, or a flood) are dropped and counted, so the wait list cannot grow
        without bound (each would be held until the sim's time reached its stamp)."""
        self._pending.sort(key=lambda tm: tm[1]["stamp"])
        extra, self._pending = self._pending[PENDING_LIMIT:], self._pending[:PENDING_LIMIT]
        assert self.bus is not None
        for topic, _msg in extra:
            st = self.bus.stats.get(topic)  # (a node bound to a character counts under the wire name: held_dropped)
            if st is not None:
                st.dropped += 1
        self.held_dropped += len(extra)
        if self.held_dropped == len(extra) or self.held_dropped % 1000 < len(extra):
            first = extra[0][1]
            self.log.warning("lockstep: over %d messages held for later states: dropped the %d stamped furthest "
                             "ahead (from t=%g, e.g. '%s' on %s; %d so far)", PENDING_LIMIT, len(extra),
                             first["stamp"], first.get("source", ""), extra[0][0], self.held_dropped)

    def _deliver_lockstep_state(self, state: dict[str, Any]) -> None:
        """Honour the barrier: wait for what the state says was published before it, then deliver in order."""
        assert self.bus is not None
        if not self._ticking:  # the first state: the sim is ticking now, spinning pays from here on
            self._ticking = True
            self.spin.rebase(self.bus)
        while True:
            newer = self._wait_barrier(state)
            if newer is None:
                break
            # the sim stepped on without this node's ack (it counts it as stalled): this state is superseded, the
            # newer one is answered instead, and that answer takes the node back into the lockstep
            self.superseded_states += 1
            if self.superseded_states <= 5 or self.superseded_states % 1000 == 0:
                self.log.warning("lockstep: the state of tick %s arrived while this node waited for the barrier of "
                                 "tick %s: the sim went on without it; answering tick %s (%d skipped so far)",
                                 newer.get("tick"), state.get("tick"), newer.get("tick"), self.superseded_states)
            state = newer
        # Only what was made before this state belongs to it: a message stamped at this state's time (another
        # participant's answer to it) waits for the next state, whether it arrived before or after this one.
        now = state["time"]
        ready = [tm for tm in self._pending if tm[1]["stamp"] < now]
        self._pending = [tm for tm in self._pending if tm[1]["stamp"] >= now]
        if len(self._pending) > PENDING_LIMIT:
            self._drop_far_ahead()
        ready.sort(key=lambda tm: (tm[1]["source"], tm[0], tm[1]["seq"]))
        for topic, msg in ready:
            self._dispatch(topic, msg)
        trace.mark("c_ready")
        self._dispatch("state", state)
        trace.mark("c_done")
        self.bus.publish("_ack", "Ack", self.sim_time,
                         {"tick": state["tick"], "published": self.bus.published_seqs()})
        trace.mark("c_acked")

    def _wait_barrier(self, state: dict[str, Any]) -> dict[str, Any] | None:
        """Wait for what ``state``'s barrier names (docs/protocol.md section 8), up to lockstep_timeout_s, keeping
        what arrives pending. Returns a newer state if one arrived meanwhile (the sim did not wait for this node).

        A (source, topic) still missing at the timeout is given up: named in one warning (the source that did
        not send what the barrier said it had, not this node, is at fault) and not waited for again until that
        source has sent that far, so one lying or lost source costs one timeout, not one every tick."""
        assert self.bus is not None
        barrier = state.get("barrier") or {}
        behind = self.bus.barrier_behind(barrier, self.id)
        if behind and self._given_up:
            behind = self._not_given_up(behind)
        deadline = None
        while behind:
            now = time.monotonic()
            if deadline is None:
                deadline = now + float(self.config.get("lockstep_timeout_s", 2.0))
            if not self._running:
                break
            if now >= self._next_hb:  # waiting: still alive, and saying so (the supervisor blames the right node)
                self._heartbeat()
            if now > deadline:
                self._give_up(behind, state)
                break
            newer = None
            for topic, msg in self.bus.poll(20, self.spin.us(self.bus)):
                if topic == "state":
                    newer = msg  # (a poll's batch holds the newest state of the sim only)
                elif topic != "_hb":
                    self._pending.append((topic, msg))
            if newer is not None:
                return newer
            behind = self.bus.barrier_behind(barrier, self.id)
            if behind and self._given_up:
                behind = self._not_given_up(behind)
        return None

    def _not_given_up(self, behind: dict[tuple[str, str], int]) -> dict[tuple[str, str], int]:
        """``behind`` without the (source, topic) given up on, unless that source has since sent that far."""
        assert self.bus is not None
        out = {}
        for key, seq in behind.items():
            level = self._given_up.get(key)
            if level is not None:
                if self.bus.last_seen(*key) < level:
                    continue
                del self._given_up[key]
            out[key] = seq
        return out

    def _give_up(self, behind: dict[tuple[str, str], int], state: dict[str, Any]) -> None:
        assert self.bus is not None
        timeout = float(self.config.get("lockstep_timeout_s", 2.0))
        for (src, topic), seq in sorted(behind.items()):
            self._given_up[(src, topic)] = seq
            got = self.bus.last_seen(src, topic)
            message = (f"lockstep barrier of tick {state.get('tick')}: '{src}' acked '{topic}' up to seq {seq}, but "
                       f"only {got} arrived here in {timeout:g} s; not waiting for '{src}' on '{topic}' again until "
                       f"it sends that far")
            self.log.warning("%s", message)
            self.event("warning", message=message, source=src, topic=topic)
        self.report["lockstep_barriers_given_up"] = self.report.get("lockstep_barriers_given_up", 0) + len(behind)

    superseded_states = 0

    def run(self) -> int:
        """Configure, handshake, activate, loop until stopped, shut down. Returns the exit code."""
        self._thread = threading.get_ident()
        if not self.config.get("in_process"):   # a thread of the node's that raised: one line, and the node fails
            threading.excepthook = self._thread_failed
        if not self.config.get("in_process"):  # in one process with others (gambol.inprocess): its supervisor's
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, self._on_signal)
        try:
            self.configure()
        except ValueError as exc:
            # bad input found at configure (a missing character role, a bad file: CharacterError, YamlError,
            # ParamError are ValueErrors): one clear line naming file and what, no traceback; the run fails
            self.log.error("configure failed: %s", exc)
            return 2
        except Exception as exc:  # a bug of the node's configure (not refused input): one line, where it was raised
            self.log.error("configure failed: %s%s", _failure(exc),
                           "\n" + traceback.format_exc() if debugging() else "")
            return 1
        except (SystemExit, KeyboardInterrupt) as exc:
            if isinstance(exc, KeyboardInterrupt):
                self.log.error("configure failed: %s", one_line(exc))
                return 1
            self._callback_ended("configure", exc, "configure: ")
            return self.exit_code
        self.bus = self._make_bus()
        self.place_main_thread()
        self.apply_priority()
        hb_period = float(self.config.get("heartbeat_s", 0.2))
        expect = self.config.get("expect") or {}
        short = self.wait_subscribers(expect, float(self.config.get("handshake_timeout_s", 20.0)))
        if short:
            self.log.warning("handshake timed out; subscribers missing per topic: %s%s", short,
                             self._awaited(short))
        self._status = "active"
        self._hb_period = hb_period
        self._peer_timeout = float(self.config.get("peer_timeout_s", 1.0))
        self._lost_peers: set[str] = set()
        self._hook("activate", self.activate)
        self._heartbeat()
        period = 1.0 / self.RATE if self.RATE else None
        next_update = time.monotonic() if period else float("inf")
        while self._running:
            if self.TICKS:
                try:
                    if not self.tick():
                        break
                except Exception as exc:  # its clock is broken: one line (the traceback with --debug), it ends
                    self._callback_failed("tick", exc, "tick: ")
                    break
                except BaseException as exc:
                    self._callback_ended("tick", exc, "tick: ")
                    continue
                now = time.monotonic()
                if now >= self._next_hb:
                    self._heartbeat()
                    self._check_peers(now)
                continue
            now = time.monotonic()
            wake = min(self._next_hb, next_update)
            msgs = self.bus.poll(max(0.0, (wake - now) * 1000.0), self.spin.us(self.bus))
            if self.lockstep:
                # Everything of the batch is pending before any state of it is delivered: a command that
                # arrived in the same batch, after the state that names it in its barrier, belongs to it.
                self._pending.extend((t, m) for t, m in msgs if t not in ("state", "_hb"))
                for topic, msg in msgs:
                    if topic == "state":
                        self._deliver_lockstep_state(msg)
            else:
                for topic, msg in msgs:
                    self._dispatch(topic, msg)
            now = time.monotonic()
            if now >= next_update:
                try:
                    self.update(now)
                except Exception as exc:
                    self._callback_failed("update", exc, "update: ")
                except BaseException as exc:
                    self._callback_ended("update", exc, "update: ")
                next_update = max(next_update + period, now) if period else float("inf")
            if now >= self._next_hb:
                self._heartbeat()
                self._check_peers(now)
        self._status = "finalizing"
        try:
            self._hook("deactivate", self.deactivate)
        finally:
            self._heartbeat()
            self.write_stats()
            trace.dump(self.id)
            self._hook("shutdown", self.shutdown)
            self.bus.close()
        if self._callback_errors and not self.exit_code:
            # it kept running, but a callback that raised is a bug the run must not pass over: the node fails
            last = f"; the last: {self._last_error}" if self._last_error != self._first_error else ""
            self.log.error("%d callback error(s) in this run (the first: %s%s): exit 1", self._callback_errors,
                           self._first_error, last)
            return 1
        return self.exit_code

    def wait_subscribers(self, expect: dict[str, int], timeout_s: float) -> dict[str, int]:
        """The handshake, in short slices: between them a node whose supervisor died leaves at once (the parent
        death signal covers that too; this is the check for where it is unavailable)."""
        assert self.bus is not None
        deadline = time.monotonic() + timeout_s
        watch = GraphWatch(self.run_dir) if self.config.get("run_dir") else None
        told: set[str] = set()
        waiting_for = expect
        say_at = time.monotonic() + HANDSHAKE_SAY_S
        while True:
            left = deadline - time.monotonic()
            short = self.bus.wait_subscribers(waiting_for, max(0.0, min(0.25, left)))
            if not short or left <= 0:
                return short
            if say_at and time.monotonic() >= say_at:  # a long wait says once what it waits for, and how long
                say_at = 0.0
                self.log.info("handshake: still waiting for subscribers %s%s; up to %.0f s more "
                              "(handshake_timeout_s)", short, self._awaited(short, watch), max(0.0, left))
            if watch is not None:
                # a peer that ended before subscribing (its configure failed) never will: not waited for (from
                # the whole `expect` each time: the ended ones are subtracted once)
                waiting_for, gone = watch.expected_now(expect, self.config.get("bind"))
                for nid in sorted(set(gone) - told):
                    self.log.info("handshake: not waiting for '%s' (it %s)", nid, gone[nid])
                told |= set(gone)
            if parent_gone():
                end_by_sigterm()

    def _awaited(self, short: dict[str, int], watch: GraphWatch | None = None) -> str:
        """`` (subscribers expected from: a, b)``: the graph's live nodes that subscribe to the topics a handshake
        is short of (the ones not there yet are among them), or nothing where the run has no graph.json."""
        if watch is None:
            watch = GraphWatch(self.run_dir) if self.config.get("run_dir") else None
        names = watch.subscribers_of(short, self.config.get("bind")) if watch is not None else []
        return f" (subscribers expected from: {', '.join(names)})" if names else ""

    def place_main_thread(self) -> None:
        """Run this node's main thread on the CPUs of config key ``cpus`` (the launch file's, or the lockstep
        placement). Called after the bus exists, so ZeroMQ's I/O threads, started with the bus, keep the whole
        machine: on Linux sched_setaffinity(0) moves only the calling thread."""
        cpus = self.config.get("cpus")
        if not cpus or not hasattr(os, "sched_setaffinity"):
            return
        try:
            allowed = sorted(os.sched_getaffinity(0))
            os.sched_setaffinity(0, set(int(c) for c in cpus))
            self.cpus = sorted(os.sched_getaffinity(0))
        except (OSError, ValueError) as exc:  # a CPU gone offline since the launch file was checked: say so, go on
            self.log.warning("cannot run on CPUs %s (config key cpus): %s; the OS places this node", cpus, exc)
            return
        io_cpus = self.config.get("io_cpus")
        if io_cpus is not None and sys.platform.startswith("linux"):
            # the lockstep placement (not a launch file's own `cpus:`): let go of it while the machine is
            # oversubscribed (Placement)
            self.spin.placement = Placement(self.cpus, [int(c) for c in io_cpus], allowed)

    def apply_priority(self) -> None:
        """Real-time scheduling for a node on the live path (REALTIME_PRIORITY) in a realtime graph, or as the
        launch file's ``priority:`` / GAMBOL_PRIORITY say (after the bus, so its I/O threads get it too)."""
        env = os.environ.get(PRIORITY_ENV)
        if env and env not in PRIORITIES:
            self.log.warning("%s=%r is not one of %s: ignored", PRIORITY_ENV, env, ", ".join(PRIORITIES))
        want = priority_setting(self.config)
        if want == "auto":  # a realtime graph driven from a pad, and this node on the pad's path
            live = (self.REALTIME_PRIORITY and bool(self.config.get("live_input")) and not self.config.get("lockstep")
                    and not self.config.get("in_process"))
            want = "realtime" if live else "normal"
        if want != "realtime":
            return
        self.priority = set_realtime_priority()
        if self.priority != "realtime":
            self.log.info("priority: %s", self.priority)

    # In a realtime graph this node is on the path from the pad to the physics: ask for real-time scheduling
    REALTIME_PRIORITY: ClassVar[bool] = False
    priority = "normal"            # what the node runs at (write_stats, the report's node_runtime)
    cpus: list[int] | None = None  # where the main thread was placed (None: the OS decides)
    exit_code = 0                  # what run() returns (a node may set it in deactivate: the sim's halt)
    _ticking = False               # a lockstep state has arrived

    def write_stats(self) -> None:
        if self.bus is None:
            return
        out = self.run_dir / "stats"
        out.mkdir(parents=True, exist_ok=True)
        data = {"node": self.id, "run_id": os.environ.get(RUN_ID_ENV),
                "topics": self.bus.topic_stats(), "callback_errors": self._callback_errors,
                "bus_errors": self.bus.errors[-10:], "spin": self.spin.report(), "cpus": self.cpus,
                "io_cpus": self.config.get("io_cpus"), "priority": self.priority}
        if self.held_dropped:  # lockstep messages dropped for being held past PENDING_LIMIT (_drop_far_ahead)
            data["held_dropped"] = self.report["held_dropped"] = self.held_dropped
        hostile = self.bus.hostile_counts()
        if hostile:  # what misbehaving peers did to this node's bus (refused notices and claims, cut connections)
            data["bus"] = hostile
            self.report["bus"] = hostile
        if self.superseded_states:
            self.report["lockstep_states_skipped"] = self.superseded_states
        if self.report:
            data["report"] = self.report
        tmp = out / f".{self.id}.json.tmp"
        tmp.write_text(json.dumps(data))
        tmp.replace(out / f"{self.id}.json")
