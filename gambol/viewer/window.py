"""The viewer (nodes/viewer.py wires it): MuJoCo's own viewer (``mujoco.viewer.launch_passive``) on the live
`state`.

It runs in its own process, is never a lockstep participant and keeps only the newest state, so it
cannot slow the physics: a slow redraw just skips states. It rebuilds the same scene and character as
the sim (from the sim params the supervisor hands every node, or from its own params), poses them from each state and
overlays what drives the character: the active layer per joint group, poses per layer, controller
events, physics modifiers, attachments and recent input actions.

Without a display (no ``DISPLAY`` / ``WAYLAND_DISPLAY``, or GLFW cannot open a window) it logs that once
and, with ``no_display: consume`` (default), keeps consuming state headless until stopped; with
``no_display: exit`` it exits 0 at once. Closing the window ends the node (exit 0).
"""

from __future__ import annotations

import os
import threading
import time
from collections import Counter, deque
from typing import Any

from gambol.media.render import CHARACTER_COLOR_NAMES
from gambol.node import Node
from gambol.viewer.cheatsheet import cheat_sheet
from gambol.viewer.controls import Controls

# sim params the viewer needs to build the same model; `None` here means "take it from the sim's config"
_MODEL_PARAMS = ("scene", "character", "initial_pose", "physics_rate", "control_rate", "seed", "world", "modifiers",
                 "characters")




def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class ViewerWindow(Node):
    """MuJoCo viewer window on the live state, with an overlay of layers, poses, controllers, modifiers, actions."""

    RATE = 20.0  # update(): send what keys and drags asked for (also while the sim is paused), notice a closed window

    # -- set-up ------------------------------------------------------------------------------------
    def _model_params(self) -> dict[str, Any]:
        # the supervisor hands every node the sim's params (no node reads another's config file)
        sim_params: dict[str, Any] = dict(self.config.get("sim_params") or {})
        if not sim_params:
            self.log.info("no sim params in the config; building the model from the viewer's own params")
        own = {k: self.params[k] for k in _MODEL_PARAMS if self.params.get(k) is not None}
        return {**sim_params, **own}

    def configure(self) -> None:
        import mujoco

        from gambol.media.render import StatePoser, world_from_sim_params

        self.characters: list[str] = []     # several characters (docs/multi.md): one State per character
        chars = self._model_params().get("characters") or []
        if chars:
            self._configure_multi()
        else:
            self.world = world_from_sim_params(self._model_params())
        self.model = self.world.model
        if not self.params["nice"]:
            self.model.light_castshadow[:] = 0
            self.model.mat_reflectance[:] = 0
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = self.world.data.qpos
        self.scratch = mujoco.MjData(self.model)  # the drag's perturbation force is computed here
        self.controls = Controls(self.params["sim"], float(self._model_params().get("realtime_factor") or 1.0),
                                 self.params["push_period"])
        self.controls.help = bool(self.params["cheat_sheet"])
        self.sheet = cheat_sheet(self.params["mapping"])
        self.paused = False
        self.speed = self.controls.factor
        self.attract = ""  # the attract mode's step (director events), shown until a user takes over
        self.poser = StatePoser(self.model)
        self.posers = {c: StatePoser(self.model, prefix=f"{c}/") for c in self.characters}
        self.latest_by: dict[str, dict[str, Any]] = {}
        self.limbs = self._joint_groups()
        self.handle: Any = None
        self._open_s = 0.0
        self.headless = False
        self._viewer_threads: list[threading.Thread] = []
        self.latest: dict[str, Any] | None = None
        self.states_seen = 0
        self.frames = 0
        self.pose_by_layer: dict[str, str] = {}
        self.controllers: deque[str] = deque(maxlen=3)
        self.actions: deque[str] = deque(maxlen=max(1, self.params["actions_shown"]))
        self.falls = 0
        self.falls_by: list[str] = []   # several characters: whose each fall was
        self._first: tuple[float, float] | None = None  # (wall, sim) of the first state
        self._sync_s = self._sync_max = 0.0
        self._new_state = threading.Event()
        self._drawing = False
        self._drawer: threading.Thread | None = None
        self.first_frame_t: float | None = None
        # The window opens here, before the bus and its handshake: the sim waits for this node's subscription,
        # so a realtime run starts once the window is up and the viewer shows it from t=0 (opened in activate,
        # a window slow to appear, 1-2 s under software GL on a busy machine, missed the start of the run).
        self._open_window()

    def _configure_multi(self) -> None:
        """The scene with every character, each placed in its start pose and in its own colour; `self.world` is
        the first one's view (joint groups, camera). Its States come on CHARACTER/state (the viewer's
        `characters` param wires them)."""
        from gambol.media.render import scene_of_characters

        self.world, self.characters = scene_of_characters(self._model_params())

    def _joint_groups(self) -> dict[str, list[str]]:
        """Joint groups for the overlay: the character's `limb:` of each joint (one group per joint if none)."""
        joints = (self.world.character_cfg.get("joints") or {})
        groups: dict[str, list[str]] = {}
        for name in self.world.joint_names:
            limb = str((joints.get(name) or {}).get("limb", name))
            groups.setdefault(limb, []).append(name)
        return groups

    def _open_window(self) -> None:
        if not has_display():
            self._go_headless("no display (DISPLAY and WAYLAND_DISPLAY are unset)")
            return
        if self.params["gl_threads"] > 0:
            os.environ.setdefault("LP_NUM_THREADS", str(self.params["gl_threads"]))
        try:
            import mujoco.viewer

            before = set(threading.enumerate())
            t0 = time.monotonic()
            self.handle = mujoco.viewer.launch_passive(self.model, self.data, key_callback=self.controls.on_key,
                                                       show_left_ui=self.params["show_ui"],
                                                       show_right_ui=self.params["show_ui"])
            self._viewer_threads = [t for t in threading.enumerate() if t not in before]
            self._open_s = time.monotonic() - t0
        except Exception as exc:  # GLFW without a usable display raises here
            self._go_headless(f"cannot open a window: {type(exc).__name__}: {exc}")
            return
        self._aim_camera()
        self.log.info("viewer window open in %.2f s (%d joint groups in the overlay)", self._open_s, len(self.limbs))

    def activate(self) -> None:
        if self.handle is None:
            return
        # Drawing waits on the viewer's GL thread (a frame per overlay change on software GL): do it off the
        # node's loop, which keeps receiving (latest state only) and heartbeating. The waits release the GIL.
        self._drawing = True
        self._drawer = threading.Thread(target=self._draw_loop, name="viewer-draw", daemon=True)
        self._drawer.start()

    def _aim_camera(self) -> None:
        import mujoco

        p = self.params
        with self.handle.lock():
            cam = self.handle.cam
            cam.distance, cam.azimuth, cam.elevation = p["distance"], p["azimuth"], p["elevation"]
            mujoco.mj_kinematics(self.model, self.data)
            cam.lookat[:] = self.data.xpos[self.world.root_id]
            if self.characters:     # several: look at the middle of them, no tracking of one
                root = self.world.character_root.split("/")[-1]
                roots = [self.data.xpos[self.world.character_model.body_id(f"{c}/{root}")] for c in self.characters]
                cam.lookat[:] = sum(roots) / len(roots)
                cam.distance = max(cam.distance, 1.5 + float(max(abs(r - cam.lookat).max() for r in roots)) * 2.5)
                return
            if p["track"]:
                cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
                cam.trackbodyid = int(self.world.root_id)

    def _go_headless(self, why: str) -> None:
        self.headless = True
        self.report["headless"] = why
        if self.params["no_display"] == "exit":
            self.log.warning("%s: the viewer exits (no_display: exit)", why)
            self.stop()
        else:
            self.log.warning("%s: the viewer runs headless, consuming state only", why)

    # -- messages ----------------------------------------------------------------------------------
    def on_state(self, msg: dict[str, Any]) -> None:
        self.latest = msg
        self.states_seen += 1
        self._new_state.set()
        if self._first is None:
            self._first = (time.monotonic(), float(msg["time"]))
            self.log.info("first state: t=%.3f s from %s", msg["time"], msg["source"])

    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        if self.characters and topic.endswith("/state") and topic[:-len("/state")] in self.posers:
            msg["_character"] = topic[:-len("/state")]
            self.latest_by[topic[:-len("/state")]] = msg
            self.on_state(msg)
            return
        if topic == "targets" and msg.get("pose"):
            self.pose_by_layer[msg["layer"]] = msg["pose"]
        elif topic == "events":
            kind, data = msg["event"], msg["data"]
            if kind == "pose" and data.get("pose"):
                self.pose_by_layer[str(data.get("layer", "?"))] = str(data["pose"])
            elif kind == "controller" and data.get("what") in ("attract", "attract_off"):
                self.attract = str(data.get("step", "")) if data["what"] == "attract" else ""
            elif kind == "controller":
                name = data.get("name") or data.get("controller") or data.get("what") or ""
                self.controllers.appendleft(f"{msg['t']:.2f} {data.get('node', msg['source'])}: {name}".strip())
            elif kind == "fall":
                self.falls += 1
                self.falls_by.append(str(data.get("character", "")))
            elif kind == "sim" and data.get("what") in ("pause", "resume", "step", "speed"):
                self.paused = bool(data.get("paused"))      # what the sim did, not what was asked
                self.speed = float(data.get("realtime_factor") or self.speed)
        elif topic == "commands":
            self.controllers.appendleft(f"{msg['stamp']:.2f} {msg['op']} {msg['name']} -> {msg['target']}")
        elif topic == "actions":
            self.actions.appendleft(f"{msg['name']} {msg['value']:+.2f}")

    # -- drawing -----------------------------------------------------------------------------------
    def overlay(self, st: dict[str, Any]) -> tuple[str, str]:
        """The two text columns of the overlay for state ``st``."""
        layers = list(st.get("layers") or [])
        owner = list(st.get("owner") or [])
        idx = {n: i for i, n in enumerate(st["joint_names"])}
        left, right = ["time", "falls"], [f"{st['time']:.2f} s  (tick {st['tick']})", str(self.falls)]
        if self.attract:
            left.append("attract mode")
            right.append(f"{self.attract}  (a pad button or key takes over)")
        if self.paused or self.speed != 1.0:
            left.append("clock")
            right.append(("PAUSED (Space: go on, Right: step)" if self.paused else "") +
                         ("" if self.speed == 1.0 else f"{'  ' if self.paused else ''}slow motion x{self.speed:g}"))
        if self._first is not None:
            wall = time.monotonic() - self._first[0]
            if wall > 0.5:
                left.append("realtime x")
                right.append(f"{(st['time'] - self._first[1]) / wall:.2f}")
        for limb, joints in self.limbs.items():
            owners = Counter(layers[owner[idx[j]]] if j in idx and idx[j] < len(owner) and 0 <= owner[idx[j]]
                             < len(layers) else "hold" for j in joints)
            (top, n), = owners.most_common(1)
            left.append(limb)
            right.append(top if n == len(joints) else "/".join(f"{k}:{v}" for k, v in owners.most_common()))
        # copies first: the node's thread updates these while the drawing thread builds the text
        for layer, pose in dict(self.pose_by_layer).items():
            left.append(f"pose {layer}")
            right.append(pose)
        mods = st.get("modifiers") or {}
        left.append("physics")
        right.append(", ".join(sorted(mods)) if mods else "normal")
        if st.get("attachments"):
            left.append("attached")
            right.append(", ".join(f"{a.get('link')}+{a.get('obj')}" for a in st["attachments"]))
        for i, c in enumerate(list(self.controllers)):
            left.append("controller" if i == 0 else "")
            right.append(c[:48])
        if self.params["actions_shown"]:
            for i, a in enumerate(list(self.actions)):
                left.append("actions" if i == 0 else "")
                right.append(a[:40])
        return "\n".join(left), "\n".join(right)

    def character_overlay(self, st: dict[str, Any], with_time: bool) -> tuple[str, str]:
        """One character's block of the overlay with several characters: who drives each joint group, its
        poses, its physics modifiers and falls (the clock and the controllers once, in the first block)."""
        left, right = self.overlay(st)
        rows = list(zip(left.split("\n"), right.split("\n"), strict=True))
        groups = set(self.limbs)
        keep = [r for r in rows if r[0] in groups or r[0].startswith("pose ") or r[0] == "physics"
                or (with_time and r[0] in ("time", "realtime x", "clock", "controller", ""))]
        falls = sum(1 for e in self.falls_by if e == st.get("_character"))
        keep.insert(1 if with_time else 0, ("falls", str(falls)))
        return "\n".join(k for k, _ in keep), "\n".join(v for _, v in keep)

    def texts(self, st: dict[str, Any]) -> list[tuple[Any, tuple[str, str]]]:
        """The overlay (top left) and, while shown, the cheat sheet (top right). Several characters: one
        overlay each (the first top left, the second bottom left, more below the first), titled by character."""
        import mujoco

        out = []
        if self.params["overlay"] and self.characters:
            cols: list[tuple[str, str]] = []
            for i, c in enumerate(self.characters):
                cst = self.latest_by.get(c)
                if cst is not None:
                    left, right = self.character_overlay(cst, with_time=i == 0)
                    color = CHARACTER_COLOR_NAMES[i % len(CHARACTER_COLOR_NAMES)]
                    cols.append((f"[{c}]\n{left}", f"{color}\n{right}"))
            if cols:
                out.append((mujoco.mjtGridPos.mjGRID_TOPLEFT, cols[0] if len(cols) < 3 else
                            ("\n".join(c[0] for c in cols[::2]), "\n".join(c[1] for c in cols[::2]))))
            if len(cols) >= 2:
                rest = cols[1::2]
                out.append((mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, ("\n".join(c[0] for c in rest),
                                                                  "\n".join(c[1] for c in rest))))
        elif self.params["overlay"]:
            out.append((mujoco.mjtGridPos.mjGRID_TOPLEFT, self.overlay(st)))
        if self.controls.help:
            out.append((mujoco.mjtGridPos.mjGRID_TOPRIGHT, self.sheet))
        else:
            out.append((mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT, ("H", "controls")))
        return out

    def update(self, now: float) -> None:
        while self.controls.selections:
            self.log.info("drag: selected body %s (Ctrl + right-drag pushes it)", self.controls.selections.popleft())
        for topic, kind, fields in self.controls.take():
            self.publish(topic, kind, **fields)
            if topic == "physics":
                self.log.info("drag: push %s %s N", fields["body"], fields["args"]["force"])
            else:
                self.log.info("key: %s %s", fields["name"], fields["args"] or "")
        if self.handle is not None and not self.handle.is_running():
            self.log.info("viewer window closed; the viewer node ends")
            self.stop()

    def _draw_loop(self) -> None:
        import mujoco

        period = 1.0 / self.params["fps"]
        text_period = 1.0 / self.params["overlay_hz"]
        next_text = 0.0
        shown_text: tuple[str, str] | None = None
        while self._drawing:
            fresh = self._new_state.wait(0.05)  # not fresh (paused sim): still draw texts and read drags
            self._new_state.clear()
            st = self.latest
            handle = self.handle
            if st is None or handle is None or not handle.is_running():
                continue
            t0 = time.monotonic()
            with handle.lock():
                if fresh and self.characters:
                    import mujoco as mj

                    for c, cst in list(self.latest_by.items()):     # each character from its own State
                        self.posers[c].apply(self.data, cst, kinematics=False)
                    mj.mj_kinematics(self.model, self.data)
                    mj.mj_comPos(self.model, self.data)
                    mj.mj_camlight(self.model, self.data)
                elif fresh:
                    self.poser.apply(self.data, st)
                self.controls.perturb(self.model, self.data, self.scratch, handle.perturb, t0, self.paused)
            if t0 >= next_text or not fresh:
                texts = self.texts(st)
                if texts != shown_text:
                    handle.set_texts([(mujoco.mjtFontScale.mjFONTSCALE_100, pos, *cols) for pos, cols in texts])
                    shown_text = texts
                next_text = t0 + text_period
            if not fresh:
                continue
            handle.sync()
            self.frames += 1
            if self.frames == 1:
                self.first_frame_t = float(st["time"])
                self.log.info("first frame drawn (t=%.3f s)", st["time"])
            dt = time.monotonic() - t0
            self._sync_s += dt
            self._sync_max = max(self._sync_max, dt)
            rest = period - dt
            if rest > 0:
                time.sleep(rest)  # pacing the redraw rate, not synchronising anything

    # -- the end -----------------------------------------------------------------------------------
    def deactivate(self) -> None:
        self._drawing = False
        if self._drawer is not None:
            self._drawer.join(timeout=3.0)
        self.report.update({"states_seen": self.states_seen, "frames": self.frames, "controls": self.controls.counts,
                            "cheat_sheet_shown": self.controls.help,
                            "sync_ms_mean": 1e3 * self._sync_s / max(1, self.frames),
                            "sync_ms_max": 1e3 * self._sync_max, "open_s": self._open_s,
                            "first_frame_t": self.first_frame_t,   # sim time of the first frame (None: none)
                            "headless": self.report.get("headless", False)})

    def shutdown(self) -> None:
        if self.handle is not None:
            self.handle.close()
            self.handle = None
        # The viewer's GL thread must be gone before the interpreter tears down, or it can crash on exit.
        for t in self._viewer_threads:
            t.join(timeout=3.0)

