"""Runs of a batch in a worker process: ``python -m gambol.batch.worker JOB.json`` (one run) or
``python -m gambol.batch.worker --serve`` (run after run, job paths on stdin: the local pool's workers).

The job (written by gambol.batch.execute) names the launch file, the `--set` overrides, the duration, the
runner and the folder for the run's files. The worker runs the graph headless and in lockstep and writes
``report.json`` (the same report as `gambol launch --report`) and then ``result.json`` ({status, error, rc}):
a result.json present means the run ended on its own; a worker killed before writing it is a lost run, which
the batch retries once.

Runners (the seam between a batch and how a graph runs):
- ``graph``: the multi-process lockstep graph, supervised from this process (gambol.supervisor.run_graph).
- ``inprocess``: every Python node in this one process (gambol.inprocess, when present).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import traceback
from pathlib import Path
from typing import Any

RUNNERS = ("graph", "inprocess")


def inprocess_available() -> bool:
    try:
        import gambol.inprocess as ip  # noqa: F401 - helper B's in-process runner (issue 15 item 1)
    except ImportError:
        return False
    return callable(getattr(ip, "run_graph", None))


def default_runner() -> str:
    return "inprocess" if inprocess_available() else "graph"


def _error_of(rc: int, report: dict[str, Any]) -> str:
    """Why a run failed, in one line, from its report."""
    parts = []
    for node, st in (report.get("nodes") or {}).items():
        if st.get("status") == "failed":
            parts.append(f"node '{node}' failed (exit {st.get('exit_code')})"
                         + (f": {st['error']}" if st.get("error") else ""))
    for c in report.get("failed_controllers") or []:
        parts.append(f"controller '{c.get('controller')}' of '{c.get('node')}' failed at t={c.get('t')}: "
                     f"{c.get('reason', '')}")
    halt = (report.get("measurements") or {}).get("halt_reason")
    if (report.get("measurements") or {}).get("halted") and not any(str(halt) in p for p in parts):
        parts.append(f"the sim halted: {report['measurements'].get('halt_reason')}")
    parts += [f"missing {m}" for m in report.get("missing") or []]
    return "; ".join(parts) or f"exit code {rc}"


def run_job(job: dict[str, Any]) -> tuple[int, dict[str, Any]]:
    """Run one job in this process; (exit code, report)."""
    from gambol import launchfile

    overrides = launchfile.parse_set(list(job.get("set") or []))
    graph = launchfile.load(job["launch"], overrides, lockstep=True)
    duration = job.get("duration")
    runner = job.get("runner") or default_runner()
    if runner == "inprocess":
        import gambol.inprocess as ip

        run_graph = ip.run_graph
    else:
        from gambol import supervisor

        run_graph = supervisor.run_graph
    # sockets under a short /tmp folder (ipc paths are limited to ~107 bytes), not in the batch's folder
    tmp = Path(tempfile.mkdtemp(prefix="gbw", dir="/tmp"))
    try:
        return run_graph(graph, tmp / "run", headless=True, duration=duration, quiet=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def do_job(job_path: Path) -> None:
    """Run the job at ``job_path``; its report.json, then result.json, in the job's folder."""
    job = json.loads(job_path.read_text())
    out = Path(job["out"])
    result: dict[str, Any]
    try:
        rc, report = run_job(job)
        try:
            (out / ".report.json.tmp").write_text(json.dumps(report, default=_jsonable))
            (out / ".report.json.tmp").replace(out / "report.json")
        except OSError as exc:  # the disk, not the run: lost (retried; a resume runs it again), never "failed"
            result = {"status": "lost", "rc": rc, "error": f"cannot write report.json: {exc.strerror or exc}"}
        else:
            result = {"status": "ok" if rc == 0 else "failed", "rc": rc,
                      "error": "" if rc == 0 else _error_of(rc, report)}
    except Exception as exc:  # noqa: BLE001 - a bad run is a row of the table, not a traceback
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        result = {"status": "failed", "rc": 2, "error": first}
        print(traceback.format_exc(), file=sys.stderr)
    (out / ".result.json.tmp").write_text(json.dumps(result))
    (out / ".result.json.tmp").replace(out / "result.json")


def serve() -> int:
    """``--serve``: run job after job in this one process (imports and model caches paid once), each job's
    path a line on stdin, each answered by a line on the original stdout once its result.json is written.
    Everything the run prints (fds 1 and 2) goes to that job's worker.log."""
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    for line in sys.stdin:
        job_path = Path(line.strip())
        if not line.strip():
            continue
        sys.stdout.flush()
        sys.stderr.flush()
        log = os.open(job_path.parent / "worker.log", os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        try:
            do_job(job_path)
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
        replies.write(f"done {job_path}\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--serve":
        return serve()
    do_job(Path(argv[0]))
    return 0


def _jsonable(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    sys.exit(main())
