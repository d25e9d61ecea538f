"""pygame/SDL set-up shared by the SDL, keyboard and virtual-pad code, and the ctypes handle on the
very libSDL2 that pygame loaded (so virtual joysticks and mappings land in the same SDL instance)."""

from __future__ import annotations

import ctypes
import os
from collections import deque
from pathlib import Path
from typing import Any

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
# Without a focused window SDL would drop joystick events; the input node has no window.
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")

_lib: ctypes.CDLL | None = None


def _loaded_sdl_path() -> str | None:
    """The libSDL2 file mapped into this process by pygame (Linux: /proc/self/maps)."""
    try:
        with open("/proc/self/maps") as maps:
            for line in maps:
                path = line.split()[-1] if line.strip() else ""
                name = os.path.basename(path)
                if name.startswith("libSDL2-2") or name.startswith("libSDL2.so"):
                    return path
    except OSError:
        pass
    return None


def sdl_library() -> ctypes.CDLL:
    """ctypes view of pygame's libSDL2, with the signatures gambol uses declared."""
    global _lib
    if _lib is not None:
        return _lib
    import pygame  # noqa: F401 - loads libSDL2 into the process

    path = _loaded_sdl_path()
    if path is None:
        libdir = Path(pygame.__file__).resolve().parent.parent / "pygame.libs"
        found = sorted(libdir.glob("libSDL2-2*.so*"))
        if not found:
            raise OSError("cannot find the libSDL2 that pygame uses (no pygame.libs/libSDL2-2*.so*)")
        path = str(found[0])
    lib = ctypes.CDLL(path)
    c_int, c_void_p = ctypes.c_int, ctypes.c_void_p
    sigs: dict[str, tuple[list[Any], Any]] = {
        "SDL_JoystickAttachVirtual": ([c_int, c_int, c_int, c_int], c_int),
        "SDL_JoystickDetachVirtual": ([c_int], c_int),
        "SDL_JoystickIsVirtual": ([c_int], c_int),
        "SDL_JoystickOpen": ([c_int], c_void_p),
        "SDL_JoystickClose": ([c_void_p], None),
        "SDL_JoystickInstanceID": ([c_void_p], ctypes.c_int32),
        "SDL_JoystickGetDeviceInstanceID": ([c_int], ctypes.c_int32),
        "SDL_JoystickGetDeviceVendor": ([c_int], ctypes.c_uint16),
        "SDL_JoystickGetDeviceProduct": ([c_int], ctypes.c_uint16),
        "SDL_JoystickSetVirtualAxis": ([c_void_p, c_int, ctypes.c_int16], c_int),
        "SDL_JoystickSetVirtualButton": ([c_void_p, c_int, ctypes.c_uint8], c_int),
        "SDL_JoystickSetVirtualHat": ([c_void_p, c_int, ctypes.c_uint8], c_int),
        "SDL_NumJoysticks": ([], c_int),
        "SDL_GameControllerAddMapping": ([ctypes.c_char_p], c_int),
        "SDL_GetError": ([], ctypes.c_char_p),
    }
    for name, (argtypes, restype) in sigs.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = argtypes, restype
    _lib = lib
    return lib


def sdl_error() -> str:
    msg = sdl_library().SDL_GetError()
    return msg.decode(errors="replace") if msg else ""


def device_index_of(instance_id: int) -> int | None:
    """Current device index of a joystick instance id (indices shift when devices go away)."""
    lib = sdl_library()
    for i in range(lib.SDL_NumJoysticks()):
        if lib.SDL_JoystickGetDeviceInstanceID(i) == instance_id:
            return i
    return None


def ensure_pygame() -> None:
    """Initialise the pygame parts input needs: the event queue (needs the video subsystem; the
    dummy driver is used when there is no display), joysticks and game controllers. Idempotent."""
    import pygame
    import pygame._sdl2.controller as controller

    if not pygame.display.get_init():
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        try:
            pygame.display.init()
        except pygame.error:
            os.environ["SDL_VIDEODRIVER"] = "dummy"
            pygame.display.init()
    if not pygame.joystick.get_init():
        pygame.joystick.init()
    if not controller.get_init():
        controller.init()


class _Resync:
    """Queued to subscribers when a batch of events was lost: they must re-read device state."""

    type = -1


RESYNC = _Resync()


class SdlHub:
    """One per process: pumps pygame's event queue once per call and hands every event to each
    subscriber, so several users (SDL pads, keyboard, more than one InputSource) can share it."""

    _instance: SdlHub | None = None

    def __init__(self) -> None:
        ensure_pygame()
        import pygame

        self._pygame = pygame
        self._subscribers: list[deque] = []
        self.lost_batches = 0

    @classmethod
    def get(cls) -> SdlHub:
        if cls._instance is None:
            cls._instance = SdlHub()
        else:
            ensure_pygame()
        return cls._instance

    def subscribe(self, maxlen: int = 8192) -> deque:
        queue: deque = deque(maxlen=maxlen)
        self._subscribers.append(queue)
        return queue

    def unsubscribe(self, queue: deque) -> None:
        self._subscribers = [q for q in self._subscribers if q is not queue]

    def pump(self) -> None:
        pg = self._pygame
        if not pg.display.get_init():  # somebody quit the display: the queue needs it back
            ensure_pygame()
        try:
            events = pg.event.get()
        except (SystemError, KeyError):
            # pygame 2.6 updates its joystick instance map while converting events; a pad that was
            # plugged and unplugged between two pumps makes it raise and the batch is lost. Tell
            # subscribers to re-read the devices, then drain what is left.
            self.lost_batches += 1
            events = [RESYNC]
            for _ in range(8):
                try:
                    events += pg.event.get()
                    break
                except (SystemError, KeyError):
                    continue
        if events:
            for queue in self._subscribers:
                queue.extend(events)


def add_controller_mapping(mapping: str, where: str) -> None:
    """Add one SDL GameController mapping string (gamecontrollerdb.txt format)."""
    ensure_pygame()
    rc = sdl_library().SDL_GameControllerAddMapping(mapping.encode())
    if rc < 0:
        raise ValueError(f"{where}: SDL rejected the controller mapping: {sdl_error() or mapping!r}")


def add_controller_mapping_file(path: str | Path, where: str = "") -> int:
    """Add every mapping line of a gamecontrollerdb.txt-style file; returns how many were added."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ValueError(f"{where or p}: cannot read SDL mapping file {p}: {exc.strerror}") from None
    n = 0
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        add_controller_mapping(line, f"{p}:{lineno}")
        n += 1
    return n
