"""Input-device latency building block: SDL_JoystickSetVirtualButton -> Action out of
InputSource.poll, through SDL's event queue, GameController mapping, conditioning and mapping.

    python bench/input_device.py [--n 500] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from typing import Any

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, round(q * (len(s) - 1))))]


def bench_input_latency(n: int = 500, max_polls: int = 1000) -> dict[str, Any]:
    """Press and release button ``a`` of a virtual pad ``n`` times; for each press time the first
    ``select_pose`` action coming out of ``poll`` (busy polling, as the node's loop would at its
    top rate). Also times an idle poll (nothing changes) with the sdl backend."""
    from gambol.input import InputSource, VirtualPad

    pad = VirtualPad()
    src = InputSource(backends=("sdl",), raw_period=0)
    latencies: list[float] = []
    polls_needed: list[int] = []
    try:
        pad.attach()
        clock = time.perf_counter
        for _ in range(max_polls):
            if any(e["data"]["what"] == "connected" for e in src.poll(clock())[2]):
                break
        else:
            raise RuntimeError("virtual pad never connected")
        for _ in range(n):
            t0 = clock()
            pad.set_button("a", 1)
            for k in range(1, max_polls + 1):
                _, actions, _ = src.poll(clock())
                if any(a["name"] == "select_pose" for a in actions):
                    latencies.append(clock() - t0)
                    polls_needed.append(k)
                    break
            else:
                raise RuntimeError(f"no select_pose within {max_polls} polls of the press")
            pad.set_button("a", 0)
            for _ in range(max_polls):
                raw, _, _ = src.poll(clock())
                if raw and raw[0]["buttons"][0] == 0:
                    break
        idle_n = 20000
        t0 = clock()
        for _ in range(idle_n):
            src.poll(t0)
        idle_us = (clock() - t0) / idle_n * 1e6
    finally:
        src.close()
        pad.detach()
    ms = [x * 1e3 for x in latencies]
    return {"name": "input_device", "n": n, "p50_ms": round(_pct(ms, 0.5), 4), "p99_ms": round(_pct(ms, 0.99), 4),
            "max_ms": round(max(ms), 4), "mean_ms": round(statistics.fmean(ms), 4),
            "polls_per_press_max": max(polls_needed), "idle_poll_us": round(idle_us, 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    result = bench_input_latency(args.n)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
