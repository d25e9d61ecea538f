"""Helpers of the C++ balance tests (no tests here): record States from the in-process sim, replay them to the
Python BalanceController in-process and to `gambol_balance` as a real process over the bus, tick by tick.

The C++ node runs in lockstep against Python stand-ins for the sim (publishes each State, waits for that tick's
Ack) and a director (publishes ControllerCommands the State's barrier names), so every output is attributed to
the tick whose State caused it, exactly as in a `gambol launch --lockstep` graph.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zmq
from cpp_support import Peer as BasePeer
from cpp_support import build_helper, built_bin_dir, ep

from gambol import codec
from gambol.control import Outbox
from gambol.reactive.balance import BalanceController
from gambol.reactive.scenarios import push_spec
from gambol.sim.harness import Harness
from gambol.sim.world import World

ROOT = Path(__file__).resolve().parents[1]
WAIT = 10.0   # upper bound for things that take milliseconds




def built_balance_binary() -> Path:
    """cpp/build/bin/gambol_balance, built (incrementally); skips the test when there is no C++ toolchain."""
    built_bin_dir()
    return build_helper().binary("gambol_balance")


# -- recording ------------------------------------------------------------------------------------------
class _Recorder:
    """A do-nothing controller that keeps every State the harness hands out (before the others act)."""

    def __init__(self) -> None:
        self.states: list[dict[str, Any]] = []

    def start(self, state: dict[str, Any], out: Outbox) -> None:
        pass

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        self.states.append(state)

    def on_event(self, event: dict[str, Any], out: Outbox) -> None:
        pass

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        pass


def record_states(pushes: list[dict[str, Any]], seconds: float, params: dict[str, Any] | None = None
                  ) -> list[dict[str, Any]]:
    """States of a run of the in-process sim with the Python balance controller in the loop."""
    world = World("flat", "humanoid", pushes=pushes)
    rec = _Recorder()
    Harness(world, [("rec", rec), ("balance", BalanceController(params or {}, label="balance"))]).run(seconds)
    return rec.states


def default_recording() -> list[dict[str, Any]]:
    """~4.5 s: quiet stance, a 150 N push, a diagonal push that needs steps, a 400 N push that topples it."""
    pushes = [push_spec("+x", 150.0, t=1.0), push_spec("-x+y", 180.0, t=2.2), push_spec("-y", 400.0, t=3.5)]
    return record_states(pushes, 4.6)


def encode_states(states: list[dict[str, Any]], barriers: dict[int, dict[str, Any]] | None = None) -> list[bytes]:
    """State payloads as the sim node sends them (seq from 1, stamp = time); barriers: tick index -> barrier."""
    out = []
    barrier: dict[str, Any] = {}
    for i, s in enumerate(states):
        barrier = (barriers or {}).get(i, barrier)
        out.append(codec.encode("State", i + 1, float(s["time"]), "sim", {**s, "barrier": barrier}))
    return out


# -- normalised outputs -----------------------------------------------------------------------------------
@dataclass
class TickOut:
    """What a controller sent in one tick: PoseTargets (normalised dicts) and events (kind, data)."""

    targets: list[dict[str, Any]] = field(default_factory=list)
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)


def _norm_target(f: dict[str, Any]) -> dict[str, Any]:
    def arr(key: str) -> np.ndarray:
        v = f.get(key)
        return np.zeros(0) if v is None or len(v) == 0 else np.asarray(v, dtype=float)

    return {"layer": f["layer"], "joints": list(f["joints"]), "q": arr("q"), "ks": arr("ks"), "kd": arr("kd"),
            "tau": arr("tau"), "pose_gain": float(f.get("pose_gain", 1.0)), "blend": float(f.get("blend", 0.0)),
            "expiry": float(f.get("expiry", 0.5)), "pose": f.get("pose", ""), "release": bool(f.get("release"))}


def _norm_event(kind: str, data: dict[str, Any]) -> tuple[str, dict[str, Any]]:
    return kind, {k: v for k, v in data.items() if k not in ("node", "traceback", "message")}


Message = tuple[str, str, dict[str, Any]]   # (topic, kind, fields) the director sends before a State


def command(op: str, target: str = "balance", name: str = "") -> Message:
    return "commands", "ControllerCommand", {"target": target, "op": op, "name": name, "args": {}}


def action(name: str, value: float = 1.0, **args: Any) -> Message:
    return "actions", "Action", {"name": name, "value": value, "args": args}


COMMAND_STAMP_LEAD = 0.005   # s before the State's time: made before it (lockstep delivers it with that State)


def python_replay(payloads: list[bytes], commands: dict[int, list[Message]] | None = None,
                  params: dict[str, Any] | None = None, label: str = "balance"
                  ) -> tuple[list[TickOut], BalanceController]:
    """The Python controller fed the decoded payloads in-process under its runtime (commands of tick i delivered
    before its State, as the lockstep runtime does, routed as gambol.control.ControllerNode routes them), its
    outputs per tick."""
    ctrl = BalanceController(params or {}, label=label)
    out = Outbox(label)
    ticks: list[TickOut] = []
    seqs: dict[str, int] = {}
    for i, payload in enumerate(payloads):
        state = codec.decode("state", payload)
        for topic, kind, fields in (commands or {}).get(i, []):
            seqs[topic] = seqs.get(topic, 0) + 1
            stamp = state["time"] - COMMAND_STAMP_LEAD
            msg = codec.decode(topic, codec.encode(kind, seqs[topic], stamp, "director", fields))
            if topic == "actions":                          # as ControllerNode routes them
                ctrl.on_command(msg, out)
            elif msg.get("target") in (label, "*"):
                ctrl.runtime.on_command(msg, out)
        ctrl.runtime.on_state(state, out)
        tick = TickOut()
        for topic, _kind, fields in out.take():
            if topic == "targets":
                tick.targets.append(_norm_target(fields))
            elif topic == "events":
                tick.events.append(_norm_event(fields["event"], fields["data"]))
        ticks.append(tick)
    return ticks, ctrl


# -- the C++ node over the bus ----------------------------------------------------------------------------
class Peer(BasePeer):
    """The bus peer of tests/cpp_support.py, with the fields-as-a-dict publish and a raising recv."""

    def publish(self, topic: str, kind: str, stamp: float, fields: dict[str, Any]) -> int:
        s = self.seq.get(topic, 0) + 1
        self.seq[topic] = s
        self.pub.send_multipart([topic.encode(), codec.encode(kind, s, stamp, self.id, fields)])
        return s

    def send(self, topic: str, payload: bytes) -> None:
        self.pub.send_multipart([topic.encode(), payload])

    def recv(self, timeout: float = WAIT) -> tuple[str, dict[str, Any]]:
        if not self.sub.poll(timeout * 1000, zmq.POLLIN):
            raise AssertionError(f"{self.id}: nothing received within {timeout} s")
        t, payload = self.sub.recv_multipart()
        return t.decode(), codec.decode(t.decode(), payload)


def node_config(run_dir: Path, params: dict[str, Any] | None = None, node_id: str = "balance") -> dict[str, Any]:
    sim, director = ep(run_dir, "sim"), ep(run_dir, "director")
    return {
        "id": node_id, "run_dir": str(run_dir), "params": dict(params or {}),
        "bind": ep(run_dir, node_id), "publishes": ["targets", "events"],
        "subscribe": {"state": [sim], "commands": [director], "actions": [director], "_hb": [sim, director]},
        "peers": {"sim": sim, "director": director},
        "expect": {"targets": 1, "events": 1, "_ack": 1, "_hb": 1},
        "lockstep": True, "lockstep_participant": True, "lockstep_timeout_s": WAIT,
        "heartbeat_s": 0.02, "peer_timeout_s": 30.0, "handshake_timeout_s": WAIT, "curve": None,
    }


@dataclass
class CppBalance:
    proc: subprocess.Popen
    sim: Peer
    director: Peer
    run_dir: Path
    log: Path
    node_id: str = "balance"
    round_trips: list[float] = field(default_factory=list)
    sent: dict[str, int] = field(default_factory=dict)

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def tick(self, payload: bytes, tick: int, commands: list[Message] = (), stamp: float = 0.0) -> TickOut:
        """Commands first (named by the State's barrier), then the State; everything up to its Ack."""
        for topic, kind, fields in commands:
            self.director.publish(topic, kind, stamp, fields)
            self.sent[topic] = self.sent.get(topic, 0) + 1
        for topic in {t for t, _k, _f in commands}:
            self._wait_received(topic, self.sent[topic])
        t0 = time.perf_counter()
        self.sim.send("state", payload)
        out = TickOut()
        while True:
            topic, msg = self.sim.recv()
            if topic == "_ack":
                assert msg["tick"] == tick, f"ack for tick {msg['tick']}, expected {tick}"
                self.round_trips.append(time.perf_counter() - t0)
                return out
            if topic == "targets":
                out.targets.append(_norm_target(msg))
            elif topic == "events":
                out.events.append(_norm_event(msg["event"], msg["data"]))

    def _wait_received(self, topic: str, count: int) -> None:
        """Until the node's heartbeat counts `count` messages received on `topic`.

        Both lockstep runtimes (gambol/node.py, cpp/include/gambol/node.hpp) check a State's barrier against the
        seqs of everything drained from the socket, but deliver a batch in arrival order: when a command and the
        State that names it arrive in one batch with the State first, the State is delivered before the command
        (the command lands one tick late). Waiting until the node has drained the command keeps the replay
        deterministic; docs/cpp.md ("C++ balance") reports the race."""
        while True:
            topic_, msg = self.sim.recv()
            if topic_ == "_hb" and msg["topics"].get(topic, {}).get("received", 0) >= count:
                return
            assert topic_ in ("_hb", "events"), f"{topic_} while waiting for a heartbeat"

    def replay(self, payloads: list[bytes], commands: dict[int, list[Message]] | None = None,
               ticks: list[int] | None = None) -> list[TickOut]:
        outs = []
        for i, payload in enumerate(payloads):
            state_tick = ticks[i] if ticks else codec.decode("state", payload)["tick"]
            stamp = float(codec.decode("state", payload)["time"]) - COMMAND_STAMP_LEAD
            outs.append(self.tick(payload, state_tick, (commands or {}).get(i, []), stamp))
        return outs

    def stop(self) -> dict[str, Any]:
        """SIGTERM, wait, and return the stats file (its `report` holds the controller's figures)."""
        self.proc.send_signal(signal.SIGTERM)
        rc = self.proc.wait(WAIT)
        assert rc == 0, f"gambol_balance exited {rc}:\n{self.output()}"
        return json.loads((self.run_dir / "stats" / f"{self.node_id}.json").read_text())


@contextmanager
def cpp_balance(binary: Path, params: dict[str, Any] | None = None) -> Iterator[CppBalance]:
    """gambol_balance as a process in lockstep with a Python sim and director; always killed at the end."""
    run_dir = Path(tempfile.mkdtemp(prefix="gbbal-", dir="/tmp"))   # ipc:// paths must stay short
    ctx = zmq.Context()
    proc = None
    try:
        sim = Peer(ctx, "sim", ep(run_dir, "sim"))
        director = Peer(ctx, "director", ep(run_dir, "director"))
        sim.connect(ep(run_dir, "balance"), "targets", "events", "_ack", "_hb")
        cfg_path = run_dir / "balance.json"
        cfg_path.write_text(json.dumps(node_config(run_dir, params)))
        log = run_dir / "balance.log"
        with open(log, "wb") as fh:
            proc = subprocess.Popen([str(binary), "--config", str(cfg_path)], stdout=fh, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL)
        node = CppBalance(proc, sim, director, run_dir, log)
        sim.wait_subscription("state")
        director.wait_subscription("commands")
        while True:   # its first heartbeat: the handshake is over, it is running
            topic, msg = sim.recv()
            if topic == "_hb":
                break
        yield node
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
        if proc is not None:
            proc.wait(WAIT)
        ctx.destroy(linger=0)
        shutil.rmtree(run_dir, ignore_errors=True)


# -- comparison -------------------------------------------------------------------------------------------
@dataclass
class Parity:
    ticks: int = 0
    targets: int = 0
    max_q_diff: float = 0.0
    max_ks_diff: float = 0.0
    mismatches: list[str] = field(default_factory=list)
    python_switches: list[tuple[int, str, str]] = field(default_factory=list)
    cpp_switches: list[tuple[int, str, str]] = field(default_factory=list)


def _same_nan(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.array_equal(np.isnan(a), np.isnan(b)))


def compare(py: list[TickOut], cpp: list[TickOut], q_tol: float = 1e-6) -> Parity:
    """Tick by tick: the same messages in the same order, joints equal, q within q_tol, the rest equal."""
    p = Parity(ticks=len(py))
    for i, (a, b) in enumerate(zip(py, cpp, strict=True)):
        for kind, data in a.events:
            if kind == "controller":
                p.python_switches.append((i, data["what"], data["reason"]))
        for kind, data in b.events:
            if kind == "controller":
                p.cpp_switches.append((i, data["what"], data["reason"]))
        if [k for k, _ in a.events] != [k for k, _ in b.events] or a.events != b.events:
            p.mismatches.append(f"tick {i}: events {a.events} vs {b.events}")
        if len(a.targets) != len(b.targets):
            p.mismatches.append(f"tick {i}: {len(a.targets)} targets vs {len(b.targets)}")
            continue
        for ta, tb in zip(a.targets, b.targets, strict=True):
            p.targets += 1
            if ta["joints"] != tb["joints"]:
                p.mismatches.append(f"tick {i}: joints {ta['joints']} vs {tb['joints']}")
                continue
            for key in ("layer", "pose", "release"):
                if ta[key] != tb[key]:
                    p.mismatches.append(f"tick {i}: {key} {ta[key]!r} vs {tb[key]!r}")
            for key in ("pose_gain", "blend", "expiry"):
                if abs(ta[key] - tb[key]) > 1e-12:
                    p.mismatches.append(f"tick {i}: {key} {ta[key]} vs {tb[key]}")
            dq = float(np.max(np.abs(ta["q"] - tb["q"]))) if len(ta["q"]) else 0.0
            p.max_q_diff = max(p.max_q_diff, dq)
            if not dq <= q_tol:
                p.mismatches.append(f"tick {i}: q differs by {dq:.3g} rad")
            for key in ("ks", "kd", "tau"):
                if not _same_nan(ta[key], tb[key]):
                    p.mismatches.append(f"tick {i}: {key} {ta[key]} vs {tb[key]}")
                elif len(ta[key]):
                    ok = ~np.isnan(ta[key])
                    d = float(np.max(np.abs(ta[key][ok] - tb[key][ok]), initial=0.0))
                    if key == "ks":
                        p.max_ks_diff = max(p.max_ks_diff, d)
                    if d > 1e-9:
                        p.mismatches.append(f"tick {i}: {key} differs by {d}")
    return p


def stats_of_update_times(values: list[float]) -> dict[str, float]:
    a = np.asarray(values) * 1e6
    return {"p50_us": round(float(np.percentile(a, 50)), 1), "p99_us": round(float(np.percentile(a, 99)), 1),
            "max_us": round(float(a.max()), 1)}


def short_tmp() -> Path:
    d = Path(tempfile.mkdtemp(prefix="gbb", dir="/tmp"))
    os.chmod(d, 0o700)
    return d
