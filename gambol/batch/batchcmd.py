"""`gambol batch FILE --grid NODE.PARAM=YAML_LIST ... [--seeds N] [--jobs N] [--out DIR] [--fields a,b]`."""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

from gambol.batch import core, grid, table
from gambol.batch.worker import RUNNERS, default_runner


def add_common(p: argparse.ArgumentParser) -> None:
    """Options a batch and a tune share: what each run is and where it runs."""
    p.add_argument("file", help="launch file path or the name of a shipped one")
    p.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                   help="an override for every run (YAML value)")
    p.add_argument("--duration", type=float, help="simulated seconds per run (default: the launch file's; at most "
                   "what gambol launch takes)")
    p.add_argument("--jobs", type=int,
                   help="runs at once (default: this machine's CPU count; on Ray: the cluster's CPUs; at most "
                        f"{core.MAX_JOBS} local)")
    p.add_argument("--timeout", type=float, help="wall seconds before a run counts as hung and is killed "
                   "(default: max(120, 20 x duration))")
    p.add_argument("--runner", choices=("auto", *RUNNERS), default="auto",
                   help="graph: a multi-process lockstep graph; inprocess: every node in one process, C++ nodes "
                        "from their .so twins (default auto: inprocess when available)")
    p.add_argument("--in-process", dest="runner", action="store_const", const="inprocess",
                   help="same as --runner inprocess")
    p.add_argument("--ray", metavar="ADDRESS", help="run on a Ray cluster (ADDRESS host:port, or 'local' for a "
                   "Ray started in this process); pip install 'gambol[cluster]'")
    p.add_argument("--fresh-workers", action="store_true",
                   help="a new worker process for every run (default: each of the --jobs workers runs run after run)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_common(p)
    p.add_argument("--grid", action="append", default=[], metavar="NODE.PARAM=YAML_LIST",
                   help="one axis of the grid: each element of the list is one value (push.direction, "
                        "push.force, push.t: a push scenario, docs/batch.md)")
    p.add_argument("--seeds", help="N: sim.seed 0..N-1 (also A..B or A,B,C)")
    p.add_argument("--out", help="folder for the reports, manifest and table (default: batch-DATE-TIME); the same "
                   "folder again resumes")
    p.add_argument("--fields", help="report fields of the table, dotted paths, comma-separated "
                   f"(default: {','.join(table.DEFAULT_FIELDS)})")
    p.add_argument("--retry-failed", action="store_true", help="on resume, run failed and hung runs again too")
    p.add_argument("--max-runs", type=int, default=grid.MAX_RUNS, metavar="N",
                   help=f"refuse a grid of more runs than this (default {grid.MAX_RUNS}; counted before any is made)")


def check_jobs(args: argparse.Namespace) -> None:
    """--jobs: at least 1 (0 is not 'the default'), and a bounded number of local worker processes."""
    check_ray(args.ray)
    if args.jobs is None:
        return
    if args.jobs < 1:
        raise core.BatchError(f"--jobs {args.jobs}: at least 1")
    if not args.ray and args.jobs > core.MAX_JOBS:
        raise core.BatchError(f"--jobs {args.jobs}: at most {core.MAX_JOBS} local worker processes")


def check_ray(address: str | None) -> None:
    """--ray: 'local', 'auto' (the cluster `ray start` made on this machine) or [ray://]HOST:PORT; refused before
    Ray is imported (or found missing)."""
    if address is None or address in ("local", "auto"):
        return
    m = re.fullmatch(r"(ray://)?([A-Za-z0-9.\-]+|\[[0-9A-Fa-f:.]+\]):(\d{1,5})", address)
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise core.BatchError(f"--ray {address!r}: expected HOST:PORT (like 10.0.0.5:6379), 'auto' or 'local'")


def runner_of(args: argparse.Namespace) -> str:
    return default_runner() if args.runner in (None, "auto") else args.runner


def backend_of(args: argparse.Namespace, plan: core.Plan) -> core.Backend:
    if args.ray:
        from gambol.batch.raybackend import RayBackend

        return RayBackend(args.ray, plan, jobs=args.jobs)
    return core.LocalBackend(args.jobs or os.cpu_count() or 1, fresh=args.fresh_workers)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out or f"batch-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        check_jobs(args)
        core.check_out(out)
        if args.max_runs < 1:
            raise core.BatchError(f"--max-runs {args.max_runs}: at least 1")
        plan = core.make_plan(args.file, args.grid, args.set, args.seeds, args.duration, runner_of(args),
                              table.parse_fields(args.fields), args.timeout, max_runs=args.max_runs,
                              progress=None if args.no_progress else sys.stderr)
        backend = backend_of(args, plan)
    except (grid.GridError, core.BatchError, ValueError) as exc:
        print(f"gambol batch: {exc}", file=sys.stderr)
        return 2
    where = f"Ray {args.ray}" if args.ray else f"{backend.capacity} local job{'s' * (backend.capacity != 1)}"
    same = len(plan.runs) - len(core.distinct_runs(plan.runs))
    if same:
        print(f"gambol batch: {same} of the {len(plan.runs)} runs are the same run as an earlier one (the same "
              "overrides, like push.direction +y and 90, or a value twice): each is run once, its rows share the "
              "result", file=sys.stderr)
    print(f"gambol batch: {len(plan.runs)} runs of {plan.launch.name} ({plan.duration:g} s each, {plan.runner} "
          f"runner, {where}) into {out}", file=sys.stderr)
    try:
        res = core.run(plan, backend, out, progress=not args.no_progress, retry_failed=args.retry_failed)
    except core.BatchIOError as exc:   # the folder could not be written mid-batch: not a refused input
        print(f"gambol batch: {exc}; the runs recorded before are kept: free space and the same command resumes",
              file=sys.stderr)
        return 1
    except core.BatchError as exc:
        print(f"gambol batch: {exc}", file=sys.stderr)
        return 2
    finally:
        backend.close()
    print(table.summary_text(res.summary), file=sys.stderr)
    if args.fields:
        for note in _absent_fields(plan, out, res.rows):
            print(f"gambol batch: {note}", file=sys.stderr)
    print(f"gambol batch: {res.ran} ran, {res.skipped} already done, in {res.wall_s:.1f} s; table: "
          + ", ".join(str(f) for f in res.files), file=sys.stderr)
    if res.interrupted:
        left = sum(r["status"] == "pending" for r in res.rows)
        print(f"gambol batch: interrupted with {left} runs left: the same command resumes", file=sys.stderr)
        return 130
    return 0 if res.summary["failed"] == 0 else 1


def _absent_fields(plan: core.Plan, out: Path, rows: list[dict]) -> list[str]:
    """--fields that no ok run's report has (a typo is an empty column, said with the closest names)."""
    import json

    ok = [r for r, row in zip(plan.runs, rows, strict=True) if row["status"] == "ok"]
    empty = [f for f in plan.fields if all(row[f] is None for row in rows if row["status"] == "ok")]
    if not ok or not empty:
        return []
    try:
        report = json.loads((out / "runs" / ok[0].key / "report.json").read_bytes().decode())
    except (OSError, ValueError):
        return []
    return [f"--fields {f}: no run's report has this field: its column is empty{table.suggest(report, f)}"
            for f in empty if not table.has_field(report, f)]

