"""Balance node: gambol.reactive.balance.BalanceController (ankle, hip and stepping strategies) on the
`reactive` layer. The C++ port (cpp/build/bin/gambol_balance, launch/balance_cpp.yaml) takes the same params."""

from __future__ import annotations

from gambol.reactive.balance import BalanceController
from gambol.reactive.base import ReactiveNode


class BalanceNode(ReactiveNode):
    """Standing balance: COM over the support by ankle and hip strategies, capture-point steps."""

    CONTROLLER = BalanceController


NODE = BalanceNode
