"""Where runs live (sockets, configs, graph.json, stats) and the cleanup of old ones.

Kept free of heavy imports: `gambol node list` / `topic list` read graph.json through it and must answer
at once.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

KEEP_RUN_DIRS = 20  # default run dirs kept in the run base; older ones are removed when a new run starts
LOCK_NAME = ".lock"  # RUN_DIR/.lock: flock'ed by the run's supervisor (or replay) for the whole run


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
    """Maybe live (never removed by the cleanup): its supervisor's pid exists. `run_dir_locked` is the exact test."""
    return pid_alive(supervisor_pid(run_dir))


def run_dir_locked(run_dir: Path) -> bool | None:
    """Whether a process holds the flock on RUN_DIR/.lock, i.e. a graph (its supervisor, or a replay) runs there
    now: the pid in graph.json alone cannot tell (the supervisor died and the pid was reused, or the file names
    some other process). False when there is no .lock; None when it cannot be tested (no permission).

    The test takes a shared lock for an instant and lets go; a supervisor taking the dir in that instant retries
    (gambol.supervisor.lock_run_dir)."""
    try:
        fd = os.open(Path(run_dir) / LOCK_NAME, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC | os.O_NOCTTY)
    except FileNotFoundError:
        return False
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


ENDED = ("exited", "failed")  # graph.json statuses of a node that is gone for good (not "respawning")


@dataclass(frozen=True)
class Ended:
    """How a node ended, as graph.json says: failed or exited (code 0), and its exit code if known."""

    failed: bool
    exit_code: int | None

    def __str__(self) -> str:
        status = "failed" if self.failed else "exited"
        return f"{status}, exit code {self.exit_code}" if self.exit_code is not None else status


class GraphWatch:
    """A node's view of its run's graph.json, to stop waiting for peers that have ended: a controller whose
    configure failed never subscribes, so the sim's handshake would wait out its timeout (20 s) and its lockstep
    barrier another `lockstep_timeout_s`. The supervisor rewrites the file (atomically) on every status change;
    it is parsed again only when it changed."""

    def __init__(self, run_dir: Path) -> None:
        self.path = Path(run_dir) / "graph.json"
        self._stamp: tuple[int, int] | None = None
        self._nodes: dict[str, Any] = {}

    def _nodes_now(self) -> dict[str, Any]:
        try:
            st = self.path.stat()
        except OSError:
            return self._nodes
        stamp = (st.st_mtime_ns, st.st_size)
        if stamp != self._stamp:
            try:
                nodes = json.loads(self.path.read_text()).get("nodes")
            except (OSError, ValueError, AttributeError):
                return self._nodes  # not ours to judge: keep what was known
            if isinstance(nodes, dict):
                self._nodes = {k: v for k, v in nodes.items() if isinstance(v, dict)}
            self._stamp = stamp
        return self._nodes

    def ended(self) -> dict[str, Ended]:
        """Node id -> how it ended, for every node that has ended for good."""
        out = {}
        for nid, node in self._nodes_now().items():
            if node.get("status") in ENDED:
                rc = node.get("exit_code")
                out[nid] = Ended(node["status"] == "failed", rc if isinstance(rc, int) else None)
        return out

    def subscribers_of(self, topics: Iterable[str], endpoint: str | None) -> list[str]:
        """The nodes of the graph that subscribe to any of ``topics`` from the node bound at ``endpoint`` and have
        not ended (who a handshake that is short of subscribers may be waiting for), sorted."""
        ended = self.ended()
        want = set(topics)
        out = set()
        for nid, node in self._nodes_now().items():
            subs = node.get("subscribes")
            if nid in ended or not isinstance(subs, dict):
                continue
            if any(t in want and isinstance(eps, list) and endpoint in eps for t, eps in subs.items()):
                out.add(nid)
        return sorted(out)

    def expected_now(self, expect: dict[str, int], endpoint: str | None) -> tuple[dict[str, int], dict[str, str]]:
        """``expect`` (subscribers per topic of the node bound at ``endpoint``) less the subscriptions of nodes
        that have ended; and those nodes with how they ended."""
        ended = self.ended()
        if not ended or not endpoint:
            return expect, {}
        nodes = self._nodes_now()
        gone: dict[str, str] = {}
        out = dict(expect)
        for nid, how in ended.items():
            subs = nodes[nid].get("subscribes")
            if not isinstance(subs, dict):
                continue
            for topic, endpoints in subs.items():
                if topic in out and isinstance(endpoints, list) and endpoint in endpoints:
                    out[topic] = max(0, out[topic] - 1)
                    gone[nid] = str(how)
        return out, gone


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


# -- bounded, JSON-safe copies of what other processes sent (events, messages, node files) ------------------------
BYTES_SHOWN = 32  # bytes of a binary value a copy shows (as hex)


def truncated(what: str) -> str:
    """The marker a bounded copy puts where it left something out."""
    return f"<truncated: {what}>"


def bytes_text(b: bytes | bytearray | memoryview) -> str:
    """A binary value as a short string: `<2 bytes: 00ff>` (the first BYTES_SHOWN bytes, hex)."""
    b = bytes(b)
    more = "..." if len(b) > BYTES_SHOWN else ""
    return f"<{len(b)} bytes: {b[:BYTES_SHOWN].hex()}{more}>"


def bounded_copy(value: Any, *, max_depth: int = 32, max_items: int | None = None, max_str: int | None = None,
                 jsonable: bool = True) -> Any:
    """A copy of a decoded message / JSON value that is safe to print, store and write: containers nested deeper
    than `max_depth` become a `<truncated: ...>` string, lists and maps longer than `max_items` keep their first
    `max_items` entries and a marker, strings longer than `max_str` are cut with a marker.

    With `jsonable` (the run report, --json output) the copy is strict JSON (`json.dumps(..., allow_nan=False)`
    takes it): a non-finite float (NaN, inf) becomes None (null), bytes a `<N bytes: HEX>` string, numpy values
    lists and numbers, anything else its str(), and a map key that JSON cannot hold its str(). Finite numbers,
    strings and everything within the limits are kept as they are (the same JSON text as before)."""
    return _bounded(value, 1, max_depth, max_items, max_str, jsonable)


def _bounded_key(k: Any, jsonable: bool) -> Any:
    if not jsonable or isinstance(k, (str, int)) or k is None:  # bool is an int
        return k
    if isinstance(k, float):
        return k if math.isfinite(k) else ("nan" if math.isnan(k) else ("inf" if k > 0 else "-inf"))
    if isinstance(k, (bytes, bytearray)):
        return bytes_text(k)
    return str(k)


def _bounded(v: Any, depth: int, max_depth: int, max_items: int | None, max_str: int | None, jsonable: bool) -> Any:
    if isinstance(v, str):
        if max_str is not None and len(v) > max_str:
            return v[:max_str] + truncated(f"{len(v) - max_str} more characters")
        return v
    if isinstance(v, float):
        return v if not jsonable or math.isfinite(v) else None
    if v is None or isinstance(v, int):  # bool is an int
        return v
    if isinstance(v, dict):
        if depth > max_depth:
            return truncated(f"a map nested deeper than {max_depth} levels")
        out = {}
        for i, (k, x) in enumerate(v.items()):
            if max_items is not None and i >= max_items:
                out[truncated("keys")] = f"{len(v) - max_items} more"
                break
            out[_bounded_key(k, jsonable)] = _bounded(x, depth + 1, max_depth, max_items, max_str, jsonable)
        return out
    if isinstance(v, (list, tuple)):
        if depth > max_depth:
            return truncated(f"a list nested deeper than {max_depth} levels")
        items = v if max_items is None or len(v) <= max_items else v[:max_items]
        out_l = [_bounded(x, depth + 1, max_depth, max_items, max_str, jsonable) for x in items]
        if len(items) < len(v):
            out_l.append(truncated(f"{len(v) - len(items)} more items"))
        return out_l
    if not jsonable:
        return v  # bytes, numpy arrays ...: the printer shows them its own way
    if isinstance(v, (bytes, bytearray, memoryview)):
        return bytes_text(v)
    if hasattr(v, "tolist"):  # numpy arrays and scalars (numpy is not imported here)
        return _bounded(v.tolist(), depth, max_depth, max_items, max_str, jsonable)
    return str(v)
