"""Benchmark: what the physics modifiers cost while none is on (idle), beside bare `mj_step` in the same run.

On a World("flat") standing, with no modifier active (tests/test_modifiers_api.py checks by structure that
World.tick then calls neither hook and steps a tick's substeps in one mj_step call); measured here in
alternating blocks, so a burst of load from other processes hits all alike, best of the rounds, both clocks
(wall, and CPU time of this thread):

- ``bare_step_us``: mj_step(m, d) in a Python loop on a copy of the world's MjData (warm start included);
- ``hooked_step_us``: the same loop with the idle ``before_substep()`` / ``after_substep()`` around each step
  (what a substep-by-substep path pays for them), and ``hooks_ns_per_substep`` the two hooks alone;
  ``hooks_fraction`` = hooks / bare step (the old test's bounds: under 1 us a substep and 5 % of mj_step,
  ``within_targets``);
- ``world_idle_step_us``: World.tick() per substep with the modifiers idle, beside ``bare_nstep_step_us``,
  mj_step(m, d, substeps) once a tick: ``world_idle_ratio``.

Run: gambol bench modifiers [--json] [--quick]   (or python -m gambol.benches.modifiers)   prints one JSON object
"""

from __future__ import annotations

import copy
import json
import sys
import time
from typing import Any

import mujoco
from gambol.benches._baseline import interleave, ratio

CLOCKS = {"wall": time.perf_counter, "cpu": time.thread_time}


def _timed(fn: Any) -> Any:
    def block() -> dict[str, float]:
        t = {k: c() for k, c in CLOCKS.items()}
        fn()
        return {k: c() - t[k] for k, c in CLOCKS.items()}
    return block


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    from gambol.sim.world import World

    world = World("flat")
    for _ in range(50):
        world.tick()
    mods = world.modifiers
    idle = mods.substep_hooks_idle()
    m, sub = world.model, world.substeps
    d = copy.copy(world.data)
    before, after = mods.before_substep, mods.after_substep
    ticks = 40 if quick else 200
    n = ticks * sub
    rounds = 3 if quick else 15
    step = mujoco.mj_step

    def bare() -> None:
        for _ in range(n):
            step(m, d)

    def hooked() -> None:
        for _ in range(n):
            before()
            step(m, d)
            after()

    def hooks_only() -> None:
        for _ in range(n):
            before()
            after()

    def bare_nstep() -> None:
        for _ in range(ticks):
            step(m, d, sub)

    def world_idle() -> None:
        for _ in range(ticks):
            world.tick()

    blocks = {"bare": bare, "hooked": hooked, "hooks": hooks_only, "bare_nstep": bare_nstep, "world": world_idle}
    got = interleave({k: _timed(fn) for k, fn in blocks.items()}, rounds)
    per = {clock: {k: min(r[clock] for r in got[k]) / n for k in blocks} for clock in CLOCKS}

    def figures(p: dict[str, float]) -> dict[str, Any]:
        return {"bare_step_us": round(p["bare"] * 1e6, 3), "hooked_step_us": round(p["hooked"] * 1e6, 3),
                "hooked_ratio": round(ratio(p["hooked"], p["bare"]) or 0.0, 4),
                "hooks_ns_per_substep": round(p["hooks"] * 1e9, 1),
                "hooks_fraction": round(ratio(p["hooks"], p["bare"]) or 0.0, 5),
                "bare_nstep_step_us": round(p["bare_nstep"] * 1e6, 3),
                "world_idle_step_us": round(p["world"] * 1e6, 3),
                "world_idle_ratio": round(ratio(p["world"], p["bare_nstep"]) or 0.0, 4)}

    cpu = figures(per["cpu"])
    out = {"benchmark": "modifiers", "quick": quick, "scene": "flat", "substeps": sub, "steps_per_block": n,
           "rounds": rounds, "hooks_idle": idle, **cpu, "wall": figures(per["wall"]),
           "within_targets": cpu["hooks_ns_per_substep"] < 1000.0 and cpu["hooks_fraction"] < 0.05,
           "baseline": "bare mj_step of the same model on a copy of the world's data, interleaved block by block "
                       "with the hooked loop, the hooks alone and World.tick; best of the rounds, CPU time of "
                       "this thread (wall in 'wall')"}
    if progress:
        print(f"mj_step {cpu['bare_step_us']} us, with idle hooks {cpu['hooked_step_us']} us, hooks alone "
              f"{cpu['hooks_ns_per_substep']} ns a substep ({100 * cpu['hooks_fraction']:.2f} %); idle World.tick "
              f"{cpu['world_idle_ratio']}x mj_step(m, d, {sub})", file=sys.stderr)
    return out


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv, progress="--json" not in sys.argv)))
