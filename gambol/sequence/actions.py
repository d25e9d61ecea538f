"""Checks of a sequence book's actions against the world they will act on (at launch: gambol.nodes.sequencer)."""

from __future__ import annotations

from .model import Book


def check_physics_actions(book: Book, scene: str, character: str) -> None:
    """The physics actions of every state and sequence applied, in file order, to a World of the sequencer's
    scene and character, as the sim applies the PhysicsCommand they become: a value the sim would refuse at run
    time (`gravity` scale 1000, `axis_scale` without axes) is a ValueError at the action's file:line now. Guarded
    actions (`if: FLAG`) too: a flag set later sends them."""
    actions = [a for spec in book.sequences.values()
               for owner in (spec, *spec.states.values()) for a in (*owner.enter, *owner.exit)
               if a.kind == "physics" and a.fields.get("op") != "push"]   # pushes: bounded by the loader
    if not actions:
        return
    from gambol.sim.check import error_words
    from gambol.sim.commands import check_modifier_args
    from gambol.sim.world import World

    world = World(scene, character, settle=0.0)
    for a in actions:
        op, body, args = a.fields["op"], a.fields.get("body", ""), dict(a.fields.get("args") or {})
        try:
            check_modifier_args(op, args)
            world.modifiers.apply(op, body, args)
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{a.where}: physics: {error_words(exc)} (the sim would refuse it)") from None
