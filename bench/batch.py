"""Benchmark: `gambol batch` throughput with --jobs 1 and --jobs 2, and whether the two tables are the same.

The batch: the stand launch file (PD on the held Stand pose) under a 0.2 s torso push in each of the 8
directions of `gambol bench push` x 8 seeds = 64 runs, each lockstep and headless. The figure is runs per
wall second of the whole batch (worker start-up, imports and model load included: what a user waits for).

Beside it, measured in the same run: bare `mj_step` of the same scene in one process and in two processes at
once (`bare_parallel_speedup`), i.e. what two processes get out of this machine's two cores right now (other
users' load included); `speedup_vs_bare` = the batch's speedup over the bare one.

Run: python -m gambol.benches.batch [--quick] [--json]   (or gambol bench batch)   prints one JSON object
"""

from __future__ import annotations

import json
import multiprocessing as mp
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

DIRECTIONS = ["+x", "+x+y", "+y", "-x+y", "-x", "-x-y", "-y", "+x-y"]


def _bare_steps(seconds: float, q: Any) -> None:
    import mujoco

    from gambol.sim.world import World

    w = World("flat")
    m, d = w.model, w.data
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            mujoco.mj_step(m, d)
        n += 100
    q.put(n / (time.perf_counter() - t0))


def bare_rate(procs: int, seconds: float) -> float:
    """mj_step per second summed over `procs` processes stepping at once."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    ps = [ctx.Process(target=_bare_steps, args=(seconds, q)) for _ in range(procs)]
    for p in ps:
        p.start()
    rates = [q.get(timeout=600) for _ in ps]
    for p in ps:
        p.join(timeout=60)
    return sum(rates)


def batch(jobs: int, out: Path, seeds: int, directions: list[str], duration: float) -> dict[str, Any]:
    cmd = [sys.executable, "-P", "-m", "gambol.cli", "batch", "stand", "--grid",
           f"push.direction=[{', '.join(directions)}]", "--seeds", str(seeds), "--set", "push.force=150",
           "--set", "push.t=1.0", "--duration", str(duration), "--jobs", str(jobs), "--out", str(out),
           "--no-progress"]
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=7200)
    wall = time.monotonic() - t0
    if r.returncode != 0:
        raise RuntimeError(f"batch --jobs {jobs} failed: {r.stderr[-2000:]}")
    runs = len(directions) * seeds
    return {"jobs": jobs, "runs": runs, "wall_s": round(wall, 2), "runs_per_s": round(runs / wall, 4)}


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    seeds, directions = (2, DIRECTIONS[:4]) if quick else (8, DIRECTIONS)
    duration = 3.0
    with tempfile.TemporaryDirectory(prefix="gbb") as tmp:
        bare1 = bare_rate(1, 3.0)
        bare2 = bare_rate(2, 3.0)
        one = batch(1, Path(tmp) / "j1", seeds, directions, duration)
        if progress:
            print(f"batch --jobs 1: {one}", file=sys.stderr)
        two = batch(2, Path(tmp) / "j2", seeds, directions, duration)
        if progress:
            print(f"batch --jobs 2: {two}", file=sys.stderr)
        bare2_after = bare_rate(2, 3.0)
        bare1_after = bare_rate(1, 3.0)
        same = (Path(tmp) / "j1" / "table.csv").read_text() == (Path(tmp) / "j2" / "table.csv").read_text()
        runner = json.loads((Path(tmp) / "j1" / "batch.json").read_text())["runner"]
    bare_speedup = (bare2 + bare2_after) / (bare1 + bare1_after)
    speedup = two["runs_per_s"] / one["runs_per_s"]
    return {"benchmark": "batch", "quick": quick, "launch": "stand", "runs": one["runs"], "duration_s": duration,
            "runner": runner, "jobs1": one, "jobs2": two, "speedup": round(speedup, 3),
            "same_table": same,
            "bare_mj_step_per_s": {"one_process": round((bare1 + bare1_after) / 2),
                                   "two_processes": round((bare2 + bare2_after) / 2)},
            "bare_parallel_speedup": round(bare_speedup, 3),
            "speedup_vs_bare": round(speedup / bare_speedup, 3)}


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv, progress="--json" not in sys.argv)))
