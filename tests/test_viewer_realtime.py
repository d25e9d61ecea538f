"""The viewer does not slow the physics: launch/stand.yaml in realtime with and without a viewer node, under Xvfb.

As a test it runs 2 simulated seconds each. As a script (``python tests/test_viewer_realtime.py``) it runs
10 s each, prints the numbers for docs/viewer.md and saves docs/img/viewer.png (a screenshot of the viewer
window under Xvfb, read from Xvfb's frame buffer file) and docs/img/frame.png (a frame of `gambol render`).
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import yaml
from ui_support import need_commands

ROOT = Path(__file__).resolve().parents[1]
STAND = ROOT / "launch" / "stand.yaml"


@contextmanager
def xvfb(fbdir: Path | None = None) -> Iterator[str]:
    """A private Xvfb; yields its DISPLAY. With ``fbdir`` the screen is also the file fbdir/Xvfb_screen0 (XWD)."""
    r, w = os.pipe()
    cmd = ["Xvfb", "-displayfd", str(w), "-screen", "0", "1024x768x24", "-nolisten", "tcp"]
    if fbdir is not None:
        cmd += ["-fbdir", str(fbdir)]
    proc = subprocess.Popen(cmd, pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    try:
        with os.fdopen(r) as fh:
            yield ":" + fh.readline().strip()
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def launch_file(base: Path, viewer: bool, extra_nodes: list[dict] | None = None, pushes: list | None = None) -> Path:
    doc = yaml.safe_load(STAND.read_text())
    if pushes:
        doc["nodes"][0]["params"]["pushes"] = pushes
    doc["nodes"] += extra_nodes or []
    if viewer:
        doc["nodes"].append({"id": "viewer", "node": "viewer", "gui": True})
    path = base / ("stand_viewer.yaml" if viewer else "stand_plain.yaml")
    path.write_text(yaml.safe_dump(doc))
    return path


def run_stand(base: Path, display: str, seconds: float, viewer: bool, *, file: Path | None = None,
              record: Path | None = None, during=None) -> dict:
    """One realtime run; ``during(proc)`` is called while it runs (e.g. to take a screenshot)."""
    file = file or launch_file(base, viewer)
    tag = file.stem
    report = base / f"{tag}.json"
    cmd = [sys.executable, "-m", "gambol.cli", "launch", str(file), "--duration", str(seconds), "--report",
           str(report), "--run-dir", str(base / f"run-{tag}"), "--quiet"]
    if record:
        cmd += ["--record", str(record)]
    env = {**os.environ, "DISPLAY": display}
    env.pop("MUJOCO_GL", None)
    proc = subprocess.Popen(cmd, env=env, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        if during is not None:
            during(proc)
        _, err = proc.communicate(timeout=seconds * 10 + 60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-3000:]
    rep = json.loads(report.read_text())
    m = rep["measurements"]
    out = {"realtime_factor": rep["realtime_factor"], "late_fraction": m["late_fraction"],
           "max_lateness_ms": m["max_lateness_ms"], "sim_time": rep["sim_time"]}
    if viewer:
        v = rep["node_reports"].get("viewer") or {}
        out.update({"viewer_frames": v.get("frames"), "viewer_states_seen": v.get("states_seen"),
                    "viewer_headless": v.get("headless"), "viewer_draw_ms": v.get("sync_ms_mean"),
                    "viewer_first_frame_t": v.get("first_frame_t")})
    return out


def read_xwd(path: Path) -> np.ndarray:
    """The RGB pixels of an XWD file (Xvfb -fbdir writes its screen as one): 32-bit TrueColor, LSB first."""
    data = path.read_bytes()
    fields = struct.unpack(">25I", data[:100])
    header_size, width, height, bytes_per_line, ncolors = fields[0], fields[4], fields[5], fields[12], fields[19]
    if fields[11] != 32 or fields[7] != 0:
        raise ValueError(f"{path}: only 32-bit LSB-first XWD is handled (bpp {fields[11]}, order {fields[7]})")
    px = np.frombuffer(data, np.uint8, count=height * bytes_per_line, offset=header_size + 12 * ncolors)
    return px.reshape(height, bytes_per_line // 4, 4)[:, :width, [2, 1, 0]].copy()


def test_a_viewer_under_xvfb_does_not_slow_a_realtime_run(short_tmp: Path) -> None:
    need_commands("Xvfb", "xvfb-run", install="xvfb")
    with xvfb() as display:
        plain = run_stand(short_tmp, display, 2.0, viewer=False)
        seen = run_stand(short_tmp, display, 2.0, viewer=True)
    # it drew while the sim ran (fewer frames than asked when the machine is busy: that is the viewer yielding),
    # from the run's start: the window opens before the handshake, so the sim starts once it is up (it opened
    # after it, and on a busy machine a window 1.5 s late drew 2 frames of a 2 s run)
    assert seen["viewer_headless"] is False and seen["viewer_frames"] >= 5, seen
    assert seen["viewer_first_frame_t"] is not None and seen["viewer_first_frame_t"] < 1.0, seen
    assert plain["realtime_factor"] > 0.95, plain
    # the physics keeps the wall clock with the viewer drawing next to it
    assert seen["realtime_factor"] > 0.95 * plain["realtime_factor"], (plain, seen)


def main() -> None:  # pragma: no cover - the measurement for docs/viewer.md
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    base = Path(tempfile.mkdtemp(prefix="gbv", dir="/tmp"))
    img_dir = ROOT / "docs" / "img"
    img_dir.mkdir(parents=True, exist_ok=True)
    results = {}
    with xvfb(base) as display:
        for viewer in (False, True, False, True):
            r = run_stand(base, display, seconds, viewer)
            results.setdefault("with_viewer" if viewer else "without_viewer", []).append(r)
        # a screenshot of the viewer during a run with a controller and a push (so the overlay has something)
        shot_file = launch_file(base, True, [{"id": "hold", "node": "hold",
                                              "params": {"pose": "Stand", "layer": "keyframe", "expiry": 0.3}}],
                                pushes=[{"t": 3.0, "body": "Torso", "force": [400, 0, 0], "duration": 0.2}])
        shot_file = shot_file.rename(base / "shot.yaml")

        def grab(proc) -> None:
            run_dir = base / "run-shot"
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and proc.poll() is None:
                g = run_dir / "graph.json"
                if g.exists() and "viewer" in g.read_text():
                    break
                time.sleep(0.05)
            time.sleep(5.2)  # ~3.6 s of simulated time after the start: mid-fall after the push at 3 s
            screen = read_xwd(base / "Xvfb_screen0")
            ys, xs = np.nonzero(screen.max(axis=2) > 0)  # the window; the rest of the root window is black
            plt.imsave(img_dir / "viewer.png", screen[: ys.max() + 1, : xs.max() + 1])

        run_stand(base, display, 6.0, True, file=shot_file, record=base / "shot.log", during=grab)
    from gambol.media.render import render_log

    frames: list[np.ndarray] = []
    render_log(base / "shot.log", base / "shot.mp4", fps=30, width=640, height=480, start=3.55, end=3.6,
               progress=False, on_frame=lambda i, img: frames.append(img))
    plt.imsave(img_dir / "frame.png", frames[0])
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
