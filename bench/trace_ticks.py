"""Where a lockstep tick's wall time goes: per-stage times from a run traced with GAMBOL_TRACE_DIR.

    GAMBOL_TRACE_DIR=/tmp/tr gambol launch hold --lockstep --headless --duration 20
    python -m gambol.benches.trace_ticks /tmp/tr          (prints one JSON object)

The sim marks, per tick: ``s_state0`` (starts building the state), ``s_sent`` (state sent), ``s_acked``
(every participant acked), ``s_applied`` (commands applied; physics next). Every lockstep participant marks
``c_ready`` (state decoded, its barrier met), ``c_done`` (its callback returned) and ``c_acked`` (ack sent).
All processes stamp CLOCK_MONOTONIC, so the stages line up across processes. Stages:

- build_send: state() + encode + send (sim);    - to_<node>: ZeroMQ hop + decode + barrier check;
- <node>_step: the controller's callback;       - <node>_ack: encode and send the ack;
- back_from_<node>: the hop back and the sim's decode of the answer (the last participant's, when several);
- apply: the commands applied;                   - physics: World.tick() and the loop back to the next state.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

SIM_MARKS = ("s_state0", "s_sent", "s_acked", "s_applied")
NODE_MARKS = ("c_ready", "c_done", "c_acked")


def _ticks(marks: list[list[Any]], names: tuple[str, ...], start: str) -> list[dict[str, int]]:
    """Group one process's marks into ticks that begin at ``start`` (first occurrence of each name kept)."""
    out: list[dict[str, int]] = []
    cur: dict[str, int] = {}
    for label, t in marks:
        if label not in names:
            continue
        if label == start:
            if cur:
                out.append(cur)
            cur = {label: t}
        elif cur and label not in cur:
            cur[label] = t
    if cur:
        out.append(cur)
    return out


def _stats(values_ns: list[int]) -> dict[str, float]:
    x = np.asarray(values_ns, dtype=float) / 1e3
    return {"p50_us": round(float(np.median(x)), 1), "mean_us": round(float(x.mean()), 1),
            "p90_us": round(float(np.percentile(x, 90)), 1), "p99_us": round(float(np.percentile(x, 99)), 1)}


def analyse(trace_dir: Path, sim: str = "sim", skip: int = 100, control_rate: float = 100.0) -> dict[str, Any]:
    """Stage statistics of a traced lockstep run (the first ``skip`` ticks, start-up, left out); the realtime
    factor its mean tick gives at ``control_rate`` Hz."""
    sim_file = trace_dir / f"{sim}.trace.json"
    if not sim_file.exists():
        raise FileNotFoundError(f"{sim_file}: no sim trace (was the run started with GAMBOL_TRACE_DIR={trace_dir}?)")
    sim_ticks = [t for t in _ticks(json.loads(sim_file.read_text()), SIM_MARKS, "s_state0")
                 if all(m in t for m in SIM_MARKS)]
    nodes: dict[str, list[dict[str, int]]] = {}
    for f in sorted(trace_dir.glob("*.trace.json")):
        node = f.name[: -len(".trace.json")]
        if node != sim:
            ticks = [t for t in _ticks(json.loads(f.read_text()), NODE_MARKS, "c_ready") if len(t) == 3]
            if ticks:
                nodes[node] = ticks
    stages: dict[str, list[int]] = {"build_send": [], "apply": [], "physics": [], "total": []}
    for node in nodes:
        for k in (f"to_{node}", f"{node}_step", f"{node}_ack", f"back_from_{node}"):
            stages[k] = []
    # A participant's tick belongs to the sim tick whose state it answered: its first c_ready after that tick's
    # s_state0, done before the sim had every ack. (Not "after s_sent", nor "acked before s_acked": a process
    # preempted between sending and stamping stamps late, so on a loaded machine the answer can be stamped
    # before s_sent or the ack after s_acked; such a tick then shows a negative hop, not a lost tick.)
    cursors = dict.fromkeys(nodes, 0)
    used = 0
    for i, tk in enumerate(sim_ticks[:-1]):
        nxt = sim_ticks[i + 1]["s_state0"]
        row: dict[str, int] = {}
        complete = True
        for node, nticks in nodes.items():
            j = cursors[node]
            while j < len(nticks) and nticks[j]["c_ready"] < tk["s_state0"]:
                j += 1
            cursors[node] = j
            if j >= len(nticks) or nticks[j]["c_done"] > tk["s_acked"]:
                complete = False
                break
            c = nticks[j]
            row[f"to_{node}"] = c["c_ready"] - tk["s_sent"]
            row[f"{node}_step"] = c["c_done"] - c["c_ready"]
            row[f"{node}_ack"] = c["c_acked"] - c["c_done"]
            row[f"back_from_{node}"] = tk["s_acked"] - c["c_acked"]
        if not complete or i < skip:
            continue
        row["build_send"] = tk["s_sent"] - tk["s_state0"]
        row["apply"] = tk["s_applied"] - tk["s_acked"]
        row["physics"] = nxt - tk["s_applied"]
        row["total"] = nxt - tk["s_state0"]
        for k, v in row.items():
            stages[k].append(v)
        used += 1
    if not used:
        raise ValueError(f"{trace_dir}: no complete traced ticks after the first {skip}")
    total = np.asarray(stages["total"], dtype=float)
    return {"ticks": used, "participants": sorted(nodes),
            "stages": {k: _stats(v) for k, v in stages.items() if v},
            "ticks_over_1ms": int((total > 1e6).sum()),
            "rtf_from_mean_tick": round(1.0 / control_rate / (float(total.mean()) * 1e-9), 2)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("trace_dir", type=Path)
    ap.add_argument("--sim", default="sim", help="id of the sim node")
    ap.add_argument("--control-rate", type=float, default=100.0,
                    help="Hz, to turn the mean tick into a realtime factor")
    ap.add_argument("--skip", type=int, default=100, help="start-up ticks to leave out")
    args = ap.parse_args(argv)
    try:
        out = analyse(args.trace_dir, args.sim, args.skip, args.control_rate)
    except (FileNotFoundError, ValueError) as exc:
        print(f"trace_ticks: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
