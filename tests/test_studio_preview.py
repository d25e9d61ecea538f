"""The studio's preview and its safety nets, driven in a real chromium (docs/studio.md): pinned preview holds
the root (a one-legged pose does not fall) while dynamic preview lets physics play it (it falls); an edit the
sim refuses is shown with the sim's reason; a crash loses no edit (the autosave journal)."""

from __future__ import annotations

import json
import os
import signal

from studio_support import studio_page, wait_for

PELVIS_Z = ("(() => { const v = window.studio.view; const p = v.bodyPos(window.studio.hello.root);"
            " return p ? p[2] : null; })()")


def _sim_time(page) -> float:
    return float(page.evaluate("window.studio.lastFrame.t"))


def _hold_for(page, seconds: float) -> float:
    """The lowest pelvis height seen over ``seconds`` of simulated time (measured from the live frames)."""
    t0 = _sim_time(page)
    low = [10.0]

    def done():
        z = page.evaluate(PELVIS_Z)
        low[0] = min(low[0], z)
        return _sim_time(page) - t0 >= seconds

    wait_for(done, 120, f"{seconds} s of simulated time")
    return low[0]


def test_pinned_holds_a_pose_that_dynamic_preview_lets_fall(tmp_path):
    with studio_page(tmp_path) as page:
        standing = page.evaluate(PELVIS_Z)
        page.select_option("#mode", "pinned")
        page.wait_for_function("window.studio.lastFrame.mode === 'pinned'")
        page.select_option("#pose-list", "Kick")
        page.wait_for_function("window.studio.pose.current === 'Kick'")
        low_pinned = _hold_for(page, 2.5)
        assert low_pinned > standing - 0.03, (low_pinned, standing)
        page.select_option("#mode", "dynamic")
        page.wait_for_function("window.studio.lastFrame.mode === 'dynamic'")
        low_dynamic = _hold_for(page, 4.0)
        assert low_dynamic < 0.6 * standing, (low_dynamic, standing)
        page.select_option("#pose-list", "Stand")
        page.wait_for_function("window.studio.pose.current === 'Stand'")
        page.click("#btn-reset")
        wait_for(lambda: page.evaluate(PELVIS_Z) > standing - 0.05, 60, "the reset character to stand again")


def test_an_edit_the_sim_refuses_is_shown_with_its_reason(tmp_path):
    with studio_page(tmp_path) as page:
        page.fill("#ks-right_elbow", "1000000")
        page.press("#ks-right_elbow", "Enter")
        page.wait_for_function("document.getElementById('status').textContent.includes('the sim refused')",
                               timeout=30000)
        assert "ks" in page.text_content("#status")
        page.fill("#ks-right_elbow", "")
        page.press("#ks-right_elbow", "Enter")
        page.wait_for_function("!('right_elbow' in window.studio.pose.pose.gains)")


def test_a_number_being_typed_survives_an_answer_that_comes_meanwhile(tmp_path):
    # the user types a joint angle while an earlier request (New) is still in flight: its answer redraws the
    # editors, and used to put the old angle back into the box being typed in, so Enter then changed nothing
    with studio_page(tmp_path) as page:
        page.fill("#pose-name-input", "Draft")
        page.fill("#n-neck_y", "25")                                   # typed, not yet committed
        page.evaluate("document.getElementById('btn-new').click()")    # a click that leaves the focus where it is
        page.wait_for_function("window.studio.pose.current === 'Draft'")
        assert page.input_value("#n-neck_y") == "25"
        page.press("#n-neck_y", "Enter")
        page.wait_for_function("window.studio.pose.full.neck_y === 25")
        assert page.evaluate("window.studio.pose.current") == "Draft"


def test_a_crash_loses_no_edit(tmp_path):
    with studio_page(tmp_path, "run1") as page:
        page.fill("#pose-name-input", "Draft")
        page.click("#btn-new")
        page.fill("#n-neck_y", "25")
        page.press("#n-neck_y", "Enter")
        page.wait_for_function("window.studio.pose.full.neck_y === 25")
        pids = [int(v["pid"]) for v in json.loads(
            (tmp_path / "run1" / "graph.json").read_text())["nodes"].values()]
        sup = int(json.loads((tmp_path / "run1" / "graph.json").read_text())["supervisor_pid"])
        for pid in [sup, *pids]:          # a crash: nothing gets to save or say goodbye
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    with studio_page(tmp_path, "run2") as page:
        page.wait_for_function("document.getElementById('status').textContent.includes('restored 1 unsaved')")
        assert page.evaluate("window.studio.pose.current") == "Draft"
        assert page.evaluate("window.studio.pose.full.neck_y") == 25
        assert "Draft *" in page.text_content("#pose-list")
