"""Draws push_polar.png: the largest survived 0.2 s torso push per direction (`gambol bench push`), the stepping
set before and after the reach lean, the bench's 8 directions and the held-out 8 (docs/reactive.md section 8).
The figures are the benches' printed tables of the tenth session (python = cpp, cell for cell)."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

BENCH_DEG = [0, 45, 90, 135, 180, 225, 270, 315]
HELD_DEG = [22.5, 67.5, 112.5, 157.5, 202.5, 247.5, 292.5, 337.5]
ROWS = {
    "ninth session's set, bench": (BENCH_DEG, [381.2, 371.9, 418.8, 303.1, 371.9, 303.1, 418.8, 371.9], "C7", "o--"),
    "ninth session's set, held out": (HELD_DEG, [418.8, 312.5, 318.8, 296.9, 296.9, 318.8, 312.5, 418.8], "C7", "s:"),
    "with the reach lean, bench": (BENCH_DEG, [381.2, 387.5, 437.5, 378.1, 412.5, 378.1, 437.5, 387.5], "C0", "o-"),
    "with the reach lean, held out": (HELD_DEG, [421.9, 312.5, 312.5, 321.9, 321.9, 312.5, 312.5, 421.9], "C1", "s-"),
}


def main() -> None:
    fig = plt.figure(figsize=(6.4, 6.4))
    ax = fig.add_subplot(projection="polar")
    for label, (deg, force, color, style) in ROWS.items():
        th = np.radians(np.array(deg + deg[:1]))
        ax.plot(th, force + force[:1], style, color=color, label=label, lw=1.6, ms=4)
    ring = np.linspace(0, 2 * np.pi, 200)
    ax.plot(ring, np.full_like(ring, 350.0), color="C3", lw=1.0, label="350 N (issue 18)")
    ax.set_rlim(0, 460)
    ax.set_rticks([100, 200, 300, 400])
    ax.set_rlabel_position(33.75)
    ax.set_thetagrids([0, 45, 90, 135, 180, 225, 270, 315], ["+x", "+x+y", "+y", "-x+y", "-x", "-x-y", "-y", "+x-y"])
    ax.set_title("largest 0.2 s torso push survived (N), every smaller push too", fontsize=10)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, -0.32), fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(Path(__file__).with_suffix(".png"), dpi=110)


if __name__ == "__main__":
    main()
