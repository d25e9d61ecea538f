"""The studio node: the pose and sequence editors' bridge to the live character (docs/studio.md).

It is a node like any other (docs/controllers.md): it reads `state` and `events`, and drives the character
through messages only. The pose being edited is sent on the `interactive` layer (the highest: it shows over
anything else in the graph); a sequence run from the editor is a `Sequencer` (the sequencer node's own
controller, under the same ControllerRuntime) hosted here, on the `keyframe` layer, with the poses as
edited, saved or not. The web page gets each State as a small JSON frame over the WebSocket (body poses
only: the browser draws, this node renders nothing).

Threads: the web server's thread edits the pose `Session` (under its lock) and queues what must reach the bus;
this node's thread alone publishes. `update()` runs at 250 Hz, so a slider move reaches the sim within a few
milliseconds, without waiting for the next State.
"""

from __future__ import annotations

import dataclasses
import math
import os
import queue
import time
from pathlib import Path
from typing import Any, ClassVar

import mujoco
import numpy as np

from gambol.bus import QUEUED
from gambol.control import ControllerRuntime, Outbox
from gambol.node import Node, Param

from . import sequences as seqs
from .server import WebServer
from .session import EFFECTORS, Session, StudioError

MODES = ("dynamic", "pinned", "off")
MIRRORS = ("left_to_right", "right_to_left")
MAX_TEXT = 200            # a name in a request (pose, joint, sequence, state): as gambol.sim.poses.MAX_NAME_CHARS
MAX_WHERE = 4096          # the file label a sequence check reports its errors under
_REQUIRED = object()


class _Args:
    """A request's arguments, each checked for its type before any handler sees it (a wrong one: StudioError
    naming the argument; the reply names the op)."""

    def __init__(self, r: dict[str, Any]) -> None:
        self.r = r

    def _get(self, key: str, default: Any) -> Any:
        if key not in self.r or (self.r[key] is None and default is not _REQUIRED):
            if default is _REQUIRED:
                raise StudioError(f"`{key}` is missing")
            return default
        return self.r[key]

    @staticmethod
    def _kind(v: Any) -> str:
        return "null" if v is None else {bool: "true/false", str: "text", int: "a number", float: "a number",
                                         dict: "an object", list: "a list"}.get(type(v), type(v).__name__)

    def text(self, key: str, default: Any = _REQUIRED, limit: int = MAX_TEXT) -> Any:
        v = self._get(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if not isinstance(v, str):
            raise StudioError(f"`{key}` must be a text, got {self._kind(v)}")
        if len(v) > limit:
            raise StudioError(f"`{key}` is {len(v)} characters long (at most {limit})")
        return v

    def number(self, key: str, default: Any = _REQUIRED) -> Any:
        v = self._get(key, default)
        if v is default and default is not _REQUIRED:
            return v
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise StudioError(f"`{key}` must be a finite number, got {str(v)[:40]!r} ({self._kind(v)})")
        return v

    def mapping(self, key: str) -> dict[str, Any]:
        v = self._get(key, _REQUIRED)
        if not isinstance(v, dict):
            raise StudioError(f"`{key}` must be an object, got {self._kind(v)}")
        return v

    def texts(self, key: str) -> list[str]:
        v = self._get(key, _REQUIRED)
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise StudioError(f"`{key}` must be a list of texts, got {self._kind(v)}")
        return v

    def choice(self, key: str, choices: tuple[str, ...], default: Any = _REQUIRED) -> str:
        v = self._get(key, default)
        if v not in choices or not isinstance(v, str):
            raise StudioError(f"`{key}` must be one of {', '.join(choices)}, got {str(v)[:60]!r}")
        return v
# edits that name the pose the page shows (`pose`): a second page on the same studio may have opened another
FOCUSED = ("pose.set_joint", "pose.set_joints", "pose.set_gain", "pose.set", "pose.mirror", "pose.ik",
           "pose.effector")
RENEW_TICKS = 10          # the preview's targets are renewed every 10 ticks (expiry 0.5 s)
PIN_RENEW_S = 50.0        # cut_forces hold lasts at most 60 s: renewed before it lapses


def geometry(model: Any) -> list[dict[str, Any]]:
    """The visible geoms, in their body's frame, for the page to draw (sent once, with the hello)."""
    m = model.model
    names = set(model.body_names)
    out = []
    kinds = {int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere", int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
             int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "capsule",
             int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "sphere"}
    for g in range(m.ngeom):
        kind = kinds.get(int(m.geom_type[g]))
        body = m.body(int(m.geom_bodyid[g])).name
        if kind is None or body not in names or m.geom_rgba[g][3] < 0.05 or int(m.geom_group[g]) > 2:
            continue
        out.append({"body": body, "kind": kind, "size": [round(float(v), 4) for v in m.geom_size[g]],
                    "pos": [round(float(v), 4) for v in m.geom_pos[g]],
                    "quat": [round(float(v), 5) for v in m.geom_quat[g]],
                    "rgba": [round(float(v), 3) for v in m.geom_rgba[g]],
                    "character": body in set(model.character_bodies)})
    return out


def input_actions() -> list[str]:
    """Action names of the shipped input mapping (what an `action:` transition may wait for)."""
    import yaml

    path = Path(__file__).resolve().parent.parent / "assets" / "input" / "default.yaml"
    found: set[str] = set()

    def walk(x: Any) -> None:
        if isinstance(x, dict):
            if isinstance(x.get("action"), str):
                found.add(x["action"])
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    try:
        walk(yaml.safe_load(path.read_text()))
    except (OSError, yaml.YAMLError):
        pass
    return sorted(found)


class StudioNode(Node):
    """The studio: pose and sequence editors on the live character (a web page; interactive layer)."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "character": Param("str", "humanoid", "character being edited (the sim's)"),
        "scene": Param("str", "flat", "scene the sim runs"),
        "project": Param("str", "", "project folder (default: GAMBOL_PROJECT, else the current directory)"),
        "host": Param("str", "127.0.0.1", "address the web page is served on (local only by default)"),
        "port": Param("int", 0, "port (0: any free one)", min=0, max=65535),
        "token": Param("str", "", "the URL's token (default: a new random one per run)"),
        "mode": Param("str", "dynamic", "preview at start: dynamic | pinned | off", choices=MODES),
    }
    INPUTS = {"state": True, "events": False}
    OUTPUTS = {"targets": QUEUED, "physics": QUEUED, "commands": QUEUED, "attach": QUEUED}
    RATE = 250.0
    LOCKSTEP = False   # interactive: it never holds the simulation's clock

    # ---- lifecycle -----------------------------------------------------------------------------------
    def configure(self) -> None:
        project = self.params["project"] or os.environ.get("GAMBOL_PROJECT") or os.getcwd()
        os.environ["GAMBOL_PROJECT"] = str(Path(project).resolve())
        self.project = Path(project).resolve()
        self.session = Session(self.project, self.params["character"], self.params["scene"])
        self.geoms = geometry(self.session.model)
        self.actions = input_actions()
        self.ops: queue.SimpleQueue[tuple[str, dict[str, Any]]] = queue.SimpleQueue()
        self.mode = self.params["mode"]
        self.sent_version = -1
        self.sent_pose = ""
        self.ticks_since = 0
        self.pinned_at: float | None = None
        self.state_msg: dict[str, Any] | None = None
        self.outbox = Outbox(self.id)
        self.seq_rt: ControllerRuntime | None = None
        self.seq_info: dict[str, Any] = {"running": False}
        self.history: list[dict[str, Any]] = []
        self.frames = 0
        self.errors_shown = 0
        self.poses_broadcast = 0
        self.server = WebServer(self.handle, host=self.params["host"], port=self.params["port"],
                                token=self.params["token"] or None, on_connect=self.hello)
        url = self.server.start()
        (self.run_dir / f"{self.id}.url").write_text(url + "\n")
        self.log.info("studio at %s", url)

    def activate(self) -> None:
        self.event("studio", what="serving", url=self.server.url.split("?")[0], project=str(self.project))

    def deactivate(self) -> None:
        self.report.update({"frames": self.frames, "dropped_frames": self.server.dropped,
                            "bad_requests": self.server.bad_requests, "http_errors": self.server.http_errors,
                            "transitions": len(self.history), "poses_broadcast": self.poses_broadcast,
                            "poses_dirty": sum(d.dirty for d in self.session.docs.values())})

    def shutdown(self) -> None:
        self.server.stop()

    # ---- the page's requests (web thread) --------------------------------------------------------------
    def hello(self, tab: str = "") -> dict[str, Any]:
        """What a page gets when its socket opens (``tab``: the page's id, from the socket's URL: its own undo)."""
        s = self.session
        with s.as_client(tab[:MAX_TEXT]):
            pose = s.state()
        draft, draft_error = seqs.read_draft(self.project)
        return {"seq_draft": draft, "seq_draft_error": draft_error,
                "character": s.cname, "joints": s.joint_info, "limbs": s.limbs, "effectors": list(EFFECTORS),
                "geoms": self.geoms, "bodies": list(s.model.body_names),
                "character_bodies": list(s.model.character_bodies), "root": s.model.character_root,
                "pose": pose, "sequences": seqs.sequence_files(self.project), "actions": self.actions,
                "mode": self.mode, "project": str(self.project),
                "effector_links": self.effector_links(), "joint_bodies": self.joint_bodies()}

    def effector_links(self) -> dict[str, str]:
        """Effector -> the body whose position the view shows its ring at."""
        cm = self.session.model
        eff = cm.character_cfg.get("effectors") or {}
        out = {}
        for name in EFFECTORS:
            link = (eff.get(name) or {}).get("link")
            if link is None:
                try:
                    site, _chain = cm.effector(name)
                    sid = cm.site_id(site)
                    link = cm.model.body(int(cm.model.site_bodyid[sid])).name if sid >= 0 else site
                except (KeyError, ValueError):
                    continue
            out[name] = cm.link_body(str(link))
        return out

    def joint_bodies(self) -> dict[str, str]:
        m = self.session.model.model
        return {j: m.body(int(m.jnt_bodyid[m.joint(j).id])).name for j in self.session.joint_names}

    def handle(self, req: dict[str, Any]) -> dict[str, Any]:
        """One request of the page: {"ok": true, "result": ...}, or {"ok": false, "error": "<op>: why"}."""
        op = req.get("op", "")
        if not isinstance(op, str) or not op or len(op) > 60:
            return {"ok": False, "error": f"bad request: `op` must be the name of a request, got {str(op)[:60]!r}"}
        try:
            return {"ok": True, "result": self._handle(op, req)}
        except (StudioError, ValueError, KeyError, TypeError) as exc:
            msg = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
            return {"ok": False, "error": f"{op}: {msg}"}
        except RecursionError:
            return {"ok": False, "error": f"{op}: the request is nested too deeply"}

    def _handle(self, op: str, r: dict[str, Any]) -> Any:
        s, a = self.session, _Args(r)
        simple = {"pose.open": lambda: s.open(a.text("name")),
                  "pose.new": lambda: s.new(a.text("name"), a.text("base", None) if "base" in r else "Stand"),
                  "pose.duplicate": lambda: s.duplicate(a.text("name"), a.text("new_name")),
                  "pose.rename": lambda: s.rename(a.text("name"), a.text("new_name")),
                  "pose.delete": lambda: s.delete(a.text("name")),
                  "pose.set_joint": lambda: s.set_joint(a.text("joint"), r.get("deg")),
                  "pose.set_joints": lambda: s.set_joints(a.mapping("angles")),
                  "pose.set_gain": lambda: s.set_gain(a.text("joint"), r.get("ks"), r.get("kd")),
                  "pose.set": lambda: s.set_setting(a.text("key"), r.get("value")),
                  "pose.mirror": lambda: s.mirror(a.choice("direction", MIRRORS, "left_to_right")),
                  "pose.undo": s.undo, "pose.redo": s.redo,
                  "pose.save": lambda: self._save(a.text("name", None)),
                  "pose.state": s.state, "pose.balance": lambda: s.balance(a.text("pose", None)),
                  "pose.view": lambda: s.state(a.text("name", None)),
                  "pose.effector": lambda: {"effector": a.choice("effector", EFFECTORS),
                                            "pos": s.effector_position(a.choice("effector", EFFECTORS))},
                  "pose.ik": lambda: s.ik(a.choice("effector", EFFECTORS), self._target(r)),
                  "seq.list": lambda: seqs.sequence_files(self.project),
                  "seq.open": lambda: seqs.open_file(a.text("name"), self._catalog(), self.project),
                  "seq.save": lambda: seqs.save(a.text("name"), a.mapping("doc"), self._catalog(), self.project),
                  "seq.poses": lambda: sorted(s.docs),
                  "seq.draft": lambda: seqs.write_draft(self.project, self._draft(r)),
                  "pose.thumbs": lambda: s.thumbnails(a.texts("names"))}
        if op in simple and op.startswith("pose."):
            # each page (tab) has its own undo history: its requests name it (`tab`, made by the page at its load)
            with s.as_client(a.text("tab", "")):
                if op in FOCUSED and r.get("pose") is not None:
                    s.focus(a.text("pose"))    # the edit lands on the pose the page shows (another page may have
                return simple[op]()            # opened another one)
        if op in simple:
            return simple[op]()
        if op in ("seq.check", "seq.run"):
            doc, where = a.mapping("doc"), a.text("where", None, limit=MAX_WHERE) or "<editor>"
            errors, book = seqs.check(doc, self._catalog(), where)
            if op == "seq.check":
                return {"errors": errors, "graph": seqs.graph(doc, book)}
            if errors:
                raise StudioError(errors[0])
            sequence, state = a.text("sequence", None), a.text("state", None)
            if sequence and sequence not in book.sequences:
                raise StudioError(f"no sequence {sequence!r} in the file (sequences: {', '.join(book.sequences)})")
            states = book.sequences[sequence or book.first].states
            if state and state not in states:
                raise StudioError(f"no state {state!r} in sequence {sequence or book.first!r} "
                                  f"(states: {', '.join(states)})")
        if op == "preview.mode":
            r = {**r, "mode": a.choice("mode", MODES)}
        if op == "bench.mark":
            r = {"n": a.number("n", None)}
        if op in ("preview.mode", "preview.reset", "seq.run", "seq.stop", "bench.mark"):
            self.ops.put((op, r))
            return {"queued": op}
        raise StudioError(f"unknown request {op!r}")

    @staticmethod
    def _draft(r: dict[str, Any]) -> dict[str, Any] | None:
        """The page's unsaved sequence, each field checked (`doc` null: there is none any more)."""
        if r.get("doc") is None:
            return None
        a = _Args(r)
        return {"doc": a.mapping("doc"), "name": a.text("name"), "path": a.text("path", None, limit=MAX_WHERE),
                "sequence": a.text("sequence", None), "save_name": a.text("save_name", None)}

    @staticmethod
    def _target(r: dict[str, Any]) -> list[float]:
        t = r.get("target")
        if not isinstance(t, list) or len(t) != 3 or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in t):
            raise StudioError(f"IK `target` must be three finite numbers (x, y, z metres), got {str(t)[:80]}")
        return [float(v) for v in t]

    def _save(self, name: str | None) -> dict[str, Any]:
        """Save, then (node thread) tell every running node: a changed pose reaches them all at once."""
        out = self.session.save(name)
        self.ops.put(("pose.broadcast", {"name": name or self.session.current, "file": out.get("saved", "")}))
        return out

    def _broadcast_pose(self, name: str, file: str) -> None:
        """The `pose` event (docs/protocol.md): the saved pose as the library now resolves it (base and mirror
        applied), so a receiver needs no file of its own and every node applies the same angles."""
        from gambol.sim.poses import POSE_EVENT, pose_event_data

        pose = self.session.library().get(name)
        self.event(POSE_EVENT, **pose_event_data(pose, self.session.cname, file))
        self.poses_broadcast += 1

    def _catalog(self) -> Any:
        from gambol.sequence import Catalog

        cat = Catalog.from_world(self.session.model)
        return dataclasses.replace(cat, poses=self.session.live_library())

    # ---- the bus (node thread) -----------------------------------------------------------------------
    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        if topic == "events":
            if self.seq_rt is not None and msg.get("source") != self.id:
                self.seq_rt.controller.on_event(msg, self.outbox)
            if msg.get("event") == "error" and self.errors_shown < 200 and msg.get("source") == "sim":
                self.errors_shown += 1   # an edit the sim refused: the page shows why
                self.server.broadcast({"type": "sim_error", "message": str((msg.get("data") or {}).get("message"))})

    def on_state(self, msg: dict[str, Any]) -> None:
        self.state_msg = msg
        self._drain()
        if self.seq_rt is not None:
            self.seq_rt.on_state(msg, self.outbox)
            self._collect_transitions()
        elif self.mode != "off":
            self.ticks_since += 1
            if self.ticks_since >= RENEW_TICKS or self.session.version != self.sent_version:
                self._send_preview()
            if self.mode == "pinned" and (self.pinned_at is None or msg["time"] - self.pinned_at > PIN_RENEW_S):
                self._pin(True)
        self._flush()
        self._frame(msg)

    def update(self, now: float) -> None:
        self._drain()
        if self.state_msg is not None and self.seq_rt is None and self.mode != "off" \
                and self.session.version != self.sent_version:
            self._send_preview()       # a slider move goes out now, not at the next State
            self._flush()

    def _drain(self) -> None:
        while True:
            try:
                op, r = self.ops.get_nowait()
            except queue.Empty:
                return
            try:
                self._node_op(op, r)
            except Exception as exc:  # noqa: BLE001 - shown on the page; the studio goes on
                self.server.broadcast({"type": "error", "message": f"{op}: {type(exc).__name__}: {exc}"})
            self._flush()

    def _node_op(self, op: str, r: dict[str, Any]) -> None:
        if op == "preview.mode":
            self._stop_sequence()
            new = r["mode"]
            if self.mode == "pinned" and new != "pinned":
                self._pin(False)
            if new == "off":
                self._release_preview()
            self.mode = new
            if new == "pinned":
                self._pin(True)
            self.sent_version = -1
        elif op == "preview.reset":
            # the character back at its start AND the sequence run from the editor stopped: left running, it went
            # on from its active state on a character put back in the start pose (a walk resumed mid-stride)
            running = self.seq_info.get("sequence") if self.seq_rt is not None else None
            self._stop_sequence()
            self.outbox.command("sim", "command", "reset")
            self.pinned_at = None          # a reset drops the modifiers: pin again on the next tick
            self.sent_version = -1         # and the layers: the preview is sent again at once
            said = "reset: the character is back at its start"
            if running:
                said += f"; the sequence {running} was stopped (Run starts it again)"
            self.server.broadcast({"type": "mode", "mode": self.mode, "seq": self.seq_info, "said": said})
            return
        elif op == "seq.run":
            self._start_sequence(r)
        elif op == "seq.stop":
            self._stop_sequence()
        elif op == "pose.broadcast":
            self._broadcast_pose(str(r["name"]), str(r.get("file", "")))
            return
        elif op == "bench.mark":
            self.server.broadcast({"type": "mark", "n": r.get("n"), "t_wall": time.time()})
        self.server.broadcast({"type": "mode", "mode": self.mode, "seq": self.seq_info})

    def _send_preview(self) -> None:
        names, q, ks, kd, gain, pose = self.session.preview_target()
        version = self.session.version
        blend = 0.3 if pose != self.sent_pose else 0.0   # a new pose is blended into; slider moves are immediate
        self.outbox.target("interactive", names, q, ks=ks, kd=kd, pose_gain=gain, blend=blend, expiry=0.5,
                           pose=pose)
        self.sent_version, self.sent_pose, self.ticks_since = version, pose, 0

    def _release_preview(self) -> None:
        self.outbox.release("interactive", list(self.session.joint_names), blend=0.2)
        self.sent_pose = ""

    def _pin(self, on: bool) -> None:
        root = self.session.model.character_root
        if on:
            self.outbox.physics("cut_forces", root, mode="hold", duration=60.0)
            self.pinned_at = float(self.state_msg["time"]) if self.state_msg else 0.0
        else:
            self.outbox.physics("cut_forces", root, on=False)
            self.pinned_at = None

    # ---- sequences run from the editor ------------------------------------------------------------------
    def _start_sequence(self, r: dict[str, Any]) -> None:
        from gambol.sequence import Sequencer

        self._stop_sequence()
        errors, book = seqs.check(r["doc"], self._catalog(), r.get("where") or "<editor>")
        if errors:
            raise StudioError(errors[0])
        sequence = r.get("sequence") or book.first
        seq = Sequencer(book, self._catalog(), ident=self.id, sequence=sequence)
        if self.mode == "pinned":
            self._pin(False)
        self._release_preview()      # the keyframe layer must show: nothing of ours above it
        rt = ControllerRuntime(seq, f"{self.id}.sequencer")
        rt.configure()
        state = r.get("state")
        if state:
            seq.pending.append(("select", sequence, {"state": state}))
        self.seq_rt = rt
        self.history = []
        self.seq_info = {"running": True, "sequence": sequence, "state": None, "file": r.get("where", "")}

    def _stop_sequence(self) -> None:
        if self.seq_rt is None:
            return
        self.seq_rt.switch(False, "studio stop", self.outbox)
        self.seq_rt = None
        self.seq_info = {"running": False}
        self.sent_version = -1          # the preview takes over again
        if self.mode == "pinned":
            self._pin(True)

    def _collect_transitions(self) -> None:
        seq = self.seq_rt.controller if self.seq_rt is not None else None
        for _topic, _kind, f in self.outbox.messages:
            if _topic == "events" and f["event"] == "transition":
                d = f["data"]
                self.history.append({"t": round(f["t"], 3), "from": d.get("from"), "to": d.get("to"),
                                     "why": d.get("why"), "sequence": d.get("sequence")})
                del self.history[:-200]
        if seq is not None:
            self.seq_info.update(state=seq.state.name if seq.state is not None else None,
                                 sequence=seq.seq.name if seq.seq is not None else None)

    def _flush(self) -> None:
        for topic, kind, fields in self.outbox.take():
            if topic == "events":
                self.event(fields["event"], **fields["data"])
            else:
                self.publish(topic, kind, **fields)

    # ---- frames for the page -------------------------------------------------------------------------
    def _frame(self, s: dict[str, Any]) -> None:
        if not self.server.clients:
            return
        self.frames += 1

        def r(x: Any, n: int = 4) -> list[float]:
            return np.round(np.asarray(x, dtype=float), n).tolist() if x is not None and len(x) else []

        frame = {"type": "frame", "t": round(float(s["time"]), 3), "tick": int(s["tick"]),
                 "bodies": list(s["body_names"]) if self.frames % 50 == 1 else None,
                 "pos": r(s["body_pos"]), "quat": r(s["body_quat"]), "com": r(s.get("com")),
                 "support": r(s.get("support")), "q": r(s["q"]), "target": r(s.get("target")),
                 "owner": list(s.get("owner") or []), "layers": list(s.get("layers") or []),
                 "joint_names": list(s["joint_names"]) if self.frames % 50 == 1 else None,
                 "contacts": [{"a": c.get("a"), "b": c.get("b"), "force": round(float(c.get("force", 0.0)), 1),
                               "pos": r(c.get("pos"), 3)} for c in (s.get("contacts") or [])[:40]],
                 "mode": self.mode, "seq": self.seq_info, "history": self.history[-30:] if self.seq_rt else None,
                 "version": self.session.version, "standing_height": float(s.get("standing_height") or 0.0)}
        if any(isinstance(v, float) and not math.isfinite(v) for v in frame["com"]):
            frame["com"] = []
        self.server.broadcast(frame)


NODE = StudioNode
