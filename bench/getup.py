"""Benchmark: get up (from lying prone, supine, on the side, and after real falls) and protective falls, with the
whole reactive chain (balance -> fall -> get up -> balance), in the in-process lockstep Harness, seed 0.

Every number is measured from the simulation, tick by tick (100 Hz control, 500 Hz physics):

* standing: pelvis above 90 % of the standing height and nothing but the feet on the ground
  (gambol.reactive.metrics.standing); `standing_s` is the first such time, from the end of `lay_down` or from
  the push;
* help: the get-up's helper impulse by body (`assist_<body>_Ns`, `push_<body>_Ns`) and peak, as the controller
  sums the PhysicsCommand pushes it sends (GetUpController.help_s); `helper_Ns` is their sum;
* torque: the largest |actuator force| / the joint's torque limit (the sim clamps the PD actuators at their
  forcerange, character.yaml `torque`), sampled after every control tick, and the share of joint-ticks at the
  limit (ratio > 0.999);
* head: ticks in which the Head touches anything that is not the character (the ground), by the chain's
  stage, and the stage (and get-up phase) of the first such tick;
* falls: the first bodies after the feet to touch the ground, and whether a hand, forearm or shin (hands or
  knees) came before the head and the trunk.

* walks: walk3d felled by a push (400 N sideways either way, 500 N forward, each at three step phases): the
  time to standing after the push and whether the first get-up attempt stood.

Run: gambol bench getup [--json] [--quick]   (--quick: prone, supine, side, 4 of the 8 push directions and 3
of the 9 walk falls)
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from gambol.reactive.chain import ReactiveChain
from gambol.reactive.metrics import standing
from gambol.reactive.scenarios import DIRECTIONS, lay_down, push_spec
from gambol.reactive.stateview import StateView
from gambol.sim.harness import Harness
from gambol.sim.world import World

FEET = ("RightFoot", "LeftFoot")
PROTECTIVE = ("RightHand", "LeftHand", "RightForearm", "LeftForearm", "RightShin", "LeftShin")
PUSH_N = 500.0
PUSH_T = 2.0
LYING = ("prone", "supine", "side")


def _stage(chain: ReactiveChain) -> str:
    g = chain.stages.get("getup")
    if chain.stage == "getup" and g is not None and g.sequence:
        return f"getup:{g.sequence[g.phase].get('name', g.phase)}"
    return chain.stage


def trial(world: World, seconds: float, t0: float, params: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run the chain on `world` for `seconds` from now; times in the result are relative to `t0`."""
    chain = ReactiveChain(params or {})
    harness = Harness(world, [("reactive", chain)])
    character = frozenset(world.character_bodies)
    limit = np.asarray(world.joints.torque, dtype=float)
    act = world.joints.act_ids
    names = world.joint_names
    worst, worst_joint, saturated, samples = 0.0, "", 0, 0
    first_standing = None
    up = False
    head_ticks: dict[str, int] = {}
    head_first: tuple[float, str] | None = None
    first_contact: dict[str, float] = {}
    stages: list[tuple[float, str]] = []
    end = world.time + seconds - 1e-9
    while world.time < end:
        state = harness.tick()
        ratio = np.abs(world.data.actuator_force[act]) / limit
        i = int(np.argmax(ratio))
        if ratio[i] > worst:
            worst, worst_joint = float(ratio[i]), names[i]
        saturated += int(np.count_nonzero(ratio > 0.999))
        samples += len(ratio)
        view = StateView(state)
        t = round(float(state["time"]) - t0, 3)
        if not stages or stages[-1][1] != chain.stage:
            stages.append((t, chain.stage))
        touching = view.bodies_touching_ground(character)
        for body in touching:
            first_contact.setdefault(body, t)
        if "Head" in touching:
            head_ticks[chain.stage] = head_ticks.get(chain.stage, 0) + 1
            if head_first is None:
                head_first = (t, _stage(chain))
        up = standing(view, FEET, character, 0.9)
        if up and first_standing is None and (not stages or any(s == "getup" for _, s in stages)):
            first_standing = t
    getup = chain.stages["getup"]
    help_s = {k: round(v, 1) for k, v in getup.help_s.items()}
    helper = round(sum(v for k, v in getup.help_s.items() if k.endswith("_Ns")), 1)
    order = sorted((t, b) for b, t in first_contact.items() if b not in FEET)
    firsts = [b for _, b in order[:3]]
    head_t = first_contact.get("Head", float("inf"))
    trunk_t = min((first_contact.get(b, float("inf")) for b in ("Torso", "Pelvis", "Head")), default=float("inf"))
    prot_t = min((first_contact.get(b, float("inf")) for b in PROTECTIVE), default=float("inf"))
    return {"standing_s": first_standing, "standing_at_end": up, "stage_at_end": chain.stage,
            "sequence": getup.which, "attempts": getup.attempts, "helper_Ns": helper, "help": help_s,
            "torque_ratio_max": round(worst, 4), "torque_ratio_joint": worst_joint,
            "torque_saturated_share": round(saturated / max(1, samples), 5),
            "head_ticks": head_ticks, "head_first": head_first, "first_contacts": firsts,
            "hands_or_knees_first": prot_t < min(head_t, trunk_t) if firsts else None,
            "stages": stages}


def from_lying(how: str, seconds: float = 15.0, params: dict[str, Any] | None = None) -> dict[str, Any]:
    world = World("flat", seed=0)
    lay_down(world, how)
    return trial(world, seconds, world.time, params)


def after_push(direction: str, seconds: float = 17.0, params: dict[str, Any] | None = None) -> dict[str, Any]:
    """The push at PUSH_T; the run lasts `seconds` from t = 0 (17: 15 s after the push)."""
    world = World("flat", seed=0, pushes=[push_spec(direction, PUSH_N, t=PUSH_T)])
    out = trial(world, seconds, PUSH_T, params)
    out["fell"] = world.measurements()["falls"] > 0
    return out


# a walk felled by a push (tests/test_reactive_getup.py's walk cases): 400 N sideways either way and 500 N
# forward, 0.2 s on the torso, each at 8.0, 8.25 and 8.5 s (three phases of the step cycle)
WALK_PUSHES = [(name, force, t) for name, force in (("+y", [0.0, 400.0, 0.0]), ("-y", [0.0, -400.0, 0.0]),
                                                    ("+x", [500.0, 0.0, 0.0])) for t in (8.0, 8.25, 8.5)]


def after_walk_fall(force: list[float], t_push: float, seconds: float = 17.0,
                    params: dict[str, Any] | None = None) -> dict[str, Any]:
    """walk3d selected (the chain idle under it, as the director leaves it), a push at `t_push`; the run lasts
    `seconds` after the push. standing_s from the push; `attempts`: the get-up's attempts (1 = first)."""
    from gambol.sequence import Catalog, Sequencer, load_book

    world = World("flat", seed=0, pushes=[{"t": t_push, "body": "Torso", "force": list(force), "duration": 0.2}])
    catalog = Catalog.from_world(world)
    walk = Sequencer(load_book(["walk3d"], catalog), catalog, sequence="walk3d")
    chain = ReactiveChain({"activation": "interactive", **(params or {})})
    harness = Harness(world, [("sequencer", walk), ("reactive", chain)])
    character = frozenset(world.character_bodies)
    first = None
    k = 0
    while world.time < t_push + seconds - 1e-9:
        if k == 50:     # what the director sends when pad x selects the walk
            chain.on_command({"op": "select", "name": "idle", "source": "director"}, harness.controllers[1][2])
        k += 1
        view = StateView(harness.tick())
        if first is None and world.time > t_push and chain.stage in ("getup", "balance") \
                and chain.stages["getup"].attempts and standing(view, FEET, character, 0.9):
            first = round(world.time - t_push, 3)
    getup = chain.stages["getup"]
    return {"standing_s": first, "stage_at_end": chain.stage, "sequence": getup.which, "attempts": getup.attempts,
            "falls": world.measurements()["falls"],
            "helper_Ns": round(sum(v for k_, v in getup.help_s.items() if k_.endswith("_Ns")), 1)}


def run(quick: bool = False, progress: bool = False) -> dict[str, Any]:
    t_wall = time.perf_counter()
    dirs = ["+x", "+y", "-x", "-x-y"] if quick else list(DIRECTIONS)
    lying = {}
    for how in LYING:
        lying[how] = from_lying(how)
        if progress:
            print(f"# lying {how}: {lying[how]['standing_s']} s, helper {lying[how]['helper_Ns']} N s", flush=True)
    pushes = {}
    for d in dirs:
        pushes[d] = after_push(d)
        if progress:
            r = pushes[d]
            print(f"# push {d}: standing {r['standing_s']} s, head ticks {r['head_ticks']} {r['head_first']}",
                  flush=True)
    walks = {}
    for name, force, t in (WALK_PUSHES[::3] if quick else WALK_PUSHES):
        key = f"{name}@{t:g}"
        walks[key] = after_walk_fall(force, t)
        if progress:
            print(f"# walk {key}: standing {walks[key]['standing_s']} s, attempts {walks[key]['attempts']}", flush=True)
    everything = list(lying.values()) + list(pushes.values())
    return {
        "lying": lying, "pushes": pushes, "push_N": PUSH_N, "push_t": PUSH_T,
        "all_standing_within_15_s": all(r["standing_s"] is not None and r["standing_s"] < 15.0 for r in everything),
        "max_helper_Ns": max(r["helper_Ns"] for r in everything),
        "torque_ratio_max": max(r["torque_ratio_max"] for r in everything),
        "falls_with_head_contact": sorted(d for d, r in pushes.items() if r["head_ticks"]),
        "falls_with_head_contact_before_getup": sorted(
            d for d, r in pushes.items() if set(r["head_ticks"]) - {"getup"}),
        "walks": walks, "walk_falls_up_first_attempt": sum(1 for r in walks.values() if r["standing_s"] is not None
                                                            and r["attempts"] == 1 and r["stage_at_end"] == "balance"),
        "walk_falls": len(walks),
        "wall_s": round(time.perf_counter() - t_wall, 1), "quick": quick,
    }
