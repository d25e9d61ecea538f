"""SDL GameController / joystick backend: hot-plug, several pads, standard names via SDL's mapping
database (built in, plus SDL_GAMECONTROLLERCONFIG and mapping files)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from gambol.input.device import DeviceState
from gambol.input.names import (
    CONTROLLER_AXES,
    CONTROLLER_BUTTONS,
    TRIGGERS,
    generic_axis_names,
    generic_button_names,
)
from gambol.input.sdl import RESYNC, SdlHub, sdl_library

_N_AXES, _N_BUTTONS = len(CONTROLLER_AXES), len(CONTROLLER_BUTTONS)
_TRIGGER_INDICES = frozenset(CONTROLLER_AXES.index(t) for t in TRIGGERS)


def _controller_axis(index: int, raw: int) -> float:
    # SDL gives sticks in -32768..32767 and triggers in 0..32767.
    v = raw / 32767.0
    if index in _TRIGGER_INDICES:
        return min(1.0, max(0.0, v))
    return min(1.0, max(-1.0, v))


class _Opened:
    __slots__ = ("obj", "state", "is_controller")

    def __init__(self, obj: Any, state: DeviceState, is_controller: bool):
        self.obj, self.state, self.is_controller = obj, state, is_controller


class SdlBackend:
    """Keeps a DeviceState per plugged SDL joystick, updated from the event queue.

    ``update()`` returns connection changes as ``(what, state)`` with what in connected /
    disconnected; a disconnected state is already neutral. ``label`` decides the backend name a
    device reports (the replay uses it to mark its virtual pads)."""

    name = "sdl"

    def __init__(self, hub: SdlHub | None = None, label: Callable[[int], str] | None = None):
        import pygame
        import pygame._sdl2.controller as controller

        self._pg = pygame
        self._ctl = controller
        self._hub = hub or SdlHub.get()
        self._queue = self._hub.subscribe()
        self._label = label or (lambda instance_id: "sdl")
        self._open: dict[int, _Opened] = {}
        self._pending: list[tuple[str, DeviceState]] = []
        pg = pygame
        self._added = {pg.JOYDEVICEADDED, pg.CONTROLLERDEVICEADDED}
        self._removed = {pg.JOYDEVICEREMOVED, pg.CONTROLLERDEVICEREMOVED}
        self.scan()

    # -- devices --------------------------------------------------------------------------------
    @property
    def states(self) -> list[DeviceState]:
        return [o.state for o in self._open.values()]

    def vendor_products(self) -> set[tuple[int, int]]:
        """USB ids of the pads SDL has open (the HID backend leaves those alone)."""
        return {o.state.info["usb"] for o in self._open.values() if o.state.info.get("usb")}

    def scan(self) -> None:
        """Open every joystick SDL knows and gambol has not opened yet (start-up, new mappings)."""
        for index in range(self._pg.joystick.get_count()):
            self._open_index(index)

    def _open_index(self, index: int) -> None:
        lib = sdl_library()
        if index >= lib.SDL_NumJoysticks():
            return
        instance_id = int(lib.SDL_JoystickGetDeviceInstanceID(index))
        if instance_id < 0 or instance_id in self._open:
            return
        usb = (int(lib.SDL_JoystickGetDeviceVendor(index)), int(lib.SDL_JoystickGetDeviceProduct(index)))
        try:
            if self._ctl.is_controller(index):
                ctl = self._ctl.Controller(index)
                joy = ctl.as_joystick()
                state = DeviceState.controller(instance_id, self._label(instance_id), ctl.name, joy.get_guid())
                for i in range(_N_AXES):
                    state.axes[i] = _controller_axis(i, ctl.get_axis(i))
                for i in range(_N_BUTTONS):
                    state.buttons[i] = 1 if ctl.get_button(i) else 0
                opened = _Opened(ctl, state, True)
            else:
                joy = self._pg.joystick.Joystick(index)
                state = DeviceState(instance_id, self._label(instance_id), joy.get_name(), joy.get_guid(),
                                    "joystick", generic_axis_names(joy.get_numaxes()),
                                    generic_button_names(joy.get_numbuttons()), joy.get_numhats())
                for i in range(joy.get_numaxes()):
                    state.axes[i] = max(-1.0, min(1.0, joy.get_axis(i)))
                for i in range(joy.get_numbuttons()):
                    state.buttons[i] = 1 if joy.get_button(i) else 0
                for i in range(joy.get_numhats()):
                    state.hats[i] = tuple(joy.get_hat(i))  # type: ignore[assignment]
                opened = _Opened(joy, state, False)
        except self._pg.error:
            return  # gone again before we could open it; its removal event follows
        state.info["usb"] = usb if usb != (0, 0) else None
        state.info["sdl_instance_id"] = instance_id
        state.version += 1
        self._open[instance_id] = opened
        self._pending.append(("connected", state))

    def _resync(self) -> None:
        """Events were lost: close pads that are gone, re-read the state of the others, open new ones."""
        lib = sdl_library()
        present = {int(lib.SDL_JoystickGetDeviceInstanceID(i)) for i in range(lib.SDL_NumJoysticks())}
        for instance_id in [i for i in self._open if i not in present]:
            self._close(instance_id)
        for o in self._open.values():
            st = o.state
            try:
                if o.is_controller:
                    for i in range(_N_AXES):
                        st.set_axis(i, _controller_axis(i, o.obj.get_axis(i)))
                    for i in range(_N_BUTTONS):
                        st.set_button(i, 1 if o.obj.get_button(i) else 0)
                else:
                    for i in range(len(st.axes)):
                        st.set_axis(i, max(-1.0, min(1.0, o.obj.get_axis(i))))
                    for i in range(len(st.buttons)):
                        st.set_button(i, 1 if o.obj.get_button(i) else 0)
                    for i in range(len(st.hats)):
                        st.set_hat(i, tuple(o.obj.get_hat(i)))
            except self._pg.error:
                pass
        self.scan()

    def _close(self, instance_id: int) -> None:
        opened = self._open.pop(instance_id, None)
        if opened is None:
            return
        opened.state.neutralize()
        opened.state.connected = False
        try:
            opened.obj.quit()
        except self._pg.error:
            pass
        self._pending.append(("disconnected", opened.state))

    def close(self) -> None:
        for instance_id in list(self._open):
            opened = self._open.pop(instance_id)
            try:
                opened.obj.quit()
            except self._pg.error:
                pass
        self._hub.unsubscribe(self._queue)

    # -- events ---------------------------------------------------------------------------------
    def update(self) -> list[tuple[str, DeviceState]]:
        """Apply queued SDL events (call after ``SdlHub.pump()``)."""
        pg = self._pg
        queue = self._queue
        opened_map = self._open
        while queue:
            ev = queue.popleft()
            t = ev.type
            if t == pg.CONTROLLERAXISMOTION:
                o = opened_map.get(ev.instance_id)
                if o is not None:
                    o.state.set_axis(ev.axis, _controller_axis(ev.axis, ev.value))
            elif t == pg.CONTROLLERBUTTONDOWN or t == pg.CONTROLLERBUTTONUP:
                o = opened_map.get(ev.instance_id)
                if o is not None:
                    o.state.set_button(ev.button, 1 if t == pg.CONTROLLERBUTTONDOWN else 0)
            elif t == pg.JOYAXISMOTION:
                o = opened_map.get(ev.instance_id)
                if o is not None and not o.is_controller:
                    o.state.set_axis(ev.axis, max(-1.0, min(1.0, ev.value)))
            elif t == pg.JOYBUTTONDOWN or t == pg.JOYBUTTONUP:
                o = opened_map.get(ev.instance_id)
                if o is not None and not o.is_controller:
                    o.state.set_button(ev.button, 1 if t == pg.JOYBUTTONDOWN else 0)
            elif t == pg.JOYHATMOTION:
                o = opened_map.get(ev.instance_id)
                if o is not None and not o.is_controller:
                    o.state.set_hat(ev.hat, tuple(ev.value))
            elif t in self._added:
                self._open_index(ev.device_index)
            elif t in self._removed:
                self._close(ev.instance_id)
            elif ev is RESYNC:
                self._resync()
        pending, self._pending = self._pending, []
        return pending
