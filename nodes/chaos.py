"""The chaos node: misbehaves on purpose (hangs, crashes, garbage, a rogue's attack) so that a graph's fault
handling can be tested and shown. A shim: the behaviour is `gambol.chaos.ChaosNode`."""

from __future__ import annotations

from gambol.chaos import ChaosNode

NODE = ChaosNode
