"""Reactive chain node: balance -> protective fall -> get up -> balance (gambol.reactive.chain).

One node runs the three stages so that only one of them drives the `reactive` layer at a time; `stages`
chooses which are used (e.g. [fall, getup] for a character that has no balance controller, or that has a
separate balance node that must not overlap: then give the two nodes disjoint claims)."""

from __future__ import annotations

from gambol.reactive.base import ReactiveNode
from gambol.reactive.chain import ReactiveChain


class FallNode(ReactiveNode):
    """Protective fall and get up, with balance in front (one stage at a time)."""

    CONTROLLER = ReactiveChain


NODE = FallNode
