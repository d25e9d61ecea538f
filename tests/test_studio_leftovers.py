"""The studio's three leftovers of the last sweep, met as a person meets them, in a real chromium (docs/studio.md):

- *Reset character* while a sequence runs: the character is back at its start AND the sequence is stopped, seen in
  the page (it used to reset the sim only: the sequence went on from its active state, a walk resumed mid-stride);
- two tabs: each tab's Ctrl-Z undoes its own edits only (the history used to be the studio's: tab B's Ctrl-Z undid
  tab A's edit), and an undo that would overwrite the other tab's newer save is refused, saying so;
- small windows (320x240, 480x320, a phone's 375x667): every editor's controls are reachable by scrolling the page
  and clickable (the editor sat right of an 800 px view, in a scroll box 170 px high at 240 px).

Screenshots go to $GAMBOL_TEST_SHOTS (default: the test's tmp folder).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml
from studio_support import chromium, need_browser, open_studio, studio

ROOT = "window.studio.view.bodyPos(window.studio.hello.root)"


def _shot(page, tmp_path: Path, name: str) -> None:
    folder = Path(os.environ.get("GAMBOL_TEST_SHOTS") or tmp_path)
    folder.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(folder / f"{name}.png"))


def _wait_status(page, text: str, timeout: float = 20000) -> None:
    page.wait_for_function("(t) => document.getElementById('status').textContent.includes(t)", arg=text,
                           timeout=timeout)


def _type_into(page, selector: str, text: str) -> None:
    page.click(selector)
    page.keyboard.press("Control+a")
    page.keyboard.type(text)
    page.keyboard.press("Enter")


def _angle(page, joint: str) -> float:
    return page.evaluate(f"window.studio.pose.full.{joint}")


# ---------------------------------------------------------------- 1. Reset during a running sequence
def test_reset_during_a_running_sequence_puts_the_character_back_and_stops_the_sequence(tmp_path):
    need_browser()
    project = tmp_path / "project"
    project.mkdir()
    with studio(project, tmp_path / "run") as url, chromium() as ctx:
        page = ctx.new_page()
        open_studio(page, url)
        start = page.evaluate(ROOT)
        page.click("#tab-seq")
        page.select_option("#seq-files", "walk2d")
        page.click("#btn-seq-open")
        page.wait_for_selector("#graph .state[data-state=Ready]")
        page.click("#btn-run")
        # the walk takes the character forward (half a metre a second here): well away from its start
        page.wait_for_function(f"(x0) => {ROOT}[0] > x0 + 0.8 && document.querySelector('#graph .state.active')",
                               arg=start[0], timeout=60000)
        assert page.text_content("#seq-active").startswith("walk / ")
        _shot(page, tmp_path, "reset_1_walking")
        page.click("#btn-reset")
        # seen in the page: the sequence stopped (pill, no active state, the status says so) ...
        page.wait_for_function("document.getElementById('seq-active').textContent === 'not running'", timeout=20000)
        _wait_status(page, "reset: the character is back at its start; the sequence walk was stopped")
        # ... and the character back at its start, the preview (interactive layer) driving every joint again
        page.wait_for_function(f"(x0) => Math.abs({ROOT}[0] - x0) < 0.2", arg=start[0], timeout=20000)
        t_reset = page.evaluate("window.studio.lastFrame.t")
        page.wait_for_function("(t) => window.studio.lastFrame.t > t + 2.0", arg=t_reset, timeout=30000)
        frame = page.evaluate("window.studio.lastFrame")
        interactive = frame["layers"].index("interactive")
        assert set(frame["owner"]) == {interactive}, frame["owner"]
        # two seconds on, nothing walks it away: the sequence is not going on behind the page's back
        assert abs(page.evaluate(ROOT)[0] - start[0]) < 0.2
        assert frame["seq"] == {"running": False}
        assert page.locator("#graph .state.active").count() == 0
        assert page.text_content("#seq-active") == "not running"
        _shot(page, tmp_path, "reset_2_after")
        # Run starts it again, from its start state
        page.click("#btn-run")
        page.wait_for_function("document.getElementById('seq-active').textContent.startsWith('walk / ')",
                               timeout=20000)
        assert page.errors == [], page.errors


# ---------------------------------------------------------------- 2. per-tab undo
def test_each_tab_undoes_its_own_edits_and_an_undo_over_the_other_tabs_save_is_refused(tmp_path):
    need_browser()
    project = tmp_path / "project"
    project.mkdir()
    with studio(project, tmp_path / "run") as url, chromium() as ctx:
        a, b = ctx.new_page(), ctx.new_page()
        open_studio(a, url)
        open_studio(b, url)
        assert a.evaluate("window.studio.tab") != b.evaluate("window.studio.tab")
        stand_elbow = _angle(a, "right_elbow")
        a.fill("#pose-name-input", "Alpha")
        a.click("#btn-new")
        a.wait_for_function("window.studio.pose.current === 'Alpha'")
        b.wait_for_function("[...document.getElementById('pose-list').options].some((o) => o.value === 'Alpha')",
                            timeout=20000)
        b.select_option("#pose-list", "Alpha")
        b.wait_for_function("window.studio.pose.current === 'Alpha'")
        assert b.is_disabled("#btn-undo"), "tab B has made no edit: nothing of its own to undo"
        _type_into(b, "#n-left_elbow", "44")
        b.wait_for_function("window.studio.pose.full.left_elbow === 44")
        _type_into(a, "#n-right_elbow", "33")       # tab A's edit comes after tab B's
        a.wait_for_function("window.studio.pose.full.right_elbow === 33 && window.studio.pose.full.left_elbow === 44")
        b.wait_for_function("window.studio.pose.full.right_elbow === 33", timeout=20000)
        # Ctrl-Z in tab B: its own edit (left elbow) goes; tab A's later edit (right elbow) stays. With one history
        # for the studio, B's Ctrl-Z undid A's right elbow
        version = b.evaluate("window.studio.pose.version")
        b.focus("#s-left_elbow")
        b.keyboard.press("Control+z")
        b.wait_for_function("(v) => window.studio.pose.version > v", arg=version, timeout=10000)
        assert _angle(b, "right_elbow") == 33, "tab B's Ctrl-Z undid tab A's edit"
        assert _angle(b, "left_elbow") != 44, "tab B's Ctrl-Z did not undo its own edit"
        a.wait_for_function("window.studio.pose.full.left_elbow !== 44", timeout=20000)
        assert _angle(a, "right_elbow") == 33
        b.wait_for_function("document.getElementById('btn-undo').disabled")   # B has nothing more of its own
        assert not a.is_disabled("#btn-undo")
        # tab A's next edit, then tab B edits the same joint and saves: A's Ctrl-Z would overwrite B's save
        _type_into(a, "#n-right_elbow", "50")
        a.wait_for_function("window.studio.pose.full.right_elbow === 50")
        b.wait_for_function("window.studio.pose.full.right_elbow === 50", timeout=20000)
        _type_into(b, "#n-right_elbow", "70")
        b.wait_for_function("window.studio.pose.full.right_elbow === 70")
        b.click("#btn-save")
        _wait_status(b, "saved Alpha")
        a.wait_for_function("window.studio.pose.full.right_elbow === 70", timeout=20000)
        a.focus("#s-right_elbow")
        a.keyboard.press("Control+z")
        _wait_status(a, "not undone: right_elbow of Alpha was saved by another page since this page's edit")
        assert _angle(a, "right_elbow") == 70 and _angle(b, "right_elbow") == 70, "refused: nothing changed"
        _shot(a, tmp_path, "undo_refused_tab_a")
        a.evaluate("document.getElementById('status').textContent = ''")
        a.click("#btn-undo")                       # the button too: refused again, still nothing applied
        _wait_status(a, "not undone: right_elbow of Alpha was saved by another page")
        assert _angle(a, "right_elbow") == 70
        saved = yaml.safe_load((project / "poses" / "humanoid" / "studio.yaml").read_text())["Alpha"]["joints"]
        assert saved["right_elbow"] == 70
        # tab B undoes its own edit (back to A's 50): then A's undo is A's to make again, down to its first edit
        b.focus("#s-right_elbow")
        b.keyboard.press("Control+z")
        b.wait_for_function("window.studio.pose.full.right_elbow === 50", timeout=10000)
        a.wait_for_function("window.studio.pose.full.right_elbow === 50", timeout=20000)
        a.focus("#s-right_elbow")
        a.keyboard.press("Control+z")
        a.wait_for_function("window.studio.pose.full.right_elbow === 33", timeout=10000)
        a.keyboard.press("Control+z")
        a.wait_for_function(f"window.studio.pose.full.right_elbow === {stand_elbow}", timeout=10000)
        a.keyboard.press("Control+Shift+Z")
        a.wait_for_function("window.studio.pose.full.right_elbow === 33", timeout=10000)
        assert a.errors == [] and b.errors == [], (a.errors, b.errors)


# ---------------------------------------------------------------- 3. small windows
POSE_CONTROLS = ["#tab-pose", "#tab-seq", "#mode", "#btn-reset", "#view", "[data-cam=side]", "#follow",
                 "#show-layers", "#chart-joints", "#pose-list", "#pose-name-input", "#btn-new", "#btn-duplicate",
                 "#btn-rename", "#btn-delete", "#btn-save", "#btn-undo", "#btn-redo", "#btn-mirror-lr",
                 "#btn-mirror-rl", "#pose-gain", "#pose-blend", "#effector", "#ik-x", "#ik-y", "#ik-z", "#btn-ik",
                 "#s-waist_y", "#n-waist_y", "#s-right_elbow", "#n-right_elbow", "#ks-right_elbow",
                 "#kd-right_elbow"]
SEQ_CONTROLS = ["#seq-files", "#btn-seq-open", "#seq-new-name", "#btn-seq-new", "#seq-select", "#seq-save-name",
                "#btn-seq-save", "#graph #state-Ready", "#graph #state-RightStrike", "#run-state", "#btn-run",
                "#btn-stop", "#state-name", "#btn-add-state", "#btn-del-state"]
FORM_CONTROLS = ["#f-pose", "#f-blend", "#f-gain", "#f-stop", "#f-gj", "#f-gks", "#f-gkd", "#f-gadd", "#t0-kind",
                 "#t0-after", "#t0-to", "#t0-del", "#f-tadd"]

_SEEN = """(sel) => {   // the element wholly in the window and the one a click at its centre reaches
  const e = document.querySelector(sel); const r = e.getBoundingClientRect();
  const hit = document.elementFromPoint(r.left + r.width / 2, r.top + r.height / 2);
  return {inside: r.width > 0 && r.height > 0 && r.left >= -1.5 && r.top >= -1.5 && r.right <= innerWidth + 1.5
                  && r.bottom <= innerHeight + 1.5,
          hit: !!hit && (hit === e || e.contains(hit)), box: [r.left, r.top, r.right, r.bottom],
          hitWhat: hit ? hit.tagName + '#' + hit.id : null};
}"""


def _reachable(page, selectors: list[str]) -> list[str]:
    """The controls a person cannot reach: after scrolling each into view, it must be wholly inside the window,
    not covered (a click at its centre reaches it), and take a click (Playwright's actionability checks)."""
    bad = []
    for sel in selectors:
        loc = page.locator(sel).first
        loc.scroll_into_view_if_needed(timeout=10000)
        seen = page.evaluate(_SEEN, sel)
        if not (seen["inside"] and seen["hit"]):
            bad.append(f"{sel}: {seen}")
            continue
        if page.evaluate("(s) => !document.querySelector(s).disabled", sel):
            loc.click(trial=True, timeout=10000)
    return bad


@pytest.mark.parametrize("size", [(320, 240), (480, 320), (375, 667)], ids=lambda s: f"{s[0]}x{s[1]}")
def test_every_editor_control_is_reachable_and_clickable_in_a_small_window(tmp_path, size):
    need_browser()
    width, height = size
    project = tmp_path / "project"
    project.mkdir()
    with studio(project, tmp_path / "run") as url, chromium(width, height) as ctx:
        page = ctx.new_page()
        open_studio(page, url)
        _shot(page, tmp_path, f"small_{width}x{height}_1_open")
        # no sideways scrolling: the editor is below the view, not 800 px to the right of it
        scroll_w = page.evaluate("document.documentElement.scrollWidth")
        assert scroll_w <= width, f"the page is {scroll_w} px wide in a {width} px window"
        assert _reachable(page, POSE_CONTROLS) == []
        # used as a person would: a new pose, a slider clicked, undone, saved
        page.locator("#pose-name-input").scroll_into_view_if_needed()
        page.fill("#pose-name-input", "Small")
        page.click("#btn-new")
        page.wait_for_function("window.studio.pose.current === 'Small'")
        slider = page.locator("#s-right_elbow")
        slider.scroll_into_view_if_needed()
        box = slider.bounding_box()
        page.mouse.click(box["x"] + 0.8 * box["width"], box["y"] + box["height"] / 2)
        page.wait_for_function("window.studio.pose.full.right_elbow > 100", timeout=10000)
        _shot(page, tmp_path, f"small_{width}x{height}_2_slider")
        page.click("#btn-undo")
        page.wait_for_function("window.studio.pose.full.right_elbow < 100", timeout=10000)
        page.click("#btn-save")
        _wait_status(page, "saved Small")
        # the sequence editor: a file opened, a state picked, its form, run and stopped
        page.click("#tab-seq")
        page.select_option("#seq-files", "walk2d")
        page.click("#btn-seq-open")
        page.wait_for_selector("#graph #state-Ready")
        assert page.evaluate("document.documentElement.scrollWidth") <= width
        assert _reachable(page, SEQ_CONTROLS) == []
        page.click("#graph #state-RightStrike")
        page.wait_for_selector("#f-pose")
        assert _reachable(page, FORM_CONTROLS) == []
        page.click("#btn-run")
        page.wait_for_function("document.getElementById('seq-active').textContent.startsWith('walk / ')",
                               timeout=20000)
        page.locator("#seq-active").scroll_into_view_if_needed()
        _shot(page, tmp_path, f"small_{width}x{height}_3_sequence")
        page.click("#btn-stop")
        page.wait_for_function("document.getElementById('seq-active').textContent === 'not running'",
                               timeout=20000)
        assert page.evaluate("document.documentElement.scrollWidth") <= width
        assert page.errors == [], page.errors
