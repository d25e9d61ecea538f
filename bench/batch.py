"""Benchmark: `gambol batch` throughput with --jobs 1 and --jobs 2, and whether the two tables are the same.

The batch: the stand launch file (PD on the held Stand pose) under a 0.2 s torso push in each of the 8
directions of `gambol bench push` x 8 seeds = 64 runs, each lockstep and headless. The figure is runs per
wall second of the whole batch (worker start-up, imports and model load included: what a user waits for).

Beside it, measured in the same run: bare `mj_step` of the same scene in one process and in two processes at
once (`bare_parallel_speedup`), i.e. what two processes get out of this machine's two cores right now (other
users' load included); `speedup_vs_bare` = the batch's speedup over the bare one.

The two batches of a pair run in turn, three pairs (A B A B), each with its own bare pair right before it; the
headline is the median pair, every pair is in `pairs`, and `same_table` compares every table with the first.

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


def run(quick: bool = False, progress: bool = True, rounds: int | None = None) -> dict[str, Any]:
    """``rounds`` pairs of (--jobs 1, --jobs 2) batches in turn, A B A B, each pair with its bare mj_step pair
    (one process, then two at once) right before it: this machine's speed moves minute to minute, so each
    speedup is judged against the bare speedup of its own minutes; the headline is the median pair."""
    seeds, directions = (2, DIRECTIONS[:4]) if quick else (8, DIRECTIONS)
    rounds = rounds if rounds is not None else (1 if quick else 3)
    duration = 3.0
    pairs: list[dict[str, Any]] = []
    same = True
    with tempfile.TemporaryDirectory(prefix="gbb") as tmp:
        for r in range(rounds):
            bare1, bare2 = bare_rate(1, 2.0), bare_rate(2, 2.0)
            one = batch(1, Path(tmp) / f"j1_{r}", seeds, directions, duration)
            two = batch(2, Path(tmp) / f"j2_{r}", seeds, directions, duration)
            first = (Path(tmp) / "j1_0" / "table.csv").read_text()
            same &= all((Path(tmp) / d / "table.csv").read_text() == first for d in (f"j1_{r}", f"j2_{r}"))
            speedup, bare_speedup = two["runs_per_s"] / one["runs_per_s"], bare2 / bare1
            pairs.append({"jobs1": one, "jobs2": two, "speedup": round(speedup, 3),
                          "bare_mj_step_per_s": {"one_process": round(bare1), "two_processes": round(bare2)},
                          "bare_parallel_speedup": round(bare_speedup, 3),
                          "speedup_vs_bare": round(speedup / bare_speedup, 3)})
            if progress:
                print(f"round {r + 1}/{rounds}: --jobs 1 {one['wall_s']} s, --jobs 2 {two['wall_s']} s, speedup "
                      f"{speedup:.2f}x (bare two processes {bare_speedup:.2f}x)", file=sys.stderr)
        runner = json.loads((Path(tmp) / "j1_0" / "batch.json").read_text())["runner"]
    head = sorted(pairs, key=lambda p: p["speedup"])[len(pairs) // 2]
    return {"benchmark": "batch", "quick": quick, "launch": "stand", "runs": head["jobs1"]["runs"],
            "duration_s": duration, "runner": runner, "rounds": rounds,
            "jobs1": head["jobs1"], "jobs2": head["jobs2"], "speedup": head["speedup"],
            "speedups": [p["speedup"] for p in pairs], "same_table": same,
            "bare_mj_step_per_s": head["bare_mj_step_per_s"], "bare_parallel_speedup": head["bare_parallel_speedup"],
            "speedup_vs_bare": head["speedup_vs_bare"],
            "baseline": "bare_parallel_speedup: bare mj_step of the same scene, two processes at once over one, "
                        "measured right before each pair; the headline pair is the median speedup",
            "pairs": pairs}


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv, progress="--json" not in sys.argv)))
