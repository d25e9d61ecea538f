"""Hold a named pose on one layer (`node: hold`): wires gambol.hold.HoldPose to the node runtime."""

from __future__ import annotations

from gambol.control import Controller, ControllerNode
from gambol.hold import HoldPose, check_hold_params, load_pose_library, read_pose_library
from gambol.node import Param

__all__ = ["HoldNode", "HoldPose", "load_pose_library", "read_pose_library", "NODE"]


class HoldNode(ControllerNode):
    """Sends one pose on one layer every `every` ticks, with an expiry (so it lapses if this node dies)."""

    PARAMS = {
        "character": Param("str", "humanoid", "character whose pose library to use"),
        "pose": Param("str", "Stand", "pose name"),
        "layer": Param("str", "script", "control layer",
                       choices=("keyframe", "script", "reactive", "interactive")),
        "expiry": Param("float", 0.3, "seconds until the targets lapse unless renewed", min=0.0),
        "every": Param("int", 1, "send every N control ticks", min=1),
    }

    @classmethod
    def check(cls, params: dict) -> None:
        """Before anything starts (gambol launch): `pose` is one of the character's poses."""
        check_hold_params(params)

    def make_controller(self) -> Controller:
        p = self.params
        return HoldPose(p["character"], p["pose"], p["layer"], p["expiry"], p["every"])


NODE = HoldNode
