"""ControllerNode routing: commands by target, actions, and selections left to a director."""

from __future__ import annotations

from gambol.control import SELECT_FROM_ACTIONS, Controller, ControllerNode


class Recorder(Controller):
    def __init__(self) -> None:
        self.seen: list[str] = []

    def on_command(self, command, out) -> None:
        self.seen.append(command.get("name", ""))


class Node(ControllerNode):
    PARAMS = {"select_from_actions": SELECT_FROM_ACTIONS}

    def make_controller(self) -> Controller:
        return Recorder()


def _node(select: bool) -> Node:
    n = Node({"id": "seq", "params": {"select_from_actions": select}})
    n.configure()
    return n


def test_selections_and_sticks_from_actions_can_be_left_to_a_director() -> None:
    # a director turns select_* and the steer stick into commands; other actions (transitions) still come through
    for select, want in ((True, ["select_sequence", "steer", "jump"]), (False, ["jump"])):
        n = _node(select)
        n.on_message("actions", {"name": "select_sequence", "source": "input", "args": {"sequence": "walk"}})
        n.on_message("actions", {"name": "steer", "source": "input", "args": {}})
        n.on_message("actions", {"name": "jump", "source": "input", "args": {}})
        assert n.controller.seen == want


def test_commands_reach_only_their_target() -> None:
    n = _node(True)
    n.on_message("commands", {"target": "other", "op": "select", "name": "a", "source": "director"})
    n.on_message("commands", {"target": "seq", "op": "select", "name": "b", "source": "director"})
    n.on_message("commands", {"target": "*", "op": "select", "name": "c", "source": "director"})
    assert n.controller.seen == ["b", "c"]


def test_an_auto_condition_that_raises_faults_the_controller_once() -> None:
    """A controller's auto_condition runs before its step, outside the step's guard: one that raised did so on
    every State (the node's callback error, every tick). It is a fault as a raising step is: one error event,
    the controller off."""
    from gambol.control import Controller, ControllerRuntime, Outbox

    class Broken(Controller):
        name = "broken"

        def auto_condition(self, state):
            raise KeyError("State has no body 'Pelvis'")

    rt = ControllerRuntime(Broken(), "broken", active=False, activation="automatic", claims=["*"])
    out = Outbox()
    for tick in range(5):
        rt.on_state({"time": 0.01 * tick, "tick": tick, "joint_names": ["a"]}, out)
    errors = [m for m in out.messages if m[0] == "events" and m[2].get("event") == "error"]
    assert len(errors) == 1 and "State has no body 'Pelvis'" in errors[0][2]["data"]["message"], out.messages
    assert rt.faulted and not rt.active
