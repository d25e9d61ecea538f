"""Benchmark: the largest 0.2 s torso push a character survives, PD alone vs the balance controller, for any
character whose file maps the roles (gambol.sim.roles) - e.g. dm_control's humanoid (`dm_humanoid`).

Everything goes through roles: the push is on the `torso` role, the fall test watches the `pelvis` role and
the `*_foot` roles, the balance controller finds its joints by role. Each trial is an in-process lockstep run
(gambol.sim.harness.Harness, the sim node's command application), so it is deterministic. Survived = for
`window` s after the push starts the pelvis stays above 60 % of its standing height and nothing but the feet
touches the ground. The search is bench/push.py's: scan up in `step` N until the first failure, bisect that
interval down to `resolution` N.

Run: python bench/push_roles.py [--character dm_humanoid] [--directions +x,-x,+y,-y] [--quick] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from gambol.benches.push import largest_survived  # the same scan-then-bisect search

from gambol.reactive.balance import BalanceController
from gambol.reactive.scenarios import DIRECTIONS, push_spec
from gambol.reactive.stateview import StateView
from gambol.sim.harness import Harness
from gambol.sim.roles import roles_of
from gambol.sim.world import World

PUSH_T = 2.0          # s: the push starts after the stance has settled
DURATION = 0.2        # s
FOUR = ("+x", "-x", "+y", "-y")


def survives(character: str, force: float, direction: str, mode: str, window: float = 3.0,
             params: dict[str, Any] | None = None) -> bool:
    """One lockstep trial: mode `off` (PD on the held stand pose) or `balance`."""
    torso = roles_of(character).body("torso")
    world = World("flat", character, pushes=[push_spec(direction, force, t=PUSH_T, duration=DURATION, body=torso)])
    controllers = []
    if mode == "balance":
        controllers.append(("balance", BalanceController({"character": character, **(params or {})})))
    harness = Harness(world, controllers)
    roles = world.roles
    pelvis = roles.body("pelvis")
    feet = set(roles.side_bodies("foot").values())
    character_bodies = frozenset(world.character_bodies)
    low = None
    while world.time < PUSH_T + window - 1e-9:
        state = harness.tick()
        view = StateView(state)
        if low is None:
            low = 0.6 * float(view.pos(pelvis)[2])
        if world.time < PUSH_T:
            continue
        if view.pos(pelvis)[2] < low or (view.bodies_touching_ground(character_bodies) - feet):
            return False
    return True


def run(character: str = "dm_humanoid", directions: tuple[str, ...] = FOUR, quick: bool = False,
        progress: bool = True, params: dict[str, Any] | None = None) -> dict[str, Any]:
    step, resolution, limit = (40.0, 10.0, 400.0) if quick else (20.0, 5.0, 600.0)
    t0 = time.monotonic()
    out: dict[str, Any] = {"benchmark": "push_roles", "character": character, "push_duration_s": DURATION,
                           "body": "torso role", "window_s": 3.0,
                           "search": {"step_N": step, "resolution_N": resolution, "limit_N": limit},
                           "survived_n": {}}
    for mode in ("off", "balance"):
        row = {}
        for d in directions:
            if d not in DIRECTIONS:
                raise SystemExit(f"unknown direction {d!r} (directions: {', '.join(DIRECTIONS)})")

            def trial(f, d=d, mode=mode):
                return survives(character, f, d, mode, params=params)
            row[d] = largest_survived(trial, step, resolution, limit)
            if progress:
                print(f"push {character} {mode:7s} {d:3s} {row[d]:6.1f} N ({time.monotonic() - t0:.0f} s)",
                      file=sys.stderr)
        out["survived_n"][mode] = row
    out["balance_better_everywhere"] = all(out["survived_n"]["balance"][d] > out["survived_n"]["off"][d]
                                           for d in directions)
    out["wall_s"] = round(time.monotonic() - t0, 1)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--character", default="dm_humanoid")
    ap.add_argument("--directions", default=",".join(FOUR))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true", help="only the JSON line (no progress)")
    ap.add_argument("--set", action="append", default=[], metavar="PARAM=VALUE",
                    help="balance param (JSON value), e.g. ankle_kp=2.0")
    args = ap.parse_args(argv)
    params = {k: json.loads(v) for k, v in (s.split("=", 1) for s in args.set)}
    print(json.dumps(run(args.character, tuple(args.directions.split(",")), args.quick, not args.json, params)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
