"""`gambol bench sim`: the sim node's physics step vs bare mj_step, lockstep and realtime graph speed.

- step_ratio: World.tick() per physics substep (PD, limits, arbitration, checks) / bare mj_step, same
  model, same run (bench/sim_step.py).
- lockstep_rtf_100hz / _500hz: simulated seconds per wall second of `launch/hold.yaml` (the sim and
  one trivial Python controller node answering every tick) in lockstep at 100 / 500 Hz control,
  500 Hz physics: the median of three 20 s runs (all three in lockstep_rtf_*_runs; --quick: one 5 s run),
  with how they ran (lockstep_*hz: the State packed in C or Python, main-thread CPUs, spin windows) and the
  bare mj_step time measured just before each (lockstep_*hz_bare_step_us: this machine's speed moves).
- baselines (issue 20; bench/_baseline.py): bare pyzmq round trips (`bare_pyzmq_rtt_us`, a plain pyzmq echo
  process) and bare physics (`lockstep_*hz_bare_rtf`: simulated seconds per wall second of bare mj_step of
  the same standing humanoid at the same 500 Hz physics, half the run's simulated time before it and half
  after) are measured in blocks right before and after each lockstep run; `lockstep_*hz_ratio` =
  lockstep_rtf / bare_rtf of that run (median over the runs); the same for the in-process runs
  (`lockstep_100hz_in_process_bare_rtf`, `lockstep_100hz_in_process_ratio`).
- lockstep_rtf_100hz_in_process: the same graph at 100 Hz with its Python nodes in one process
  (gambol/inprocess.py), median of three runs, each with the bare mj_step time measured just before it.
- realtime_late_fraction: late control ticks / all ticks of the same graph in realtime mode (60 s;
  --quick: 10 s). A tick is late when it starts more than half a control period after its time.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Any

from gambol import launchfile, supervisor


def _run(duration: float, lockstep: bool, control_rate: float, in_process: bool = False) -> dict[str, Any]:
    graph = launchfile.load(launchfile.find_launch_file("hold"), {"sim": {"control_rate": control_rate}},
                            lockstep=lockstep)
    run_graph = supervisor.run_graph
    if in_process:  # the same graph with its Python nodes in this process (gambol/inprocess.py)
        from gambol.inprocess import run_graph
    with tempfile.TemporaryDirectory(prefix="gbs", dir="/tmp") as d:
        rc, rep = run_graph(graph, Path(d), headless=True, duration=duration, quiet=True, echo_logs=False)
    if rc != 0:
        raise RuntimeError(f"bench graph failed (rc {rc}): {rep['nodes']}")
    return rep


def _bare_step_us(steps: int = 2000) -> float:
    """This minute's machine speed: bare mj_step of the standing humanoid (it moves by 1.5x minute to minute,
    so each lockstep run is reported with the one measured right before it)."""
    import time

    import mujoco

    from gambol.sim.world import World

    w = World("flat", initial_pose="Stand")
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(w.model, w.data)
    return round((time.perf_counter() - t0) / steps * 1e6, 2)


def _bare_rtf(world: Any, sim_s: float) -> float:
    """Simulated seconds per wall second of bare mj_step of ``world``'s scene over ``sim_s`` simulated seconds.
    The callers give half the lockstep run's simulated time on each side of it: a bare block of a fixed
    second took ~15 ms of wall time beside a run of ~1 s, so a burst of load in either one alone moved the
    ratio."""
    from gambol.benches._baseline import bare_wall_per_sim_s

    return 1.0 / bare_wall_per_sim_s(world.model, world.data, sim_s)


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    from gambol.benches._baseline import BarePyzmq
    from gambol.benches.sim_step import measure_step_ratio

    from gambol.sim.world import World

    def say(msg: str) -> None:
        if progress:
            print(msg, file=sys.stderr, flush=True)

    say("physics step vs bare mj_step ...")
    step = measure_step_ratio(seconds=1.0 if quick else 4.0)
    out: dict[str, Any] = {"bench": "sim", "step": step, "step_ratio": step["step_ratio"],
                           "bare_step_us": step["bare_step_us"]}
    scene = World("flat", initial_pose="Stand")
    zmq_bare = BarePyzmq().open()  # its echo process ends at close() below, or at exit on an error
    duration = 5.0 if quick else 20.0  # simulated seconds of each lockstep run
    for rate in (100, 500):
        say(f"lockstep graph at {rate} Hz control ...")
        # three runs, the median reported with all of them: this machine's speed moves from one run to the next
        reps, bare, bare_rtf = [], [], []
        for _ in range(1 if quick else 3):
            bare.append(_bare_step_us())
            before = _bare_rtf(scene, 0.5 * duration)
            zmq_bare.block(500)
            reps.append(_run(duration, True, rate))
            zmq_bare.block(500)
            bare_rtf.append(0.5 * (before + _bare_rtf(scene, 0.5 * duration)))  # the bare physics of the run's minutes
        rtfs = [r["realtime_factor"] for r in reps]
        ratios = [r / b for r, b in zip(rtfs, bare_rtf, strict=True)]
        out[f"lockstep_{rate}hz_bare_rtf"] = round(sorted(bare_rtf)[len(bare_rtf) // 2], 2)
        out[f"lockstep_{rate}hz_bare_rtf_runs"] = [round(x, 2) for x in bare_rtf]
        out[f"lockstep_{rate}hz_ratio"] = round(sorted(ratios)[len(ratios) // 2], 4)
        out[f"lockstep_{rate}hz_ratio_runs"] = [round(x, 4) for x in ratios]
        rep = reps[rtfs.index(sorted(rtfs)[len(rtfs) // 2])]
        out[f"lockstep_rtf_{rate}hz"] = rep["realtime_factor"]
        out[f"lockstep_rtf_{rate}hz_runs"] = [round(x, 2) for x in rtfs]
        out[f"lockstep_{rate}hz_bare_step_us"] = bare  # the machine's speed just before each run
        # how it ran: the State packed in C or Python, main-thread CPUs, spin windows
        out[f"lockstep_{rate}hz"] = {"state_path": rep["measurements"].get("state_path"),
                                     "node_runtime": rep.get("node_runtime", {})}
    say("lockstep graph at 100 Hz control, in process ...")
    reps, bare, bare_rtf = [], [], []
    for _ in range(1 if quick else 3):
        bare.append(_bare_step_us())
        before = _bare_rtf(scene, 0.5 * duration)
        zmq_bare.block(500)
        reps.append(_run(duration, True, 100, in_process=True))
        zmq_bare.block(500)
        bare_rtf.append(0.5 * (before + _bare_rtf(scene, 0.5 * duration)))
    rtfs = [r["realtime_factor"] for r in reps]
    ratios = [r / b for r, b in zip(rtfs, bare_rtf, strict=True)]
    out["lockstep_rtf_100hz_in_process"] = sorted(rtfs)[len(rtfs) // 2]
    out["lockstep_rtf_100hz_in_process_runs"] = [round(x, 2) for x in rtfs]
    out["lockstep_100hz_in_process_bare_step_us"] = bare
    out["lockstep_100hz_in_process_bare_rtf"] = round(sorted(bare_rtf)[len(bare_rtf) // 2], 2)
    out["lockstep_100hz_in_process_ratio"] = round(sorted(ratios)[len(ratios) // 2], 4)
    out["lockstep_100hz_in_process_ratio_runs"] = [round(x, 4) for x in ratios]
    zmq_bare.close()
    out["bare_pyzmq_rtt_us"] = zmq_bare.report()
    secs = 10.0 if quick else 60.0
    say(f"realtime graph for {secs:.0f} s ...")
    rep = _run(secs, False, 100)
    m = rep["measurements"]
    out["realtime_late_fraction"] = m["late_fraction"]
    out["realtime"] = {"seconds": secs, "ticks": m["ticks"], "late_ticks": m["late_ticks"],
                       "max_lateness_ms": m["max_lateness_ms"], "realtime_factor": rep["realtime_factor"]}
    return out
