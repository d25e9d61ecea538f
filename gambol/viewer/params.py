"""The viewer's params (declared by nodes/viewer.py)."""

from __future__ import annotations

from gambol.node import Param

VIEWER_PARAMS: dict[str, Param] = {
    "sim": Param("str", "sim", "id of the simulation node whose config gives scene and character"),
    "scene": Param("str", None, "scene (default: the sim's)"),
    "character": Param("str", None, "character (default: the sim's)"),
    "initial_pose": Param("str", None, "start pose (default: the sim's)"),
    "physics_rate": Param("float", None, "physics rate (default: the sim's)"),
    "control_rate": Param("float", None, "control rate (default: the sim's)"),
    "seed": Param("int", None, "seed (default: the sim's)"),
    "world": Param("dict", None, "extra World arguments (default: the sim's)"),
    "modifiers": Param("list", None, "start-up modifiers (default: the sim's)"),
    "characters": Param("list", None, "several characters (docs/multi.md): the sim's `characters` list, the "
                        "same here; the viewer then takes every CHARACTER/state and shows them all, one "
                        "overlay each"),
    "fps": Param("float", 30.0, "redraws per second at most", min=1.0, max=240.0),
    "overlay": Param("bool", True, "draw the text overlay"),
    "overlay_hz": Param("float", 5.0, "overlay text refreshes per second at most (each costs a frame)",
                        min=0.1),
    "track": Param("bool", True, "camera follows the character's root body (mouse still orbits and zooms)"),
    "distance": Param("float", 3.2, "initial camera distance (m)", min=0.1),
    "azimuth": Param("float", 135.0, "initial camera azimuth (deg)"),
    "elevation": Param("float", -12.0, "initial camera elevation (deg)"),
    "nice": Param("bool", False, "shadows and reflections (several times the GL cost on software GL)"),
    "show_ui": Param("bool", False, "show MuJoCo's side panels"),
    "no_display": Param("str", "consume", "without a display: keep consuming state headless, or exit 0",
                        choices=("consume", "exit")),
    "actions_shown": Param("int", 4, "recent input actions in the overlay", min=0),
    "gl_threads": Param("int", 1, "llvmpipe render threads (LP_NUM_THREADS) for software GL: fewer "
                                  "threads leave the cores to the physics", min=0),
    "mapping": Param("str", "default", "pad mapping shown in the cheat sheet (the input node's `mapping`)"),
    "cheat_sheet": Param("bool", True, "show the controls cheat sheet at start (H toggles it)"),
    "push_period": Param("float", 0.1, "s between the pushes a mouse drag sends (each lasts as long)",
                         min=0.01, max=1.0),
}
