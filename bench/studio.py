"""`gambol bench studio`: from a slider move in the studio's page to the sim applying the new target.

Runs `gambol studio` (the sim in realtime plus the studio node) in a fresh project folder, opens its page in
Debian's chromium (Playwright, no browser download) and, in the page, moves the right elbow's slider N times:
each move is timed from the slider's `input` event to the first pushed State frame whose applied target
(`State.target`) for that joint is the new value, i.e. browser -> WebSocket -> studio node -> bus -> sim tick ->
State -> studio node -> WebSocket -> browser; the sim's own part is a fraction of that. Meanwhile the page
draws the 3D view as a person sees it, and its frame rate is sampled (`fps`). The sim's `late_fraction` (ticks
that started late in realtime) comes from the run report when the studio ends.

Baseline in the same run: a bare pyzmq REQ/REP round trip over TCP on localhost (no gambol code), so the
latency can be read as a ratio on a loaded machine.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import zmq

PROBE_JS = """
async (n) => {
  const S = window.studio, j = 'right_elbow', idx = S.jointNames.indexOf(j);
  const slider = document.getElementById('s-' + j);
  const lat = [];
  for (let k = 0; k < n; k++) {
    const deg = 20 + (k % 2) * 40 + (k % 7);
    const got = new Promise((res) => { S.frameHook = (f) => {
      if (f.target.length && Math.abs(f.target[idx] * 57.29578 - deg) < 0.3) {
        S.frameHook = null; res(performance.now());
      } }; });
    slider.value = deg;
    const t0 = performance.now();
    slider.dispatchEvent(new Event('input'));
    const t1 = await Promise.race([got, new Promise((r) => setTimeout(() => r(null), 2000))]);
    lat.push(t1 === null ? null : t1 - t0);
    await new Promise((r) => setTimeout(r, 40));
  }
  return lat;
}
"""


def zmq_round_trip(n: int = 2000) -> dict[str, float]:
    """Bare pyzmq REQ/REP round trips (ms) over TCP on localhost: the same-run baseline."""
    ctx = zmq.Context()
    rep, req = ctx.socket(zmq.REP), ctx.socket(zmq.REQ)
    port = rep.bind_to_random_port("tcp://127.0.0.1")
    req.connect(f"tcp://127.0.0.1:{port}")
    import threading

    def echo() -> None:
        for _ in range(n + 50):
            rep.send(rep.recv())

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    payload = b"x" * 200
    times = []
    for i in range(n + 50):
        t0 = time.perf_counter()
        req.send(payload)
        req.recv()
        if i >= 50:
            times.append((time.perf_counter() - t0) * 1e3)
    th.join(5)
    req.close(0)
    rep.close(0)
    ctx.term()
    a = np.asarray(times)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "max": float(a.max()), "n": n}


def sim_alone_late_fraction(seconds: float) -> float | None:
    """The realtime sim alone (launch/stand.yaml), same machine, same minutes: late ticks without the studio."""
    with tempfile.TemporaryDirectory(prefix="gambol-bench-stand-") as d:
        rep = Path(d) / "r.json"
        subprocess.run([sys.executable, "-m", "gambol.cli", "launch", "stand", "--headless", "--duration",
                        str(seconds), "--report", str(rep), "--quiet"], env=dict(os.environ, GAMBOL_PROJECT=""),
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
        if not rep.is_file():
            return None
        sim = (json.loads(rep.read_text()).get("node_reports") or {}).get("sim") or {}
        return sim.get("late_fraction")


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise RuntimeError("gambol bench studio needs Debian's chromium (apt-get install chromium)")
    moves = 60 if quick else 300
    fps_seconds = 4 if quick else 10
    say = (lambda *a: print(*a, file=sys.stderr, flush=True)) if progress else (lambda *a: None)
    base = zmq_round_trip(1000 if quick else 3000)
    say(f"baseline: bare pyzmq round trip p50 {base['p50']:.3f} ms")
    late_alone = sim_alone_late_fraction(5.0 if quick else 15.0)
    say(f"baseline: the realtime sim alone: late_fraction {late_alone}")
    tmp = Path(tempfile.mkdtemp(prefix="gambol-bench-studio-"))
    project, run_dir, report = tmp / "project", tmp / "run", tmp / "report.json"
    project.mkdir()
    env = dict(os.environ, GAMBOL_PROJECT="")
    proc = subprocess.Popen([sys.executable, "-m", "gambol.cli", "studio", "--project", str(project), "--no-browser",
                             "--run-dir", str(run_dir), "--report", str(report)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    result: dict[str, Any] = {}
    try:
        url_file = run_dir / "studio.url"
        deadline = time.monotonic() + 120
        while not (url_file.is_file() and url_file.read_text().strip()):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("gambol studio did not start")
            time.sleep(0.1)
        url = url_file.read_text().strip()
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            try:
                page = browser.new_page(viewport={"width": 1500, "height": 950})
                page.goto(url)
                page.wait_for_function("window.studio && window.studio.jointNames && window.studio.frames > 20",
                                       timeout=60000)
                say(f"page up; {moves} slider moves")
                lat = page.evaluate(PROBE_JS, moves)
                say(f"sampling the 3D view's frame rate for {fps_seconds} s")
                fps = []
                f0 = page.evaluate("window.studio.view.frames")
                t0 = time.monotonic()
                for _ in range(fps_seconds):
                    page.wait_for_timeout(1000)
                    fps.append(page.evaluate("window.studio.view.fps"))
                frames = page.evaluate("window.studio.view.frames") - f0
                fps_mean = frames / (time.monotonic() - t0)
            finally:
                browser.close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
    rep = json.loads(report.read_text()) if report.is_file() else {}
    sim = (rep.get("node_reports") or {}).get("sim") or {}
    late = sim.get("late_fraction", (rep.get("measurements") or {}).get("late_fraction"))
    ok = np.asarray([v for v in lat if v is not None], dtype=float)
    missed = sum(v is None for v in lat)
    result = {
        "latency_ms": {"p50": round(float(np.percentile(ok, 50)), 2), "p99": round(float(np.percentile(ok, 99)), 2),
                       "max": round(float(ok.max()), 2), "n": int(len(ok)), "missed": int(missed)},
        "fps": round(float(fps_mean), 1), "fps_samples": [round(float(v), 1) for v in fps],
        "late_fraction": None if late is None else float(late),
        "sim_ticks": sim.get("ticks"),
        "baseline_sim_alone_late_fraction": late_alone,
        "load_average_1min": round(os.getloadavg()[0], 2), "cpus": os.cpu_count(),
        "baseline_zmq_round_trip_ms": {k: round(v, 4) if isinstance(v, float) else v for k, v in base.items()},
        "latency_p50_over_baseline_p50": round(float(np.percentile(ok, 50)) / base["p50"], 1),
        "targets": {"latency_p99_ms": 50, "fps": 30, "late_fraction": 0.005},
    }
    result["meets_targets"] = bool(result["latency_ms"]["p99"] < 50 and missed == 0 and result["fps"] >= 30
                                   and late is not None and late < 0.005)
    shutil.rmtree(tmp, ignore_errors=True)
    return result


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))
