"""Helpers of the studio tests: a `gambol studio` process in a project folder, and a real browser (Debian's
chromium driven by Playwright: no browser download). Every process is ended, even when a test fails."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def need_browser() -> str:
    """The system chromium; without it the UI tests cannot run (CI installs it: .ci/run)."""
    if CHROMIUM is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (apt-get install chromium)")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    pytest.importorskip("playwright")
    return CHROMIUM


@contextmanager
def chromium(width: int = 1500, height: int = 950) -> Iterator[object]:
    """A browser context; every page it opens collects its uncaught errors and console errors in ``.errors``."""
    from playwright.sync_api import sync_playwright

    exe = need_browser()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox", "--disable-gpu"])
        try:
            ctx = b.new_context(viewport={"width": width, "height": height})

            def watch(page):
                page.errors = []
                page.on("pageerror", lambda e: page.errors.append(f"uncaught: {e}"))
                page.on("console", lambda m: page.errors.append(f"console: {m.text}") if m.type == "error" else None)

            ctx.on("page", watch)
            yield ctx
        finally:
            b.close()


def gambol_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "gambol.cli", *args]


def wait_for(cond, timeout: float, what: str, poll: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


@contextmanager
def studio(project: Path, run_dir: Path, *extra: str, timeout: float = 90.0) -> Iterator[str]:
    """`gambol studio --project PROJECT` running; yields its URL (with the token)."""
    env = dict(os.environ, GAMBOL_PROJECT="")
    log = open(run_dir.parent / f"{run_dir.name}.log", "w")  # noqa: SIM115 - closed in finally
    proc = subprocess.Popen(gambol_cmd("studio", "--project", str(project), "--no-browser", "--run-dir",
                                       str(run_dir), *extra), stdout=log, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)
    try:
        url_file = run_dir / "studio.url"

        def ready():
            if proc.poll() is not None:
                raise AssertionError(f"gambol studio exited with {proc.returncode}: "
                                     f"{(run_dir.parent / f'{run_dir.name}.log').read_text()[-3000:]}")
            return url_file.is_file() and url_file.read_text().strip()

        yield wait_for(ready, timeout, "the studio's URL")
    finally:
        end(proc)
        log.close()


def end(proc: subprocess.Popen, grace: float = 20.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    return proc.returncode


@contextmanager
def browser(width: int = 1500, height: int = 950) -> Iterator[object]:
    from playwright.sync_api import sync_playwright

    exe = need_browser()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox", "--disable-gpu"])
        try:
            page = b.new_page(viewport={"width": width, "height": height})
            page.errors = []  # type: ignore[attr-defined]
            page.on("pageerror", lambda e: page.errors.append(str(e)))  # type: ignore[attr-defined]
            yield page
        finally:
            b.close()


def open_studio(page, url: str) -> None:
    page.goto(url)
    page.wait_for_function("window.studio && window.studio.hello && window.studio.frames > 10", timeout=60000)


@contextmanager
def studio_page(tmp_path: Path, run: str = "run") -> Iterator[object]:
    """A studio on the project folder ``tmp_path/project`` (made if missing), run dir ``tmp_path/run``, opened in
    a browser page that has its first frames: what most studio tests begin with."""
    need_browser()
    project = tmp_path / "project"
    project.mkdir(exist_ok=True)
    with studio(project, tmp_path / run) as url, browser() as page:
        open_studio(page, url)
        yield page


def canvas_point(page, body: str) -> tuple[float, float]:
    """Where a body is drawn in the 3D view, in page coordinates (what a person aims the mouse at)."""
    p = page.evaluate(f"window.studio.screenOfBody({body!r})")
    box = page.locator("#view").bounding_box()
    w, h = page.evaluate("[document.getElementById('view').width, document.getElementById('view').height]")
    return box["x"] + p["x"] * box["width"] / w, box["y"] + p["y"] * box["height"] / h
