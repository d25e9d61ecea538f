"""`gambol bench scale`: several characters in one world (docs/multi.md): graph cost per character vs physics.

For 1, 2 and 4 characters (humanoids 2 m apart, each standing with its own balance node bound to it), a
lockstep graph (the sim and N `balance` nodes) runs `seconds` of simulated time; its real-time factor and wall
time per control tick (`tick_us`, the sim's ticking time over its ticks) are set beside bare `mj_step` of the
same scene (the same compiled model, the characters held in their stand pose by the PD actuators, one control
tick = physics_rate / control_rate steps in one call: `bare_tick_us`), measured in the same run right before
each graph run, interleaved 1, 2, 4, 1, 2, 4, ... `ratio_to_bare` = tick_us / bare_tick_us (the median of the
repetitions). The issue's target: ratio at 4 within 1.3x of the ratio at 1 (`ratio_4_over_1`).

Run: gambol bench scale [--json] [--quick]
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

COUNTS = (1, 2, 4)
IDS = ("red", "blue", "green", "gold", "cyan", "pink", "grey", "plum")
SPACING_M = 2.0


def characters(n: int) -> list[dict[str, Any]]:
    """n humanoids on a line, 2 m apart (no contact between them), all facing +x."""
    return [{"id": IDS[i], "pos": [0.0, SPACING_M * i], "heading_deg": 0} for i in range(n)]


def launch_text(n: int, seconds: float) -> str:
    lines = [f"name: scale{n}", f"duration: {seconds}", "nodes:", "  - id: sim", "    node: sim", "    params:",
             "      scene: flat", "      initial_pose: Stand", "      characters:"]
    lines += [f"        - {{id: {c['id']}, pos: [{c['pos'][0]}, {c['pos'][1]}], heading_deg: 0}}"
              for c in characters(n)]
    for c in characters(n):
        lines += [f"  - id: {c['id']}_balance", "    node: balance", f"    character: {c['id']}"]
    return "\n".join(lines) + "\n"


def bare_tick_us(n: int, ticks: int = 300) -> float:
    """Bare mj_step of the n-character scene, one control tick (5 steps) per call, standing on PD."""
    import mujoco

    from gambol.sim.multi import MultiWorld

    mw = MultiWorld("flat", characters(n), initial_pose="Stand")
    m, d, k = mw.model, mw.data, mw.substeps
    mujoco.mj_step(m, d, k)    # warm
    t0 = time.perf_counter()
    for _ in range(ticks):
        mujoco.mj_step(m, d, k)
    return (time.perf_counter() - t0) / ticks * 1e6


def graph_run(n: int, seconds: float) -> dict[str, Any]:
    from gambol import launchfile, supervisor

    with tempfile.TemporaryDirectory(prefix="gbsc", dir="/tmp") as d:
        path = Path(d) / f"scale{n}.yaml"
        path.write_text(launch_text(n, seconds))
        graph = launchfile.load(path, {}, lockstep=True)
        run_dir = Path(d) / "run"
        run_dir.mkdir()
        rc, rep = supervisor.run_graph(graph, run_dir, headless=True, duration=seconds, quiet=True,
                                       echo_logs=False)
    if rc != 0:
        raise RuntimeError(f"scale graph with {n} characters failed (rc {rc}): {rep.get('nodes')}")
    ticks = int(rep.get("ticks") or 0)
    wall = float(rep["sim_time"]) / float(rep["realtime_factor"]) if rep.get("realtime_factor") else 0.0
    falls = {c: v.get("falls") for c, v in (rep["measurements"].get("characters") or {}).items()}
    return {"rtf": float(rep["realtime_factor"]), "tick_us": wall / max(1, ticks) * 1e6, "ticks": ticks,
            "falls": falls, "stalls": rep["measurements"].get("lockstep_stalls", 0)}


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    seconds, reps = (2.0, 1) if quick else (5.0, 3)
    samples: dict[int, list[dict[str, Any]]] = {n: [] for n in COUNTS}
    t0 = time.monotonic()
    for r in range(reps):
        for n in COUNTS:          # interleaved: the machine's speed moves minute to minute
            if progress:
                print(f"scale: {n} character(s), run {r + 1}/{reps} ...", file=sys.stderr, flush=True)
            bare = bare_tick_us(n)
            g = graph_run(n, seconds)
            samples[n].append({**g, "bare_tick_us": bare, "ratio_to_bare": g["tick_us"] / bare})
    out: dict[str, Any] = {"benchmark": "scale", "quick": quick, "seconds": seconds, "repetitions": reps,
                           "spacing_m": SPACING_M, "control_rate": 100, "physics_rate": 500, "characters": {}}
    for n in COUNTS:
        s = samples[n]
        med = statistics.median(x["ratio_to_bare"] for x in s)
        pick = min(s, key=lambda x: abs(x["ratio_to_bare"] - med))
        out["characters"][str(n)] = {
            "rtf": round(pick["rtf"], 3), "tick_us": round(pick["tick_us"], 1),
            "bare_tick_us": round(pick["bare_tick_us"], 1), "ratio_to_bare": round(pick["ratio_to_bare"], 2),
            "runs": [{k: (round(v, 2) if isinstance(v, float) else v) for k, v in x.items()} for x in s]}
    c = out["characters"]
    out["ratio_4_over_1"] = round(c["4"]["ratio_to_bare"] / c["1"]["ratio_to_bare"], 3)
    out["target_ratio_4_over_1"] = 1.3
    out["wall_s"] = round(time.monotonic() - t0, 1)
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))
