"""A controller that streams new targets every tick with a blend must move during the blend."""

from __future__ import annotations

import math

import numpy as np

from gambol.sim.world import World


def test_streamed_targets_with_a_blend_move_during_the_blend_and_do_not_jump() -> None:
    w = World("flat", initial_pose="Stand")
    j = "right_shoulder_y"
    i = w.joint_names.index(j)
    start = float(w.state()["target"][i])
    applied = []
    for k in range(60):  # 0.6 s: a ramp of the goal, re-sent every tick with a 0.3 s blend
        goal = start - math.radians(60) * min(1.0, k / 30)
        w.set_targets("script", [j], [goal], blend=0.3, expiry=0.5, pose="Ramp")
        w.tick()
        applied.append(float(w.state()["target"][i]))
    steps = np.abs(np.diff(applied))
    assert abs(applied[15] - start) > math.radians(5), "the applied target moves while the blend runs"
    assert steps.max() < math.radians(8), f"no jump: largest step {math.degrees(steps.max()):.1f} deg"
    assert abs(applied[-1] - (start - math.radians(60))) < math.radians(1)
