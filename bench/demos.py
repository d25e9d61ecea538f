"""`gambol bench demos`: every shipped demo in lockstep as a graph of processes and in process, beside bare physics.

For each demo (the shipped launch files that run headless; the C++ ones when cpp/build has their executables):
- graph_rtf: simulated seconds per wall second of the sim's loop (the report's realtime_factor), lockstep, every
  node a process (gambol.supervisor);
- in_process_rtf: the same, every node in this process (gambol.inprocess; C++ nodes loaded from their .so twins);
- bare_rtf: bare `mujoco.mj_step` of the demo's scene and character (the World the sim builds from the launch
  file's sim params, stepped with no gambol code, from its start state), in the same run; with `sim.characters`
  (spar) the scene with all its characters (the MultiWorld's one model: two humanoids' physics, not one's);
- graph_ratio, in_process_ratio: graph_rtf / bare_rtf and in_process_rtf / bare_rtf.

The three run interleaved in blocks (bare, graph, bare, in process, bare; repeated), so the machine's drift hits
them alike; bare_rtf is the median of the demo's bare blocks and each rtf the median of its runs.
"""

from __future__ import annotations

import copy
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from gambol import inprocess, launchfile, supervisor

# the shipped launch files that run headless with Python nodes only (play needs a pad and a window; chatter is
# the bus's hello-world, without a sim)
PY_DEMOS = ["hold", "stand", "nod", "walk2d", "walk3d", "block", "skis", "moves", "dunk", "balance", "fall",
            "dm_humanoid", "spar"]
CPP_DEMOS = ["nod_cpp", "balance_cpp"]


def _graph(name: str, duration: float) -> launchfile.Graph:
    return launchfile.load(launchfile.find_launch_file(name), {}, lockstep=True)


def _run(name: str, duration: float, in_process: bool) -> float:
    graph = _graph(name, duration)
    with tempfile.TemporaryDirectory(prefix="gbd", dir="/tmp") as d:
        run_graph = inprocess.run_graph if in_process else supervisor.run_graph
        rc, rep = run_graph(graph, Path(d), headless=True, duration=duration, quiet=True, echo_logs=False)
    if rc != 0:
        raise RuntimeError(f"demo {name} failed (rc {rc}, in_process={in_process}): {rep['nodes']}")
    return float(rep["realtime_factor"])


def _bare_world(name: str) -> Any:
    """The World (or, with `sim.characters`, the MultiWorld: every character in one model) the demo's sim builds:
    bare physics of the scene the demo steps, so a two-character demo is compared with two characters' physics."""
    from gambol.sim.world import World

    p = _graph(name, 1.0).node("sim").params
    physics = float(p.get("physics_rate", 500.0))
    common = {"physics_dt": 1.0 / physics, "control_dt": 1.0 / float(p.get("control_rate", 100.0)),
              "initial_pose": p.get("initial_pose", "Stand"), "seed": int(p.get("seed", 0)), **(p.get("world") or {})}
    if p.get("characters"):
        from gambol.sim.multi import MultiWorld

        keys = ("id", "character", "pos", "heading_deg", "initial_pose", "pushes")   # as SimNode._configure_multi
        raw = [{k: v for k, v in c.items() if k in keys} for c in p["characters"]]
        return MultiWorld(p.get("scene", "flat"), raw, **common)
    return World(p.get("scene", "flat"), p.get("character", "humanoid"), **common)


def _bare_rtf(world: Any, sim_seconds: float) -> float:
    """Simulated seconds per wall second of bare mj_step on a copy of the world's start state."""
    import mujoco

    m, d = world.model, copy.copy(world.data)
    steps = max(1, int(round(sim_seconds / m.opt.timestep)))
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return steps * m.opt.timestep / (time.perf_counter() - t0)


def _cpp_built() -> bool:
    try:
        for name in CPP_DEMOS:
            g = _graph(name, 1.0)
            for n in g.nodes:
                if n.argv and not Path(n.argv[0]).exists():
                    return False
        return True
    except launchfile.LaunchError:  # an executable the launch file names is not built
        return False


def measure(name: str, duration: float, rounds: int, bare_s: float) -> dict[str, Any]:
    world = _bare_world(name)
    _bare_rtf(world, 0.2)  # warm up
    bare, graph, local = [], [], []
    for _ in range(rounds):
        bare.append(_bare_rtf(world, bare_s))
        graph.append(_run(name, duration, False))
        bare.append(_bare_rtf(world, bare_s))
        local.append(_run(name, duration, True))
        bare.append(_bare_rtf(world, bare_s))
    b = statistics.median(bare)
    g, ip = statistics.median(graph), statistics.median(local)
    return {"graph_rtf": round(g, 2), "in_process_rtf": round(ip, 2), "bare_rtf": round(b, 1),
            "graph_ratio": round(g / b, 3), "in_process_ratio": round(ip / b, 3),
            "runs": {"graph": [round(x, 2) for x in graph], "in_process": [round(x, 2) for x in local],
                     "bare": [round(x, 1) for x in bare]}}


def c_paths() -> dict[str, str]:
    """Which of the optional C extensions this run used ("c") or did without ("python": slower, the same
    results): a figure taken without them is not comparable with one taken with them."""
    from gambol import codec
    from gambol.sim import simtick, statepack

    def path(ok: bool) -> str:
        return "c" if ok else "python"

    return {"state_packer": path(statepack.available()), "sim_tick": path(simtick.available()),
            "message_checks": path(codec.message_checks_in_c())}


def run(quick: bool = False, progress: bool = True, demos: list[str] | None = None) -> dict[str, Any]:
    duration, rounds, bare_s = (2.0, 1, 1.0) if quick else (5.0, 2, 2.0)
    names = list(demos or PY_DEMOS + (CPP_DEMOS if _cpp_built() else []))
    out: dict[str, Any] = {"bench": "demos", "duration_s": duration, "rounds": rounds,
                           "baseline": "bare_rtf: bare mj_step of the demo's scene, interleaved with its runs",
                           "ratios": ["graph_ratio", "in_process_ratio"], "c_paths": c_paths(), "demos": {}}
    for name in names:
        if progress:
            print(f"demo {name} ...", file=sys.stderr, flush=True)
        try:
            out["demos"][name] = measure(name, duration, rounds, bare_s)
        except RuntimeError as exc:
            out["demos"][name] = {"error": str(exc)}
        if progress:
            print(f"  {out['demos'][name]}", file=sys.stderr, flush=True)
    return out
