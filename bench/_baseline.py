"""Same-run bare baselines for every `gambol bench` (issue 20): this machine's speed drifts 2-4x within an
hour, so a figure means something only beside the bare path measured in the same minutes, as a ratio.

Three building blocks, each measured *interleaved* with the work it is the baseline of (alternating blocks,
as `gambol bench bus` does), so a burst of load from other processes hits both alike:

- :func:`interleave`: run several measured callables in alternating rounds, collect each one's results.
- :class:`PhysicsMeter`: wall time per simulated second of some work (a trial, a graph run) against bare
  ``mj_step`` of the same model per simulated second. After each measured block it runs a short bare block on
  a copy of the block's starting ``MjData`` (warm start included). ``report()`` gives
  ``{wall_per_sim_s, bare_wall_per_sim_s, ratio, ...}``; ratio = work / bare (1 = as fast as bare physics).
- :func:`bare_pyzmq_rtt_us` / :class:`BarePyzmq`: the bare pyzmq PUB/SUB round trip (a plain pyzmq echo
  process, no gambol code), the same one `gambol bench bus` uses, in blocks one can interleave.

Field names every bench uses for them (docs/performance.md, "Baselines"): the figure, ``bare_*`` for the
baseline measured the same way, ``*ratio*`` for figure / baseline.
"""

from __future__ import annotations

import atexit
import copy
import math
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


def interleave(blocks: dict[str, Callable[[], Any]], rounds: int) -> dict[str, list[Any]]:
    """Call every block once per round, in order, ``rounds`` times; each block's results in a list."""
    out: dict[str, list[Any]] = {k: [] for k in blocks}
    for _ in range(rounds):
        for name, fn in blocks.items():
            out[name].append(fn())
    return out


def ratio(value: float, base: float) -> float | None:
    """value / base, or None when either is missing or not a positive finite number."""
    if value is None or base is None or not (math.isfinite(value) and math.isfinite(base)) or base <= 0:
        return None
    return value / base


def percentiles(values: Any) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max()), "mean": float(a.mean())}


# -- bare physics ---------------------------------------------------------------------------------------
def bare_step_s(model: Any, data: Any, steps: int) -> float:
    """Wall seconds per bare ``mj_step`` of ``steps`` steps in a Python loop on ``data`` (advanced)."""
    import mujoco

    step = mujoco.mj_step
    t0 = time.perf_counter()
    for _ in range(steps):
        step(model, data)
    return (time.perf_counter() - t0) / steps


def bare_wall_per_sim_s(model: Any, data: Any, sim_s: float = 0.5) -> float:
    """Bare physics' wall seconds per simulated second: ``mj_step`` for ``sim_s`` simulated seconds on a
    copy of ``data`` (the caller's data is left alone)."""
    steps = max(1, int(round(sim_s / model.opt.timestep)))
    return bare_step_s(model, copy.copy(data), steps) / model.opt.timestep


class PhysicsMeter:
    """Work's wall time per simulated second against bare ``mj_step`` of the same scene, interleaved.

    ``with meter.block(world): ...run world...`` times the block, takes its simulated seconds from
    ``world.time`` (or pass ``sim_s`` to ``add`` for work done elsewhere, e.g. another process), then runs
    ``bare_sim_s`` simulated seconds of bare ``mj_step`` on a copy of the world's state at the block's start.
    """

    def __init__(self, bare_sim_s: float = 0.5) -> None:
        self.bare_sim_s = bare_sim_s
        self.wall_s = 0.0
        self.sim_s = 0.0
        self.bare_wall_s = 0.0
        self.bare_sim_total = 0.0
        self.blocks = 0

    def add(self, wall_s: float, sim_s: float, model: Any, data: Any) -> None:
        """One measured block (``wall_s`` for ``sim_s`` simulated seconds), then its bare block."""
        self.wall_s += wall_s
        self.sim_s += sim_s
        self.blocks += 1
        steps = max(1, int(round(self.bare_sim_s / model.opt.timestep)))
        self.bare_wall_s += bare_step_s(model, copy.copy(data), steps) * steps
        self.bare_sim_total += steps * model.opt.timestep

    @contextmanager
    def block(self, world: Any) -> Iterator[None]:
        start = copy.copy(world.data)
        t_sim = float(world.time)
        t0 = time.perf_counter()
        yield
        wall = time.perf_counter() - t0
        self.add(wall, float(world.time) - t_sim, world.model, start)

    def report(self) -> dict[str, Any]:
        work = self.wall_s / self.sim_s if self.sim_s > 0 else None
        bare = self.bare_wall_s / self.bare_sim_total if self.bare_sim_total > 0 else None
        r = ratio(work, bare) if work is not None and bare is not None else None
        return {"wall_per_sim_s": _round(work), "bare_wall_per_sim_s": _round(bare),
                "ratio": _round(r), "sim_s": round(self.sim_s, 3), "bare_sim_s": round(self.bare_sim_total, 3),
                "blocks": self.blocks, "baseline": "bare mj_step of the same model, interleaved per block"}


def _round(x: float | None, digits: int = 6) -> float | None:
    return None if x is None else round(x, digits)


# -- bare pyzmq -----------------------------------------------------------------------------------------
class BarePyzmq:
    """A live bare pyzmq ping-pong (``gambol.benches.bus.bare_session``: PUB/SUB to a plain pyzmq echo
    process, blocking receives, a state-sized payload). ``block(n)`` measures ``n`` round trips (us)."""

    def __init__(self, payload_floats: int = 120) -> None:
        self.payload = np.linspace(-1.0, 1.0, payload_floats).tobytes()
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._cm: Any = None
        self._pair: tuple[Callable[[int], None], Callable[[], Any]] | None = None
        self.rtt_us: list[float] = []

    def open(self) -> BarePyzmq:
        """Start the echo process and warm up; ``close()`` ends it (and an exit on an error does too)."""
        from gambol.benches.bus import bare_session, pingpong

        self.pingpong = pingpong
        self._tmp = tempfile.TemporaryDirectory(prefix="gbz", dir="/tmp")
        self._cm = bare_session(Path(self._tmp.name), self.payload)
        self._pair = self._cm.__enter__()
        atexit.register(self.close)
        pingpong(*self._pair, 0, warmup=200)
        return self

    def block(self, n: int = 500) -> np.ndarray:
        assert self._pair is not None, "BarePyzmq.open() first"
        us = self.pingpong(*self._pair, n, warmup=20)
        self.rtt_us.extend(us.tolist())
        return us

    def report(self) -> dict[str, float]:
        return {k: round(v, 2) for k, v in percentiles(self.rtt_us).items()} if self.rtt_us else {"n": 0}

    def close(self) -> None:
        cm, tmp = self._cm, self._tmp
        self._cm = self._tmp = self._pair = None
        atexit.unregister(self.close)
        try:
            if cm is not None:
                cm.__exit__(None, None, None)
        finally:
            if tmp is not None:
                tmp.cleanup()

    def __enter__(self) -> BarePyzmq:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


def bare_pyzmq_rtt_us(n: int = 2000) -> dict[str, float]:
    """One block of ``n`` bare pyzmq round trips (p50/p99/max/mean, us) with its own echo process."""
    with BarePyzmq() as z:
        z.block(n)
        return z.report()
