"""The simulation node (`node: sim`): wires gambol.sim.simnode.SimNode (the World, its clocks and the
lockstep barrier) to the node runtime, which drives it through its tick hook. See docs/sim.md."""

from __future__ import annotations

from gambol.sim.simnode import SIM_PARAMS, SimNode

__all__ = ["SIM_PARAMS", "SimNode", "NODE"]

NODE = SimNode
