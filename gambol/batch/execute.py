"""Run one job in a fresh worker process (gambol.batch.worker) with a timeout; classify how it ended.

Used by the local pool (one thread per slot) and by the Ray task alike, so a run means the same thing on
both. Outcomes:
- ``ok`` / ``failed``: the worker wrote result.json (the graph ran; failed: its error, e.g. a node failed).
- ``timeout``: no result within the per-run timeout (a hung run): its worker's process group is killed.
- ``lost``: the worker died without a result (killed, out of memory): the batch retries it once.
- ``cancelled``: the batch is stopping (Ctrl-C): not recorded, so a resumed batch runs it again.
"""

from __future__ import annotations

import ctypes
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any


def _pdeathsig() -> None:
    """In the worker: SIGTERM when the batch process dies (Linux), so no run outlives its batch."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _kill_group(proc: subprocess.Popen, grace_s: float = 5.0) -> None:
    """SIGTERM the worker's group (its supervisor stops the graph), then SIGKILL what is left."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            return
        try:
            proc.wait(timeout=grace_s)
            return
        except subprocess.TimeoutExpired:
            continue


def execute(job: dict[str, Any], out: Path, timeout: float, cancel: threading.Event | None = None,
            on_start: Any = None) -> dict[str, Any]:
    """Run ``job`` with its files in ``out``; {status, error, rc, wall_s, pid}."""
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("result.json", "report.json"):  # a lost attempt's leftovers are not this attempt's answer
        (out / stale).unlink(missing_ok=True)
    job = {**job, "out": str(out)}
    (out / "job.json").write_text(json.dumps(job, indent=1))
    t0 = time.monotonic()
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    env.setdefault("SDL_AUDIODRIVER", "dummy")
    with open(out / "worker.log", "wb") as log:
        proc = subprocess.Popen([sys.executable, "-P", "-m", "gambol.batch.worker", str(out / "job.json")],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True, preexec_fn=_pdeathsig)
    (out / "worker.pid").write_text(f"{proc.pid}\n")  # for `kill`: a worker killed mid-run is retried once
    if on_start is not None:
        on_start(proc.pid)
    status = ""
    while True:
        try:
            proc.wait(timeout=0.2)
            break
        except subprocess.TimeoutExpired:
            pass
        if cancel is not None and cancel.is_set():
            _kill_group(proc)
            status = "cancelled"
            break
        if time.monotonic() - t0 > timeout:
            _kill_group(proc)
            status = "timeout"
            break
    wall = time.monotonic() - t0
    base = {"rc": proc.returncode, "wall_s": round(wall, 3), "pid": proc.pid}
    if status == "cancelled":
        return {**base, "status": "cancelled", "error": "the batch was stopped"}
    if status == "timeout":
        return {**base, "status": "timeout", "error": f"no result in {timeout:g} s (hung): killed"}
    return _outcome(out, proc, base)


def _tail(path: Path, n: int = 200) -> str:
    """The log's last non-blank line, at most ``n`` characters, from its last 64 kB (a run may log gigabytes)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(max(0, fh.seek(0, os.SEEK_END) - 65536))
            lines = [ln for ln in fh.read().decode(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1][-n:] if lines else ""


class Worker:
    """A worker process that runs job after job (``gambol.batch.worker --serve``): Python, MuJoCo and the model
    are loaded once, not once a run. A run that hangs, is cancelled or whose worker dies ends this process;
    the next run starts a fresh one. After ``recycle`` runs it is replaced anyway (nothing piles up)."""

    def __init__(self, recycle: int = 50) -> None:
        self.proc: subprocess.Popen | None = None
        self.runs = 0
        self.recycle = recycle

    def _spawn(self, log: Path) -> subprocess.Popen:
        env = dict(os.environ)
        for k, v in (("MUJOCO_GL", "egl"), ("SDL_VIDEODRIVER", "dummy"), ("SDL_AUDIODRIVER", "dummy")):
            env.setdefault(k, v)
        with open(log, "ab") as err:  # what it prints before its first job: into the first run's log
            return subprocess.Popen([sys.executable, "-P", "-m", "gambol.batch.worker", "--serve"],
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, env=env,
                                    start_new_session=True, preexec_fn=_pdeathsig)

    def close(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                try:
                    self.proc.stdin.close()  # type: ignore[union-attr]
                    self.proc.wait(timeout=10)
                except (OSError, subprocess.TimeoutExpired):
                    _kill_group(self.proc)
            _release(self.proc)
            self.proc = None

    def execute(self, job: dict[str, Any], out: Path, timeout: float,
                cancel: threading.Event | None = None) -> dict[str, Any]:
        out.mkdir(parents=True, exist_ok=True)
        for stale in ("result.json", "report.json", "worker.log"):
            (out / stale).unlink(missing_ok=True)
        job = {**job, "out": str(out)}
        (out / "job.json").write_text(json.dumps(job, indent=1))
        if self.proc is not None and (self.proc.poll() is not None or self.runs >= self.recycle):
            self.close()
        if self.proc is None:
            self.proc = self._spawn(out / "worker.log")
            self.runs = 0
        proc = self.proc
        (out / "worker.pid").write_text(f"{proc.pid}\n")  # for `kill`: a worker killed mid-run is retried once
        t0 = time.monotonic()
        status = ""
        try:
            proc.stdin.write(f"{out / 'job.json'}\n".encode())  # type: ignore[union-attr]
            proc.stdin.flush()  # type: ignore[union-attr]
        except OSError:
            status = "dead"
        buf = b""
        while not status:
            ready, _, _ = select.select([proc.stdout], [], [], 0.2)
            if ready:
                chunk = os.read(proc.stdout.fileno(), 4096)  # type: ignore[union-attr]
                if not chunk:
                    status = "dead"
                    break
                buf += chunk
                if b"done " in buf and buf.endswith(b"\n"):
                    status = "done"
                    break
                continue
            if proc.poll() is not None:
                status = "dead"
            elif cancel is not None and cancel.is_set():
                status = "cancelled"
            elif time.monotonic() - t0 > timeout:
                status = "timeout"
        wall = time.monotonic() - t0
        self.runs += 1
        if status in ("cancelled", "timeout", "dead"):
            if proc.poll() is None:
                _kill_group(proc)
            self.proc = None
            _release(proc)
        base = {"rc": proc.returncode, "wall_s": round(wall, 3), "pid": proc.pid}
        if status == "cancelled":
            return {**base, "status": "cancelled", "error": "the batch was stopped"}
        if status == "timeout":
            return {**base, "status": "timeout", "error": f"no result in {timeout:g} s (hung): killed"}
        return _outcome(out, proc, base)


def _release(proc: subprocess.Popen) -> None:
    """Close our ends of an ended worker's pipes (else each is an unclosed file when it is collected)."""
    for pipe in (proc.stdin, proc.stdout):
        try:
            if pipe is not None:
                pipe.close()
        except OSError:
            pass


def _outcome(out: Path, proc: subprocess.Popen, base: dict[str, Any]) -> dict[str, Any]:
    """ok / failed from the run's result.json; lost when there is none (the worker died first)."""
    try:
        result = json.loads((out / "result.json").read_text())
    except (OSError, ValueError):
        rc = proc.poll()
        why = f"killed by signal {-rc}" if rc is not None and rc < 0 else f"exit code {rc}"
        tail = _tail(out / "worker.log")
        return {**base, "rc": rc, "status": "lost", "error": f"the worker died without a result ({why})"
                + (f": {tail}" if tail else "")}
    return {**base, "status": result.get("status", "failed"), "error": result.get("error", ""),
            "graph_rc": result.get("rc")}
