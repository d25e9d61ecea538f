"""Interactive control of the character (paper section 6): the director's policy, its IK on the shared
model mirror, its params and the lockstep order of its inputs. `nodes/director.py` wires it to the graph."""

from gambol.interactive.director import Director
from gambol.interactive.node import DirectorRuntime
from gambol.interactive.params import DIRECTOR_PARAMS

__all__ = ["DIRECTOR_PARAMS", "Director", "DirectorRuntime"]
