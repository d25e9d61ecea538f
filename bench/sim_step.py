"""Benchmark: cost of one physics step inside gambol.sim.World versus a bare mujoco.mj_step.

step_us is World.tick() time divided by its substeps (so the per-tick work - layer arbitration, limit
springs, stability check, events - is included), measured while a controller streams new targets for
every joint every tick (the worst regular case: arbitration runs each tick). bare_step_us is mj_step in a
Python loop on a copy of the same state (warm start included); the two run in alternating blocks of ticks.
Also reported: the idle case (holding a pose), the ratio against mj_step(m, d, nstep) (one call per tick),
the same ratios in CPU time of this thread, state() cost, and which path did the tick's bookkeeping
(`tick_path`: "c" with gambol/sim/_simtick.c built, "python" without it or with GAMBOL_PY_TICK=1).

Run: python bench/sim_step.py [--seconds S] [--scene flat]   (prints one JSON object)
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import mujoco
import numpy as np

from gambol.sim.world import World


def _bare_copy(world: World) -> mujoco.MjData:
    """A second MjData in exactly the world's state (warm-start included), for the bare baseline."""
    return copy.copy(world.data)


def measure_step_ratio(seconds: float = 2.0, scene: str = "flat", repeats: int = 3, block_ticks: int = 10) -> dict:
    """Simulated `seconds` per measurement, best of `repeats` (the machine is shared).

    The bare baseline and the World run in alternating blocks of `block_ticks` ticks, so a burst of load
    from other processes hits both alike; both clocks are reported (wall: the definition; CPU time of this
    thread: the same ratio without the time other processes took).
    """
    world = World(scene)
    for _ in range(50):
        world.tick()
    ticks = max(block_ticks, int(round(seconds / world.control_dt)) // block_ticks * block_ticks)
    steps = ticks * world.substeps
    names = world.joint_names
    base = world.poses.get("Stand")
    q0 = dict(zip(base.joints, base.q_rad, strict=True))
    qstand = np.array([q0.get(n, 0.0) for n in names])
    m = world.model
    block_steps = block_ticks * world.substeps
    clocks = {"wall": time.perf_counter, "cpu": time.thread_time}

    def bare_block(d: mujoco.MjData, out: dict) -> None:
        t = {k: c() for k, c in clocks.items()}
        for _ in range(block_steps):
            mujoco.mj_step(m, d)
        for k, c in clocks.items():
            out[k] += c() - t[k]

    def bare_nstep_block(d: mujoco.MjData, out: dict) -> None:
        t = {k: c() for k, c in clocks.items()}
        for _ in range(block_ticks):
            mujoco.mj_step(m, d, world.substeps)
        for k, c in clocks.items():
            out[k] += c() - t[k]

    # the streamed targets, made before the clocks start: computing them is the controller's work, not the sim's
    # (0.8 us a tick of numpy, 0.7 % of the ratio); the same values as a controller computing them each tick
    first = world.tick_count
    targets = [qstand + 0.01 * np.sin(0.05 * k) for k in range(first, first + 2 * repeats * ticks + 1)]

    def world_block(stream: bool, out: dict) -> None:
        t = {k: c() for k, c in clocks.items()}
        for _ in range(block_ticks):
            if stream:
                world.set_targets("reactive", names, targets[world.tick_count - first], expiry=0.1)
            world.tick()
        for k, c in clocks.items():
            out[k] += c() - t[k]

    def run_state() -> float:
        n = 2000
        t0 = time.perf_counter()
        for _ in range(n):
            world.state()
        return (time.perf_counter() - t0) / n * 1e6

    names_ = ("bare", "bare_nstep", "stream", "hold")
    best = {k: {c: np.inf for c in clocks} for k in names_}
    best_state = np.inf
    for _ in range(repeats):
        acc = {k: dict.fromkeys(clocks, 0.0) for k in names_}
        d = _bare_copy(world)
        for _ in range(ticks // block_ticks):
            bare_block(d, acc["bare"])
            world_block(True, acc["stream"])
        d = _bare_copy(world)
        for _ in range(ticks // block_ticks):
            bare_nstep_block(d, acc["bare_nstep"])
            world_block(False, acc["hold"])
        for k in names_:
            for c in clocks:
                best[k][c] = min(best[k][c], acc[k][c] / steps * 1e6)
        best_state = min(best_state, run_state())
    wall, cpu = ({k: best[k][c] for k in names_} for c in ("wall", "cpu"))
    return {
        "scene": scene,
        "bare_step_us": round(wall["bare"], 2),
        "step_us": round(wall["stream"], 2),
        "step_ratio": round(wall["stream"] / wall["bare"], 3),
        "hold_step_us": round(wall["hold"], 2),
        "hold_step_ratio": round(wall["hold"] / wall["bare"], 3),
        "bare_nstep_step_us": round(wall["bare_nstep"], 2),
        "step_ratio_vs_nstep": round(wall["stream"] / wall["bare_nstep"], 3),
        "cpu": {"bare_step_us": round(cpu["bare"], 2), "step_us": round(cpu["stream"], 2),
                "step_ratio": round(cpu["stream"] / cpu["bare"], 3),
                "hold_step_ratio": round(cpu["hold"] / cpu["bare"], 3),
                "step_ratio_vs_nstep": round(cpu["stream"] / cpu["bare_nstep"], 3)},
        "state_us": round(best_state, 2),
        "substeps_per_tick": world.substeps,
        "tick_path": world.tick_path,       # "c": the tick's bookkeeping in gambol/sim/_simtick.c; else "python"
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
