"""Top view of the 3D walk (docs/img/walk3d_paths.png), from the simulation: the pelvis path walking straight,
turning left for 3 s and right for 6 s at full stick, and straight with 100 N pushes; footfalls marked.

    python docs/img/walk3d_paths.py [OUT.png]
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gambol.sequence import Catalog, Sequencer, load_book  # noqa: E402
from gambol.sim.harness import Harness  # noqa: E402
from gambol.sim.world import World  # noqa: E402

HERE = Path(__file__).resolve().parent
SECONDS = 20.0


def walk(turns: list[tuple[float, float]], pushes: list[dict] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis xy per tick and the xy of each footfall (swing foot touching down), for steer turns [(t, turn)]."""
    world = World("flat", pushes=pushes or [])
    catalog = Catalog.from_world(world)
    seq = Sequencer(load_book(["walk3d"], catalog), catalog, sequence="walk3d")
    harness = Harness(world, [("sequencer", seq)])
    out = harness.controllers[0][2]
    pelvis, feet = world.body_id("Pelvis"), {s: world.body_id(f"{s}Foot") for s in ("Right", "Left")}
    path, falls, state = [], [], ""
    while world.time < SECONDS - 1e-9:
        for t, turn in turns:
            if abs(world.time - t) < 0.005:
                seq.on_command({"kind": "ControllerCommand", "op": "command", "name": "steer",
                                "args": {"speed": 0.0, "turn": turn}}, out)
        harness.tick()
        path.append(world.data.xpos[pelvis, :2].copy())
        now = seq.state.name if seq.state else ""
        if now != state and now.endswith("Swing") and state.endswith("Strike"):  # the strike foot just landed
            falls.append(world.data.xpos[feet[state[: -len("Strike")]], :2].copy())
        state = now
    assert world.measurements()["falls"] == 0, "the walk fell: the picture would lie"
    return np.array(path), np.array(falls)


def main(out: Path) -> None:
    runs = [
        ("straight", [], None),
        ("full stick left for 3 s (goal +60 deg)", [(8.0, 1.0), (11.0, 0.0)], None),
        ("full stick right for 6 s (goal -120 deg)", [(8.0, -1.0), (14.0, 0.0)], None),
        ("straight, 100 N forward at 8 s and back at 14 s", [],
         [{"t": 8.0, "body": "Torso", "force": [100.0, 0.0, 0.0], "duration": 0.2},
          {"t": 14.0, "body": "Torso", "force": [-100.0, 0.0, 0.0], "duration": 0.2}]),
    ]
    fig, ax = plt.subplots(figsize=(8, 6))
    for label, turns, pushes in runs:
        path, falls = walk(turns, pushes)
        (line,) = ax.plot(path[:, 0], path[:, 1], label=label)
        ax.plot(falls[:, 0], falls[:, 1], ".", color=line.get_color(), markersize=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"walk3d, {SECONDS:.0f} s from the origin facing +x: pelvis path, dots = footfalls")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE / "walk3d_paths.png")
