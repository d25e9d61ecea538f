"""`gambol plot LOG --out plot.png`: joint target vs actual, COM, pelvis height with the fall line, events."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_recorder_damage import make_log

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fall_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("plot") / "fall.log"
    make_log(path, seconds=2.0)
    return path


def test_plot_cli_writes_a_png(fall_log: Path, tmp_path: Path) -> None:
    import matplotlib.image

    out = tmp_path / "plot.png"
    res = subprocess.run([sys.executable, "-m", "gambol.cli", "plot", str(fall_log), "--out", str(out),
                          "--joints", "right_knee", "waist_y"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(out)
    assert img.shape[0] > 400 and img.shape[1] > 600
    assert img[..., :3].std() > 0.05  # drawn, not an empty canvas
    assert "201 states" in res.stderr and "right_knee, waist_y" in res.stderr


def test_plotted_series_come_from_the_log(fall_log: Path) -> None:
    from gambol.media.plot import FALL_FRACTION, load_series

    s = load_series(fall_log, ["right_knee"])
    assert len(s["t"]) == 201 and s["t"][0] == 0.0 and s["t"][-1] == pytest.approx(2.0)
    assert s["q"].shape == s["target"].shape == (201, 1)
    assert np.isfinite(s["target"]).all()
    assert s["root"] == "Pelvis" and s["standing_height"] > 0.5
    # the push at 0.5 s fells the character: the pelvis goes below the fall line and a fall event is there
    fall_line = FALL_FRACTION * s["standing_height"]
    assert s["root_z"][0] > fall_line > s["root_z"][-1]
    falls = [e for e in s["events"] if e["kind"] == "fall"]
    assert falls and 0.5 < falls[0]["t"] < 2.0
    first_below = s["t"][np.argmax(s["root_z"] < fall_line)]
    assert abs(falls[0]["t"] - first_below) <= 0.02
    assert s["com"].shape == (201, 3)


def test_plot_names_unknown_joints(fall_log: Path, tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "gambol.cli", "plot", str(fall_log), "--out",
                          str(tmp_path / "x.png"), "--joints", "tail_wag"], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert res.returncode == 2 and "tail_wag" in res.stderr and "right_knee" in res.stderr
