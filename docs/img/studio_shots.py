"""Draw docs/img/studio_pose_editor.png and studio_sequence_editor.png from a live studio, driven as a person
would in Debian's chromium (`python docs/img/studio_shots.py`; the same steps as tests/test_studio_ui.py)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import sync_playwright

HERE = Path(__file__).resolve().parent


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="gambol-shots-"))
    (tmp / "project").mkdir()
    proc = subprocess.Popen([sys.executable, "-m", "gambol.cli", "studio", "--project", str(tmp / "project"),
                             "--no-browser", "--run-dir", str(tmp / "run")], start_new_session=True,
                            env=dict(os.environ, GAMBOL_PROJECT=""))
    try:
        url_file = tmp / "run" / "studio.url"
        while not (url_file.is_file() and url_file.read_text().strip()):
            time.sleep(0.2)
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox"])
            page = b.new_page(viewport={"width": 1400, "height": 900})
            page.goto(url_file.read_text().strip())
            page.wait_for_function("window.studio && window.studio.frames > 20", timeout=60000)
            page.fill("#pose-name-input", "Wave")
            page.click("#btn-new")
            page.wait_for_function("window.studio.pose.current === 'Wave'")
            page.click("[data-cam=front]")
            time.sleep(0.3)
            pt = page.evaluate("window.studio.screenOfBody(window.studio.hello.effector_links.right_hand)")
            box = page.locator("#view").bounding_box()
            x, y = box["x"] + pt["x"], box["y"] + pt["y"]
            page.mouse.move(x, y)
            page.mouse.down()
            for k in range(1, 11):
                page.mouse.move(x - 4.0 * k, y - 9.0 * k)
                time.sleep(0.03)
            page.mouse.up()
            page.wait_for_function("document.getElementById('ik-result').textContent !== ''")
            sb = page.locator("#s-right_elbow").bounding_box()
            page.mouse.click(sb["x"] + 0.4 * sb["width"], sb["y"] + sb["height"] / 2)
            page.click("[data-cam=iso]")
            time.sleep(2.5)
            page.screenshot(path=str(HERE / "studio_pose_editor.png"))
            page.click("#tab-seq")
            page.select_option("#seq-files", "walk2d")
            page.click("#btn-seq-open")
            page.wait_for_selector("#graph #state-Ready")
            page.click("#graph #state-RightStrike")
            page.click("#btn-run")
            page.click("[data-cam=side]")
            time.sleep(6)
            page.screenshot(path=str(HERE / "studio_sequence_editor.png"))
            b.close()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
