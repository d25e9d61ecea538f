"""A virtual SDL joystick: a gamepad without hardware, for replay, tests and benchmarks.

It is attached inside the same libSDL2 instance pygame uses, so everything downstream (SDL's
GameController mapping, hot-plug events, gambol's deadzones and mapping) runs exactly as for a
real pad.
"""

from __future__ import annotations

from collections.abc import Sequence

from gambol.input.names import CONTROLLER_AXES, CONTROLLER_BUTTONS, TRIGGERS
from gambol.input.sdl import device_index_of, ensure_pygame, sdl_error, sdl_library

SDL_JOYSTICK_TYPE_UNKNOWN = 0
SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1
_HAT_BITS = {"up": 1, "right": 2, "down": 4, "left": 8}


def hat_bits(x: int, y: int) -> int:
    """SDL hat bit mask of a pygame-style (x, y) hat value (y = +1 is up)."""
    bits = 0
    if y > 0:
        bits |= _HAT_BITS["up"]
    elif y < 0:
        bits |= _HAT_BITS["down"]
    if x > 0:
        bits |= _HAT_BITS["right"]
    elif x < 0:
        bits |= _HAT_BITS["left"]
    return bits


class VirtualPad:
    """``VirtualPad()`` is a standard game controller (6 axes, 21 buttons; SDL maps it itself, so
    names are the standard ones). ``VirtualPad(controller=False, naxes=, nbuttons=, nhats=)`` is a
    plain joystick SDL has no mapping for (a custom pad; add one with a mapping string).

    Values: sticks in [-1, 1], triggers in [0, 1] (controller pads), buttons bool, hats (x, y)."""

    def __init__(self, controller: bool = True, naxes: int = 6, nbuttons: int = 21, nhats: int = 1):
        if controller and (naxes < len(CONTROLLER_AXES)):
            raise ValueError("a virtual game controller needs at least 6 axes")
        self.controller = controller
        self.naxes, self.nbuttons, self.nhats = naxes, nbuttons, nhats
        self._handle: int | None = None
        self.instance_id: int | None = None

    # -- plug -----------------------------------------------------------------------------------
    @property
    def attached(self) -> bool:
        return self._handle is not None

    def attach(self) -> int:
        """Plug the pad in; returns its SDL instance id. Neutral state (triggers released)."""
        if self._handle is not None:
            return self.instance_id  # type: ignore[return-value]
        ensure_pygame()
        lib = sdl_library()
        kind = SDL_JOYSTICK_TYPE_GAMECONTROLLER if self.controller else SDL_JOYSTICK_TYPE_UNKNOWN
        index = lib.SDL_JoystickAttachVirtual(kind, self.naxes, self.nbuttons, self.nhats)
        if index < 0:
            raise OSError(f"SDL_JoystickAttachVirtual failed: {sdl_error()}")
        handle = lib.SDL_JoystickOpen(index)
        if not handle:
            lib.SDL_JoystickDetachVirtual(index)
            raise OSError(f"SDL_JoystickOpen on the virtual pad failed: {sdl_error()}")
        self._handle = handle
        self.instance_id = int(lib.SDL_JoystickInstanceID(handle))
        if self.controller:  # SDL starts virtual axes at 0, which a trigger reads as half pressed
            for name in TRIGGERS:
                self.set_axis(name, 0.0)
        return self.instance_id

    def detach(self) -> None:
        """Unplug: SDL recentres the inputs and sends the device-removed events."""
        if self._handle is None:
            return
        lib = sdl_library()
        lib.SDL_JoystickClose(self._handle)
        self._handle = None
        index = device_index_of(self.instance_id) if self.instance_id is not None else None
        if index is not None:
            lib.SDL_JoystickDetachVirtual(index)

    close = detach

    def __enter__(self) -> VirtualPad:
        self.attach()
        return self

    def __exit__(self, *exc: object) -> None:
        self.detach()

    # -- inputs ---------------------------------------------------------------------------------
    def _need(self) -> int:
        if self._handle is None:
            raise RuntimeError("virtual pad is not attached")
        return self._handle

    def axis_index(self, axis: int | str) -> int:
        if isinstance(axis, str):
            if not self.controller or axis not in CONTROLLER_AXES:
                raise ValueError(f"unknown axis {axis!r} for this virtual pad")
            return CONTROLLER_AXES.index(axis)
        return axis

    def button_index(self, button: int | str) -> int:
        if isinstance(button, str):
            if not self.controller or button not in CONTROLLER_BUTTONS:
                raise ValueError(f"unknown button {button!r} for this virtual pad")
            return CONTROLLER_BUTTONS.index(button)
        return button

    def set_axis_raw(self, axis: int | str, raw: int) -> None:
        """Set the joystick axis to an SDL int16 value."""
        raw = max(-32768, min(32767, int(raw)))
        if sdl_library().SDL_JoystickSetVirtualAxis(self._need(), self.axis_index(axis), raw) < 0:
            raise ValueError(f"cannot set virtual axis {axis!r}: {sdl_error()}")

    def set_axis(self, axis: int | str, value: float) -> None:
        """Sticks/plain axes: value in [-1, 1]. Controller triggers: value in [0, 1] (SDL maps the
        full joystick range -32768..32767 of a trigger onto 0..32767)."""
        index = self.axis_index(axis)
        is_trigger = self.controller and index < len(CONTROLLER_AXES) and CONTROLLER_AXES[index] in TRIGGERS
        if is_trigger:
            raw = round(max(0.0, min(1.0, value)) * 65535.0) - 32768
        else:
            raw = round(max(-1.0, min(1.0, value)) * 32767.0)
        self.set_axis_raw(index, raw)

    def set_button(self, button: int | str, pressed: bool | int) -> None:
        index = self.button_index(button)
        if sdl_library().SDL_JoystickSetVirtualButton(self._need(), index, 1 if pressed else 0) < 0:
            raise ValueError(f"cannot set virtual button {button!r}: {sdl_error()}")

    def set_hat(self, hat: int, value: Sequence[int]) -> None:
        """Hat value as pygame reports it: (x, y), x = +1 right, y = +1 up."""
        bits = hat_bits(int(value[0]), int(value[1]))
        if sdl_library().SDL_JoystickSetVirtualHat(self._need(), hat, bits) < 0:
            raise ValueError(f"cannot set virtual hat {hat}: {sdl_error()}")

    def set_stick(self, stick: str, x: float, y: float) -> None:
        """Both axes of the left or right stick (SDL convention: y = +1 is down)."""
        self.set_axis(f"{stick}x", x)
        self.set_axis(f"{stick}y", y)
