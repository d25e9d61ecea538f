"""A node for the bounds tests (tests/test_sim_bounds.py): at `at` s of sim time it sends, once, one command per
field family with an absurd value (1e308, inf, NaN) on the sim's command topics. The sim must refuse each with
an `error` event and go on as if they had never been sent."""

from __future__ import annotations

from typing import Any

from gambol.node import QUEUED, Node, Param

INF, NAN = float("inf"), float("nan")

# (topic, kind, fields, header stamp or None, the field the sim's error must name)
BAD: list[tuple[str, str, dict[str, Any], float | None, str]] = [
    ("physics", "PhysicsCommand", {"op": "push", "body": "Torso", "args": {"force": [1e308, 0.0, 0.0],
                                                                          "duration": 0.2}}, None,
     "physics.args.force[0]"),
    ("physics", "PhysicsCommand", {"op": "push", "body": "Torso", "args": {"force": [100.0, 0.0, 0.0],
                                                                          "duration": INF}}, None,
     "physics.args.duration"),
    ("physics", "PhysicsCommand", {"op": "planar", "body": "", "args": {"on": True, "normal": [1e308, 0, 1]}},
     None, "physics.args.normal[0]"),
    ("physics", "PhysicsCommand", {"op": "gravity", "body": "", "args": {"scale": NAN}}, None, ""),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [1e308]}, None,
     "targets.q[right_knee]"),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [0.3], "ks": [INF]}, None,
     "targets.ks[right_knee]"),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [0.3], "kd": [-1.0]}, None,
     "targets.kd[right_knee]"),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [0.3], "tau": [1e308]}, None,
     "targets.tau[right_knee]"),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [0.3], "pose_gain": 1e308},
     None, "targets.pose_gain"),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [0.3], "blend": NAN}, None,
     "targets.blend"),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [0.3], "expiry": INF}, None,
     "targets.expiry"),
    ("targets", "PoseTarget", {"layer": "script", "joints": ["right_knee"], "q": [0.3], "expiry": 1.0}, 1e300,
     "targets.stamp"),
]


class BoundsRogue(Node):
    """Sends the BAD commands once at `at` s."""

    PARAMS = {"at": Param("float", 0.5, "sim time to send them (s)")}
    INPUTS = {"state": True}
    OUTPUTS = {"targets": QUEUED, "physics": QUEUED}

    def configure(self) -> None:
        self.sent = False

    def on_state(self, msg: dict[str, Any]) -> None:
        if self.sent or msg["time"] < self.params["at"]:
            return
        self.sent = True
        for topic, kind, fields, stamp, _field in BAD:
            self.publish(topic, kind, stamp, **fields)
        self.event("rogue", sent=len(BAD))


NODE = BoundsRogue
