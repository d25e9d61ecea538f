"""Benchmark: cost of one physics step inside gambol.sim.World versus a bare mujoco.mj_step.

step_us is World.tick() time divided by its substeps (so the per-tick work - layer arbitration, limit
springs, stability check, events - is included), measured while a controller streams new targets for
every joint every tick (the worst regular case: arbitration runs each tick). bare_step_us is mj_step in a
Python loop on a copy of the same state. Also reported: the idle case (holding a pose) and state() cost.

Run: python bench/sim_step.py [--seconds S] [--scene flat]   (prints one JSON object)
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from gambol.sim.world import World


def _bare_step_us(world: World, steps: int) -> float:
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[:] = world.data.qpos
    d.qvel[:] = world.data.qvel
    d.ctrl[:] = world.data.ctrl
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / steps * 1e6


def measure_step_ratio(seconds: float = 2.0, scene: str = "flat", repeats: int = 3) -> dict:
    """Simulated `seconds` per measurement, best of `repeats` (the machine is shared)."""
    world = World(scene)
    for _ in range(50):
        world.tick()
    ticks = max(1, int(round(seconds / world.control_dt)))
    steps = ticks * world.substeps
    names = world.joint_names
    base = world.poses.get("Stand")
    q0 = dict(zip(base.joints, base.q_rad, strict=True))
    qstand = np.array([q0.get(n, 0.0) for n in names])

    def run_stream() -> float:
        t0 = time.perf_counter()
        for k in range(ticks):
            wiggle = 0.01 * np.sin(0.05 * (world.tick_count + k))
            world.set_targets("reactive", names, qstand + wiggle, expiry=0.1)
            world.tick()
        return (time.perf_counter() - t0) / steps * 1e6

    def run_hold() -> float:
        t0 = time.perf_counter()
        for _ in range(ticks):
            world.tick()
        return (time.perf_counter() - t0) / steps * 1e6

    def run_state() -> float:
        n = 2000
        t0 = time.perf_counter()
        for _ in range(n):
            world.state()
        return (time.perf_counter() - t0) / n * 1e6

    best = {"bare": np.inf, "stream": np.inf, "hold": np.inf, "state": np.inf}
    for _ in range(repeats):
        best["bare"] = min(best["bare"], _bare_step_us(world, steps))
        best["stream"] = min(best["stream"], run_stream())
        best["hold"] = min(best["hold"], run_hold())
        best["state"] = min(best["state"], run_state())
    return {
        "scene": scene,
        "bare_step_us": round(best["bare"], 2),
        "step_us": round(best["stream"], 2),
        "step_ratio": round(best["stream"] / best["bare"], 3),
        "hold_step_us": round(best["hold"], 2),
        "hold_step_ratio": round(best["hold"] / best["bare"], 3),
        "state_us": round(best["state"], 2),
        "substeps_per_tick": world.substeps,
        "contacts": int(world.data.ncon),
        "simulated_seconds": ticks * world.control_dt,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per measurement")
    parser.add_argument("--scene", default="flat")
    args = parser.parse_args(argv)
    print(json.dumps(measure_step_ratio(args.seconds, args.scene)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
