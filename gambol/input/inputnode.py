"""The input node's logic (nodes/input.py wires it): gamepads (SDL, HID), the keyboard fallback and replayed
pad sessions on the bus.

It runs :class:`gambol.input.InputSource` and publishes what each poll returns: ``input/raw``
(latest-value: on change and every ``raw_period`` s), ``actions`` (queued) and input events
(``events``, kind ``input``: connected, disconnected, replay_done, ...).

Clocks (docs/play.md):
- realtime: polls at ``rate`` Hz on the wall clock (Node.RATE);
- lockstep: a lockstep participant that polls once per ``State``, with the state's simulation time
  as the input clock, so a replayed session (``replay``) is advanced to exactly that time through
  the virtual SDL pad; the actions are published before the runtime acks the tick, so every run of
  the same replay gives the same actions at the same ticks.

Hot-plug comes from the library: a pad that goes away gives, in the same poll, a neutral
``input/raw`` (connected: false), neutral/release actions and a ``disconnected`` event; plugging it
back gives ``connected`` (reconnect: true) and the same device id.
"""

from __future__ import annotations

import collections
import math
import os
import threading
import time
from pathlib import Path
from typing import Any

from gambol.node import LATEST, QUEUED, Node, Param

NO_PAD_AFTER_S = 1.0  # seconds without any device before the node says it runs without a pad
REFUSE_WAIT_S = 30.0  # with a bad config: longest wait for the sim's first state before ending anyway
SIM_CLOCK_AHEAD_S = 0.5  # realtime: longest the sim clock is extrapolated past the sim's last heartbeat


def _assets_input() -> Path:
    import gambol

    return Path(gambol.__file__).resolve().parent / "assets" / "input"


def resolve_mapping(name: str | None) -> Path | None:
    """None/"default": the shipped default mapping; a path; or the name of a shipped mapping."""
    if not name or name == "default":
        return None
    p = Path(name)
    if p.exists() or p.suffix or "/" in name:
        return p
    return _assets_input() / f"{name}.yaml"


def resolve_session(name: str | None) -> Path | None:
    """A session file path, or the name of a shipped session (``demo``)."""
    if not name:
        return None
    p = Path(name)
    if p.exists() or "/" in name:
        return p
    shipped = _assets_input() / "sessions" / (name if p.suffix else f"{name}.yaml")
    return shipped if shipped.exists() else p


class _ParamCheckError(ValueError):
    """A launch-time refusal of the input node's params; ``path[0]`` names the param (the launcher's blame)."""

    def __init__(self, message: str, param: str) -> None:
        super().__init__(message)
        self.path = (param,)


class _BenchPresser:
    """Latency bench mode: a thread presses buttons of a virtual pad at random moments (as a real pad
    would, asynchronously to the poll loop) and remembers when (time.monotonic, comparable across
    processes on one machine). The node adds those times to the actions the presses produce."""

    def __init__(self, cfg: dict[str, Any], log: Any) -> None:
        from gambol.input import VirtualPad

        self.presses = int(cfg.get("presses", 200))
        self.period = float(cfg.get("period", 0.02))
        self.hold = float(cfg.get("hold", 0.004))
        self.start_after = float(cfg.get("start_after", 1.0))
        self.buttons = [str(b) for b in cfg.get("buttons", ["a", "b"])]
        self.action = str(cfg.get("action", "select_pose"))
        self.seed = int(cfg.get("seed", 0))
        # interleaved benches: press only in the blocks of `phase` (block k = floor((now - t0) / block),
        # pressing when k % 2 == phase); the bench's bare path presses in the others
        self.t0 = float(cfg.get("t0", 0.0))
        self.block = float(cfg.get("block", 0.0))
        self.phase = int(cfg.get("phase", 0))
        self.log = log
        self.pad = VirtualPad()
        self.pad.attach()
        self.pending: collections.deque[float] = collections.deque()
        self.consumed = threading.Event()
        self.stop_flag = threading.Event()
        self.done = False
        self.done_at: float | None = None
        self.sent = 0
        self.thread = threading.Thread(target=self._run, name="bench-presser", daemon=True)

    def start(self) -> None:
        self.thread.start()

    def _run(self) -> None:
        import random

        rng = random.Random(self.seed)
        if self.stop_flag.wait(self.start_after):
            return
        for k in range(self.presses):
            while self.block > 0 and int((time.monotonic() - self.t0) // self.block) % 2 != self.phase:
                if self.stop_flag.wait(0.005):
                    return
            button = self.buttons[k % len(self.buttons)]
            self.consumed.clear()
            t_press = time.monotonic()
            self.pending.append(t_press)
            self.pad.set_button(button, 1)
            self.sent += 1
            # wait for the poll loop to turn it into an action (a bench, not a test: bounded wait)
            if not self.consumed.wait(1.0):
                self.log.warning("bench: press %d not seen within 1 s", k)
            if self.stop_flag.wait(self.hold):
                return
            self.pad.set_button(button, 0)
            if self.stop_flag.wait(self.period * rng.uniform(0.5, 1.5)):
                return
        self.done = True

    def stamp(self, actions: list[dict[str, Any]], t_poll: float) -> None:
        for a in actions:
            if a["name"] == self.action and a["value"] and self.pending:
                a["args"] = {**a["args"], "t_press": self.pending.popleft(), "t_poll": t_poll}
                self.consumed.set()

    def close(self) -> None:
        self.stop_flag.set()
        if self.thread.is_alive():
            self.thread.join(timeout=2.0)
        self.pad.detach()


class _SimClock:
    """Realtime: the simulation time as the input node knows it, for the `t` of its events (protocol: an Event's
    `t` is the simulation time). The node keeps only the first State (see ``InputNode._drop_state``), so its
    ``sim_time`` would stay at that state's time; the sim's heartbeats, which it receives anyway (5 a second, the
    sim's time as their stamp), keep the clock: the last one's time, advanced over the wall time since at the pace
    the sim kept between the last two (realtime_factor, a pause, an overrun), at most ``SIM_CLOCK_AHEAD_S``, never
    going back (unless the sim's own time does: a reset)."""

    def __init__(self) -> None:
        self.t: float | None = None   # the last sim time heard, and the wall time it was heard at
        self.wall = 0.0
        self.pace = 1.0               # sim s per wall s, between the last two heartbeats
        self.last = -math.inf         # the latest estimate given

    def heard(self, t_sim: float, wall: float) -> None:
        if not math.isfinite(t_sim):
            return
        if self.t is not None:
            if t_sim < self.t:        # the sim's time went back (a reset): so may the estimates
                self.last = -math.inf
            elif wall > self.wall:
                self.pace = min(100.0, (t_sim - self.t) / (wall - self.wall))
        self.t, self.wall = t_sim, wall

    def at(self, wall: float) -> float | None:
        if self.t is None:
            return None
        est = self.t + self.pace * min(SIM_CLOCK_AHEAD_S, max(0.0, wall - self.wall))
        self.last = max(self.last, round(est, 6))
        return self.last


class _KeyWindow:
    """A small pygame window: with no pad, keys pressed while it has focus drive the keyboard
    fallback (SDL only delivers keys to a window of its own process). It shows what the node sees."""

    def __init__(self) -> None:
        import pygame

        self.pg = pygame
        self.screen = pygame.display.set_mode((420, 110))
        pygame.display.set_caption("gambol input (keyboard: focus this window)")
        pygame.font.init()
        self.font = pygame.font.Font(None, 22)
        self.lines: list[str] = []
        self.next_draw = 0.0

    def draw(self, now: float, lines: list[str]) -> None:
        if now < self.next_draw and lines == self.lines:
            return
        self.next_draw = now + 0.1
        self.lines = lines
        self.screen.fill((24, 26, 32))
        for i, line in enumerate(lines[:4]):
            self.screen.blit(self.font.render(line, True, (220, 220, 220)), (10, 10 + 24 * i))
        self.pg.display.flip()


class InputNode(Node):
    """Gamepad / keyboard / replayed pad session -> `input/raw`, `actions` and input `events`."""

    REALTIME_PRIORITY = True  # realtime graphs: the pad's poll loop is the live path's first hop (gambol.node)

    PARAMS = {
        "mapping": Param("str", "default", "mapping file (path, or the name of one in gambol/assets/input)"),
        "backends": Param("list", ["sdl", "hid", "keyboard"], "input backends: sdl, hid, keyboard"),
        "deadzone": Param("float", None, "radial stick deadzone (overrides the mapping)", min=0.0, max=0.95),
        "curve": Param("str", None, "stick response curve (overrides the mapping)", choices=("linear", "expo")),
        "expo": Param("float", 0.3, "k of the expo curve: (1-k) x + k x^3", min=0.0, max=1.0),
        "replay": Param("str", None, "pad session to play through a virtual SDL pad (path or shipped name, e.g. demo)"),
        "record": Param("str", None, "record the pad session to this file (written at shutdown)"),
        "rate": Param("float", 500.0, "realtime: polls per second (wall clock)", min=1.0, max=5000.0),
        "pad": Param("int", None, "read only this pad, by plug order (0 = the first plugged in; it keeps its "
                     "number when replugged): one input node per character (docs/multi.md); none: every device",
                     min=0),
        "raw_period": Param("float", 0.1, "input/raw keep-alive period in s (0: only on change)", min=0.0),
        "window": Param("str", "auto", "keyboard window: auto (when a display and the keyboard backend exist), "
                        "always, never", choices=("auto", "always", "never")),
        "terminal": Param("bool", False, "read keys from this process's terminal (running the node by hand)"),
        "bench": Param("dict", {}, "latency bench mode: {presses, period, hold, buttons, action, start_after, "
                       "t0, block, phase}"),
    }
    INPUTS = {"state": False}
    OUTPUTS = {"input/raw": LATEST, "actions": QUEUED}
    RATE = 500.0
    LOCKSTEP = True

    @classmethod
    def check(cls, params: dict[str, Any]) -> None:
        """Before anything starts (gambol launch): the backends, the mapping file (loaded and validated as
        `configure` loads it: its errors name file:line) and that a replay session exists. Each error carries
        the param it is about (``path``), so the launcher blames that param's line or `--set` argument."""
        from gambol.input import MappingError, load_mapping
        from gambol.input.source import BACKENDS

        backends = list(params["backends"])
        unknown = [b for b in backends if b not in BACKENDS]
        if unknown:
            raise _ParamCheckError(f"unknown input backend(s) {unknown} (known: {', '.join(BACKENDS)})",
                                   "backends")
        mapping = resolve_mapping(params["mapping"])
        name = str(params["mapping"])
        if mapping is not None and mapping.parent == _assets_input() and not mapping.exists() and "/" not in name:
            shipped = ", ".join(sorted(f.stem for f in _assets_input().glob("*.yaml")))
            raise _ParamCheckError(f"no mapping {name!r}: not a file, nor a shipped mapping ({shipped})", "mapping")
        try:
            if mapping is not None:   # the shipped default is tested with the package (and costs a pygame import)
                load_mapping(mapping)
        except MappingError as exc:
            raise _ParamCheckError(str(exc), "mapping") from None
        if params["replay"] is not None:
            replay = resolve_session(params["replay"])
            if replay is not None and not replay.exists():
                raise _ParamCheckError(f"replay session {params['replay']!r} not found ({replay})", "replay")
            if "sdl" not in backends:
                raise _ParamCheckError("replay drives a virtual SDL pad: it needs the sdl backend", "backends")

    # -- lifecycle -------------------------------------------------------------------------------
    def configure(self) -> None:
        from gambol.input import InputSource, MappingError, SessionError

        p = self.params
        self.config_error: str | None = None
        self.source: InputSource | None = None
        self.presser: _BenchPresser | None = None
        self.window: _KeyWindow | None = None
        self.counts: dict[str, int] = {}
        self.input_events: dict[str, int] = {}
        self.devices_seen: dict[int, str] = {}
        self.pads_seen = 0
        self.connected: set[int] = set()
        self.published_raw = 0
        self.max_poll_us = 0.0
        self.poll_s = 0.0
        self.polls = 0
        self.no_pad_said = False
        self.t_first: float | None = None
        self.seen_state = False
        self.activated_at = 0.0
        self.cpu_at_activate = 0.0
        self.lockstep_polling = self.lockstep
        self.sim_clock = _SimClock()   # realtime: the sim time of the node's events (lockstep: each State's)
        self.sim_source: str | None = None
        self.wall_clock = time.monotonic   # when the clock's samples were heard: the loop's `now` (tests set theirs)
        self.RATE = None if self.lockstep else float(p["rate"])  # lockstep: one poll per State
        headless = bool(self.config.get("headless"))
        backends = tuple(p["backends"])
        mapping = resolve_mapping(p["mapping"])
        replay = resolve_session(p["replay"])
        if replay is not None and not replay.exists():
            self.config_error = f"replay session {p['replay']!r} not found ({replay})"
        else:
            try:
                self.source = InputSource(mapping, backends, replay=replay, record=p["record"],
                                          deadzone=p["deadzone"], curve=p["curve"], expo=p["expo"],
                                          raw_period=p["raw_period"], terminal=bool(p["terminal"]), pad=p["pad"])
            except (MappingError, SessionError, ValueError) as exc:
                # The mapping/session loaders name file:line; the node refuses to run with it.
                self.config_error = f"{type(exc).__name__}: {exc}"
        if self.config_error is not None:
            self.log.error("cannot start: %s", self.config_error)
            self.RATE = 10.0  # only to time the refusal out
            return
        # The keyboard window: `always` now; `auto` once no pad showed up (with a display, not headless)
        self.window_auto = p["window"] == "auto" and "keyboard" in backends and not headless and \
            p["replay"] is None and not p["bench"] and bool(os.environ.get("DISPLAY") or
                                                             os.environ.get("WAYLAND_DISPLAY"))
        if p["window"] == "always":
            self._open_window()
        if p["bench"]:
            self.presser = _BenchPresser(p["bench"], self.log)
        self.report.update({"mapping": str(self.source.mapping.path), "backends": list(backends),
                            "replay": str(replay) if replay else None, "clock": "lockstep" if self.lockstep
                            else f"realtime {p['rate']:g} Hz"})

    def _open_window(self) -> None:
        try:
            self.window = _KeyWindow()
        except Exception as exc:  # no usable display after all: keyboard keys cannot reach us
            self.log.warning("no keyboard window (%s)", exc)

    def activate(self) -> None:
        self.activated_at = time.monotonic()
        self.cpu_at_activate = time.process_time()
        if self.presser is not None:
            self.presser.start()

    def _refuse(self) -> None:
        """A bad mapping or session is not run: say so on the bus (the run report's events) and end.
        Only once the sim is past its handshake (its first state), so it is not left waiting for us;
        a launch file that cannot do without the pad sets `ends_graph: true` on this node."""
        self.error(f"input: {self.config_error}", what="config")
        self.stop()

    def update(self, now: float) -> None:
        if self.config_error is not None:
            if now - self.activated_at > REFUSE_WAIT_S:
                self._refuse()
            return
        # a replay starts with the simulation (its first state), not with this process
        if self.source is not None and not self.lockstep_polling and (self.seen_state or not self.params["replay"]):
            self._poll(now)

    def on_state(self, msg: dict[str, Any]) -> None:
        first = not self.seen_state
        self.seen_state = True
        self.sim_source = msg["source"]
        self.sim_clock.heard(float(msg["time"]), self.wall_clock())
        if self.config_error is not None:
            self._refuse()
        elif self.source is not None and self.lockstep_polling:
            self._poll(msg["time"])
        elif first:
            self._drop_state()

    def _dispatch(self, topic: str, msg: dict[str, Any]) -> None:
        # realtime, without `state`: the sim's heartbeat (stamp = its simulation time) keeps the events' clock
        if topic == "_hb" and self.sim_source is not None and msg["source"] == self.sim_source:
            self.sim_clock.heard(float(msg["stamp"]), self.wall_clock())
        super()._dispatch(topic, msg)

    def _event_time(self, now: float) -> float | None:
        """The `t` of an event made in the poll at ``now``: lockstep, None (the node's sim_time: the State polled
        at); realtime, the sim clock (None before the first State: sim_time, 0)."""
        return None if self.lockstep_polling else self.sim_clock.at(now)

    def _drop_state(self) -> None:
        """Realtime: the first State is all this node needs (a replay starts with it). Every further one (500
        a second at 500 Hz control, 2.5 KB each) would wake this latency-critical loop between its polls and be
        decoded for nothing, so the node unsubscribes."""
        drop = getattr(self.bus, "drop_subscription", None)
        if drop is not None:
            drop("state")
            self.report["state_unsubscribed"] = True

    def deactivate(self) -> None:
        if self.presser is not None:
            self.presser.close()
            self.report["bench"] = {"presses": self.presser.sent, "done": self.presser.done}
            self.presser = None
        if self.source is not None:
            saved = self.params["record"]
            self.source.close()  # writes the recording
            if saved:
                self.report["recorded"] = str(Path(saved).resolve())
                self.log.info("pad session recorded to %s", saved)
            self.source = None
        self.report.update({"keyboard_window": self.window is not None,
                            "polls": self.polls, "actions": dict(sorted(self.counts.items())),
                            "input_events": dict(sorted(self.input_events.items())),
                            "devices": {str(k): v for k, v in self.devices_seen.items()},
                            "raw_published": self.published_raw, "max_poll_us": round(self.max_poll_us, 1),
                            "mean_poll_us": round(self.poll_s / max(1, self.polls) * 1e6, 2),
                            # the process's CPU share while active (all its threads): what the loop costs
                            "cpu_share": round((time.process_time() - self.cpu_at_activate)
                                               / max(1e-9, time.monotonic() - self.activated_at), 4)})

    def run(self) -> int:
        rc = super().run()
        return 2 if self.config_error is not None else rc

    # -- the loop ---------------------------------------------------------------------------------
    def _poll(self, now: float) -> None:
        assert self.source is not None
        t0 = time.perf_counter()
        raw, actions, events = self.source.poll(now)
        dt = time.perf_counter() - t0
        self.polls += 1
        self.poll_s += dt
        self.max_poll_us = max(self.max_poll_us, dt * 1e6)
        if self.presser is not None:
            if actions:
                self.presser.stamp(actions, time.monotonic())
            if self.presser.done and self.params["bench"].get("stop_when_done", True):
                if self.presser.done_at is None:
                    self.presser.done_at = now
                elif now - self.presser.done_at > 0.5:  # the last press has reached the sim by now
                    self.log.info("bench: %d presses done", self.presser.sent)
                    self.stop()
        for a in actions:  # actions first: they are what the latency is about
            self.publish("actions", "Action", **a)
            self.counts[a["name"]] = self.counts.get(a["name"], 0) + 1
        t_event = self._event_time(now) if events or not self.no_pad_said else None
        for ev in events:
            self._input_event(ev["data"], t_event)
        for item in raw:
            self.publish("input/raw", "InputRaw", **item)
            self.published_raw += 1
        if self.t_first is None:
            self.t_first = now
        if not self.no_pad_said and not self.pads_seen and now - self.t_first >= NO_PAD_AFTER_S:
            self.no_pad_said = True
            if self.window is None and self.window_auto:
                self._open_window()
            kb = "keyboard keys work in the 'gambol input' window" if self.window is not None else \
                "no keyboard window (headless or no display)"
            self.log.warning("no gamepad found: running without one (%s); plug a pad in at any time", kb)
            self.event("input", t_event, what="no_pad", keyboard_window=self.window is not None)
        if self.window is not None:
            self._draw(now, actions)

    def _input_event(self, data: dict[str, Any], t: float | None = None) -> None:
        what = data.get("what", "?")
        self.input_events[what] = self.input_events.get(what, 0) + 1
        dev = data.get("device_id")
        if what == "connected" and dev is not None:
            self.devices_seen[int(dev)] = str(data.get("device", ""))
            if data.get("backend") != "keyboard":
                self.pads_seen += 1
            self.connected.add(int(dev))
            self.log.info("pad %s connected: %s (%s)%s", dev, data.get("device"), data.get("backend"),
                          " again" if data.get("reconnect") else "")
        elif what == "disconnected" and dev is not None:
            self.connected.discard(int(dev))
            self.log.info("pad %s disconnected: neutral input sent", dev)
        self.event("input", t, **data)

    def _draw(self, now: float, actions: list[dict[str, Any]]) -> None:
        assert self.window is not None
        if actions:
            self._last_action = ", ".join(a["name"] for a in actions[-3:])
        pads = ", ".join(self.devices_seen[d] for d in sorted(self.connected)) or "none (keyboard)"
        self.window.draw(now, [f"pads: {pads}", f"last: {getattr(self, '_last_action', '-')}",
                               "keys: see docs/play.md"])


NODE = InputNode
