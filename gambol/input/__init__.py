"""gambol input devices: SDL gamepads (hot-plug), raw HID pads, keyboard, conditioning, mapping to
actions, and record/replay through a virtual SDL pad. The input node calls ``InputSource.poll``."""

import os as _os

_os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

from gambol.input.conditioning import Conditioner, ConditioningConfig, Curve  # noqa: E402
from gambol.input.mapping import DEFAULT_MAPPING, Mapping, MappingEngine, MappingError, load_mapping  # noqa: E402
from gambol.input.session import Recorder, Replay, SessionError, load_session  # noqa: E402
from gambol.input.source import InputSource  # noqa: E402
from gambol.input.virtual import VirtualPad  # noqa: E402

__all__ = [
    "DEFAULT_MAPPING", "Conditioner", "ConditioningConfig", "Curve", "InputSource", "Mapping", "MappingEngine",
    "MappingError", "Recorder", "Replay", "SessionError", "VirtualPad", "load_mapping", "load_session",
]
