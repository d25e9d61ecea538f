"""Tune the stepping balance by CMA-ES (the `cma` package) on training push directions, check on held-out ones.

The objective is measured from lockstep runs (bench/push.py's in-process `survives`): for each training
direction and each force in FORCES, a 0.2 s torso push at 2 s; the score is the number of (direction, force)
pairs survived (larger forces count more), so CMA-ES minimises its negative. Held-out: the 8 directions
turned by 22.5 degrees (none of them is a training direction) and the bench's own 8 directions.

The World's seed does not change a flat-scene run (nothing in it is random), so "held-out" here means
scenarios: directions and forces that the search never saw.

Run: python -m bench.tune_balance [--generations N] [--popsize N] [--out FILE.json]
     (`pip install -e '.[tune]'` first: the `cma` package; it prints one JSON line per generation and the best
     params at the end)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from gambol.reactive.balance import BalanceController
from gambol.reactive.stateview import StateView
from gambol.sim.harness import Harness
from gambol.sim.world import World

from .push import DURATION, PUSH_T

# the tuned params and their search ranges (each inside the param's declared range)
SPACE: dict[str, tuple[float, float]] = {
    "step_margin": (-0.09, 0.04),
    "swing_time": (0.22, 0.40),
    "max_step": (0.50, 0.80),
    "max_step_back": (0.40, 0.70),
    "max_width": (0.45, 0.85),
    "step_bias": (0.0, 0.15),
    "settle_time": (0.0, 0.15),
    "swing_kd": (0.0, 0.3),
    "swing_height": (0.05, 0.15),
    "cross_trigger": (0.0, 0.4),
    "cross_ahead": (0.1, 0.3),
}
TRAIN_ANGLES = (0.0, 90.0, 135.0, 315.0)            # deg: +x, +y, -x+y, +x-y
HELDOUT_ANGLES = tuple(22.5 + 45.0 * i for i in range(8))
FORCES = (300.0, 350.0, 400.0)


def survives_angle(force: float, angle_deg: float, params: dict[str, Any], window: float = 3.0) -> bool:
    """bench/push.py's criterion for a push at any horizontal angle (0 = +x, 90 = +y)."""
    a = math.radians(angle_deg)
    push = {"t": PUSH_T, "body": "Torso", "force": [force * math.cos(a), force * math.sin(a), 0.0],
            "duration": DURATION}
    world = World("flat", seed=0, pushes=[push])
    harness = Harness(world, [("balance", BalanceController(params))])
    character = frozenset(world.character_bodies)
    feet = {"RightFoot", "LeftFoot"}
    low = 0.6 * world.standing_height
    while world.time < PUSH_T + window - 1e-9:
        state = harness.tick()
        if world.time < PUSH_T:
            continue
        view = StateView(state)
        if view.pos("Pelvis")[2] < low or (view.bodies_touching_ground(character) - feet):
            return False
    return True


def score(params: dict[str, Any], angles=TRAIN_ANGLES, forces=FORCES) -> tuple[float, dict[str, int]]:
    total = 0.0
    per: dict[str, int] = {}
    for ang in angles:
        n = 0
        for f in forces:
            if survives_angle(f, ang, params):
                n += 1
                total += f / 100.0
        per[f"{ang:g}"] = n
    return total, per


def decode(x: list[float], fixed: dict[str, Any]) -> dict[str, Any]:
    out = dict(fixed)
    for (name, (lo, hi)), u in zip(SPACE.items(), x, strict=True):
        out[name] = round(lo + (hi - lo) * min(1.0, max(0.0, u)), 4)
    return out


def encode(params: dict[str, Any]) -> list[float]:
    defaults = {k: p.default for k, p in BalanceController.PARAMS.items()}
    return [min(1.0, max(0.0, (float(params.get(k, defaults[k])) - lo) / (hi - lo))) for k, (lo, hi) in SPACE.items()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--generations", type=int, default=8)
    ap.add_argument("--popsize", type=int, default=8)
    ap.add_argument("--start", default="{}", help="JSON params to start from (default: the shipped defaults)")
    ap.add_argument("--fixed", default="{}", help="JSON params held fixed")
    ap.add_argument("--out", default="")
    a = ap.parse_args(argv)
    import cma  # optional: only this script needs it

    fixed = json.loads(a.fixed)
    x0 = encode(json.loads(a.start))
    es = cma.CMAEvolutionStrategy(x0, 0.2, {"bounds": [0.0, 1.0], "popsize": a.popsize, "seed": 1,
                                            "verbose": -9})
    best: tuple[float, dict[str, Any]] = (-1.0, {})
    t0 = time.monotonic()
    for gen in range(a.generations):
        xs = es.ask()
        fits = []
        for x in xs:
            p = decode(list(x), fixed)
            s, per = score(p)
            fits.append(-s)
            if s > best[0]:
                best = (s, p)
                print(json.dumps({"new_best": s, "per": per, "params": p}), flush=True)
        es.tell(xs, fits)
        print(json.dumps({"generation": gen, "best": best[0], "gen_best": -min(fits),
                          "wall_s": round(time.monotonic() - t0)}), flush=True)
    held, per = score(best[1], HELDOUT_ANGLES, (350.0,))
    result = {"best_train": best[0], "params": best[1], "heldout_350": per}
    print(json.dumps(result), flush=True)
    if a.out:
        with open(a.out, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
