"""Standard names of gamepad axes and buttons (SDL GameController order) and the action vocabulary."""

from __future__ import annotations

import re
from dataclasses import dataclass, field

# SDL_GameControllerAxis order: index i of a controller's axes is CONTROLLER_AXES[i].
CONTROLLER_AXES: tuple[str, ...] = ("leftx", "lefty", "rightx", "righty", "lefttrigger", "righttrigger")
# SDL_GameControllerButton order (SDL 2.28: 21 buttons).
CONTROLLER_BUTTONS: tuple[str, ...] = (
    "a", "b", "x", "y", "back", "guide", "start", "leftstick", "rightstick", "leftshoulder",
    "rightshoulder", "dpup", "dpdown", "dpleft", "dpright", "misc1", "paddle1", "paddle2", "paddle3",
    "paddle4", "touchpad",
)
TRIGGERS: frozenset[str] = frozenset({"lefttrigger", "righttrigger"})
# Axis pairs that get a radial deadzone.
STICKS: dict[str, tuple[str, str]] = {"left": ("leftx", "lefty"), "right": ("rightx", "righty")}
HAT_DIRECTIONS: tuple[str, ...] = ("up", "down", "left", "right")
DPAD_BUTTONS: tuple[str, ...] = ("dpup", "dpdown", "dpleft", "dpright")

# Pads without a standard mapping expose numbered names: axis0, button3, hat0up.
_GENERIC_AXIS = re.compile(r"axis(\d+)$")
_GENERIC_BUTTON = re.compile(r"button(\d+)$")
_GENERIC_HAT = re.compile(r"hat(\d+)(up|down|left|right)$")


def is_axis_name(name: str) -> bool:
    return name in CONTROLLER_AXES or bool(_GENERIC_AXIS.match(name))


def is_button_name(name: str) -> bool:
    """A digital input: a standard or numbered button, or a hat direction."""
    return name in CONTROLLER_BUTTONS or bool(_GENERIC_BUTTON.match(name) or _GENERIC_HAT.match(name))


def generic_axis_names(n: int) -> tuple[str, ...]:
    return tuple(f"axis{i}" for i in range(n))


def generic_button_names(n: int) -> tuple[str, ...]:
    return tuple(f"button{i}" for i in range(n))


def hat_button_names(hat: int) -> tuple[str, str, str, str]:
    return tuple(f"hat{hat}{d}" for d in HAT_DIRECTIONS)  # type: ignore[return-value]


@dataclass(frozen=True)
class ArgSpec:
    kind: str  # str | float | vector | hand
    required: bool = True


@dataclass(frozen=True)
class ActionSpec:
    """What an action accepts: its source kind (button or stick) and its arguments."""

    source: str  # button | stick
    args: dict[str, ArgSpec] = field(default_factory=dict)
    doc: str = ""


PUSH_DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0), "back": (-1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0),
    "right": (0.0, -1.0, 0.0), "up": (0.0, 0.0, 1.0), "down": (0.0, 0.0, -1.0),
}

ACTIONS: dict[str, ActionSpec] = {
    "select_pose": ActionSpec("button", {"pose": ArgSpec("str"), "blend": ArgSpec("float", False)},
                              "switch the interactive layer to a named keyframe pose"),
    "select_sequence": ActionSpec("button", {"sequence": ArgSpec("str")}, "start a pose sequence"),
    "select_script": ActionSpec("button", {"controller": ArgSpec("str")}, "run a Python controller script"),
    "select_reactive": ActionSpec("button", {"controller": ArgSpec("str")},
                                  "select a reactive (balance/fall/get-up) controller"),
    "toggle_mode": ActionSpec("button", {}, "interactive <-> autonomous control"),
    "toggle_reactive": ActionSpec("button", {}, "reactive layer on/off"),
    "toggle_planar": ActionSpec("button", {}, "planar (2D) physics constraint on/off"),
    "toggle_skis": ActionSpec("button", {}, "long ski feet on/off"),
    "toggle_force_cut": ActionSpec("button", {}, "cut contact forces on the root body on/off"),
    "push": ActionSpec("button", {"direction": ArgSpec("vector"), "force": ArgSpec("float"),
                                  "duration": ArgSpec("float", False), "body": ArgSpec("str", False)},
                       "push the character: direction (name or [x, y, z]), force in N"),
    "lean": ActionSpec("stick", {"scale": ArgSpec("float", False)}, "lean the upper body with a stick"),
    "steer": ActionSpec("stick", {"max_speed": ArgSpec("float", False), "max_turn": ArgSpec("float", False)},
                        "walk speed (stick y) and turn rate (stick x)"),
    "ik_target": ActionSpec("stick", {"hand": ArgSpec("hand"), "speed": ArgSpec("float", False)},
                            "move the IK target of a hand with a stick"),
    "reset": ActionSpec("button", {}, "reset the character and scene"),
}
