"""`--ray ADDRESS`: the batch's runs as Ray tasks, one task per run (docs/batch.md "On a Ray cluster").

The launch file's folder is shipped with the job (runtime_env working_dir: the launch file, the params files
it includes and whatever else it names relative to itself), so the cluster's machines need gambol installed
(the same version) but not the batch's files. Each task runs its run exactly as the local pool does
(gambol.batch.execute: a fresh worker process, the same timeout) on the node Ray picked, and returns the
report; the driver keeps it under --out, so the table is built the same way as a local batch's.
A task whose Ray worker dies (killed, its node lost) comes back as an error: the batch retries the run once.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from gambol.batch import grid as grid_mod
from gambol.batch.core import BatchError, Plan
from gambol.batch.execute import execute

TMP_ENV = "GAMBOL_BATCH_TMP"   # where a task keeps its run's files on the node while it runs (default: the temp dir)
SHIP_EXCLUDES = [".git", "__pycache__", "*.pyc", "build", "*.log", "batch-*", ".venv"]


def run_task(job: dict[str, Any], timeout: float) -> dict[str, Any]:
    """On a cluster node: run one job; the result, the report's text and the worker's log."""
    base = Path(os.environ.get(TMP_ENV) or tempfile.gettempdir())
    base.mkdir(parents=True, exist_ok=True)
    out = Path(tempfile.mkdtemp(prefix=f"gambol-ray-{job.get('index', 'x')}-", dir=base))
    try:
        res = execute(job, out, timeout)
        report = (out / "report.json").read_text() if (out / "report.json").exists() else None
        log = (out / "worker.log").read_text(errors="replace")[-20000:] if (out / "worker.log").exists() else ""
        return {"result": res, "report": report, "log": log, "node": _node_id()}
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _node_id() -> str:
    try:
        import ray

        return ray.get_runtime_context().get_node_id()
    except Exception:  # noqa: BLE001 - outside a Ray worker (a direct call): the host name
        return os.uname().nodename


class RayBackend:
    def __init__(self, address: str, plan: Plan, jobs: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise BatchError("--ray needs the ray package: pip install 'gambol[cluster]'") from None
        self.ray = ray
        ship = plan.launch.parent
        env: dict[str, Any] = {"working_dir": str(ship), "excludes": SHIP_EXCLUDES}
        if os.environ.get(TMP_ENV):  # the driver's choice of the tasks' scratch folder holds on the nodes too
            env["env_vars"] = {TMP_ENV: os.environ[TMP_ENV]}
        kw: dict[str, Any] = {"runtime_env": env, "log_to_driver": False, "logging_level": "warning"}
        host = address.rsplit(":", 1)[0] if address != "local" else "127.0.0.1"
        if host in ("127.0.0.1", "localhost"):  # a cluster on this machine: say which address is ours, or Ray
            kw["_node_ip_address"] = "127.0.0.1"  # probes outside addresses to find one
        try:
            if address == "local":
                ray.init(num_cpus=jobs or os.cpu_count() or 1, include_dashboard=False, **kw)
            else:
                ray.init(address=address, **kw)
        except Exception as exc:  # noqa: BLE001 - ray's connection errors are many kinds; one line for the user
            raise BatchError(f"--ray {address}: cannot connect: {str(exc).splitlines()[0][:300]}") from None
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.capacity = max(1, min(jobs, cpus) if jobs else cpus)
        self.launch_name = plan.launch.name  # the task's working directory is the shipped folder
        self.remote = ray.remote(num_cpus=1, max_retries=0)(run_task)
        self.refs: dict[cf.Future, Any] = {}

    def submit(self, plan: Plan, run: grid_mod.Run, out: Path) -> cf.Future:
        ref = self.remote.remote(plan.job(run, launch=self.launch_name), plan.timeout)
        fut = ref.future()
        self.refs[fut] = ref
        return fut

    def collect(self, fut: cf.Future, out: Path) -> dict[str, Any]:
        self.refs.pop(fut, None)
        data = fut.result()  # a dead Ray worker raises here: the batch counts the run as lost
        out.mkdir(parents=True, exist_ok=True)
        res = dict(data["result"])
        if data.get("report") is not None:
            (out / "report.json").write_text(data["report"])
        (out / "worker.log").write_text(data.get("log", ""))
        (out / "result.json").write_text(json.dumps({**res, "ray_node": data.get("node")}))
        return res

    def cancel(self, futures: list[cf.Future]) -> None:
        for fut in futures:
            ref = self.refs.pop(fut, None)
            try:
                if ref is not None:
                    self.ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001, S110 - already finished or gone: nothing to cancel
                pass
        cf.wait(futures, timeout=30)

    def close(self) -> None:
        self.refs.clear()
        self.ray.shutdown()
