"""Keyboard fallback: keys drive the same virtual pad axes/buttons as a gamepad.

Two sources: pygame key events (only while a pygame window exists: without one SDL delivers no
keys), and a terminal (stdin in cbreak mode, or any file descriptor). A terminal sends characters,
not key-up events, so a key counts as held until ``terminal_hold`` seconds after its last character
(terminal auto-repeat keeps a held key alive)."""

from __future__ import annotations

import os
import select
import warnings
from typing import Any

from gambol.input.device import DeviceState
from gambol.input.mapping import KeyboardMap
from gambol.input.names import CONTROLLER_AXES, CONTROLLER_BUTTONS, TRIGGERS
from gambol.input.sdl import RESYNC, SdlHub

_ESCAPES = {b"[A": "up", b"[B": "down", b"[C": "right", b"[D": "left",
            b"OA": "up", b"OB": "down", b"OC": "right", b"OD": "left"}
_CONTROL = {b" ": "space", b"\r": "return", b"\n": "return", b"\t": "tab", b"\x7f": "backspace",
            b"\x08": "backspace"}


def terminal_key_names(data: bytes) -> list[str]:
    """pygame key names of the keys in a chunk of terminal input (arrows come as escape codes)."""
    names: list[str] = []
    i = 0
    while i < len(data):
        c = data[i:i + 1]
        if c == b"\x1b":
            seq = data[i + 1:i + 3]
            if seq in _ESCAPES:
                names.append(_ESCAPES[seq])
                i += 3
                continue
            names.append("escape")
        elif c in _CONTROL:
            names.append(_CONTROL[c])
        elif 32 < data[i] < 127:
            names.append(c.decode().lower())
        i += 1
    return names


class TerminalKeys:
    """Non-blocking key reader on a file descriptor; a TTY is put in cbreak mode until close()."""

    def __init__(self, fd: int, hold: float = 0.5):
        self.fd = fd
        self.hold = hold
        self._saved: Any = None
        self._last: dict[str, float] = {}
        if os.isatty(fd):
            import termios
            import tty

            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)

    def read(self, now: float) -> set[str]:
        """Names of the keys held at ``now``."""
        while True:
            ready, _, _ = select.select([self.fd], [], [], 0)
            if not ready:
                break
            try:
                data = os.read(self.fd, 1024)
            except OSError:
                data = b""
            if not data:
                break
            for name in terminal_key_names(data):
                self._last[name] = now
        return {k for k, t in self._last.items() if now - t < self.hold}

    def close(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None


class KeyboardBackend:
    """One virtual pad (standard names, ``backend: keyboard``) driven by keys."""

    name = "keyboard"

    def __init__(self, keymap: KeyboardMap, hub: SdlHub | None = None, terminal: int | None = None,
                 terminal_hold: float = 0.5):
        import pygame

        self._pg = pygame
        self._hub = hub
        self._queue = hub.subscribe() if hub is not None else None
        self.keymap = keymap
        self.terminal = TerminalKeys(terminal, terminal_hold) if terminal is not None else None
        self.state = DeviceState("keyboard", "keyboard", "Keyboard", "keyboard", "keyboard",
                                 CONTROLLER_AXES, CONTROLLER_BUTTONS)
        self.state.connected = False
        self._down: set[str] = set()  # key names held in the window
        codes: dict[int, str] = {}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for keys in [*keymap.buttons.values(), *(n + p for n, p in keymap.axes.values())]:
                for k in keys:
                    codes[pygame.key.key_code(k)] = k
        self._codes = codes
        self._button_keys = [(CONTROLLER_BUTTONS.index(b), keys) for b, keys in keymap.buttons.items()
                             if b in CONTROLLER_BUTTONS]
        self._axis_keys = [(CONTROLLER_AXES.index(a), neg, pos, a in TRIGGERS) for a, (neg, pos) in keymap.axes.items()
                           if a in CONTROLLER_AXES]

    @property
    def states(self) -> list[DeviceState]:
        return [self.state] if self.state.connected else []

    def _window(self) -> bool:
        pg = self._pg
        return pg.display.get_init() and pg.display.get_surface() is not None

    def update(self, now: float) -> list[tuple[str, DeviceState]]:
        pg = self._pg
        if self._queue is not None:
            queue, codes, down = self._queue, self._codes, self._down
            while queue:
                ev = queue.popleft()
                if ev.type == pg.KEYDOWN or ev.type == pg.KEYUP:
                    name = codes.get(ev.key)
                    if name is not None:
                        if ev.type == pg.KEYDOWN:
                            down.add(name)
                        else:
                            down.discard(name)
                elif ev.type == pg.WINDOWFOCUSLOST or ev is RESYNC:
                    down.clear()  # key-ups went elsewhere, or were lost
        available = self.terminal is not None or (self._queue is not None and self._window())
        changes: list[tuple[str, DeviceState]] = []
        st = self.state
        if available and not st.connected:
            st.connected = True
            st.version += 1
            changes.append(("connected", st))
        elif not available and st.connected:
            self._down.clear()
            st.neutralize()
            st.connected = False
            changes.append(("disconnected", st))
            return changes
        if not st.connected:
            return changes
        held = set(self._down)
        if self.terminal is not None:
            held |= self.terminal.read(now)
        for index, keys in self._button_keys:
            st.set_button(index, 1 if any(k in held for k in keys) else 0)
        for index, neg, pos, trigger in self._axis_keys:
            p = 1.0 if any(k in held for k in pos) else 0.0
            n = 1.0 if any(k in held for k in neg) else 0.0
            st.set_axis(index, p if trigger else p - n)
        return changes

    def close(self) -> None:
        if self._queue is not None and self._hub is not None:
            self._hub.unsubscribe(self._queue)
        if self.terminal is not None:
            self.terminal.close()
