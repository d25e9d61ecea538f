"""The pose sequencer node: runs sequence files (state machines of keyframe poses) on the `keyframe` layer.

    - id: sequencer
      node: sequencer
      params: {sequences: [walk2d], start: walk, scene: flat}

Inputs: `state` (every tick), `events` (the sim's contacts and sensors, other nodes' events), `commands`
(`ControllerCommand{target: <this id> or *, op: select | activate | deactivate | toggle | command, name}`),
`actions` (input actions: every action can trigger a transition; `select_sequence {sequence}` selects).
Outputs: `targets`, `physics`, `attach`, `commands`, and `transition` / `controller` events.
A sequence file with a mistake stops the node at configure with `file:line: message` (exit code 2).
The node's report (run report `node_reports.<id>`) is `Sequencer.summary()`: transitions, visits, tracking.
See docs/sequences.md.
"""

from __future__ import annotations

from typing import Any, ClassVar

from gambol.control import SELECT_FROM_ACTIONS, Controller, ControllerNode
from gambol.node import Param
from gambol.sequence.actions import check_physics_actions
from gambol.yamlio import YamlError


def build(params: dict[str, Any], ident: str = "sequencer", world: Any = None):
    """(Sequencer, Catalog) for node params; raises YamlError / ValueError with file:line on bad input."""
    from gambol.sequence import Catalog, Sequencer, load_book

    if world is None:
        from gambol.sim.model import CharacterModel  # names, poses, mirror: no settling simulation

        world = CharacterModel(params.get("scene", "flat"), params.get("character", "humanoid"))
    catalog = Catalog.from_world(world)
    book = load_book(list(params.get("sequences") or []), catalog, params.get("flags") or {})
    start = params.get("start") or None
    if start is not None and start not in book.sequences:
        raise ValueError(f"param 'start': unknown sequence {start!r} (sequences: {', '.join(book.sequences)})")
    return Sequencer(book, catalog, ident=ident, sequence=start, active=bool(params.get("active", True))), catalog


class SequencerNode(ControllerNode):
    """Pose sequences with timer, contact, sensor, action and command transitions (keyframe layer)."""

    PARAMS: ClassVar[dict[str, Param]] = {
        "sequences": Param("list", ["walk2d"], "sequence files: shipped names (gambol/assets/sequences) or paths"),
        "start": Param("str", None, "sequence to run first (default: the first one of the first file)"),
        "flags": Param("dict", {}, "values for the flags the sequence files declare (`if:` guards)"),
        "scene": Param("str", "flat", "scene the sim runs (the sequence files may name its bodies)"),
        "character": Param("str", "humanoid", "character the sim runs (its poses, joints and bodies)"),
        "select_from_actions": SELECT_FROM_ACTIONS,
        "active": Param("bool", True, "start running at once (false: wait for activate or select)"),
    }

    @classmethod
    def check(cls, params: dict[str, Any]) -> None:
        """Validate sequence files for launch-time checks (raises with file:line)."""
        sequencer, _catalog = build(params)
        check_physics_actions(sequencer.book, params.get("scene", "flat"), params.get("character", "humanoid"))

    def make_controller(self) -> Controller:
        try:
            self.sequencer, _catalog = build(self.params, self.id)
        except (YamlError, ValueError, KeyError) as exc:
            message = str(exc.args[0]) if isinstance(exc, KeyError) and exc.args else str(exc)
            self.log.error("bad sequences: %s", message)
            raise SystemExit(2) from None
        return self.sequencer

    def deactivate(self) -> None:
        self.report.update(self.sequencer.summary())


NODE = SequencerNode
