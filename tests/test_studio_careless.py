"""The studio used as a careless animator uses it, in a real chromium (docs/studio.md, "Bad input"):

- garbage typed into the number fields (text the field cannot read, an empty pose gain, a refused value, one far
  out of range) is refused or clamped *and said*, the field is put back, the pose keeps its value (an empty pose
  gain used to be sent as 0: a limp character without a word), and nothing reaches the console;
- Ctrl-Z after a slider was moved (the focus is on the slider: it used to be swallowed) and Ctrl-Shift-Z (the
  key is "Z" then: it never matched);
- two tabs on one studio: each edit lands on the pose its page shows (it used to land on the pose the other tab
  had opened), and a tab sees the other's edits of its pose; saved in both, nothing is lost;
- a sequence being edited survives a reload and a SIGKILL of the studio (it lived in the page only);
- a sequence file broken on disk meanwhile (not UTF-8, bad YAML) is named in the message.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
from collections.abc import Iterator
from contextlib import contextmanager

import yaml
from studio_support import chromium, need_browser, open_studio, studio, wait_for


def _status(page) -> str:
    return page.text_content("#status") or ""


def _wait_status(page, text: str, timeout: float = 20000) -> None:
    page.wait_for_function("(t) => document.getElementById('status').textContent.includes(t)", arg=text,
                           timeout=timeout)


def _new_pose(page, name: str) -> None:
    page.fill("#pose-name-input", name)
    page.click("#btn-new")
    page.wait_for_function(f"window.studio.pose && window.studio.pose.current === {name!r}")


def _type_into(page, selector: str, text: str, then: str = "Enter") -> None:
    """What a person does: click the field, select all, type (or delete), then Enter or Tab."""
    page.click(selector)
    page.keyboard.press("Control+a")
    if text:
        page.keyboard.type(text)
    else:
        page.keyboard.press("Delete")
    page.keyboard.press(then)


@contextmanager
def _pose_at_40(tmp_path, name: str) -> Iterator[tuple[object, object]]:
    """A studio on an empty project and one page on a new pose ``name`` with right_elbow typed to 40: (the
    project folder, the page)."""
    need_browser()
    project = tmp_path / "project"
    project.mkdir()
    with studio(project, tmp_path / "run") as url, chromium() as ctx:
        page = ctx.new_page()
        open_studio(page, url)
        _new_pose(page, name)
        _type_into(page, "#n-right_elbow", "40")
        page.wait_for_function("window.studio.pose.full.right_elbow === 40")
        yield project, page


def test_garbage_in_number_fields_is_refused_said_and_put_back(tmp_path):
    with _pose_at_40(tmp_path, "Careless") as (_project, page):
        version = page.evaluate("window.studio.pose.version")
        # text the number field cannot read ("1e", "--5"; letters it does not even take): refused, said, put back
        for junk in ("1e", "--5", "1e400"):
            page.evaluate("document.getElementById('status').textContent = ''")
            _type_into(page, "#n-right_elbow", junk)
            _wait_status(page, "right_elbow degrees: not a number; not changed")
            assert page.input_value("#n-right_elbow") == "40.0", junk
        _type_into(page, "#n-right_elbow", "")
        _wait_status(page, "right_elbow degrees: empty; type a number (not changed)")
        assert page.input_value("#n-right_elbow") == "40.0"
        assert page.evaluate("window.studio.pose.version") == version, "no edit was sent"
        # far out of range: clamped to the joint's limit, and said
        _type_into(page, "#n-right_elbow", "1e300")
        _wait_status(page, "right_elbow: 1e300 deg is outside its range 0..150: set to 150")
        assert page.input_value("#n-right_elbow") == "150.0"
        # an emptied pose gain was sent as 0 (the character went limp, nothing said): refused, and put back
        _type_into(page, "#pose-gain", "", then="Tab")
        _wait_status(page, "pose gain: empty; type a number (not changed)")
        assert page.evaluate("window.studio.pose.pose.pose_gain") == 1
        assert page.input_value("#pose-gain") == "1"
        _type_into(page, "#pose-gain", "1e", then="Tab")
        _wait_status(page, "pose gain: not a number; not changed")
        assert page.input_value("#pose-gain") == "1"
        # a value the studio refuses: said, and the field shows the pose's value again (not the refused one)
        _type_into(page, "#pose-gain", "-1", then="Tab")
        _wait_status(page, "pose.set: pose gain must be between 0 and 100, got -1")
        page.wait_for_function("document.getElementById('pose-gain').value === '1'")
        _type_into(page, "#pose-blend", "1e300", then="Tab")
        _wait_status(page, "pose.set: blend must be between 0 and 10 s")
        page.wait_for_function("document.getElementById('pose-blend').value === ''")
        _type_into(page, "#ks-right_elbow", "-1", then="Tab")
        _wait_status(page, "pose.set_gain: right_elbow ks: must be a number >= 0")
        page.wait_for_function("document.getElementById('ks-right_elbow').value === ''")
        # IK: an emptied coordinate is not a reach to 0
        page.fill("#ik-x", "")
        page.click("#btn-ik")
        _wait_status(page, "IK x: empty; type a number (not changed)")
        assert page.evaluate("window.studio.pose.pose.pose_gain") == 1
        assert page.evaluate("window.studio.pose.full.right_elbow") == 150
        assert page.errors == [], page.errors   # each refusal above was said, none was an uncaught error


def test_shortcuts_work_after_a_slider_was_used(tmp_path):
    with _pose_at_40(tmp_path, "Keys") as (project, page):
        page.focus("#s-right_elbow")
        page.keyboard.press("ArrowRight")      # the slider by keyboard: 40.5
        page.wait_for_function("window.studio.pose.full.right_elbow === 40.5")
        page.keyboard.press("Control+z")       # the focus is still on the slider
        page.wait_for_function("window.studio.pose.full.right_elbow === 40", timeout=10000)
        page.keyboard.press("Control+Shift+Z")  # with Shift the key is "Z"
        page.wait_for_function("window.studio.pose.full.right_elbow === 40.5", timeout=10000)
        # Ctrl-S in a number field being typed: the typed value is committed, then saved
        page.click("#n-right_elbow")
        page.keyboard.press("Control+a")
        page.keyboard.type("55")
        page.keyboard.press("Control+s")
        _wait_status(page, "saved Keys to")
        page.wait_for_function("window.studio.pose.full.right_elbow === 55 && !window.studio.pose.pose.dirty")
        assert page.errors == [], page.errors
    saved = yaml.safe_load((project / "poses" / "humanoid" / "studio.yaml").read_text())
    assert saved["Keys"]["joints"]["right_elbow"] == 55


def test_two_tabs_edit_the_pose_each_shows_and_nothing_is_lost(tmp_path):
    need_browser()
    project = tmp_path / "project"
    project.mkdir()
    with studio(project, tmp_path / "run") as url, chromium() as ctx:
        a, b = ctx.new_page(), ctx.new_page()
        open_studio(a, url)
        open_studio(b, url)
        _new_pose(a, "Alpha")
        _new_pose(b, "Beta")           # the studio's current pose is Beta now; tab A still shows Alpha
        _type_into(a, "#n-right_elbow", "33")
        a.wait_for_function("window.studio.pose.full.right_elbow === 33")
        assert a.evaluate("window.studio.pose.current") == "Alpha"
        full = a.evaluate("request('pose.view', {name: 'Beta'}).then((s) => s.full.right_elbow)")
        stand = a.evaluate("request('pose.view', {name: 'Stand'}).then((s) => s.full.right_elbow)")
        assert full == stand, "tab A's edit landed on Beta, the pose tab B opened"
        # tab B opens Alpha too: each sees the other's edits of it
        b.select_option("#pose-list", "Alpha")
        b.wait_for_function("window.studio.pose.current === 'Alpha' && window.studio.pose.full.right_elbow === 33")
        _type_into(b, "#n-left_elbow", "44")
        a.wait_for_function("window.studio.pose.full.left_elbow === 44", timeout=20000)
        assert a.input_value("#n-left_elbow") == "44.0"
        _type_into(a, "#n-right_knee", "20")
        b.wait_for_function("window.studio.pose.full.right_knee === 20", timeout=20000)
        # saved in both: both edits are in the file, none lost
        a.click("#btn-save")
        _wait_status(a, "saved Alpha")
        b.click("#btn-save")
        _wait_status(b, "saved Alpha")
        saved = yaml.safe_load((project / "poses" / "humanoid" / "studio.yaml").read_text())["Alpha"]["joints"]
        assert (saved["right_elbow"], saved["left_elbow"], saved["right_knee"]) == (33, 44, 20), saved
        assert "Beta" not in yaml.safe_load((project / "poses" / "humanoid" / "studio.yaml").read_text())
        # a pose deleted in one tab: the other says so (it does not edit another pose instead)
        a.click("#btn-delete")
        _wait_status(a, "deleted Alpha")
        b.wait_for_function("window.studio.pose.current !== 'Alpha'", timeout=20000)
        _wait_status(b, "Alpha is not in the library any more")
        assert a.errors == [] and b.errors == [], (a.errors, b.errors)


def test_an_unsaved_sequence_survives_a_reload_and_a_killed_studio(tmp_path):
    need_browser()
    project = tmp_path / "project"
    project.mkdir()
    draft = project / ".gambol-studio" / "sequence-draft.json"
    with chromium() as ctx:
        with studio(project, tmp_path / "run1") as url:
            page = ctx.new_page()
            open_studio(page, url)
            page.click("#tab-seq")
            page.fill("#seq-new-name", "unsaved1")
            page.click("#btn-seq-new")
            page.wait_for_selector("#graph #state-Start")
            page.click("#graph #state-Start")
            page.fill("#state-name", "Second")
            page.click("#btn-add-state")
            page.wait_for_selector("#graph #state-Second")
            assert "(unsaved)" in page.text_content("#seq-file")
            page.reload()
            page.wait_for_function("window.studio.hello && window.studio.seq", timeout=60000)
            page.click("#tab-seq")
            page.wait_for_selector("#graph #state-Second")
            _wait_status(page, "restored the unsaved sequence file unsaved1")
            # opening another file would drop it: asked first (a dismissed question keeps it, and says so)
            page.once("dialog", lambda d: d.dismiss())
            page.click("#btn-seq-open")
            _wait_status(page, "not done: unsaved1 has unsaved edits")
            assert page.locator("#graph #state-Second").count() == 1
            wait_for(lambda: draft.is_file() and "Second" in draft.read_text(), 20, "the draft on disk")
            graph = json.loads((tmp_path / "run1" / "graph.json").read_text())
            for pid in [int(graph["supervisor_pid"]), *(int(v["pid"]) for v in graph["nodes"].values())]:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)    # a crash: nothing gets to save or say goodbye
        with studio(project, tmp_path / "run2") as url2:
            page = ctx.new_page()
            open_studio(page, url2)
            page.click("#tab-seq")
            page.wait_for_selector("#graph #state-Second")
            assert page.input_value("#seq-save-name") == "unsaved1"
            page.click("#btn-seq-save")
            _wait_status(page, "saved")
            wait_for(lambda: not draft.exists(), 20, "the draft to go once saved")
            assert page.errors == [], page.errors
    doc = yaml.safe_load((project / "sequences" / "unsaved1.yaml").read_text())
    assert set(doc["sequences"]["unsaved1"]["states"]) == {"Start", "Second"}


def test_a_sequence_file_broken_on_disk_is_named(tmp_path):
    need_browser()
    project = tmp_path / "project"
    (project / "sequences").mkdir(parents=True)
    f = project / "sequences" / "hand.yaml"
    f.write_text("sequences:\n  hand:\n    states:\n      A: {pose: Stand}\n")
    with studio(project, tmp_path / "run") as url, chromium() as ctx:
        page = ctx.new_page()
        open_studio(page, url)
        page.click("#tab-seq")
        page.select_option("#seq-files", "hand")
        page.click("#btn-seq-open")
        page.wait_for_selector("#graph #state-A")
        f.write_bytes(b"\xff\xfe\x00 edited by hand in another editor")
        page.click("#btn-seq-open")
        _wait_status(page, f"seq.open: {f}: not UTF-8 text (byte 0")
        f.write_text("sequences:\n  hand:\n    states:\n      A: {pose: Stand\n")
        page.click("#btn-seq-open")
        page.wait_for_function("(f) => document.getElementById('seq-errors').textContent.startsWith(f + ':')",
                               arg=str(f), timeout=20000)
        assert page.errors == [], page.errors
