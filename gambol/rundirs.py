"""Where runs live (sockets, configs, graph.json, stats) and the cleanup of old ones.

Kept free of heavy imports: `gambol node list` / `topic list` read graph.json through it and must answer
at once.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

KEEP_RUN_DIRS = 20  # default run dirs kept in the run base; older ones are removed when a new run starts


def default_run_base() -> Path:
    base = os.environ.get("XDG_RUNTIME_DIR")
    root = Path(base) / "gambol" if base and os.access(base, os.W_OK) else Path(f"/tmp/gambol-{os.getuid()}")
    return root


def pid_alive(pid: int | None) -> bool:
    if not pid:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    try:  # a zombie (ended, not yet reaped) is dead
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[-1].split()[0] != "Z"
    except OSError:
        return True


def supervisor_pid(run_dir: Path) -> int | None:
    """The pid of the run's supervisor: graph.json's, else the PID the dir's name ends with."""
    try:
        return int(json.loads((run_dir / "graph.json").read_text()).get("supervisor_pid") or 0) or None
    except (OSError, ValueError, AttributeError):
        tail = run_dir.name.rsplit("-", 1)[-1]
        return int(tail) if tail.isdigit() else None


def run_dir_live(run_dir: Path) -> bool:
    return pid_alive(supervisor_pid(run_dir))


def _is_default_run_dir(d: Path) -> bool:
    """Names make_run_dir gives: DATE-TIME-PID (20261220-153012-4242)."""
    parts = d.name.split("-")
    return len(parts) == 3 and all(p.isdigit() for p in parts) and len(parts[0]) == 8 and len(parts[1]) == 6


def clean_run_dirs(base: Path, keep: int = KEEP_RUN_DIRS) -> list[Path]:
    """Remove all but the newest `keep` default run dirs under `base`, never a live one; returns the removed.
    Dirs given with --run-dir live elsewhere and are never touched."""
    if not base.is_dir():
        return []
    dirs = sorted((d for d in base.iterdir() if d.is_dir() and not d.is_symlink() and _is_default_run_dir(d)),
                  key=lambda d: d.name)
    removed = []
    for d in dirs[:max(len(dirs) - keep, 0)]:
        if not run_dir_live(d):
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
    return removed
