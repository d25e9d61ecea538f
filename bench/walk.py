"""Benchmark: how far the walks go and which pushes they survive (walk2d in planar mode, walk3d in 3D).

For each walk: the distance and sideways offset after `seconds` unpushed, then 0.2 s torso pushes at several
phases of the gait (push times spread over a stride) in four directions (forward, back, left, right; walk2d is
planar, so only forward and back) at each force. Survived = no `fall` (pelvis below 60 % of standing) within
`window` s after the push. Every trial is an in-process lockstep run (gambol.sim.harness, the same command
application as the sim node), seed 0.

speed (issue 20): per walk, the trials' wall time per simulated second (`walks.NAME.speed.wall_per_sim_s`)
against bare mj_step of the same scene (`bare_wall_per_sim_s`, a 0.5 s block after every trial,
bench/_baseline.py), and `ratio` = the first / the second.

Run: gambol bench walk [--json] [--quick]   (prints one JSON object)
"""

from __future__ import annotations

import sys
import time
from contextlib import nullcontext
from typing import Any

from gambol.benches._baseline import PhysicsMeter

from gambol.sequence import Catalog, Sequencer, load_book
from gambol.sim.harness import Harness
from gambol.sim.world import World

WALKS = {"walk2d": ("walk2d", "walk"), "walk3d": ("walk3d", "walk3d")}   # name -> (sequence file, sequence)
DIRECTIONS = {"forward": (1.0, 0.0), "back": (-1.0, 0.0), "left": (0.0, 1.0), "right": (0.0, -1.0)}


def trial(walk: str, seconds: float, push: dict[str, Any] | None = None,
          meter: PhysicsMeter | None = None) -> dict[str, Any]:
    """One run: fell (and when), where the pelvis ended. ``meter`` times its ticks against bare physics."""
    file, sequence = WALKS[walk]
    world = World("flat", seed=0, pushes=[push] if push else [])
    catalog = Catalog.from_world(world)
    harness = Harness(world, [("sequencer", Sequencer(load_book([file], catalog), catalog, sequence=sequence))])
    pelvis = world.body_id("Pelvis")
    fell = False
    with meter.block(world) if meter is not None else nullcontext():
        while world.time < seconds - 1e-9:
            harness.tick()
            if world.measurements()["falls"]:
                fell = True
                break
    if fell:
        return {"fell": True, "t": round(world.time, 3)}
    x, y = (float(v) for v in world.data.xpos[pelvis, :2])
    return {"fell": False, "x": round(x, 3), "y": round(y, 3)}


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    seconds, window = (12.0, 4.0) if quick else (30.0, 6.0)
    phases = (10.0, 10.5) if quick else (9.5, 10.0, 10.5, 11.0, 11.5, 12.0, 20.0)
    forces = (100.0,) if quick else (60.0, 100.0, 150.0, 200.0)
    t0 = time.monotonic()
    out: dict[str, Any] = {"benchmark": "walk", "quick": quick, "seed": 0, "push_body": "Torso",
                           "push_duration_s": 0.2, "phases_s": list(phases), "window_s": window, "walks": {}}
    for walk in WALKS:
        if progress:
            print(f"{walk}: {seconds:.0f} s unpushed ...", file=sys.stderr, flush=True)
        meter = PhysicsMeter()  # wall time per simulated second of this walk's trials vs bare mj_step
        base = trial(walk, seconds, meter=meter)
        entry: dict[str, Any] = {"unpushed": {"seconds": seconds, **base}, "survived": {}}
        directions = ("forward", "back") if walk == "walk2d" else tuple(DIRECTIONS)
        for direction in directions:
            dx, dy = DIRECTIONS[direction]
            for force in forces:
                if progress:
                    print(f"{walk}: {force:.0f} N {direction} at {len(phases)} phases ...", file=sys.stderr, flush=True)
                ok = sum(not trial(walk, t + window, {"t": t, "body": "Torso", "force": [force * dx, force * dy, 0.0],
                                                      "duration": 0.2}, meter)["fell"] for t in phases)
                entry["survived"].setdefault(direction, {})[f"{force:.0f}"] = f"{ok}/{len(phases)}"
        entry["speed"] = meter.report()
        out["walks"][walk] = entry
    out["wall_s"] = round(time.monotonic() - t0, 1)
    return out
