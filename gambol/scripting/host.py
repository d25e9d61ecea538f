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
import copy
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gambol.control import Controller, Outbox

from .api import ScriptContext, build_namespace
from .loader import ScriptError, describe_exception, load_script
from .mirror import ModelMirror
from .targets import merge

log = logging.getLogger("gambol.scripting")
LAYER = "script"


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
        self.executor: concurrent.futures.ThreadPoolExecutor | None = None
        # simulated time of the last overrun report, per kind: a call that took too long (False), one still
        # running past its budget (True); and whether the call now running has been reported as still running
        self.last_overrun_report = {False: -np.inf, True: -np.inf}
        self.call_reported = False

    @property
    def busy(self) -> bool:
        return self.future is not None and not self.future.done()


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
                 clock: Callable[[], float] = time.monotonic, logger: logging.Logger | None = None):
        self.mirror = mirror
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
        for spec in specs:
            self._check_character(spec)
            slot = self._new_slot(spec)
            if spec.active and not self._load(slot):
                # reported; the host runs on and loads the script once its file is fixed (hot reload)
                slot.status = "error"
                slot.bad_mtime = _mtime(spec.file)

    # ---- set-up ----------------------------------------------------------------------------------------
    def _check_character(self, spec: ControllerSpec) -> None:
        if spec.character and spec.character != self.character:
            raise ScriptError(f"controller {spec.label()!r} is for character {spec.character!r}, but this scene has "
                              f"only {self.character!r}", spec.where)

    def _new_slot(self, spec: ControllerSpec) -> Slot:
        ctx = ScriptContext(spec.label(), self.character, self.mirror, self.host_id, self.default_blend,
                            self.ik_gravity, self.ik_rate)
        slot = Slot(spec, ctx)
        self.slots.append(slot)
        return slot

    def _load(self, slot: Slot) -> bool:
        """(Re)load a slot's script into a fresh instance. On failure the slot keeps what it had."""
        try:
            loaded = load_script(slot.spec.file, slot.spec.cls, build_namespace(slot.ctx))
            instance = loaded.cls()
            for k, v in slot.spec.params.items():
                setattr(instance, k, v)
        except ScriptError as exc:
            self._report_error(slot, exc, "load")
            return False
        except Exception as exc:  # the constructor raised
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
        self.log.error("controller %s: %s at %s\n%s", slot.name, err.message, err.where, err.tb)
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
                if not slot.call_reported:  # its overrun fell in the last report's second: it is reported now
                    self._report_overrun(slot, time.perf_counter() - slot.started_at, still_running=True)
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
        """start() once, then step(): what one tick of a controller is."""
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
            except Exception as exc:
                self._failed(slot, exc)
            finally:
                self._timed(slot, time.perf_counter() - t0)
                self._take_outgoing(slot)
                slot.ctx.end_step()
            return
        if slot.executor is None:
            slot.executor = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix=f"script-{slot.name}")
        t0 = time.perf_counter()
        slot.future = slot.executor.submit(self._call, slot)
        slot.started_at = t0
        slot.call_reported = False
        try:
            slot.future.result(timeout=self.budget_s if self.budget_s > 0 else None)
        except concurrent.futures.TimeoutError:
            slot.stats.overruns += 1
            self._report_overrun(slot, self.budget_s, still_running=True)
            return
        except Exception:
            pass   # collected below
        self._collect(slot)

    def _collect(self, slot: Slot) -> None:
        fut, slot.future = slot.future, None
        if fut is None:
            return
        elapsed = time.perf_counter() - getattr(slot, "started_at", time.perf_counter())
        exc = fut.exception()
        if exc is not None:
            self._failed(slot, exc)
        self._timed(slot, elapsed, reported=elapsed > self.budget_s > 0 and slot.stats.overruns > 0)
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
                    message=f"controller {slot.name!r} {'is still in' if still_running else 'took'} "
                            f"{seconds * 1000.0:.1f} ms in {slot.ctx.phase}() "
                            f"(budget {self.budget_s * 1000.0:.1f} ms)")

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
        except Exception as exc:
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
        books = [s.ctx.book for s in self.slots if s.ctx.character == self.character and not s.busy]
        held: set[str] = set()
        for s in self.slots:   # joints of a controller still busy in its worker: neither renewed nor released
            if s.busy:
                held.update(self.mirror.joint_names[i] for i in np.nonzero(s.ctx.book.driven)[0])
        merged = merge(books, self.mirror.joint_names, t)
        joints = merged.joints if merged is not None else []
        now_sent = set(joints)  # once, not once per joint of the last tick's targets
        gone = [j for j in self.sent.get(self.character, []) if j not in now_sent and j not in held]
        if gone:
            out.release(LAYER, gone, blend=self.release_blend)
        if merged is not None:
            out.target(LAYER, merged.joints, merged.q, ks=merged.ks, kd=merged.kd, tau=merged.tau, pose_gain=1.0,
                       blend=0.0, expiry=self.expiry, pose=merged.pose)
        self.sent[self.character] = list(joints) + [j for j in self.sent.get(self.character, []) if j in held]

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
                "poses_changed": self.poses_changed, "poses_refused": self.poses_refused}

    def shutdown(self) -> None:
        for s in self.slots:
            if s.executor is not None:
                s.executor.shutdown(wait=False, cancel_futures=True)
