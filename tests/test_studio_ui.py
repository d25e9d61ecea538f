"""The studio driven as a person drives it: a real chromium, clicks, drags, typing (docs/studio.md).

- a pose `Wave` made only through the UI (drag the right hand's IK target up and out, then one slider), saved:
  `gambol pose show Wave` prints it, and a lockstep run holds it within 3 degrees after 2 s;
- a sequence built only through the UI (Stand -> Wave after 1 s -> Stand after 1.5 s, looping), saved and run
  headless in lockstep by the sequencer: the report's transitions come at those times;
- walk2d's sequence in the editor: the same states and transitions as its YAML, run live with the active
  state highlighted.
"""

from __future__ import annotations

import json
import math
import subprocess
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from studio_support import browser, canvas_point, gambol_cmd, need_browser, open_studio, studio, studio_page, wait_for

WAVE_FILE = textwrap.dedent("""\
    # a pose made for the sequence test
    Wave:
      base: Stand
      joints: {right_shoulder_y: -20, right_shoulder_x: 40, right_shoulder_z: 30, right_elbow: 50}
    """)


def _env(project: Path) -> dict[str, str]:
    import os

    return dict(os.environ, GAMBOL_PROJECT=str(project))


def _states_at(log: Path, t_min: float):
    from gambol.recording import LogReader

    with LogReader(log) as r:
        for rec in r.records(["state"]):
            m = rec.decode()
            if m["time"] >= t_min:
                return m
    raise AssertionError(f"no state at t >= {t_min} in {log}")


def _click_elbow_and_save(page, fraction: float, pose: str) -> float:
    """The right elbow's slider clicked at ``fraction`` of its track, then Save: the angle the page shows."""
    box = page.locator("#s-right_elbow").bounding_box()
    page.mouse.click(box["x"] + fraction * box["width"], box["y"] + box["height"] / 2)
    page.wait_for_function("Math.abs(window.studio.pose.full.right_elbow - "
                           "(+document.getElementById('s-right_elbow').value)) < 0.01", timeout=10000)
    elbow = float(page.input_value("#s-right_elbow"))
    page.click("#btn-save")
    page.wait_for_function(f"document.getElementById('status').textContent.startsWith('saved {pose}')",
                           timeout=20000)
    return elbow


def test_wave_pose_made_in_the_ui(tmp_path):
    project = tmp_path / "project"   # studio_page makes it
    with studio_page(tmp_path) as page:
        page.fill("#pose-name-input", "Wave")
        page.click("#btn-new")
        page.wait_for_function("window.studio.pose && window.studio.pose.current === 'Wave'")
        page.click("[data-cam=front]")
        time.sleep(0.3)
        # the right hand's ring, picked and dragged up and out (the camera faces the character: its right
        # hand is on the left of the picture)
        x, y = canvas_point(page, page.evaluate("window.studio.hello.effector_links.right_hand"))
        page.mouse.move(x, y)
        page.mouse.down()
        for k in range(1, 11):
            page.mouse.move(x - 4.0 * k, y - 9.0 * k)
            time.sleep(0.03)
        page.mouse.up()
        page.wait_for_function("document.getElementById('ik-result').textContent !== ''", timeout=20000)
        page.wait_for_function("window.studio.pose.full.right_shoulder_x > 20", timeout=20000)
        ik_angles = page.evaluate("window.studio.pose.full")
        # then one slider: the right elbow, clicked at 40 % of its track
        elbow = _click_elbow_and_save(page, 0.4, "Wave")
        page.screenshot(path=str(tmp_path / "pose_editor.png"))
        assert page.errors == []
    saved = project / "poses" / "humanoid" / "studio.yaml"
    assert saved.is_file(), "the studio saves into the project folder"
    # gambol pose show prints it (the project layered over the shipped library)
    out = subprocess.run(gambol_cmd("pose", "show", "Wave", "--json"), env=_env(project), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    shown = json.loads(out.stdout)
    assert shown["name"] == "Wave" and str(saved) in shown["source"]
    assert abs(shown["joints"]["right_elbow"]["deg"] - elbow) < 0.01
    assert abs(shown["joints"]["right_shoulder_x"]["deg"] - ik_angles["right_shoulder_x"]) < 0.01
    # a lockstep run: the hold controller holds Wave, tracked joints within 3 degrees after 2 s
    rec = tmp_path / "wave.log"
    run = subprocess.run(gambol_cmd("launch", "hold", "--headless", "--lockstep", "--duration", "2.2",
                                    "--set", "hold.pose=Wave", "--record", str(rec), "--quiet"),
                         env=_env(project), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    st = _states_at(rec, 2.0)
    names = list(st["joint_names"])
    q = np.degrees(np.asarray(st["q"], dtype=float))
    worst = max(abs(q[names.index(j)] - v["deg"]) for j, v in shown["joints"].items())
    assert worst < 3.0, f"Wave held with a {worst:.2f} deg error at t=2 s"


def _count_yaml(doc: dict, seq: str) -> tuple[int, int]:
    """States and transitions of a sequence as its YAML says, a mirrored state's inherited ones counted."""
    states = doc["sequences"][seq]["states"]
    n = len(doc["sequences"][seq].get("transitions") or [])
    for st in states.values():
        own = st.get("transitions")
        if own:
            n += len(own)
        elif st.get("mirror_of"):
            n += len(states[st["mirror_of"]].get("transitions") or [])
    return len(states), n


def test_walk2d_in_the_sequence_editor_runs_live(tmp_path):
    need_browser()
    project = tmp_path / "project"
    project.mkdir()
    from gambol.sequence.loader import find_sequence_file

    doc = yaml.safe_load(find_sequence_file("walk2d").read_text())
    n_states, n_edges = _count_yaml(doc, "walk")
    with studio(project, tmp_path / "run") as url, browser() as page:
        open_studio(page, url)
        page.click("#tab-seq")
        page.select_option("#seq-files", "walk2d")
        page.click("#btn-seq-open")
        page.wait_for_selector("#graph .state[data-state=Ready]")
        shown_states = page.locator("#graph g.state[id^=state-]").count()
        shown_edges = page.locator("#graph g.edge").count()
        assert (shown_states, shown_edges) == (n_states, n_edges) == (5, 6)
        standing = page.evaluate("window.studio.view.bodyPos(window.studio.hello.root)[2]")
        page.click("#btn-run")
        t_run = page.evaluate("window.studio.lastFrame.t")
        seen: set[str] = set()
        lowest = [standing]

        def walking():
            active = page.evaluate("[...document.querySelectorAll('#graph .state.active')].map(g => g.dataset.state)")
            assert len(active) <= 1
            seen.update(active)
            lowest[0] = min(lowest[0], page.evaluate("window.studio.view.bodyPos(window.studio.hello.root)[2]"))
            return len(seen) >= 4 and page.evaluate("window.studio.lastFrame.t") > t_run + 5.0

        wait_for(walking, 60, "the walk to pass through four states, highlighted")
        assert page.locator("#history-list li").count() >= 3
        assert lowest[0] > 0.85 * standing, "the walk (planar mode from the sequence) keeps the body up"
        assert "refused" not in page.text_content("#status")
        page.screenshot(path=str(tmp_path / "sequence_editor.png"))
        page.click("#btn-stop")
        page.wait_for_function("document.getElementById('seq-active').textContent === 'not running'")
        assert page.errors == []


def test_sequence_built_in_the_ui_runs_in_lockstep(tmp_path):
    need_browser()
    project = tmp_path / "project"
    (project / "poses" / "humanoid").mkdir(parents=True)
    (project / "poses" / "humanoid" / "wave.yaml").write_text(WAVE_FILE)
    with studio(project, tmp_path / "run") as url, browser() as page:
        open_studio(page, url)
        page.click("#tab-seq")
        page.fill("#seq-new-name", "wavecycle")
        page.click("#btn-seq-new")
        page.wait_for_selector("#graph #state-Start")
        # Start (Stand) -> Wave after 1 s
        page.click("#graph #state-Start")
        page.fill("#state-name", "Waving")
        page.click("#btn-add-state")
        page.wait_for_selector("#graph #state-Waving")
        page.click("#graph #state-Waving")
        page.wait_for_selector("#f-pose")
        page.select_option("#f-pose", "Wave")
        page.wait_for_function("window.studio.seq.sequences.wavecycle.states.Waving.pose === 'Wave'")
        # Waving -> Start on a second timer (1.5 s): no longer a stop state, loops
        page.uncheck("#f-stop")
        page.wait_for_function("!window.studio.seq.sequences.wavecycle.states.Waving.stop")
        page.click("#f-tadd")
        page.wait_for_selector("#t0-after")
        page.select_option("#t0-to", "Start")
        page.fill("#t0-after", "1.5")
        page.press("#t0-after", "Enter")
        page.wait_for_function("(() => { const t = window.studio.seq.sequences.wavecycle.states.Waving.transitions;"
                               " return t && t[0].after === 1.5 && t[0].to === 'Start'; })()")
        page.wait_for_function("document.getElementById('seq-errors').textContent === ''")
        page.fill("#seq-save-name", "wavecycle")
        page.click("#btn-seq-save")
        page.wait_for_function("document.getElementById('status').textContent.startsWith('saved')", timeout=20000)
        assert page.errors == []
    saved = project / "sequences" / "wavecycle.yaml"
    assert saved.is_file()
    doc = yaml.safe_load(saved.read_text())
    states = doc["sequences"]["wavecycle"]["states"]
    assert states["Start"]["pose"] == "Stand" and states["Waving"]["pose"] == "Wave"
    # headless lockstep run by the sequencer node
    (project / "launch").mkdir()
    (project / "launch" / "wavecycle.yaml").write_text(textwrap.dedent("""\
        name: wavecycle
        nodes:
          - id: sim
            node: sim
            params: {scene: flat, initial_pose: Stand, seed: 0}
          - id: sequencer
            node: sequencer
            ends_graph: true
            params: {sequences: [wavecycle]}
        """))
    report = tmp_path / "report.json"
    run = subprocess.run(gambol_cmd("launch", "wavecycle", "--headless", "--lockstep", "--duration", "6.2",
                                    "--report", str(report), "--quiet"),
                         env=_env(project), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    rep = json.loads(report.read_text())
    trans = [e for e in rep["events"] if e["kind"] == "transition" and e.get("why", "").startswith("timer")]
    got = [(round(e["t"], 2), e["from"], e["to"]) for e in trans]
    want = [(1.0, "Start", "Waving"), (2.5, "Waving", "Start"), (3.5, "Start", "Waving"), (5.0, "Waving", "Start"),
            (6.0, "Start", "Waving")]
    assert len(got) == len(want), got
    for (t, a, b), (wt, wa, wb) in zip(got, want, strict=True):
        assert (a, b) == (wa, wb) and math.isclose(t, wt, abs_tol=0.011), got


@pytest.mark.parametrize("bad", ["poses"])
def test_bad_pose_file_shows_file_and_line(tmp_path, bad):
    need_browser()
    project = tmp_path / "project"
    (project / "poses" / "humanoid").mkdir(parents=True)
    (project / "poses" / "humanoid" / "broken.yaml").write_text("Broken:\n  joints:\n    right_kneee: 10\n")
    with studio(project, tmp_path / "run") as url, browser() as page:
        open_studio(page, url)
        page.wait_for_function("document.getElementById('status').textContent.includes('broken.yaml:3')")
        # the rest stays usable: the shipped poses are there, a slider moves the preview
        assert page.locator("#pose-list option").count() >= 20
        page.fill("#n-right_elbow", "30")
        page.press("#n-right_elbow", "Enter")
        page.wait_for_function("window.studio.pose.full.right_elbow === 30")


DROP_THE_SOCKET = """async () => {
    // a bug in a page (or an attacker) sends a message over the studio's 8 MiB limit: the studio closes the socket
    const ws = window.studio.ws;
    const closed = new Promise((resolve) => ws.addEventListener("close", resolve));
    ws.send("x".repeat(9 * 1024 * 1024));
    const pending = request("pose.balance").then(() => "answered", (e) => e.message);  // sent after it: never read
    const late = new Promise((resolve) => setTimeout(() => resolve("neither answered nor refused in 10 s"), 10000));
    await Promise.race([closed, late]);
    const during = await Promise.race([request("pose.balance").then(() => "answered", (e) => e.message), late]);
    return [await Promise.race([pending, late]), during];
}"""


def test_a_dropped_socket_is_said_and_made_again_and_no_click_is_lost_silently(tmp_path):
    """The page used to show "disconnected" for good: what it had asked was never answered nor refused, and what
    a person clicked afterwards went into a closed socket without a word. Now each is refused in the status line,
    the page reconnects (the studio's hello rebuilds the editors) and the next save works."""
    project = tmp_path / "project"
    with studio_page(tmp_path) as page:
        page.fill("#pose-name-input", "Stretch")
        page.click("#btn-new")
        page.wait_for_function("window.studio.pose && window.studio.pose.current === 'Stretch'")
        pending, during = page.evaluate(DROP_THE_SOCKET)
        # the close code says why when its frame arrives before the connection goes (1009); on a busy machine
        # the page may still be sending, and it only sees the connection break (1006)
        why = ("(a message over the studio's 8 MiB limit)",
               "(it broke: the studio stopped, the network dropped, or the studio refused what was sent)")
        assert pending in [f"pose.balance: not done: the connection closed {w}" for w in why], pending
        assert during == "pose.balance: not done: not connected to the studio (reconnecting)"
        assert page.evaluate("window.studio.disconnects") == 1
        errors = page.evaluate("window.studio.errors")
        assert any(f"the connection to the studio closed {w}; reconnecting" in e for e in errors for w in why), errors
        page.wait_for_function("window.studio.hellos === 2 && document.getElementById('conn').textContent === 'live'",
                               timeout=30000)
        assert page.evaluate("window.studio.pose.current") == "Stretch"   # the studio kept the session
        # a request the page itself makes too big is refused before it is sent: the socket stays
        big = page.evaluate("request('seq.check', {doc: {doc: 'x'.repeat(9 * 1024 * 1024)}})"
                            ".then(() => 'answered', (e) => e.message)")
        assert big == "seq.check: not sent: the request is 9.0 MiB, over the studio's 8 MiB limit", big
        # one of 4 MiB is under the limit in bytes (it was refused by a count of characters): sent and answered
        mid = page.evaluate("request('seq.check', {doc: {doc: 'x'.repeat(4 * 1024 * 1024)}})"
                            ".then(() => 'answered', (e) => e.message)")
        assert "not sent" not in mid and "connection closed" not in mid, mid
        assert page.evaluate("window.studio.disconnects") == 1
        elbow = _click_elbow_and_save(page, 0.7, "Stretch")
        page.screenshot(path=str(tmp_path / "reconnected.png"))
        assert page.errors == []
    saved = yaml.safe_load((project / "poses" / "humanoid" / "studio.yaml").read_text())
    assert abs(saved["Stretch"]["joints"]["right_elbow"] - elbow) < 0.01, saved
