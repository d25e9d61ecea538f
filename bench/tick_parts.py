"""Where a lockstep tick goes, per part, for one demo run in process (gambol.inprocess): the whole graph is then
one thread, so every microsecond of it belongs to exactly one part.

Parts (CPU time of the thread, microseconds per control tick; wall time beside it):
- mj_step: MuJoCo itself;  world: the rest of World.tick or MultiWorld.tick (layer arbitration, actuator writes,
  limit springs,
  pushes, modifiers, stability checks, events);
- state_build: World.state_message (the State message, packed);  state_hash: World.hash_state;
- apply: the sim applying the tick's commands (SimNode._apply_inbox: targets, physics, attach);
- ctl:ID: node ID's callbacks (on_state / on_message: the controller, its runtime, encoding what it publishes);
- decode: receiving (Bus._accept: msgpack decode and the checks), for every node;
- cpp:ID: a C++ node loaded in process (gambol.inprocess_cpp): all it does itself (its runtime, its checks and
  decoding, the controller, encoding); link: the hand-over of its mail and of what it publishes;
- runtime: the rest (lockstep barrier and acks, the sim's loop, the local bus, the hub's switches, heartbeats).

Run: python -m gambol.benches.tick_parts DEMO [--seconds S]   (prints one JSON object)
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import greenlet

_CLOCKS: dict[str, Callable[[], float]] = {"cpu": time.thread_time, "wall": time.perf_counter}


class _Meter:
    """Exclusive time per part: every event (a part entered or left, a greenlet switch) charges the time since the
    last event to the part on top of the running greenlet's stack."""

    def __init__(self) -> None:
        self.stacks: dict[Any, list[str]] = {}
        self.acc: dict[str, dict[str, float]] = {c: {} for c in _CLOCKS}
        self.last = {c: f() for c, f in _CLOCKS.items()}
        self.on = False

    def _charge(self, glet: Any) -> None:
        stack = self.stacks.get(glet)
        part = stack[-1] if stack else "runtime"
        for c, f in _CLOCKS.items():
            now = f()
            if self.on:
                a = self.acc[c]
                a[part] = a.get(part, 0.0) + now - self.last[c]
            self.last[c] = now

    def enter(self, part: str) -> None:
        g = greenlet.getcurrent()
        self._charge(g)
        self.stacks.setdefault(g, []).append(part)

    def leave(self) -> None:
        g = greenlet.getcurrent()
        self._charge(g)
        self.stacks[g].pop()

    def switch(self, event: str, args: tuple) -> None:
        if event in ("switch", "throw"):
            self._charge(args[0])


def _wrap(meter: _Meter, owner: Any, name: str, part: str | Callable[..., str]) -> Callable[[], None]:
    orig = getattr(owner, name)

    def wrapped(*a: Any, **kw: Any) -> Any:
        meter.enter(part(*a) if callable(part) else part)
        try:
            return orig(*a, **kw)
        finally:
            meter.leave()

    setattr(owner, name, wrapped)
    return lambda: setattr(owner, name, orig)


def measure(demo: str, seconds: float = 3.0, overrides: list[str] | None = None) -> dict[str, Any]:
    import mujoco

    from gambol import inprocess
    from gambol.bus import Bus
    from gambol.inprocess_cpp import LinkedNode
    from gambol.node import Node
    from gambol.sim.multi import MultiWorld
    from gambol.sim.simnode import SimNode
    from gambol.sim.world import World

    meter = _Meter()
    undo = [
        _wrap(meter, mujoco, "mj_step", "mj_step"),
        _wrap(meter, World, "tick", "world"),
        _wrap(meter, MultiWorld, "tick", "world"),      # several characters (spar): their Worlds tick through it
        _wrap(meter, World, "state_message", "state_build"),
        _wrap(meter, World, "hash_state", "state_hash"),
        _wrap(meter, SimNode, "_apply_inbox", "apply"),
        _wrap(meter, Node, "_dispatch", lambda node, *_: f"ctl:{node.id}"),
        _wrap(meter, Bus, "_accept", "decode"),
        _wrap(meter, LinkedNode, "life", lambda node: f"cpp:{node.cfg['id']}"),
        _wrap(meter, LinkedNode, "_wait_and_deliver", "link"),
        _wrap(meter, LinkedNode, "_send", "link"),
    ]
    # only the ticks count: the meter runs from the sim's first tick to its last
    orig_tick = SimNode.tick

    def tick(node: SimNode) -> bool:
        meter.on = True
        more = orig_tick(node)
        if not more:
            meter.on = False
        return more

    SimNode.tick = tick  # type: ignore[method-assign]
    undo.append(lambda: setattr(SimNode, "tick", orig_tick))
    old_trace = greenlet.settrace(meter.switch)
    try:
        rep = inprocess.run(demo, overrides or [], seconds)
    finally:
        greenlet.settrace(old_trace)
        for u in reversed(undo):
            u()
    ticks = max(1, int(rep["ticks"]))
    out: dict[str, Any] = {"demo": demo, "ticks": ticks, "realtime_factor": round(rep["realtime_factor"], 2)}
    for c in _CLOCKS:
        acc = meter.acc[c]
        # a part seen in a callback of the sim itself (events) is the runtime's
        acc["runtime"] = acc.get("runtime", 0.0) + acc.pop("ctl:sim", 0.0)
        total = sum(acc.values())
        out[f"{c}_us_per_tick"] = {k: round(v / ticks * 1e6, 1) for k, v in sorted(acc.items(), key=lambda kv: -kv[1])}
        out[f"{c}_total_us_per_tick"] = round(total / ticks * 1e6, 1)
        out[f"{c}_share"] = {k: round(v / total, 3) for k, v in acc.items()} if total else {}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("demo")
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args(argv)
    print(json.dumps(measure(args.demo, args.seconds)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
