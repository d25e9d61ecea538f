"""Keyboard fallback: pygame key events in a (dummy-driver) window, and terminal input on a pipe."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

from gambol.input import InputSource  # noqa: E402
from gambol.input.keyboard import terminal_key_names  # noqa: E402
from gambol.input.testing import SimClock, has_action, has_event, poll_until  # noqa: E402


def test_terminal_key_names():
    assert terminal_key_names(b"a \r\x1b[A\x1b[D\x7fQ\x1b") == ["a", "space", "return", "up", "left", "backspace",
                                                                   "q", "escape"]


def test_terminal_keys_drive_the_virtual_pad():
    r_fd, w_fd = os.pipe()
    src = InputSource(backends=("keyboard",), terminal=r_fd, terminal_hold=0.1, raw_period=0)
    try:
        clock = SimClock(0.01)
        r = src.poll(clock.tick())
        assert [e["data"]["what"] for e in r[2]] == ["connected"] and r[2][0]["data"]["backend"] == "keyboard"
        os.write(w_fd, b" ")  # space -> pad button a -> select_pose Punch
        r = poll_until(src, clock, has_action("select_pose"), max_polls=3)
        assert r[1][0]["args"] == {"pose": "Punch"}
        os.write(w_fd, b"d")  # d -> left stick right (leftx +1): steer
        r = poll_until(src, clock, has_action("steer"), max_polls=3)
        steer = next(a for a in r[1] if a["name"] == "steer")
        assert steer["args"]["x"] == pytest.approx(1.0) and steer["args"]["y"] == 0.0
        # no more characters: the key counts as released after terminal_hold, and the stick centres
        r = poll_until(src, clock, has_action("steer"), max_polls=20)
        assert next(a for a in r[1] if a["name"] == "steer")["value"] == 0.0
    finally:
        src.close()
        os.close(r_fd)
        os.close(w_fd)


def test_window_key_events_and_window_close():
    import pygame

    from gambol.input.sdl import ensure_pygame

    ensure_pygame()
    src = InputSource(backends=("keyboard",), terminal=False, raw_period=0)
    try:
        clock = SimClock(0.01)
        assert src.poll(clock.tick()) == ([], [], [])  # no window: no keyboard device
        pygame.display.set_mode((32, 32))
        poll_until(src, clock, has_event("connected"), max_polls=3)
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RETURN, mod=0, unicode="\r",
                                             scancode=40))
        r = poll_until(src, clock, has_action("toggle_mode"), max_polls=3)  # return -> start
        assert r[0][0]["backend"] == "keyboard"
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_w, mod=0, unicode="w", scancode=26))
        r = poll_until(src, clock, has_action("steer"), max_polls=3)
        assert next(a for a in r[1] if a["name"] == "steer")["args"]["y"] == pytest.approx(1.0)  # w = forward
        pygame.display.quit()  # the window goes away: neutral input and a disconnected event
        r = poll_until(src, clock, has_event("disconnected"), max_polls=3)
        assert ("steer", 0.0) in [(a["name"], a["value"]) for a in r[1]]
        assert r[0][0]["connected"] is False
    finally:
        src.close()
        if not pygame.display.get_init():
            ensure_pygame()
