"""The script host: runs Python controller scripts (paper section 5) against the live character.

:class:`ScriptHost` is a :class:`gambol.control.Controller`, so the same host runs inside the `scripts`
node (nodes/scripts.py) and in-process with :class:`gambol.sim.harness.Harness`. Per state it:

1. checks (at a low wall-clock rate) whether a script file changed and reloads it; a broken edit keeps
   the last good version running and is reported with file:line;
2. calls ``start()`` once when a controller is applied, then ``step()`` at the step rate, timing each call
   (a call over the budget is reported; off lockstep a call that overruns is left running in its worker
   thread and the host goes on);
3. turns what the scripts asked for into messages: one merged `PoseTarget` per character on the
   `script` layer (renewed every state, with an expiry), physics, attach, commands, events.

A script that raises is reported (an `error` event with its traceback and file:line) and stopped; its
joints are released to the layers below. The host itself keeps running.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import copy
import logging
import math
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gambol.control import Controller, Outbox

from .api import MAX_KD, MAX_KS, ScriptContext, build_namespace
from .loader import ScriptError, debugging, describe_exception, load_script, script_fault
from .mirror import ModelMirror
from .targets import merge

log = logging.getLogger("gambol.scripting")
LAYER = "script"
# a call still running while another controller's call hangs may be starved of the interpreter by it (a busy loop
# holds the GIL): it is blamed for its own overrun only once it has run this long (wall seconds)
STARVED_GRACE_S = 1.0
Q_LIMIT = math.tau   # the sim refuses a target angle beyond one turn either way (gambol.sim.commands BOUNDS)


def controllers_dir() -> Path:
    """The package's controllers/ folder (gambol.controllers)."""
    return Path(str(resources.files("gambol.controllers")))


@dataclass
class ControllerSpec:
    """One controller a host can run: a script file, a class in it, the character it drives."""

    file: Path
    cls: str | None = None
    character: str = ""
    name: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    active: bool = True
    where: str = ""          # where the spec was written (launch file:line), for errors

    def label(self) -> str:
        return self.name or self.cls or self.file.stem


@dataclass
class SlotStats:
    steps: int = 0
    total_ms: float = 0.0
    max_ms: float = 0.0
    overruns: int = 0
    skipped: int = 0
    errors: int = 0
    reloads: int = 0
    reload_errors: int = 0


class Worker:
    """One daemon thread that runs a controller's calls, one at a time (the off-lockstep host). A daemon, unlike
    a ThreadPoolExecutor's worker: a script hung in step() cannot keep the host's process from ending."""

    def __init__(self, name: str):
        self.calls: queue.SimpleQueue = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self.thread.start()

    def submit(self, fn: Callable, *args: Any) -> concurrent.futures.Future:
        fut: concurrent.futures.Future = concurrent.futures.Future()
        self.calls.put((fut, fn, args))
        return fut

    def _loop(self) -> None:
        while True:
            item = self.calls.get()
            if item is None:
                return
            fut, fn, args = item
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                result = fn(*args)
            except BaseException as exc:  # noqa: BLE001 - the host judges it (script_fault), not this thread
                fut.set_exception(exc)
            else:
                fut.set_result(result)
            del item, fut, fn, args

    def shutdown(self) -> None:
        self.calls.put(None)


class Slot:
    """A controller instance in the host."""

    def __init__(self, spec: ControllerSpec, ctx: ScriptContext):
        self.spec = spec
        self.ctx = ctx
        self.name = spec.label()
        self.instance: Any = None
        self.loaded = None
        self.started = False
        self.announced = False        # an `activated` event went out for this start already
        self.status = "loaded"        # loaded | running | stopped | error
        self.stats = SlotStats()
        self.next_step = -np.inf
        self.bad_mtime: int | None = None
        self.future: concurrent.futures.Future | None = None
        self.executor: Worker | None = None
        # the call now (or last) running, as its own thread saw it: when it began and ended (perf_counter) and
        # the thread's CPU seconds in it; None until it began. Overruns are judged on these, not on how long the
        # host waited: a call that waited for the interpreter (another script's busy loop) is not blamed for it
        self.call_began: float | None = None
        self.call_ended: float | None = None
        self.call_cpu = 0.0
        self.call_counted = False      # this call is counted in stats.overruns already
        # simulated time of the last overrun report, per kind: a call that took too long (False), one still
        # running past its budget (True); and whether the call now running has been reported as still running
        self.last_overrun_report = {False: -np.inf, True: -np.inf}
        self.call_reported = False

    @property
    def busy(self) -> bool:
        return self.future is not None and not self.future.done()


@contextlib.contextmanager
def _importing(ctx: ScriptContext, path: Path) -> Iterator[None]:
    """While a script's module runs (and its class is made) the API refuses calls that need a State (phase
    `import`); the context learns the script's path (file:line of its warnings)."""
    phase, ctx.phase, ctx.script_path = ctx.phase, "import", str(path)
    try:
        yield
    finally:
        ctx.phase = phase if phase != "import" else "step"


def _mtime(path: Path) -> int | None:
    try:
        return Path(path).stat().st_mtime_ns
    except OSError:
        return None


def resolve_script(file: str | Path, bases: list[Path]) -> Path:
    """A script path: absolute, or relative to one of `bases` (the launch file's folder, its parent, the
    package's controllers/ and its parent, the working directory); `dunk` means controllers/dunk.py."""
    p = Path(file)
    if p.is_absolute():
        return p
    cands = []
    for base in bases:
        cands.append(base / p)
        if not p.suffix:
            cands.append(base / (str(p) + ".py"))
    for c in cands:
        if c.is_file():
            return c.resolve()
    tried = ", ".join(str(c.parent) for c in cands[:6])
    raise ScriptError(f"controller script {str(file)!r} not found (looked in {tried})")


class ScriptHost(Controller):
    """Runs controller scripts. See the module docstring."""

    name = "scripts"
    HOSTS_CONTROLLERS = True  # it selects, activates and stops its scripts itself (docs/scripting.md)

    def __init__(self, mirror: ModelMirror, specs: list[ControllerSpec] = (), *, library: list[ControllerSpec] = (),
                 host_id: str = "scripts", rate: float = 0.0, expiry: float = 0.3, step_budget_ms: float = 10.0,
                 reload_check_s: float = 0.5, synchronous: bool = True, default_blend: float = 0.1,
                 release_blend: float = 0.2, ik_gravity: bool = True, ik_rate: float = 3.0, search: list[Path] = (),
                 clock: Callable[[], float] = time.monotonic, logger: logging.Logger | None = None,
                 graph_nodes: Iterable[str] | None = None):
        """``graph_nodes``: the ids of the graph's nodes (None: not known, e.g. a host run by a tool): a command a
        script sends to a node the graph does not have is refused at the call."""
        self.mirror = mirror
        self.graph_nodes = frozenset(graph_nodes) if graph_nodes is not None else None
        self.character = mirror.world.source.name
        self.poses_changed = self.poses_refused = 0    # `pose` events (the studio's saves) applied / refused
        self.host_id = host_id
        self.rate = float(rate)
        self.expiry = float(expiry)
        self.budget_s = float(step_budget_ms) / 1000.0
        self.reload_check_s = float(reload_check_s)
        self.synchronous = bool(synchronous)
        self.default_blend = float(default_blend)
        self.release_blend = float(release_blend)
        self.ik_gravity = bool(ik_gravity)
        self.ik_rate = float(ik_rate)
        self.search = [Path(p) for p in search] + [controllers_dir(), controllers_dir().parent, Path.cwd()]
        self.clock = clock
        self.log = logger or log
        self.slots: list[Slot] = []
        self.library: list[ControllerSpec] = list(library)
        self.sent: dict[str, list[str]] = {}         # character -> joints in the last message
        self.next_reload_check = -np.inf
        self.pending_out: list[tuple[str, str, dict[str, Any]]] = []   # host events made outside a tick
        self.state: dict[str, Any] = {}
        self.load_errors: list[str] = []
        self.events_out = 0
        self.targets_clamped = 0                   # ticks a merged target was held inside the sim's bounds
        self.last_clamp_report = -np.inf
        self.last_gain_report = -np.inf
        for spec in specs:
            self._check_character(spec)
            slot = self._new_slot(spec)
            if spec.active and not self._load(slot):
                # reported; the host runs on and loads the script once its file is fixed (hot reload). It failed:
                # said as a controller's fault (the run's failed_controllers, its exit code), not only logged
                slot.status = "error"
                slot.bad_mtime = _mtime(spec.file)
                self._event("controller", controller=slot.name, what="failed", reason="load", file=str(spec.file))

    # ---- set-up ----------------------------------------------------------------------------------------
    def _check_character(self, spec: ControllerSpec) -> None:
        if spec.character and spec.character != self.character:
            raise ScriptError(f"controller {spec.label()!r} is for character {spec.character!r}, but this scene has "
                              f"only {self.character!r}", spec.where)

    def _new_slot(self, spec: ControllerSpec) -> Slot:
        ctx = ScriptContext(spec.label(), self.character, self.mirror, self.host_id, self.default_blend,
                            self.ik_gravity, self.ik_rate, self.graph_nodes)
        slot = Slot(spec, ctx)
        self.slots.append(slot)
        return slot

    def _load(self, slot: Slot) -> bool:
        """(Re)load a slot's script into a fresh instance. On failure the slot keeps what it had."""
        try:
            with _importing(slot.ctx, Path(slot.spec.file).resolve()):
                loaded = load_script(slot.spec.file, slot.spec.cls, build_namespace(slot.ctx))
                instance = loaded.cls()
            for k, v in slot.spec.params.items():
                setattr(instance, k, v)
        except ScriptError as exc:
            self._report_error(slot, exc, "load")
            return False
        except BaseException as exc:  # the constructor raised (sys.exit() too: script_fault)
            if not script_fault(exc):
                raise
            err = describe_exception(exc, Path(slot.spec.file).resolve(), "load")
            self._report_error(slot, err, "load")
            return False
        slot.loaded, slot.instance = loaded, instance
        slot.started = False
        slot.status = "running"
        slot.bad_mtime = None
        if not slot.spec.cls:
            slot.name = slot.spec.name or loaded.class_name
            slot.ctx.name = slot.name
        self._event("controller", controller=slot.name, what="configured", reason="load", file=str(loaded.path),
                    cls=loaded.class_name, character=self.character)
        return True

    # ---- messages ----------------------------------------------------------------------------------------
    def _event(self, kind: str, **data: Any) -> None:
        t = float(self.state.get("time", 0.0))
        self.pending_out.append(("events", "Event", {"event": kind, "t": t, "data": {"node": self.host_id, **data}}))

    def _report_error(self, slot: Slot, err: ScriptError, phase: str) -> None:
        slot.stats.errors += 1
        self.load_errors.append(str(err))
        # one line on the console (file:line and the exception); the event keeps the script's frames, the full
        # traceback (the host's own frames too) only with --debug / GAMBOL_DEBUG=1
        self.log.error("controller %s: %s at %s (%s)%s", slot.name, err.message, err.where, phase,
                       "\n" + err.tb if debugging() else "")
        file, _, line = err.where.rpartition(":")
        if not line.isdigit():
            file, line = err.where or str(slot.spec.file), "0"
        self._event("error", controller=slot.name, phase=phase, message=err.message, where=err.where,
                    file=file, line=int(line), traceback=err.tb[-2000:])

    # ---- the Controller interface ----------------------------------------------------------------------
    def step(self, state: dict[str, Any], out: Outbox) -> None:
        self.state = state
        now_wall = self.clock()
        if self.reload_check_s > 0 and now_wall >= self.next_reload_check:
            self.next_reload_check = now_wall + self.reload_check_s
            self.check_reload()
        t = float(state.get("time", 0.0))
        for slot in list(self.slots):
            if slot.status != "running":
                continue
            if slot.busy:
                slot.stats.skipped += 1
                # counted and reported once it has run past its budget itself (a report that fell in the last
                # report's second is made now)
                self._check_running(slot)
                continue
            if slot.future is not None:
                self._collect(slot)
                if slot.status != "running":
                    continue
            slot.ctx.begin(state)
            if not slot.started or self.rate <= 0 or t + 1e-9 >= slot.next_step:
                if self.rate > 0:
                    slot.next_step = max(slot.next_step + 1.0 / self.rate, t) if slot.started else t + 1.0 / self.rate
                self._run(slot)
        self._process_local_commands()
        # what the scripts asked for, in the order they asked, then the merged targets (a script that
        # detaches and then sets a pose gets the detach applied first, as the sim orders them too)
        self._flush(out)
        self._publish_targets(t, out)

    def on_event(self, event: dict[str, Any], out: Outbox) -> None:
        if event.get("source") == self.host_id:
            return
        if event.get("event") == "pose":   # a pose saved in the studio: setTargetPose(name) sees it from now on
            self._repose(event)
        for slot in self.slots:
            if slot.status == "running" and not slot.busy:
                slot.ctx.add_event(event)

    def _repose(self, event: dict[str, Any]) -> None:
        from gambol.sim.poses import PoseEventError, apply_pose_event

        try:
            if apply_pose_event(self.mirror.world.poses, event.get("data"), self.character) is not None:
                self.poses_changed += 1
        except PoseEventError as exc:
            self.poses_refused += 1
            self.log.warning("events: pose event from %r refused: %s", event.get("source"), exc)

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        if "op" in command:            # ControllerCommand
            op, name, args = command.get("op", ""), command.get("name", ""), dict(command.get("args") or {})
            if op in ("select", "activate", "deactivate", "toggle"):
                self.apply_command(op, name, args, by=command.get("source", ""))
            elif op == "command" and name == "reload":
                self.check_reload(force=True)
        else:                          # Action
            for slot in self.slots:
                if slot.status == "running" and not slot.busy:
                    slot.ctx.add_action(command)
            pressed = float(command.get("value", 1.0)) >= 0.5
            if command.get("name") in ("select_script", "select_controller") and pressed:
                args = dict(command.get("args") or {})
                target = args.get("controller") or args.get("name") or args.get("script")
                if target:
                    self.apply_command("select", str(target), args, by="action")
        self._flush(out)

    # ---- running scripts ---------------------------------------------------------------------------------
    def _call(self, slot: Slot) -> None:
        """start() once, then step(): what one tick of a controller is (timed as its own thread sees it)."""
        slot.call_cpu, slot.call_ended = time.thread_time(), None
        slot.call_began = time.perf_counter()
        try:
            self._call_script(slot)
        finally:
            slot.call_ended = time.perf_counter()
            slot.call_cpu = time.thread_time() - slot.call_cpu

    def _call_script(self, slot: Slot) -> None:
        inst = slot.instance
        if not slot.started:
            slot.started = True
            fn = getattr(inst, "start", None)
            if callable(fn):
                slot.ctx.phase = "start"
                fn()
            if not slot.announced:   # (an activate command said so already)
                self._event_later(slot, "controller", controller=slot.name, what="activated", reason="start",
                                  file=str(slot.loaded.path), cls=slot.loaded.class_name)
            slot.announced = False
        slot.ctx.phase = "step"
        inst.step()

    def _event_later(self, slot: Slot, kind: str, **data: Any) -> None:
        slot.ctx.send("events", "Event", event=kind, t=slot.ctx.now, data={"node": self.host_id, **data})

    def _take_outgoing(self, slot: Slot) -> None:
        """Queue what a controller asked for, in call order with the host's own events."""
        self.pending_out.extend(slot.ctx.outgoing)
        slot.ctx.outgoing.clear()

    def _run(self, slot: Slot) -> None:
        if self.synchronous:
            t0 = time.perf_counter()
            try:
                self._call(slot)
            except BaseException as exc:  # sys.exit() in a script is that script's fault (script_fault)
                if not script_fault(exc):
                    raise                  # a real Ctrl-C of an in-process host
                self._failed(slot, exc)
            finally:
                self._timed(slot, time.perf_counter() - t0)
                self._take_outgoing(slot)
                slot.ctx.end_step()
            return
        if slot.executor is None:
            slot.executor = Worker(f"script-{slot.name}")
        t0 = time.perf_counter()
        slot.call_began = slot.call_ended = None
        slot.call_counted = slot.call_reported = False
        slot.future = slot.executor.submit(self._call, slot)
        slot.started_at = t0
        if not self._wait(slot):
            self._check_running(slot)   # left running: blamed if it has itself run past its budget
            return
        self._collect(slot)

    def _wait(self, slot: Slot) -> bool:
        """Wait for the slot's call up to its budget, counted from when the call began in its thread (not from
        the submission: a worker that got the interpreter late is not cut short). Whether it is done."""
        fut = slot.future
        if self.budget_s <= 0:
            concurrent.futures.wait([fut])
            return True
        concurrent.futures.wait([fut], timeout=self.budget_s)
        began = slot.call_began
        if not fut.done() and began is not None and slot.call_ended is None:
            rest = began + self.budget_s - time.perf_counter()
            if rest > 0:
                concurrent.futures.wait([fut], timeout=rest)
        return fut.done()

    def _hung_elsewhere(self, slot: Slot) -> bool:
        """Another controller's call is left running past its budget (it may hold the interpreter)."""
        return any(o is not slot and o.busy and o.call_counted for o in self.slots)

    def _check_running(self, slot: Slot) -> None:
        """A call left running: counted as an overrun and reported (still_running) once it has run past its
        budget itself. One that has not begun, or runs long only while another controller's call hangs (for up
        to STARVED_GRACE_S: that one may hold the interpreter), is not blamed: the hang stays the hung one's."""
        began = slot.call_began
        if self.budget_s <= 0 or began is None or slot.call_ended is not None:
            return
        ran = time.perf_counter() - began
        # (the wait for it timed out at its budget: a clock tick short of it is still over)
        if ran < self.budget_s - 1e-4 or (ran < STARVED_GRACE_S and self._hung_elsewhere(slot)):
            return
        if not slot.call_counted:
            slot.call_counted = True
            slot.stats.overruns += 1
        if not slot.call_reported:
            self._report_overrun(slot, ran, still_running=True)

    def _collect(self, slot: Slot) -> None:
        fut, slot.future = slot.future, None
        if fut is None:
            return
        if slot.call_began is not None and slot.call_ended is not None:
            elapsed = slot.call_ended - slot.call_began     # the call itself, as its thread timed it
        else:
            elapsed = time.perf_counter() - getattr(slot, "started_at", time.perf_counter())
        exc = fut.exception()
        if exc is not None:
            # anything out of a worker is the script's (signals reach the main thread only): sys.exit() too
            self._failed(slot, exc)
        # counted while it ran already; or it ran long only for want of the interpreter while another controller
        # hung (its thread's CPU time stayed under the budget): not its overrun
        starved = slot.call_cpu <= self.budget_s and self._hung_elsewhere(slot)
        self._timed(slot, elapsed, reported=slot.call_counted or starved)
        self._take_outgoing(slot)
        slot.ctx.end_step()

    def _timed(self, slot: Slot, seconds: float, reported: bool = False) -> None:
        st = slot.stats
        ms = seconds * 1000.0
        st.steps += 1
        st.total_ms += ms
        st.max_ms = max(st.max_ms, ms)
        if self.budget_s > 0 and seconds > self.budget_s and not reported:
            st.overruns += 1
            self._report_overrun(slot, seconds)

    def _report_overrun(self, slot: Slot, seconds: float, still_running: bool = False) -> None:
        t = float(self.state.get("time", 0.0))
        last = slot.last_overrun_report
        # at most one report of each kind per simulated second per controller (a script a little over its budget
        # on every tick must not flood the report); a call still running whose report fell inside that second is
        # reported on the first tick after it (step(): it is not lost, and a slow call does not hide a hang)
        if t - last[still_running] < 1.0:
            return
        last[still_running] = t
        if still_running:
            slot.call_reported = True
        # synchronous (lockstep): the call only took longer than its budget on this machine, the run is not
        # harmed (the sim waits): a count in the report and an `overrun` event, not an `error`. Off lockstep a
        # call that overruns is left running in its worker while the character goes on: that is an error.
        kind = "error" if still_running or not self.synchronous else "overrun"
        self._event(kind, what="overrun", controller=slot.name, ms=round(seconds * 1000.0, 3),
                    budget_ms=self.budget_s * 1000.0, overruns=slot.stats.overruns, still_running=still_running,
                    phase=slot.ctx.phase, file=str(slot.spec.file),
                    message=f"controller {slot.name!r} ({slot.spec.file}) "
                            + (f"is still in {slot.ctx.phase}() after {seconds * 1000.0:.1f} ms" if still_running
                               else f"took {seconds * 1000.0:.1f} ms in {slot.ctx.phase}()")
                            + f" (budget {self.budget_s * 1000.0:.1f} ms)")

    def _failed(self, slot: Slot, exc: BaseException) -> None:
        path = Path(slot.loaded.path) if slot.loaded else Path(slot.spec.file).resolve()
        err = describe_exception(exc, path, slot.ctx.phase)
        # what the failing call asked for before it raised is still sent, before the error report
        self._take_outgoing(slot)
        self._report_error(slot, err, err.phase)
        self.stop_slot(slot, status="error")

    # ---- hot reload --------------------------------------------------------------------------------------
    def check_reload(self, force: bool = False) -> None:
        for slot in self.slots:
            if slot.loaded is None and slot.status == "error":     # never loaded: retry when the file changes
                mtime = _mtime(slot.spec.file)
                if mtime is not None and (mtime != slot.bad_mtime or force):
                    if not self._load(slot):
                        slot.status = "error"
                        slot.bad_mtime = mtime
                continue
            if slot.loaded is None or slot.status not in ("running",) or slot.busy:
                continue
            try:
                mtime = slot.loaded.path.stat().st_mtime_ns
            except OSError:
                continue
            if (mtime == slot.loaded.mtime_ns or mtime == slot.bad_mtime) and not force:
                continue
            self.reload(slot, mtime)

    def reload(self, slot: Slot, mtime: int | None = None) -> bool:
        """Load the slot's file again; the new version gets start() on a checkpoint of the controller's
        targets. A syntax error, an exception at import or in start() keeps the running version."""
        ctx = slot.ctx
        saved = (copy.deepcopy(ctx.book), len(ctx.outgoing), len(ctx.local_commands), dict(ctx.pending),
                 dict(ctx.ik_targets))
        ns = build_namespace(ctx)
        try:
            with _importing(ctx, slot.loaded.path):
                loaded = load_script(slot.loaded.path, slot.spec.cls or slot.loaded.class_name, ns)
                instance = loaded.cls()
            for k, v in slot.spec.params.items():
                setattr(instance, k, v)
            if self.state:
                ctx.begin(self.state)
            fn = getattr(instance, "start", None)
            ctx.phase = "start"
            if callable(fn):
                fn()
        except BaseException as exc:  # sys.exit() in the new version too (script_fault)
            if not script_fault(exc):
                raise
            err = exc if isinstance(exc, ScriptError) else describe_exception(exc, slot.loaded.path, "reload")
            err.phase = "reload"
            ctx.book, ctx.pending, ctx.ik_targets = saved[0], saved[3], saved[4]
            del ctx.outgoing[saved[1]:]
            del ctx.local_commands[saved[2]:]
            slot.bad_mtime = mtime
            slot.stats.reload_errors += 1
            self._report_error(slot, err, "reload")
            self._event("script", what="reload_failed", controller=slot.name, file=str(slot.loaded.path),
                        where=err.where, kept="previous version")
            return False
        slot.loaded, slot.instance = loaded, instance
        slot.started = True
        slot.bad_mtime = None
        slot.stats.reloads += 1
        self._event("script", what="reloaded", controller=slot.name, file=str(loaded.path), cls=loaded.class_name)
        return True

    # ---- selection ---------------------------------------------------------------------------------------
    def find_spec(self, name: str, args: dict[str, Any] | None = None) -> tuple[Slot | None, ControllerSpec | None]:
        """A slot whose controller is `name` (instance, class or file stem), else a library spec or a
        script file of that name."""
        args = args or {}
        for slot in self.slots:
            labels = {slot.name, slot.spec.name, slot.spec.cls or "", slot.spec.file.stem,
                      slot.loaded.class_name if slot.loaded else ""}
            if name in labels:
                return slot, slot.spec
        for spec in self.library:
            if name in {spec.name, spec.cls or "", spec.file.stem}:
                return None, spec
        file = args.get("file") or name
        try:
            path = resolve_script(file, self.search)
        except ScriptError:
            # a class name: look for it in the scripts of the search folders
            seen: set[Path] = set()
            for base in self.search:
                base = Path(base)
                if base in seen or not base.is_dir():
                    continue
                seen.add(base)
                for candidate in sorted(base.glob("*.py")):
                    try:
                        if f"class {name}" in candidate.read_text():
                            return None, ControllerSpec(candidate.resolve(), name, self.character, name)
                    except OSError:
                        continue
            return None, None
        return None, ControllerSpec(path, args.get("class") or None, self.character, str(args.get("as", "")))

    def apply_command(self, op: str, name: str, args: dict[str, Any] | None = None, by: str = "") -> bool:
        """select (this controller only, on its character), activate (alongside), deactivate, toggle.
        args.below: the new controller ranks under controller `by` (which then wins shared joints)."""
        args = args or {}
        slot, spec = self.find_spec(name, args)
        if spec is None:
            self._event("error", what="select", controller=name, by=by,
                        message=f"no controller {name!r} (known: {', '.join(s.name for s in self.slots) or 'none'}; "
                                f"library: {', '.join(s.label() for s in self.library) or 'none'})")
            return False
        if op == "toggle":
            op = "deactivate" if slot is not None and slot.status == "running" else "activate"
        if op == "deactivate":
            if slot is not None and slot.status == "running":
                self.stop_slot(slot)
            return True
        if slot is None:
            slot = self._new_slot(spec)
        if op == "select":
            for other in self.slots:
                if other is not slot and other.status == "running" and other.ctx.character == slot.ctx.character:
                    self.stop_slot(other)
        if slot.status != "running":
            if slot in self.slots:
                self.slots.remove(slot)
            # the newest controller wins shared joints, unless it is asked in `below` the one that asks
            caller = next((s for s in self.slots if s.name == by), None)
            if args.get("below") and caller is not None:
                self.slots.insert(self.slots.index(caller), slot)
            else:
                self.slots.append(slot)
            slot.ctx.book.release()
            slot.ctx.ik_targets.clear()
            slot.next_step = -np.inf
            if not self._load(slot):
                slot.status = "error"
                return False
            if op == "select":
                self._event("controller", controller=slot.name, what="selected", reason=f"select by {by or '?'}",
                            selected=slot.name, by=by)
            else:
                slot.announced = True
                self._event("controller", controller=slot.name, what="activated", reason=f"activate by {by or '?'}",
                            by=by)
        return True

    def stop_slot(self, slot: Slot, status: str = "stopped") -> None:
        """Stop a controller: no more calls, its joints go back to the layers below."""
        slot.status = status
        slot.ctx.book.release()
        slot.ctx.ik_targets.clear()
        self._take_outgoing(slot)
        self._event("controller", controller=slot.name, what="failed" if status == "error" else "deactivated",
                    reason=status)
        if slot.busy:
            slot.future.cancel()

    def _process_local_commands(self) -> None:
        for slot in list(self.slots):
            cmds, slot.ctx.local_commands = slot.ctx.local_commands, []
            for c in cmds:
                self.apply_command(c["op"], c["name"], c.get("args"), by=c.get("by", slot.name))

    # ---- output ------------------------------------------------------------------------------------------
    def _publish_targets(self, t: float, out: Outbox) -> None:
        live = [s for s in self.slots if s.ctx.character == self.character and not s.busy]
        books = [s.ctx.book for s in live]
        held: set[str] = set()
        for s in self.slots:   # joints of a controller still busy in its worker: neither renewed nor released
            if s.busy:
                held.update(self.mirror.joint_names[i] for i in np.nonzero(s.ctx.book.driven)[0])
        merged = merge(books, self.mirror.joint_names, t)
        if merged is not None:
            self._keep_in_bounds(merged, live, t, out)
        joints = merged.joints if merged is not None else []
        now_sent = set(joints)  # once, not once per joint of the last tick's targets
        gone = [j for j in self.sent.get(self.character, []) if j not in now_sent and j not in held]
        if gone:
            out.release(LAYER, gone, blend=self.release_blend)
        if merged is not None:
            out.target(LAYER, merged.joints, merged.q, ks=merged.ks, kd=merged.kd, tau=merged.tau, pose_gain=1.0,
                       blend=0.0, expiry=self.expiry, pose=merged.pose)
        self.sent[self.character] = list(joints) + [j for j in self.sent.get(self.character, []) if j in held]

    def _keep_in_bounds(self, merged: Any, live: list[Slot], t: float, out: Outbox) -> None:
        """A merged target beyond what the sim takes (one turn either way; an offset on top of a target near
        the limit can get there) would have the sim refuse the whole message, every controller's joints with
        it: such a joint is held at its limit instead, and that is reported (an `error` event naming the
        joints and the controllers that drive them, at most one a simulated second)."""
        bad = np.nonzero(np.abs(merged.q) > Q_LIMIT)[0]
        if merged.ks.max() > MAX_KS or merged.kd.max() > MAX_KD:
            self._keep_gains_in_bounds(merged, live, t, out)
        if not len(bad):
            return
        names = self.mirror.joint_names
        idx = np.array([names.index(merged.joints[k]) for k in bad], dtype=int)
        merged.q[bad] = np.clip(merged.q[bad], self.mirror.lo[idx], self.mirror.hi[idx])
        self.targets_clamped += 1
        if t - self.last_clamp_report < 1.0:
            return
        self.last_clamp_report = t
        self._bounds_event(out, t, idx.tolist(), live, "targets of {joints} (controller {owners}) beyond "
                           f"+-{Q_LIMIT:.4g} rad (a joint offset on top of its target): held at the joint's limit")

    def _bounds_event(self, out: Outbox, t: float, idx: list[int], live: list[Slot], message: str) -> None:
        """A `target_bounds` error event: the joints held at a bound and the controllers driving them."""
        names = self.mirror.joint_names
        owners = sorted({next((s.name for s in reversed(live) if s.ctx.book.driven[j]), "?") for j in idx})
        joints = [names[j] for j in idx]
        self._emit(out, "events", "Event", {"event": "error", "t": t, "data": {
            "node": self.host_id, "what": "target_bounds", "joints": joints, "controllers": owners,
            "clamped": self.targets_clamped,
            "message": message.format(joints=", ".join(joints), owners=", ".join(owners))}})

    def _keep_gains_in_bounds(self, merged: Any, live: list[Slot], t: float, out: Outbox) -> None:
        """Gains each inside what the API takes can multiply past the sim's bounds (setGain ks 1e5 times
        setPoseGain 50): such a gain is held at the bound (the whole layer would be refused), and that is reported
        as the targets beyond one turn are (`target_bounds`, at most one a simulated second)."""
        hot = np.nonzero((merged.ks > MAX_KS) | (merged.kd > MAX_KD))[0]
        np.minimum(merged.ks, MAX_KS, out=merged.ks)
        np.minimum(merged.kd, MAX_KD, out=merged.kd)
        self.targets_clamped += 1
        if t - self.last_gain_report < 1.0:
            return
        self.last_gain_report = t
        names = self.mirror.joint_names
        self._bounds_event(out, t, [names.index(merged.joints[k]) for k in hot], live,
                           "gains of {joints} (controller {owners}) beyond the sim's ks <= "
                           f"{MAX_KS:g} N m/rad, kd <= {MAX_KD:g} N m s/rad (setGain times setPoseGain): held at "
                           "the bound")

    def _flush(self, out: Outbox) -> None:
        for slot in self.slots:
            if not slot.busy:
                self._take_outgoing(slot)      # e.g. a reload's start()
        for topic, kind, fields in self.pending_out:
            self._emit(out, topic, kind, fields)
        self.pending_out.clear()

    def _emit(self, out: Outbox, topic: str, kind: str, fields: dict[str, Any]) -> None:
        if topic == "log":
            self.log.info("%s", fields.get("text", ""))
            return
        if topic == "events":
            self.events_out += 1
            if fields["event"] == "warning":     # (a script's warning: on the console too, once each)
                self.log.warning("%s", fields.get("data", {}).get("message", ""))
            out.event(fields["event"], fields["t"], **fields.get("data", {}))
        else:
            out.messages.append((topic, kind, fields))

    # ---- report ------------------------------------------------------------------------------------------
    def report(self) -> dict[str, Any]:
        ctrl = {}
        for s in self.slots:
            st = s.stats
            ctrl[s.name] = {"status": s.status, "file": str(s.spec.file), "steps": st.steps,
                            "mean_ms": round(st.total_ms / st.steps, 4) if st.steps else 0.0,
                            "max_ms": round(st.max_ms, 4), "overruns": st.overruns, "skipped": st.skipped,
                            "errors": st.errors, "reloads": st.reloads, "reload_errors": st.reload_errors}
        return {"controllers": ctrl, "budget_ms": self.budget_s * 1000.0, "synchronous": self.synchronous,
                "targets_clamped": self.targets_clamped,
                "poses_changed": self.poses_changed, "poses_refused": self.poses_refused}

    def fail_hung(self) -> list[tuple[str, dict[str, Any]]]:
        """At the end: the controllers whose call is still running (left running off lockstep) are failed (status
        error); per controller a message naming the script file and the line it is at now, and the data of its
        `error` event."""
        frames = sys._current_frames()
        out = []
        for s in self.slots:
            if not s.busy or s.call_began is None:
                continue
            ran = time.perf_counter() - s.call_began
            path = str(Path(s.loaded.path)) if s.loaded else str(s.spec.file)
            where, line = path, 0
            frame = frames.get(s.executor.thread.ident) if s.executor is not None else None
            while frame is not None:          # the innermost frame in the script file: where it hangs
                if frame.f_code.co_filename == path:
                    where, line = f"{path}:{frame.f_lineno}", frame.f_lineno
                    break
                frame = frame.f_back
            s.status = "error"
            s.stats.errors += 1
            out.append((f"controller {s.name}: still in {s.ctx.phase}() at {where} after {ran:.1f} s: hung; the "
                        f"host ends without it", {"controller": s.name, "what": "hang", "phase": s.ctx.phase,
                                                   "where": where, "file": path, "line": line,
                                                   "ms": round(ran * 1000.0, 1)}))
        return out

    def shutdown(self) -> None:
        """End the workers; a call still running is left to its daemon thread (it cannot keep the process up)."""
        for s in self.slots:
            if s.future is not None and not s.future.done():
                s.future.cancel()
            if s.executor is not None:
                s.executor.shutdown()
