"""Hold a named pose on one layer: the simplest controller node (benchmarks, tests, a base layer)."""

from __future__ import annotations

from typing import Any

import numpy as np

from gambol.control import Controller, ControllerNode, Outbox
from gambol.node import Param


def load_pose_library(character: str, joint_names: list[str]):
    """The character's pose library, resolved against the joints the sim reports (no MuJoCo model needed)."""
    from gambol.sim.character import resolve_character
    from gambol.sim.poses import PoseLibrary

    src = resolve_character(character)
    n = len(joint_names)
    lib = PoseLibrary(list(joint_names), np.full(n, -np.inf), np.full(n, np.inf))
    if src.poses_dir is not None:
        lib.load_dir(src.poses_dir)
    return lib


class HoldPose(Controller):
    name = "hold"

    def __init__(self, character: str, pose: str, layer: str, expiry: float, every: int) -> None:
        self.character, self.pose_name, self.layer, self.expiry, self.every = character, pose, layer, expiry, every
        self.ticks = 0

    def start(self, state: dict[str, Any], out: Outbox) -> None:
        self.pose = load_pose_library(self.character, state["joint_names"]).get(self.pose_name)

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        if self.ticks % self.every == 0:
            out.target(self.layer, list(self.pose.joints), self.pose.q_rad, pose_gain=self.pose.pose_gain,
                       expiry=self.expiry, pose=self.pose_name)
        self.ticks += 1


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

    def make_controller(self) -> Controller:
        p = self.params
        return HoldPose(p["character"], p["pose"], p["layer"], p["expiry"], p["every"])


NODE = HoldNode
