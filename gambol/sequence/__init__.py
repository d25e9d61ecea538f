"""Pose sequences: state machines of keyframe poses with event transitions and SIMBICON feedback.

    from gambol.sequence import Catalog, load_book, Sequencer
    book = load_book(["walk2d"], Catalog.from_world(world))
    Harness(world, [("sequencer", Sequencer(book, catalog))]).run(30)

File format and behaviour: docs/sequences.md.
"""

from .catalog import Catalog
from .loader import SequenceError, check_graph, find_sequence_file, load_book
from .machine import Sequencer
from .model import Book, SequenceSpec, StateSpec, Transition

__all__ = ["Catalog", "SequenceError", "load_book", "find_sequence_file", "check_graph", "Sequencer", "Book",
           "SequenceSpec", "StateSpec", "Transition"]
