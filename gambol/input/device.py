"""The state of one input device as a backend sees it, before conditioning."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from gambol.input.names import CONTROLLER_AXES, CONTROLLER_BUTTONS


@dataclass
class DeviceState:
    """Axes are normalised to [-1, 1] (triggers [0, 1]), buttons 0/1, hats (x, y) with y = +1 up.

    ``version`` grows with every change so consumers can skip work on idle devices; ``taps`` holds
    the buttons that went down since the consumer last looked, so a press and release that both
    happen between two polls is still seen as a press."""

    key: Any  # backend handle: SDL instance id, HID path, "keyboard"
    backend: str  # sdl | hid | keyboard | replay
    name: str
    guid: str
    layout: str  # controller | joystick | hid | keyboard
    axis_names: tuple[str, ...]
    button_names: tuple[str, ...]
    nhats: int = 0
    axes: list[float] = field(default_factory=list)
    buttons: list[int] = field(default_factory=list)
    hats: list[tuple[int, int]] = field(default_factory=list)
    connected: bool = True
    version: int = 0
    taps: set[int] = field(default_factory=set)
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.axes:
            self.axes = [0.0] * len(self.axis_names)
        if not self.buttons:
            self.buttons = [0] * len(self.button_names)
        if not self.hats:
            self.hats = [(0, 0)] * self.nhats

    @classmethod
    def controller(cls, key: Any, backend: str, name: str, guid: str, **kw: Any) -> DeviceState:
        return cls(key, backend, name, guid, "controller", CONTROLLER_AXES, CONTROLLER_BUTTONS, **kw)

    def set_axis(self, i: int, value: float) -> None:
        if 0 <= i < len(self.axes) and self.axes[i] != value:
            self.axes[i] = value
            self.version += 1

    def set_button(self, i: int, value: int) -> None:
        if 0 <= i < len(self.buttons):
            if value and not self.buttons[i]:
                self.taps.add(i)
            if self.buttons[i] != value:
                self.buttons[i] = value
                self.version += 1

    def set_hat(self, i: int, value: tuple[int, int]) -> None:
        if 0 <= i < len(self.hats) and self.hats[i] != value:
            self.hats[i] = value
            self.version += 1

    def neutralize(self) -> None:
        """Everything released and centred (what a consumer must see when a pad goes away)."""
        self.axes = [0.0] * len(self.axes)
        self.buttons = [0] * len(self.buttons)
        self.hats = [(0, 0)] * len(self.hats)
        self.taps.clear()
        self.version += 1

    def layout_header(self) -> dict[str, Any]:
        """The pad's layout, as stored in recorded sessions."""
        return {"name": self.name, "guid": self.guid, "layout": self.layout,
                "axes": list(self.axis_names), "buttons": list(self.button_names), "hats": self.nhats}
