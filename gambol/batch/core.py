"""A batch: plan the runs, run them on a backend (local pool or Ray), keep a manifest so an interrupted batch
resumes, and collect one table in grid order (docs/batch.md)."""

from __future__ import annotations

import concurrent.futures as cf
import fcntl
import hashlib
import json
import math
import os
import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO

from gambol.batch import grid as grid_mod
from gambol.batch import table as table_mod
from gambol.batch.execute import Worker, execute
from gambol.batch.progress import Progress

FINAL = ("ok", "failed", "timeout", "lost")   # how a recorded run ended
MAX_ATTEMPTS = 2                               # a lost run (its worker died) is tried once more
MAX_JOBS = 256                                 # local worker processes at once


class BatchError(ValueError):
    """A batch that cannot start (bad arguments, a folder in use): one line for the user."""


class BatchIOError(BatchError):
    """A batch that could not go on: its folder could not be written (the disk full, a folder made read-only)."""


# a run's report larger than this is taken for damage (a real one is tens of kB), not read into memory
MAX_REPORT_BYTES = 256 * 1024 * 1024


def launch_digest(path: Path) -> str:
    """What of the launch file decides a run: its text and that of the params files it names."""
    h = hashlib.sha256(path.read_bytes())
    try:
        from gambol import yamlio

        doc = yamlio.load(path)
        extra = doc.get("params_files") if isinstance(doc, dict) else None
        for name in extra or []:
            p = (path.parent / str(name))
            if p.is_file():
                h.update(p.read_bytes())
    except Exception:  # noqa: BLE001 - the launch file's own check words the error; the digest stays the text's
        pass
    return h.hexdigest()[:16]


@dataclass
class Plan:
    launch: Path
    runs: list[grid_mod.Run]
    duration: float | None
    runner: str
    label_keys: list[str]
    fields: list[str]
    timeout: float
    context: dict[str, Any] = field(default_factory=dict)

    def job(self, run: grid_mod.Run, launch: str | None = None) -> dict[str, Any]:
        return {"launch": launch or str(self.launch), "set": run.set_args(), "duration": self.duration,
                "runner": self.runner, "key": run.key, "index": run.index}


# a check of at least this many distinct values says its progress (the launch file is loaded once a value, about
# 1 ms each: the largest axis a command line holds, some 20000 values, is 20 s of checking); fewer are silent
CHECK_PROGRESS_MIN = 200


class CheckProgress:
    """`gambol batch: checking the grid against FILE: I/N distinct values` on ``stream`` while validate loads the
    launch file once a value: redrawn in place on a terminal (each 1 %), one line each tenth in a log."""

    def __init__(self, stream: TextIO, total: int, launch: Path, who: str = "gambol batch") -> None:
        self.stream, self.total, self.launch, self.who = stream, total, launch, who
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.shown = -1

    def update(self, done: int) -> None:
        step = done * (100 if self.tty else 10) // max(1, self.total)
        if step == self.shown:
            return
        self.shown = step
        text = f"{self.who}: checking the grid against {self.launch.name}: {done}/{self.total} distinct values"
        self.stream.write("\r\x1b[K" + text if self.tty else text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self.shown >= 0:
            self.stream.write("\n")
            self.stream.flush()


def validate(launch: Path, runs: list[grid_mod.Run], axes: list[grid_mod.Axis], option: str = "--grid",
             progress: TextIO | None = None, who: str = "gambol batch") -> None:
    """Load the launch file once per distinct axis value (not once per combination), so a bad value is refused
    naming its --grid argument (``option``) before any run starts. ``progress``: a stream for a CheckProgress
    when there are at least CHECK_PROGRESS_MIN distinct values (None: silent)."""
    from gambol import launchfile

    if not runs:
        return
    base = runs[0].overrides
    tried: set[str] = set()
    todo: list[tuple[grid_mod.Axis | None, Any, list[str]]] = []
    for axis in axes or [None]:
        for value in (axis.values if axis else [None]):
            over = dict(base)
            if axis is not None:
                over[axis.key] = value
            sets = [f"{k}={json.dumps(v)}" for k, v in grid_mod.expand(over).items()]
            sig = grid_mod.canonical(sets)
            if sig in tried:
                continue
            tried.add(sig)
            todo.append((axis, value, sets))
    shown = (CheckProgress(progress, len(todo), launch, who)
             if progress is not None and len(todo) >= CHECK_PROGRESS_MIN else None)
    try:
        for done, (axis, value, sets) in enumerate(todo):
            if shown is not None:
                shown.update(done)
            try:
                launchfile.load(launch, launchfile.parse_set(sets), lockstep=True)
            except launchfile.LaunchError as exc:
                where = f"{option} {axis.key}={json.dumps(value)}: " if axis is not None else ""
                raise BatchError(f"{where}{exc}") from None
        if shown is not None:
            shown.update(len(todo))
    finally:
        if shown is not None:
            shown.close()


def make_plan(launch: str, grid_items: list[str], set_items: list[str], seeds: str | None,
              duration: float | None, runner: str, fields: list[str], timeout: float | None = None,
              check: bool = True, max_runs: int = grid_mod.MAX_RUNS, progress: TextIO | None = None) -> Plan:
    from gambol import launchfile

    launchfile.check_duration(duration)  # the numbers first: refused before a big grid is built
    check_timeout(timeout)
    path = launchfile.find_launch_file(launch).resolve()
    axes = grid_mod.parse_grid(grid_items)
    sets = grid_mod.parse_sets(set_items)
    runs = grid_mod.build_runs(axes, sets, grid_mod.parse_seeds(seeds, limit=max_runs), limit=max_runs)
    if check:
        validate(path, runs, axes, progress=progress)
    label_keys = [a.key for a in axes] + (["sim.seed"] if seeds else [])
    return plan_of(path, runs, label_keys, duration, runner, fields, timeout)


def check_timeout(timeout: float | None) -> None:
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise BatchError(f"--timeout {timeout:g}: must be a finite number of wall seconds > 0")


def plan_of(path: Path, runs: list[grid_mod.Run], label_keys: list[str], duration: float | None, runner: str,
            fields: list[str], timeout: float | None = None) -> Plan:
    """A plan for runs already made (gambol tune makes its own): the duration settled, the runs keyed."""
    from gambol import launchfile

    where = "--duration"
    if duration is None:
        duration = launchfile.load(path, lockstep=True).duration
        where = f"{path}: duration"
    if duration is None:
        raise BatchError(f"{path}: the launch file sets no duration: give --duration S (a batch run must end)")
    launchfile.check_duration(duration, where)  # gambol launch's limits (finite, > 0, at most MAX_DURATION)
    check_timeout(timeout)
    context = {"launch": launch_digest(path), "duration": duration, "runner": runner}
    for r in runs:
        r.key = grid_mod.run_key(r.overrides, context)
    # generous: start-up of the graph's processes plus the run at a few times real time on a loaded machine
    timeout = float(timeout) if timeout else max(120.0, 20.0 * float(duration))
    return Plan(path, runs, float(duration), runner, label_keys, fields, timeout, context)


class Backend(Protocol):
    capacity: int

    def submit(self, plan: Plan, run: grid_mod.Run, out: Path) -> cf.Future: ...

    def collect(self, fut: cf.Future, out: Path) -> dict[str, Any]: ...

    def cancel(self, futures: list[cf.Future]) -> None:
        """End these in-flight runs (the batch is stopping); return once they have ended."""

    def close(self) -> None: ...


class LocalBackend:
    """`--jobs N` worker processes on this machine, each running run after run (`fresh`: a new process for every
    run). A crash or a hang is one run's either way: that worker is ended and the next run gets a new one."""

    def __init__(self, jobs: int, fresh: bool = False) -> None:
        if jobs < 1:
            raise BatchError(f"--jobs {jobs}: at least 1")
        self.capacity = jobs
        self.fresh = fresh
        self.cancelling = threading.Event()
        self.pool = cf.ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="gambol-batch")
        self.local = threading.local()  # one Worker per pool thread (the thread that started it owns it:
        self.workers: list[Worker] = []  # PR_SET_PDEATHSIG follows the parent thread)
        self.lock = threading.Lock()

    def _execute(self, job: dict[str, Any], out: Path, timeout: float) -> dict[str, Any]:
        if self.fresh:
            return execute(job, out, timeout, self.cancelling)
        w = getattr(self.local, "worker", None)
        if w is None:
            w = self.local.worker = Worker()
            with self.lock:
                self.workers.append(w)
        return w.execute(job, out, timeout, self.cancelling)

    def submit(self, plan: Plan, run: grid_mod.Run, out: Path) -> cf.Future:
        return self.pool.submit(self._execute, plan.job(run), out, plan.timeout)

    def collect(self, fut: cf.Future, out: Path) -> dict[str, Any]:
        return fut.result()

    def cancel(self, futures: list[cf.Future]) -> None:
        self.cancelling.set()
        cf.wait(futures)
        self.cancelling.clear()

    def close(self) -> None:
        self.cancelling.set()
        # each worker is closed on the thread that started it (its PR_SET_PDEATHSIG parent), then the pool ends
        for _ in range(self.capacity):
            self.pool.submit(self._close_mine)
        self.pool.shutdown(wait=True)
        for w in self.workers:  # any a thread did not get to
            w.close()

    def _close_mine(self) -> None:
        w = getattr(self.local, "worker", None)
        if w is not None:
            w.close()


class Manifest:
    """manifest.jsonl in the batch folder: one line per finished run, keyed by the run's key; the last line of a
    key wins. Appended and flushed as each run ends, so a batch killed at any point loses no finished run.
    A damaged line (cut by a kill or a full disk mid-write, edited by hand, junk) is skipped and counted in
    ``damaged``: its run is simply run again."""

    def __init__(self, out: Path) -> None:
        self.path = out / "manifest.jsonl"
        self.entries: dict[str, dict[str, Any]] = {}
        self.damaged = 0
        self.ends_clean = True   # the file ends with a newline (a cut last line must not swallow the next)
        if self.path.exists():
            try:
                data = self.path.read_bytes()
            except OSError as exc:
                raise BatchError(f"{self.path}: cannot read: {exc.strerror or exc}") from None
            self.ends_clean = not data or data.endswith(b"\n")
            good: list[bytes] = []
            junk: list[bytes] = []
            for line in data.split(b"\n"):
                if not line.strip():
                    continue
                try:
                    e = json.loads(line.decode())
                except ValueError:  # not UTF-8, or not JSON: a cut line or junk
                    e = None
                if (isinstance(e, dict) and isinstance(e.get("key"), str) and e["key"]
                        and e.get("status") in FINAL and isinstance(e.get("attempts", 0), int)
                        and isinstance(e.get("error", ""), str)):
                    self.entries[e["key"]] = e
                    good.append(line)
                else:
                    junk.append(line)
            if junk:  # moved aside (kept, said once), so the manifest stays one entry a line
                self.damaged = len(junk)
                try:
                    with open(self.damaged_path, "ab") as fh:
                        fh.write(b"".join(ln + b"\n" for ln in junk))
                    tmp = self.path.with_name(".manifest.jsonl.tmp")
                    tmp.write_bytes(b"".join(ln + b"\n" for ln in good))
                    tmp.replace(self.path)
                    self.ends_clean = True
                except OSError as exc:
                    raise BatchIOError(f"{self.path}: cannot rewrite it without its damaged lines: "
                                       f"{exc.strerror or exc}") from None

    @property
    def damaged_path(self) -> Path:
        return self.path.with_name("manifest.damaged.jsonl")

    def record(self, entry: dict[str, Any]) -> None:
        line = json.dumps(entry, sort_keys=True) + "\n"
        try:
            with open(self.path, "a") as fh:
                fh.write(line if self.ends_clean else "\n" + line)
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:
            self.ends_clean = False  # some of the line may be there
            raise BatchIOError(f"{self.path}: cannot write: {exc.strerror or exc}") from None
        self.ends_clean = True
        self.entries[entry["key"]] = entry


def _lock(out: Path) -> int:
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.read(fd, 64).decode(errors="replace").strip()
        os.close(fd)
        raise BatchError(f"{out}: another batch is running in this folder (pid {holder or '?'})") from None
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    return fd


@dataclass
class Outcome:
    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    files: list[Path]
    interrupted: bool
    ran: int
    skipped: int
    wall_s: float
    # a Ctrl-C that came after the last run, while the table was written (held until it was whole): the batch had
    # nothing left to stop, but a caller with more to do (a tune's next generation) must stop
    stop_asked: bool = False


def report_fields(out: Path, key: str, fields: list[str]) -> dict[str, Any] | None:
    """The table's cells of a run from its report.json; None when it is missing, not a JSON object (junk,
    cut), or larger than any real report."""
    path = out / "runs" / key / "report.json"
    try:
        if path.stat().st_size > MAX_REPORT_BYTES:
            return None
        report = json.loads(path.read_bytes().decode())
    except (OSError, ValueError):
        return None
    if not isinstance(report, dict):
        return None
    return {f: table_mod.cell(table_mod.get_field(report, f)) for f in fields}


def rows_of(plan: Plan, out: Path, manifest: Manifest,
            cells: dict[str, dict[str, Any] | None] | None = None) -> list[dict[str, Any]]:
    """``cells``: the report cells already read (by key), not read again."""
    cells = cells if cells is not None else {}
    rows = []
    for r in plan.runs:
        e = manifest.entries.get(r.key)
        row: dict[str, Any] = {"index": r.index, **{k: table_mod.cell(r.labels.get(k)) for k in plan.label_keys},
                               "status": e["status"] if e else "pending", "error": (e or {}).get("error", ""),
                               "attempts": (e or {}).get("attempts", 0)}
        got = None
        if e is not None and e.get("status") in ("ok", "failed"):  # a hung or lost run's leftovers say nothing
            got = cells[r.key] if r.key in cells else report_fields(out, r.key, plan.fields)
        for f in plan.fields:
            row[f] = got[f] if got is not None else None
        rows.append(row)
    return rows


def run(plan: Plan, backend: Backend, out: Path, *, progress: bool = True, retry_failed: bool = False,
        on_result: Any = None, log: Any = None) -> Outcome:
    """Run every run of ``plan`` that ``out`` has not finished; collect the table. Ctrl-C / SIGTERM stop it
    (in-flight runs are cancelled and not recorded): the same call again resumes."""
    say = log or (lambda text: print(text, file=sys.stderr))
    check_out(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        lock_fd = _lock(out)
    except OSError as exc:
        raise BatchError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
    t0 = time.monotonic()
    try:
        manifest = Manifest(out)
        before = _read_json(out / "batch.json")
        try:
            _write_atomic(out / "batch.json", json.dumps({
                "launch": str(plan.launch), "duration": plan.duration, "runner": plan.runner, "fields": plan.fields,
                "labels": plan.label_keys, "runs": len(plan.runs), "context": plan.context}, indent=1))
        except OSError as exc:
            raise BatchError(f"--out {out}: cannot write there: {exc.strerror or exc}") from None
        cells: dict[str, dict[str, Any] | None] = {}
        bad = {"reports": 0, "edited": 0}

        def done(r: grid_mod.Run) -> bool:
            e = manifest.entries.get(r.key)
            if e is None or e["status"] == "lost":
                return False
            if "overrides" in e and e["overrides"] != r.overrides:  # edited by hand: not this run's answer
                bad["edited"] += 1
                return False
            if retry_failed and e["status"] != "ok":
                return False
            if e["status"] == "ok" or e.get("report"):   # it wrote a report: the table needs it
                got = report_fields(out, r.key, plan.fields)
                if got is None:
                    bad["reports"] += 1
                    return False
                cells[r.key] = got
            return True

        # runs with the same key are one run (`push.direction=[+y, 90]`, two tune candidates alike): run once,
        # into its one folder; every such row shows its result
        distinct = distinct_runs(plan.runs)
        todo = deque(r for r in distinct if not done(r))
        skipped = len(distinct) - len(todo)
        for note in _resume_notes(out, plan, manifest, bad, before):
            say(f"gambol batch: {note}")
        bar = Progress(len(distinct), skipped, enabled=progress)
        if skipped:
            bar.show(f"resumed: {skipped} runs already done in {out}")
        attempts: dict[str, int] = {}
        inflight: dict[cf.Future, grid_mod.Run] = {}
        stop = threading.Event()
        prev = {}

        def on_signal(*_: Any) -> None:
            stop.set()

        if threading.current_thread() is threading.main_thread():
            prev = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        ran = 0
        try:
            while (todo or inflight) and not stop.is_set():
                while todo and len(inflight) < backend.capacity:
                    r = todo.popleft()
                    attempts[r.key] = attempts.get(r.key, 0) + 1
                    inflight[backend.submit(plan, r, out / "runs" / r.key)] = r
                finished, _ = cf.wait(list(inflight), timeout=0.5, return_when=cf.FIRST_COMPLETED)
                for fut in sorted(finished, key=lambda f: inflight[f].index):
                    r = inflight.pop(fut)
                    try:
                        res = backend.collect(fut, out / "runs" / r.key)
                    except Exception as exc:  # noqa: BLE001 - the backend lost the task (a Ray worker died)
                        res = {"status": "lost", "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:300]}"
                               if str(exc) else type(exc).__name__}
                    if res["status"] == "cancelled":
                        continue
                    if res["status"] == "lost" and attempts[r.key] < MAX_ATTEMPTS:
                        todo.appendleft(r)
                        bar.show(f"run {r.index} lost ({res['error'][:80]}): retrying")
                        continue
                    entry = {"key": r.key, "index": r.index, "overrides": r.overrides, "status": res["status"],
                             "error": res.get("error", ""), "attempts": attempts[r.key],
                             "wall_s": res.get("wall_s"),
                             "report": (out / "runs" / r.key / "report.json").is_file()}
                    manifest.record(entry)
                    cells.pop(r.key, None)
                    ran += 1
                    if on_result is not None:
                        on_result(r, entry)
                    bar.update(res["status"] == "ok", "" if res["status"] == "ok"
                               else f"run {r.index} {res['status']}: {res.get('error', '')[:100]}")
            stop_requested = stop.is_set()
            if inflight:  # stopped: those runs are not recorded, a resume runs them
                backend.cancel(list(inflight))
                inflight.clear()
            # the table is written with the handlers still ours: a Ctrl-C now is ignored (nothing is left to
            # stop), so it cannot leave a table, a summary or a lock half-written
            rows = rows_of(plan, out, manifest, cells)
            cols = table_mod.columns(plan.label_keys, plan.fields)
            summary = table_mod.summarize(rows, plan.fields)
            summary["interrupted"] = stop_requested
            try:
                files = table_mod.write_table(rows, cols, out)
                _write_atomic(out / "summary.json", json.dumps(summary, indent=1))
            except OSError as exc:
                raise BatchIOError(f"{out}: cannot write the table: {exc.strerror or exc}") from None
            files.append(out / "summary.json")
        finally:
            if inflight:  # an error here: those runs are not recorded, a resume runs them
                backend.cancel(list(inflight))
            for s, h in prev.items():
                signal.signal(s, h)
            bar.close()
        return Outcome(rows, summary, files, stop_requested, ran, skipped, time.monotonic() - t0,
                       stop_asked=stop.is_set())
    finally:
        os.close(lock_fd)


def distinct_runs(runs: list[grid_mod.Run]) -> list[grid_mod.Run]:
    """The runs with the first of each key, in order (all of them when no two are alike)."""
    seen: set[str] = set()
    out = []
    for r in runs:
        if r.key not in seen:
            seen.add(r.key)
            out.append(r)
    return out


def check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise BatchError(f"--out {out}: is a file, not a folder")


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_bytes().decode()) if path.stat().st_size < 1 << 20 else None
    except (OSError, ValueError):
        return None


def _resume_notes(out: Path, plan: Plan, manifest: Manifest, bad: dict[str, int], before: Any) -> list[str]:
    """What a resume found in the folder that it does not take: said, never silently dropped or mixed in."""
    notes = []
    if manifest.damaged:
        notes.append(f"{manifest.path}: {manifest.damaged} damaged line{'s' * (manifest.damaged != 1)} (cut by a "
                     f"kill or a full disk, junk, or edited) moved to {manifest.damaged_path.name}: a run whose line "
                     "it was runs again")
    if bad["edited"]:
        notes.append(f"{manifest.path}: {bad['edited']} entr{'ies' if bad['edited'] != 1 else 'y'} whose "
                     "overrides do not match their key (edited by hand): those runs run again")
    if bad["reports"]:
        whose = "runs'" if bad["reports"] != 1 else "run's"
        notes.append(f"{out / 'runs'}: {bad['reports']} finished {whose} report.json missing or damaged: those runs "
                     "run again")
    keys = {r.key for r in plan.runs}
    other = sum(k not in keys for k in manifest.entries)
    if other:
        was = before.get("launch") if isinstance(before, dict) else None
        why = (f"a batch of {was}" if was and was != str(plan.launch)
               else "another grid, or a changed launch file, params file, duration or runner")
        notes.append(f"{out}: {other} finished run{'s' * (other != 1)} in its manifest {'are' if other != 1 else 'is'}"
                     f" not in this batch ({why}): kept there, not in this table")
    return notes
