"""`gambol bench input`: pad-to-target latency of the live graph in realtime mode.

The graph is the play graph's core: the sim (realtime), the input node and the director, plus a probe.
The input node runs in bench mode: a thread in its process presses buttons `a` / `b` of a virtual SDL
pad at random moments (as a real pad does, asynchronously to the poll loop) and notes
`time.monotonic()` just before each press (CLOCK_MONOTONIC is one clock for all processes of the
machine). The press goes through SDL, conditioning and the mapping to a `select_pose` action (Punch /
Kick, alternately) that carries the press time; the director turns it into a PoseTarget on the
interactive layer (blend 0); the sim applies it at its next control tick and publishes the State
whose `target` holds it. The probe node (here) receives the actions, the director's PoseTargets and
every State, and matches each press to the first State whose target of `right_shoulder_y` moved to
the pressed pose.

latency_ms (p50, p99, max): press -> the sim applying the new target (the `wall` time, CLOCK_MONOTONIC,
that the sim puts on the `pose` event it emits when it applies the pose: the whole path, including the
wait for the next control tick). to_state_ms: press -> the State carrying it received by the probe (one
hop more). stages_ms: press -> action out of InputSource.poll (sdl), press ->
PoseTarget received (director). Run for each control rate in `rates` (the first, 500 Hz, is the
headline; launch/play.yaml runs at 200 Hz). The probe is a process like the others: on an overloaded
machine its own lag in taking States off the socket is part of the figure (`probe_states_superseded`,
`load_avg` say how busy things were).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path
from typing import Any

from gambol.node import Node, Param

WATCH_JOINT = "right_shoulder_y"
POSES = {"a": "Punch", "b": "Kick"}


class LatencyProbe(Node):
    """Bench probe: times pad presses (from action args) to the State that carries the new target."""

    PARAMS = {"joint": Param("str", WATCH_JOINT, "joint whose target tells the poses apart"),
              "character": Param("str", "humanoid", "character (its pose library)")}
    INPUTS = {"state": True, "actions": True, "targets": False, "events": False}
    OUTPUTS: dict[str, str] = {}
    LOCKSTEP = False

    def configure(self) -> None:
        self.presses: list[tuple[str, float, float, float]] = []   # (pose, t_press, t_poll, t_action_rx)
        self.target_rx: list[tuple[str, float]] = []                 # (pose, t_rx)
        self.changes: list[tuple[float, float, float, int]] = []     # (t_rx, value, sim time, tick)
        self.j: int | None = None
        self.last: float | None = None
        self.pose_q: dict[str, float] = {}
        self.applied: list[tuple[str, float]] = []                   # (pose, sim's wall time of applying)

    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        now = time.monotonic()
        if topic == "actions":
            a = msg["args"]
            if msg["name"] == "select_pose" and "t_press" in a:
                self.presses.append((str(a["pose"]), float(a["t_press"]), float(a["t_poll"]), now))
        elif topic == "targets" and msg["pose"] in POSES.values():
            self.target_rx.append((msg["pose"], now))
        elif topic == "events" and msg["event"] == "pose" and "wall" in msg["data"]:
            self.applied.append((str(msg["data"].get("pose")), float(msg["data"]["wall"])))

    def on_state(self, msg: dict[str, Any]) -> None:
        now = time.monotonic()
        if self.j is None:
            names = list(msg["joint_names"])
            self.j = names.index(self.params["joint"])
            from gambol.nodes.hold import load_pose_library

            lib = load_pose_library(self.params["character"], names)
            self.pose_q = {p: float(lib.get(p).as_dict()[self.params["joint"]]) for p in POSES.values()}
        target = msg["target"]
        if len(target) == 0:
            return
        v = float(target[self.j])
        if self.last is None or v != self.last:
            self.changes.append((now, v, float(msg["time"]), int(msg["tick"])))
            self.last = v

    def deactivate(self) -> None:
        self.report.update(match(self.presses, self.target_rx, self.changes, self.pose_q))
        self.report["applied_s"] = match_applied(self.presses, self.applied)
        # states this probe drained at once (it lagged): its own lag is part of what it measures
        self.report["superseded"] = self.bus.stats["state"].superseded if self.bus else 0


def match(presses: list[tuple[str, float, float, float]], target_rx: list[tuple[str, float]],
          changes: list[tuple[float, float, float, int]], pose_q: dict[str, float]) -> dict[str, Any]:
    """Per press: the first target change after it that lands on the pressed pose's angle."""
    total, sdl, director = [], [], []
    unmatched = 0
    ci = ti = 0
    for pose, t_press, t_poll, _t_rx in presses:
        want = pose_q.get(pose)
        while ci < len(changes) and (changes[ci][0] < t_press or abs(changes[ci][1] - want) > 1e-6):
            ci += 1
        if want is None or ci >= len(changes):
            unmatched += 1
            continue
        total.append(changes[ci][0] - t_press)
        ci += 1  # one change answers one press
        sdl.append(t_poll - t_press)
        while ti < len(target_rx) and (target_rx[ti][1] < t_press or target_rx[ti][0] != pose):
            ti += 1
        if ti < len(target_rx):
            director.append(target_rx[ti][1] - t_press)
    return {"presses": len(presses), "matched": len(total), "unmatched": unmatched,
            "total_s": total, "sdl_s": sdl, "director_s": director}


def match_applied(presses: list[tuple[str, float, float, float]], applied: list[tuple[str, float]]) -> list[float]:
    """Per press: the first time after it that the sim applied the pressed pose."""
    out: list[float] = []
    ai = 0
    for pose, t_press, _t_poll, _t_rx in presses:
        while ai < len(applied) and (applied[ai][1] < t_press or applied[ai][0] != pose):
            ai += 1
        if ai < len(applied):
            out.append(applied[ai][1] - t_press)
            ai += 1
    return out


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]


def _summary(values_s: list[float]) -> dict[str, float]:
    ms = [v * 1e3 for v in values_s]
    if not ms:
        return {"n": 0}
    return {"n": len(ms), "p50": round(_pct(ms, 0.5), 3), "p99": round(_pct(ms, 0.99), 3),
            "max": round(max(ms), 3), "mean": round(sum(ms) / len(ms), 3)}


LAUNCH = """\
name: bench_input
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand, control_rate: {rate}, physics_rate: {physics}}}
  - id: input
    node: input
    ends_graph: true
    params:
      backends: [sdl]
      rate: {poll}
      raw_period: 0
      bench: {{presses: {presses}, period: {period}, hold: 0.004, buttons: [a, b], start_after: 1.5, seed: 1,
               t0: {t0!r}, block: {block}, phase: 0}}
  - id: director
    node: director
    params: {{pose_blend: 0.0, pose_hold: 0.0, rest_pose: ""}}
  - id: probe
    node: gambol.benches.input:LatencyProbe
"""


BARE = Path(__file__).resolve().parent / "_input_bare.py"
BLOCK_S = 0.1  # the gambol and the bare presser alternate in blocks of this length (t0 shared): short, so a
# burst of load from other processes (often 50-200 ms) falls on both paths alike


@contextmanager
def bare_path(tmp: Path, rate: float, poll: float, presses: int, period: float, t0: float,
              out: dict[str, Any]) -> Iterator[None]:
    """The bare input path (bench/_input_bare.py: pygame + pyzmq, no gambol code) running beside the graph,
    pressing in the blocks the gambol presser leaves free; its result lands in ``out`` on exit."""
    pad_ep, echo_ep = f"ipc://{tmp}/bare_pad", f"ipc://{tmp}/bare_echo"
    exe = [sys.executable, "-P", str(BARE)]
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    prio = ["--priority", bare_priority()]
    echo = subprocess.Popen([*exe, "echo", pad_ep, echo_ep, "--rate", str(rate), *prio], env=env,
                            stdout=subprocess.DEVNULL)
    pad = subprocess.Popen([*exe, "pad", echo_ep, pad_ep, "--presses", str(presses), "--poll-hz", str(poll),
                            "--t0", repr(t0), "--block", str(BLOCK_S), "--phase", "1", "--period", str(period),
                            "--start-after", "1.5", *prio], env=env, stdout=subprocess.PIPE, text=True)
    try:
        yield
        try:
            stdout, _ = pad.communicate(timeout=60 + presses * (period + 0.02) * 2)
        except subprocess.TimeoutExpired:
            pad.kill()
            stdout, _ = pad.communicate()
        try:
            out.update(json.loads(stdout.strip().splitlines()[-1]))
        except (IndexError, ValueError):
            out["error"] = f"bare input path gave no result (rc {pad.returncode})"
    finally:
        for proc in (pad, echo):
            if proc.poll() is None:
                proc.kill()
            proc.wait(10)


def bare_priority() -> str:
    """The scheduling class the graph's live-path nodes ask for (gambol.node.apply_priority: realtime unless
    GAMBOL_PRIORITY=normal), given to the bare path too: the ratio compares code, not scheduling classes."""
    from gambol.node import PRIORITY_ENV

    return "normal" if os.environ.get(PRIORITY_ENV) == "normal" else "realtime"


def measure(rate: float, presses: int, poll: float = 1000.0, period: float = 0.02,
            bare_path_too: bool = False) -> dict[str, Any]:
    """One realtime graph at control rate ``rate``: ``presses`` presses, latency figures; with
    ``bare_path_too`` (as `run`, the bench, does) also the bare path's ``presses`` presses in the alternate
    blocks of the same minutes, and the ratios (without it they are None and the graph presses all along)."""
    from gambol import launchfile, supervisor

    load_before = os.getloadavg()[0]
    physics = 1000.0 if 1000.0 % rate == 0 else rate
    bare: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="gbi", dir="/tmp") as d:
        t0 = time.monotonic()
        path = Path(d) / "bench_input.yaml"
        block = BLOCK_S if bare_path_too else 0.0
        path.write_text(LAUNCH.format(rate=rate, physics=physics, poll=poll, presses=presses, period=period,
                                      t0=t0, block=block))
        graph = launchfile.load(path)
        run_dir = Path(d) / "run"
        run_dir.mkdir()
        # with the bare path the presser only presses in every other block: twice the time
        cap = 1.5 + (2 if bare_path_too else 1) * presses * (period + 0.02) + 10.0
        with bare_path(Path(d), rate, poll, presses, period, t0, bare) if bare_path_too else nullcontext():
            rc, rep = supervisor.run_graph(graph, run_dir, headless=True, duration=cap, quiet=True,
                                           echo_logs=False)
    probe = (rep.get("node_reports") or {}).get("probe") or {}
    if not probe.get("total_s"):
        raise RuntimeError(f"bench graph measured nothing (rc {rc}): nodes {rep['nodes']}, "
                           f"errors {[e for e in rep['events'] if e['kind'] == 'error'][:3]}")
    if bare_path_too and not bare.get("latency_s"):
        raise RuntimeError(f"bare input path measured nothing: {bare.get('error', bare)}")
    m = rep.get("measurements") or {}
    lat, bare_lat = _summary(probe.get("applied_s") or []), _summary(bare.get("latency_s") or [])
    sdl, bare_poll = _summary(probe["sdl_s"]), _summary(bare.get("poll_s") or [])
    return {
        "control_rate_hz": rate, "poll_hz": poll, "presses": probe["presses"], "matched": probe["matched"],
        "latency_ms": lat,
        "bare_latency_ms": bare_lat,
        "ratio_p50": _ratio(lat, bare_lat, "p50"), "ratio_p99": _ratio(lat, bare_lat, "p99"),
        "to_state_ms": _summary(probe["total_s"]),
        "stages_ms": {"sdl": sdl, "director": _summary(probe["director_s"])},
        "bare_stages_ms": {"poll": bare_poll},
        # the input node's own part (press -> action out of its poll) against the bare pump's (press -> seen)
        "sdl_ratio_p99": _ratio(sdl, bare_poll, "p99"),
        "sim_late_fraction": m.get("late_fraction"), "sim_max_lateness_ms": m.get("max_lateness_ms"),
        "bare_echo_late_fraction": bare.get("echo_late_fraction"),
        "bare_pad_cpu_share": bare.get("cpu_share"),  # beside input_node.cpu_share
        "tick_period_ms": round(1e3 / rate, 3),
        # the machine's 1-minute load average (2 cores here): latency tails grow with it
        "load_avg": [round(load_before, 2), round(os.getloadavg()[0], 2)],
        "probe_states_superseded": probe.get("superseded", 0),
        "input_node": {k: (rep.get("node_reports") or {}).get("input", {}).get(k)
                       for k in ("polls", "mean_poll_us", "max_poll_us", "cpu_share")},
        # the scheduling each side ran at (gambol.node.apply_priority; the bare path asks for the same)
        "priority": {**{nid: ((rep.get("node_runtime") or {}).get(nid) or {}).get("priority")
                        for nid in ("sim", "input", "director")}, "bare": bare.get("priority")},
    }


def _ratio(a: dict[str, float], b: dict[str, float], key: str) -> float | None:
    if not a.get(key) or not b.get(key):
        return None
    return round(a[key] / b[key], 3)


def run(quick: bool = False, progress: bool = True, presses: int | None = None,
        rates: tuple[float, ...] | None = None) -> dict[str, Any]:
    n = presses if presses is not None else (200 if quick else 500)
    rates = rates if rates is not None else ((500.0,) if quick else (500.0, 200.0, 100.0))
    runs = []
    for rate in rates:
        if progress:
            print(f"input -> target latency, control {rate:g} Hz, {n} presses ...", file=sys.stderr, flush=True)
        runs.append(measure(rate, n, bare_path_too=True))
    head = runs[0]
    return {"bench": "input", "latency_ms": {k: head["latency_ms"][k] for k in ("p50", "p99", "max")},
            "bare_latency_ms": {k: head["bare_latency_ms"][k] for k in ("p50", "p99", "max")},
            "ratio_p50": head["ratio_p50"], "ratio_p99": head["ratio_p99"], "sdl_ratio_p99": head["sdl_ratio_p99"],
            "baseline": "bare_latency_ms: a virtual SDL pad press through pygame, a pyzmq hop to a plain echo "
                        "that answers at its next tick of the same control rate, no gambol code "
                        "(bench/_input_bare.py), in alternating 0.1 s blocks with the graph's presses, at the "
                        "scheduling class the graph's live-path nodes run at (priority)",
            "priority": head["priority"],
            "n": head["latency_ms"]["n"], "control_rate_hz": head["control_rate_hz"],
            "target_p99_ms": 5.0, "p99_under_target": head["latency_ms"]["p99"] < 5.0,
            "runs": runs}
