"""Markdown tables for docs/performance.md from `gambol bench NAME --json` outputs: every figure beside the
bare baseline measured in the same run, and the ratio between them, read from the JSON's own fields (the
field names are listed in docs/performance.md, "Baselines").

    gambol bench input --json > in1.json   (as often as wanted; one row per file)
    python -m gambol.benches.report_tables in1.json in2.json sim.json ...

Files of the same bench make one table, a row each, in the order given. A JSON whose bench this script
does not know gets a generic table of its `bare*` and `*ratio*` fields.
"""

from __future__ import annotations

import json
import statistics
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any


def _f(x: Any, digits: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | float):
        return f"{x:.{digits}f}"
    return str(x)


def _table(head: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _name(r: dict[str, Any]) -> str:
    return str(r.get("bench") or r.get("benchmark") or "?")


def input_table(runs: list[dict[str, Any]]) -> str:
    rows = []
    for i, r in enumerate(runs, 1):
        for k, run in enumerate(r["runs"]):
            lat, bare = run["latency_ms"], run["bare_latency_ms"]
            sdl, poll = run["stages_ms"]["sdl"], run.get("bare_stages_ms", {}).get("poll", {})
            rows.append([str(i) if k == 0 else "", _f(run["control_rate_hz"], 0), _f(lat["p50"]), _f(bare["p50"]),
                         _f(run["ratio_p50"]), _f(lat["p99"]), _f(bare["p99"]), f"**{_f(run['ratio_p99'])}**",
                         _f(sdl.get("p99")), _f(poll.get("p99")), _f(run["sim_late_fraction"], 3),
                         _f(run.get("bare_echo_late_fraction"), 3), "-".join(_f(x, 1) for x in run["load_avg"])])
    text = _table(["run", "control Hz", "p50 ms", "bare p50 ms", "ratio p50", "p99 ms", "bare p99 ms",
                   "ratio p99", "input node p99 ms", "bare pump p99 ms", "sim late", "bare echo late", "load"],
                  rows)
    heads = [r["ratio_p99"] for r in runs]
    if len(heads) > 1:
        text += (f"\n\nHeadline (500 Hz) `ratio_p99` over {len(heads)} runs: {min(heads):.2f}-{max(heads):.2f} "
                 f"(median {statistics.median(heads):.2f}); within 2x in {sum(h <= 2.0 for h in heads)} of "
                 f"{len(heads)}.")
    return text


def bus_table(runs: list[dict[str, Any]]) -> str:
    rows = [[str(i), _f(r["rtt_us"]["p50"], 1), _f(r["bare_rtt_us"]["p50"], 1), _f(r["ratio_p50"], 3),
             _f(r["rtt_us"]["p99"], 1), _f(r["bare_rtt_us"]["p99"], 1), _f(r["ratio_p99"], 3), _f(r["lost"], 0)]
            for i, r in enumerate(runs, 1)]
    return _table(["run", "rtt p50 us", "bare p50 us", "ratio_p50", "rtt p99 us", "bare p99 us", "ratio_p99",
                   "flood lost"], rows)


def sim_table(runs: list[dict[str, Any]]) -> str:
    rows = []
    for i, r in enumerate(runs, 1):
        z = r.get("bare_pyzmq_rtt_us") or {}
        rows.append([str(i), _f(r["step"]["step_us"]), _f(r["bare_step_us"]), _f(r["step_ratio"], 3),
                     _f(r["lockstep_rtf_100hz"], 1), _f(r.get("lockstep_100hz_bare_rtf"), 1),
                     f"**{_f(r.get('lockstep_100hz_ratio'), 3)}**",
                     _f(r["lockstep_rtf_500hz"], 1), _f(r.get("lockstep_500hz_bare_rtf"), 1),
                     _f(r.get("lockstep_500hz_ratio"), 3), _f(z.get("p50"), 1), _f(z.get("p99"), 1)])
    return _table(["run", "step us", "bare step us", "step_ratio", "lockstep 100 Hz rtf", "bare rtf",
                   "ratio", "lockstep 500 Hz rtf", "bare rtf", "ratio", "bare pyzmq p50 us", "p99 us"], rows)


def push_table(runs: list[dict[str, Any]]) -> str:
    rows = []
    for i, r in enumerate(runs, 1):
        for mode, speed in r["speed"].items():
            if speed is None:
                continue
            rows.append([str(i), mode, _f(speed["wall_per_sim_s"] * 1e3, 1), _f(speed["bare_wall_per_sim_s"] * 1e3, 1),
                         _f(speed["ratio"]), _f(r["min_survived_n"].get(mode), 1)])
    return _table(["run", "mode", "wall ms per sim s", "bare mj_step ms per sim s", "ratio", "min survived N"],
                  rows)


def walk_table(runs: list[dict[str, Any]]) -> str:
    rows = []
    for i, r in enumerate(runs, 1):
        for name, w in r["walks"].items():
            s = w["speed"]
            rows.append([str(i), name, _f(s["wall_per_sim_s"] * 1e3, 1), _f(s["bare_wall_per_sim_s"] * 1e3, 1),
                         _f(s["ratio"]), _f(w["unpushed"].get("x"))])
    return _table(["run", "walk", "wall ms per sim s", "bare mj_step ms per sim s", "ratio", "unpushed x m"], rows)


def demos_table(runs: list[dict[str, Any]]) -> str:
    rows = []
    for i, r in enumerate(runs, 1):
        for name, d in r["demos"].items():
            rows.append([str(i), name] + [_f(d.get(k)) for k in ("graph_rtf", "in_process_rtf", "bare_rtf",
                                                                  "graph_ratio", "in_process_ratio")])
    return _table(["run", "demo", "graph rtf", "in-process rtf", "bare rtf", "graph_ratio", "in_process_ratio"],
                  rows)


def generic_table(runs: list[dict[str, Any]]) -> str:
    keys = sorted({k for r in runs for k, v in r.items() if ("bare" in k or "ratio" in k)
                   and isinstance(v, int | float)})
    return _table(["run", *keys], [[str(i)] + [_f(r.get(k), 3) for k in keys] for i, r in enumerate(runs, 1)])


TABLES: dict[str, Callable[[list[dict[str, Any]]], str]] = {
    "input": input_table, "bus": bus_table, "sim": sim_table, "push": push_table, "walk": walk_table,
    "demos": demos_table,
}


def render(results: list[dict[str, Any]]) -> str:
    by: dict[str, list[dict[str, Any]]] = {}
    for r in results:
        by.setdefault(_name(r), []).append(r)
    parts = []
    for name, runs in by.items():
        parts.append(f"`gambol bench {name}`:\n\n" + TABLES.get(name, generic_table)(runs))
    return "\n\n".join(parts) + "\n"


def main(argv: list[str] | None = None) -> int:
    paths = argv if argv is not None else sys.argv[1:]
    if not paths:
        print(__doc__, file=sys.stderr)
        return 2
    results = []
    for p in paths:
        try:
            results.append(json.loads(Path(p).read_text().strip().splitlines()[-1]))
        except (OSError, ValueError, IndexError) as exc:
            print(f"report_tables: {p}: not a bench JSON ({exc})", file=sys.stderr)
            return 2
    sys.stdout.write(render(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
