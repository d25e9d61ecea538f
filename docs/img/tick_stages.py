"""Where one lockstep tick goes (docs/img/tick_stages.png): the traced `hold` graph (two processes over ZeroMQ)
against the same work in one process with no transport, measured now on this machine.

    python docs/img/tick_stages.py [OUT.png]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from gambol.benches.trace_ticks import analyse  # noqa: E402

from gambol import codec  # noqa: E402
from gambol.control import (
    ControllerRuntime,  # noqa: E402
    Outbox,  # noqa: E402
)
from gambol.hold import HoldPose  # noqa: E402
from gambol.sim.commands import apply_command  # noqa: E402
from gambol.sim.world import World  # noqa: E402

HERE = Path(__file__).resolve().parent
STAGES = ["build_send", "to_hold", "hold_step", "hold_ack", "back_from_hold", "apply", "physics"]
LABELS = {"build_send": "State packed + sent", "to_hold": "hop to the controller + decode",
          "hold_step": "controller", "hold_ack": "ack", "back_from_hold": "hop back + decode",
          "apply": "apply targets", "physics": "physics (5 substeps)"}


def graph_stages(seconds: float = 15.0) -> dict[str, float]:
    with tempfile.TemporaryDirectory(prefix="gbtr", dir="/tmp") as d:
        env = {**os.environ, "GAMBOL_TRACE_DIR": d}
        subprocess.run([sys.executable, "-m", "gambol.cli", "launch", "hold", "--lockstep", "--headless",
                        "--duration", str(seconds), "--quiet"], env=env, check=True, capture_output=True)
        out = analyse(Path(d))
    return {k: out["stages"][k]["mean_us"] for k in STAGES}


def in_process_stages(ticks: int = 1500) -> dict[str, float]:
    """The same per-tick work in one loop: what each stage costs with no process switch and no transport."""
    w = World("flat", initial_pose="Stand")
    ctl, out = HoldPose("humanoid", "Stand", "script", 0.3, 1), Outbox("hold")
    rt = ControllerRuntime(ctl, "hold")
    rt.configure()
    acc = dict.fromkeys(STAGES, 0.0)
    c = time.perf_counter
    for k in range(ticks + 100):
        t0 = c()
        payload = w.state_message(k, w.time, "sim", {})  # the sim's path: the C packer when built
        t1 = c()
        msg = codec.decode("state", payload)
        t2 = c()
        rt.on_state(msg, out)
        sent = [(topic, codec.encode(kind, k + 1, msg["time"], "hold", f)) for topic, kind, f in out.take()]
        t3 = c()
        ack = codec.encode("Ack", k, msg["time"], "hold", {"tick": k, "published": {"targets": k + 1}})
        t4 = c()
        got = [(topic, codec.decode(topic, p)) for topic, p in sent]
        codec.decode("_ack", ack)
        t5 = c()
        for topic, m in got:
            apply_command(w, topic, m, {})
        t6 = c()
        w.tick()
        t7 = c()
        if k >= 100:
            for stage, dt in zip(STAGES, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6), strict=True):
                acc[stage] += dt
    return {k: v / ticks * 1e6 for k, v in acc.items()}


def bare_step_us(steps: int = 3000) -> float:
    """This machine's speed right now: bare mj_step of the standing humanoid (its speed moves by 1.5x)."""
    import copy

    import mujoco

    w = World("flat", initial_pose="Stand")
    for _ in range(50):
        w.tick()
    d = copy.copy(w.data)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(w.model, d)
    return (time.perf_counter() - t0) / steps * 1e6


def main(out: Path) -> None:
    bare = bare_step_us()
    rows = {"graph (2 processes, ZeroMQ)": graph_stages(), "one process, no transport": in_process_stages()}
    fig, ax = plt.subplots(figsize=(9, 3.2))
    colors = plt.get_cmap("tab10").colors
    for y, stages in enumerate(rows.values()):
        left = 0.0
        for i, stage in enumerate(STAGES):
            ax.barh(y, stages[stage], left=left, color=colors[i], label=LABELS[stage] if y == 0 else None)
            left += stages[stage]
        ax.text(left + 8, y, f"{left:.0f} us = {1e4 / left:.1f}x real time", va="center", fontsize=8)
    ax.axvline(400, color="k", ls="--", lw=1)
    ax.text(405, -0.55, "25x", fontsize=8)
    ax.set_yticks(range(len(rows)), list(rows))
    ax.set_xlabel("mean wall time of one 10 ms control tick (us)")
    ax.set_xlim(0, max(sum(s.values()) for s in rows.values()) * 1.35)
    ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.28))
    ax.set_title(f"Where a lockstep tick of launch/hold.yaml goes (measured; bare mj_step {bare:.1f} us "
                 "at the time)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "tick_stages.png")
