"""The director node: pad actions -> poses, sequences, scripts, reactive control, physics; the
interactive/autonomous mode and the attract mode (paper section 6; docs/play.md).

A shim: the policy is `gambol.interactive.Director`, the lockstep order of its inputs
`gambol.interactive.DirectorRuntime`, its params `gambol.interactive.DIRECTOR_PARAMS`.
"""

from __future__ import annotations

from gambol.control import Controller
from gambol.interactive import DIRECTOR_PARAMS, Director, DirectorRuntime
from gambol.interactive.director import LEAN_JOINTS, STICK_STALE_S  # noqa: F401  (re-exported for tests)
from gambol.node import QUEUED


class DirectorNode(DirectorRuntime):
    """Pad actions -> poses, sequences, scripts, reactive control, physics; interactive/autonomous mode."""

    PARAMS = DIRECTOR_PARAMS
    INPUTS = {"state": True, "actions": False, "commands": False, "events": False}
    OUTPUTS = {"targets": QUEUED, "physics": QUEUED, "commands": QUEUED}

    def make_controller(self) -> Controller:
        return Director(**{k: self.params[k] for k in DIRECTOR_PARAMS}, source=self.id,
                        graph_nodes=self._graph_nodes, log=self.log.warning)


NODE = DirectorNode
