"""Measure the largest 0.2 s torso push, forward (+x) and backward (-x), that the humanoid survives standing in
`Stand` on PD alone (no balance controller, no modifiers). "Survives" = no `fall` event (pelvis below 60 % of
its standing height) within `watch` seconds after the push starts. Bisection to `resolution` newtons.

Run: python bench/sim_push.py [--resolution 5] [--duration 0.2]   (prints one JSON object)
"""

from __future__ import annotations

import argparse
import json

from gambol.sim.world import World


def survives(force_x: float, duration: float = 0.2, start: float = 0.5, watch: float = 3.0,
             body: str = "Torso") -> bool:
    w = World("flat", pushes=[{"t": start, "body": body, "force": [force_x, 0.0, 0.0], "duration": duration}])
    w.set_pose("keyframe", "Stand")
    for _ in range(int(round((start + watch) / w.control_dt))):
        w.tick()
        if w.halted:
            return False
    return not any(e["event"] == "fall" for e in w.drain_events())


def largest_survived(sign: float, duration: float, resolution: float, hi: float = 2000.0) -> float:
    lo = 0.0
    if survives(sign * hi, duration):
        return hi
    while hi - lo > resolution:
        mid = 0.5 * (lo + hi)
        if survives(sign * mid, duration):
            lo = mid
        else:
            hi = mid
    return lo


def measure_push_limits(duration: float = 0.2, resolution: float = 5.0) -> dict:
    fwd = largest_survived(+1.0, duration, resolution)
    back = largest_survived(-1.0, duration, resolution)
    return {"duration_s": duration, "resolution_N": resolution, "max_forward_push_N": round(fwd, 1),
            "max_backward_push_N": round(back, 1),
            "impulse_forward_Ns": round(fwd * duration, 1), "impulse_backward_Ns": round(back * duration, 1)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=0.2)
    parser.add_argument("--resolution", type=float, default=5.0)
    args = parser.parse_args(argv)
    print(json.dumps(measure_push_limits(args.duration, args.resolution)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
