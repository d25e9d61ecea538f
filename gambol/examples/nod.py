"""Nod: the head follows a sine, neck_y = amplitude sin(2 pi f t), on the reactive layer (docs/controllers.md)."""

from __future__ import annotations

import math
from pathlib import Path

from gambol.control import Controller, controller_node, params_from_yaml


class Nod(Controller):
    name = "nod"
    PARAMS = params_from_yaml(Path(__file__).with_name("nod.params.yaml"))
    CLAIMS = ("neck_y",)

    def activate(self, reason):
        self.t0 = None                        # start the nod from zero at the next state

    def step(self, state, out):
        self.t0 = state["time"] if self.t0 is None else self.t0
        p = self.params
        q = math.radians(p["amplitude_deg"]) * math.sin(2 * math.pi * p["frequency"] * (state["time"] - self.t0))
        out.target("reactive", self.joints, [q] * len(self.joints), expiry=0.1, pose="nod")

    def report(self):
        return {"amplitude_deg": self.params["amplitude_deg"], "frequency": self.params["frequency"]}


NODE = controller_node(Nod)
