"""The director's params (the node declares them; `Director.from_params` takes them)."""

from __future__ import annotations

from gambol.interactive.director import MODES, WORLD_ACTIONS
from gambol.node import Param

DIRECTOR_PARAMS: dict[str, Param] = {
    "character": Param("str", "humanoid", "character (its pose library and IK model)"),
    "scene": Param("str", "flat", "scene (for the IK model: same as the sim's)"),
    "mode": Param("str", "interactive", "mode at start", choices=MODES),
    "autonomous": Param("dict", {}, "what autonomous mode runs: {sequence: NAME, script: NAME}"),
    "autonomous_allows": Param("list", list(WORLD_ACTIONS), "actions still obeyed in autonomous mode"),
    "pose_layer": Param("str", "interactive", "layer for select_pose", choices=("keyframe", "script",
                                                                                 "interactive")),
    "pose_blend": Param("float", 0.15, "s to blend into a selected pose (when the pose and action give none)",
                        min=0.0),
    "pose_hold": Param("float", 1.5, "s a selected pose is held (0: until replaced); then the rest pose "
                       "blends in and lapses", min=0.0),
    "rest_pose": Param("str", "Stand", "pose blended to when a selected pose's hold ends (empty: none)"),
    "rest_blend": Param("float", 0.3, "s of that blend (the rest targets lapse right after it)", min=0.0),
    "lean_forward_deg": Param("float", 25.0, "waist_y at full forward stick", min=0.0, max=90.0),
    "lean_side_deg": Param("float", 15.0, "waist_x at full sideways stick", min=0.0, max=60.0),
    "lean_ankle_ratio": Param("float", 0.17, "ankle_y counter-rotation per waist_y (keeps the COM over the feet)",
                              min=0.0, max=1.0),
    "ik_speed": Param("float", 0.4, "m/s of the IK target at full stick", min=0.0),
    "ik_range": Param("float", 0.6, "m the IK target may move from where it started", min=0.0),
    "ik_hold": Param("float", 2.0, "s the arm holds the IK target after the stick is released", min=0.0),
    "ik_period": Param("float", 0.02, "s between IK solves of a moving/held arm", min=0.0),
    "ik_effectors": Param("dict", {"left": "left_hand", "right": "right_hand"}, "hand -> effector"),
    "sequencer": Param("str", "sequencer", "node id of the pose sequencer"),
    "scripts": Param("str", "scripts", "node id of the script host"),
    "reactive": Param("list", ["balance", "fall"], "node ids of the reactive controllers"),
    "reactive_selected": Param("str", "balance", "reactive controller toggle_reactive switches at start"),
    "reactive_on": Param("bool", True, "whether that controller is active at start"),
    "push_body": Param("str", "Torso", "body a push without a body hits"),
    "push_duration": Param("float", 0.2, "s of a push without a duration", min=0.0),
    "force_cut": Param("dict", {"duration": 0.3, "on_impact": {"min_force": 5.0}},
                       "cut_forces args while toggle_force_cut is on (re-armed after each cut)"),
    "resume_after_getup": Param("float", 1.0, "s of balance after the reactive chain got the character up "
                                "before the sequence the user had selected starts again (0: never)", min=0.0),
    "attract": Param("bool", False, "attract mode: with no user input the character plays the tour by itself "
                     "(walk, punch, kick, dunk, push, fall, get up) until a pad or key takes over"),
    "attract_idle": Param("float", 0.0, "s without user input after which attract mode starts again (0: never)",
                          min=0.0),
    "attract_plan": Param("dict", {}, "overrides of the tour's timings and choices (gambol.interactive.attract)"),
}
