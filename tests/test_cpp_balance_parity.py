"""gambol_balance (C++) against gambol.reactive.balance (Python): the same params, and tick by tick the same
outputs for the same recorded States.

The States come from the in-process sim with pushes (the Python controller in the loop, so the sequence holds
quiet stance, steps, a fall); both controllers then get exactly the same encoded payloads: the Python one
in-process, the C++ one as a real process over the bus in lockstep (publish a State, collect what it sends up
to that tick's Ack).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_cpp_balance_support import (
    WAIT,
    Message,
    action,
    built_balance_binary,
    command,
    compare,
    cpp_balance,
    default_recording,
    encode_states,
    python_replay,
    record_states,
)

from gambol import codec
from gambol.params import ParamError
from gambol.reactive.balance import BalanceController
from gambol.reactive.scenarios import push_spec


@pytest.fixture(scope="session")
def balance_bin() -> Path:
    return built_balance_binary()


@pytest.fixture(scope="module")
def recording() -> list[dict[str, Any]]:
    return default_recording()


@pytest.fixture(scope="module")
def lunge_recording() -> list[dict[str, Any]]:
    # a hard forward push: a long step, a lunge held over the front foot, then a closing step
    return record_states([push_spec("+x", 260.0, t=0.5)], 2.5, {"lunge_hold": True})


def _with_commands(ticks: dict[int, list[str | Message]]) -> tuple[dict[int, list[Message]], dict[int, dict]]:
    """Director messages per tick (a str is a ControllerCommand op), and the State barriers that name them
    (lockstep delivers them before the State)."""
    commands: dict[int, list[Message]] = {}
    barriers: dict[int, dict] = {}
    seqs: dict[str, int] = {}
    for tick, items in sorted(ticks.items()):
        commands[tick] = [command(x) if isinstance(x, str) else x for x in items]
        for topic, _kind, _fields in commands[tick]:
            seqs[topic] = seqs.get(topic, 0) + 1
        barriers[tick] = {"director": dict(seqs)}
    return commands, barriers


def _starts_from_applied(target: dict[str, Any], state: dict[str, Any]) -> bool:
    """The engage ramp: the first targets after activation are what the joints were driven to (State.target)."""
    names = list(state["joint_names"])
    applied = np.array([state["target"][names.index(j)] for j in target["joints"]])
    return bool(np.allclose(target["q"], applied, atol=1e-12))


def _run_both(binary: Path, states: list[dict[str, Any]], params: dict[str, Any],
              ops: dict[int, list[str | Message]] | None = None):
    commands, barriers = _with_commands(ops or {})
    payloads = encode_states(states, barriers)
    py, ctrl = python_replay(payloads, commands, params)
    with cpp_balance(binary, params) as node:
        cpp = node.replay(payloads, commands)
        stats = node.stop()
    return compare(py, cpp), py, ctrl, stats


def test_describe_matches_the_python_params(balance_bin: Path) -> None:
    out = subprocess.run([str(balance_bin), "--describe"], capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 0, out.stderr
    cpp = json.loads(out.stdout)
    spec = BalanceController.all_params()
    assert list(cpp["params"]) == list(spec), "same params in the same order"
    for name, p in spec.items():
        c = cpp["params"][name]
        assert c["type"] == p.type, name
        # Python's `claims` default None means "the controller's list"; C++ says that with an empty list
        assert c["default"] == (p.default if p.default is not None else []), name
        assert c.get("choices") == (list(p.choices) if p.choices else None), name
        assert (c.get("min"), c.get("max")) == (p.min, p.max), name
    from nodes.balance import BalanceNode
    py = BalanceNode.describe()
    for key in ("inputs", "required_inputs", "outputs", "policies", "lockstep"):
        assert cpp[key] == py[key], key


@pytest.mark.parametrize(("params", "needle"), [
    ({"bogus": 1}, "unknown param 'bogus'"),
    ({"expiry": 0.01}, "param 'expiry'"),
    ({"activation": "sometimes"}, "param 'activation'"),
    ({"max_steps": 1.5}, "param 'max_steps'"),
    ({"swing_time": 5.0}, "param 'swing_time'"),
    ({"stepping": "yes"}, "param 'stepping'"),
    ({"sole_center": [0.05, 0.0]}, "sole_center needs 3 numbers"),
    ({"character": "nobody"}, "unknown character 'nobody'"),
])
def test_bad_params_are_refused_by_both(balance_bin: Path, tmp_path: Path, params: dict, needle: str) -> None:
    with pytest.raises((ParamError, ValueError)) as exc:
        BalanceController(params, label="balance")
    assert needle.split("'")[0] in str(exc.value)
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"id": "balance", "run_dir": str(tmp_path), "params": params,
                               "bind": f"ipc://{tmp_path}/b.pub"}))
    out = subprocess.run([str(balance_bin), "--config", str(cfg)], capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 2, out.stderr
    assert needle in out.stderr, out.stderr


def test_parity_through_crossover_steps(balance_bin: Path) -> None:
    # a sideways push that rolls the body onto the left foot: the right foot crosses over in front of it
    params = {"crossover": True, "cross_trigger": 0.0, "first_step_margin": 0.08}
    states = record_states([push_spec("+y", 300.0, t=0.5)], 2.0, params)
    par, py, ctrl, _stats = _run_both(balance_bin, states, params)
    assert not par.mismatches, "\n".join(par.mismatches[:20])
    assert par.max_q_diff <= 1e-6
    assert ctrl.crossovers >= 1, "no crossover step: the parity would not cover it"


def test_parity_through_an_early_side_step_beyond_the_capture_point(balance_bin: Path) -> None:
    # a fast sideways push: the early first step (early_speed/early_margin) by the foot on the push side (the
    # COM-velocity side choice), landing beyond the capture point by step_gain x the COM speed, more steps
    params = {"side_step": True, "early_speed": 0.3, "early_margin": -0.05, "step_gain": 0.2, "step_margin": 0.0,
              "max_steps": 8, "settle_time": 0.05, "swing_time": 0.3, "max_width": 0.8}
    sides: list[str] = []
    orig = BalanceController._begin

    def spy(self, view, side, closing=False):
        sides.append(side)
        return orig(self, view, side, closing)

    BalanceController._begin = spy
    try:
        states = record_states([push_spec("+y", 300.0, t=0.5)], 2.0, params)
    finally:
        BalanceController._begin = orig
    par, _py, _ctrl, _stats = _run_both(balance_bin, states, params)
    assert not par.mismatches, "\n".join(par.mismatches[:20])
    assert par.max_q_diff <= 1e-6
    assert len(sides) >= 2 and sides[0] == "left", f"steps: {sides} (the first must be the left foot's side step)"


def _stepping_set() -> dict[str, Any]:
    import yaml

    return yaml.safe_load((Path(__file__).resolve().parents[1] / "launch" / "params" / "stepping.yaml")
                          .read_text())["balance"]


def _pushed_parity(balance_bin: Path, direction: str, force: float, seconds: float, params: dict):
    """Record a push at 0.5 s with these params, run both ports on it, check the targets tick by tick; the
    Python controller, for the test to check that the branch under test was taken."""
    states = record_states([push_spec(direction, force, t=0.5)], seconds, params)
    par, _py, ctrl, _stats = _run_both(balance_bin, states, params)
    assert not par.mismatches, "\n".join(par.mismatches[:20])
    assert par.max_q_diff <= 1e-6
    return ctrl


def test_parity_through_the_stepping_set_and_a_rear_step(balance_bin: Path) -> None:
    # launch/params/stepping.yaml through a hard diagonal push: the long first step leaves a split stance and
    # the rear foot steps up at the early margin (rear_step); both ports give the same targets every tick
    params = _stepping_set()
    ctrl = _pushed_parity(balance_bin, "+x+y", 300.0, 2.5, params)
    assert ctrl.rear_steps >= 1, "no rear step: the parity would not cover it"


def test_parity_of_landing_outside_the_capture_point(balance_bin: Path) -> None:
    # land_outside (in the stepping set) moves the landing sideways out from the capture point; a backward
    # diagonal push makes the set's steps plan with it (the shift counted), and both ports give the same
    # targets every tick
    params = _stepping_set()
    assert params["land_outside"] > 0.0
    ctrl = _pushed_parity(balance_bin, "-x+y", 300.0, 2.5, params)
    assert ctrl.steps >= 2 and ctrl.outside_plans >= 10, (ctrl.steps, ctrl.outside_plans)


def test_parity_of_an_early_loaded_touchdown(balance_bin: Path) -> None:
    # load_touchdown ends a swing once the body has come down on the swing foot short of its target: a hard
    # backward diagonal push tips the body onto the stepping foot mid-swing; both ports end it on the same tick
    params = _stepping_set()
    params = {**params, "load_touchdown": 0.9}
    ctrl = _pushed_parity(balance_bin, "-x+y", 350.0, 2.0, params)
    assert ctrl.load_touchdowns >= 1, "no early loaded touchdown: the parity would not cover it"


def test_parity_of_the_reach_lean(balance_bin: Path) -> None:
    # reach_lean_deg (in the stepping set) pitches the pelvis forward while the swing foot reaches behind a body
    # moving backward: a backward diagonal push makes the set's steps lean (the ticks counted), and both ports
    # give the same targets every tick
    params = _stepping_set()
    assert params["reach_lean_deg"] > 0.0
    ctrl = _pushed_parity(balance_bin, "-x+y", 350.0, 2.5, params)
    assert ctrl.steps >= 2 and ctrl.reach_leans >= 10, (ctrl.steps, ctrl.reach_leans)


def test_parity_through_pushes_steps_and_a_fall(balance_bin: Path, recording: list) -> None:
    par, py, ctrl, stats = _run_both(balance_bin, recording, {})
    assert not par.mismatches, "\n".join(par.mismatches[:20])
    assert par.max_q_diff <= 1e-6
    # the sequence exercised what it should (so the parity is not vacuous)
    assert sum(1 for t in py for m in t.targets if len(m["ks"])) >= 20, "no swing ticks (ks of the swing leg)"
    assert _starts_from_applied(py[0].targets[0], recording[0]), "the engage ramp starts from State.target"
    assert any(m["release"] for t in py for m in t.targets), "no release"
    assert par.python_switches == par.cpp_switches
    assert par.python_switches[-1][1:] == ("deactivated", "automatic"), "the fall must switch it off"
    report = stats["report"]
    assert report["updates"] == ctrl.updates and report["active"] == ctrl.active
    assert [s["what"] for s in report["switches"]] == [s["what"] for s in ctrl.switches]


def test_parity_with_lunge_closing_step_and_other_params(balance_bin: Path, lunge_recording: list) -> None:
    params = {"lunge_hold": True, "posture": {"waist_y": 4.0, "waist_x": -2.0}, "swing_gain": 1.5,
              "kp_com": 3.0, "com_offset": [0.01, -0.005], "expiry": 0.15, "engage_blend": 0.05}
    begun: list[bool] = []      # closing flag of every step the Python controller begins
    orig = BalanceController._begin

    def spy(self, view, side, closing=False):
        begun.append(closing)
        return orig(self, view, side, closing)

    BalanceController._begin = spy
    try:
        par, py, _ctrl, _stats = _run_both(balance_bin, lunge_recording, params)
    finally:
        BalanceController._begin = orig
    assert not par.mismatches, "\n".join(par.mismatches[:20])
    assert True in begun and False in begun, f"the recording needs a step and a closing step: {begun}"
    sent = [m for t in py for m in t.targets if not m["release"]]
    assert sent and all(m["expiry"] == 0.15 for m in sent)
    assert all(m["joints"][:2] == ["waist_y", "waist_x"] for m in sent)


def test_parity_of_interactive_switching(balance_bin: Path, recording: list) -> None:
    # interactive only: commands switch it; toggles; a deactivated controller stays off; reactivation resets it
    ops = {30: ["deactivate"], 50: ["activate"], 80: ["toggle"], 81: ["toggle"], 120: ["deactivate", "activate"],
           140: [action("toggle_reactive")], 145: [action("toggle_reactive", 0.0)], 150: [action("toggle_reactive")],
           160: [action("select_reactive", controller="fall")], 170: [action("select_reactive", controller="balance")],
           180: [command("deactivate", name="fall"), command("deactivate", target="other")]}
    par, py, _ctrl, _stats = _run_both(balance_bin, recording[:200], {"activation": "interactive"}, ops)
    assert not par.mismatches, "\n".join(par.mismatches[:20])
    whats = [(i, w) for i, w, _r in par.cpp_switches]
    assert whats == [(30, "deactivated"), (50, "activated"), (80, "deactivated"), (81, "activated"),
                     (120, "deactivated"), (120, "activated"), (140, "deactivated"), (150, "activated"),
                     (160, "deactivated"), (170, "activated")], "a value-0 toggle and other names are ignored"
    silent = [i for i in range(31, 50) if py[i].targets]
    assert not silent, f"targets while deactivated at ticks {silent}"
    assert _starts_from_applied(py[50].targets[0], recording[50]), "the engage ramp after activation"
    assert not _starts_from_applied(py[50 + 11].targets[0], recording[50 + 11]), "the ramp is over after 0.1 s"


def test_a_state_it_cannot_use_faults_both_the_same_way(balance_bin: Path, recording: list) -> None:
    # a State without the pelvis body: both report an error, release their joints and stay off
    states = [dict(s) for s in recording[:30]]
    bad = dict(states[20])
    names = list(bad["body_names"])
    i = names.index("Pelvis")
    names[i] = "Hips"
    bad["body_names"] = names
    states[20] = bad
    par, py, ctrl, stats = _run_both(balance_bin, states, {})
    assert not par.mismatches, "\n".join(par.mismatches[:20])
    assert [k for k, _ in py[20].events] == ["error", "controller"]
    assert py[20].targets and py[20].targets[-1]["release"]
    assert all(not t.targets for t in py[21:]), "a faulted controller stays off"
    assert ctrl.faulted and stats["report"]["faulted"] is True



def test_switches_are_timed_at_the_latest_state_not_the_senders_stamp(balance_bin: Path, recording: list) -> None:
    # a realtime input node keeps only the first State: its Actions' stamps stay at that time (here 0). Both
    # ports time a switch at their own latest State (gambol/control.py ControllerRuntime.on_command,
    # gambol/reactive/base.py on_command, cpp/include/gambol/reactive.hpp handle_command), never the stamp
    ops = {30: ["deactivate"], 50: ["activate"], 80: [action("toggle_reactive")], 90: [action("toggle_reactive")],
           100: [action("select_reactive", controller="fall")]}
    states = recording[:120]
    commands, barriers = _with_commands(ops)
    payloads = encode_states(states, barriers)
    _py, ctrl = python_replay(payloads, commands, {"activation": "interactive"})
    with cpp_balance(balance_bin, {"activation": "interactive"}) as node:
        for i, payload in enumerate(payloads):   # every command stamped 0: a stale sender's clock
            node.tick(payload, codec.decode("state", payload)["tick"], commands.get(i, []), stamp=0.0)
        stats = node.stop()
    expected = [(what, float(states[i - 1]["time"])) for i, what in
                [(30, "deactivated"), (50, "activated"), (80, "deactivated"), (90, "activated"),
                 (100, "deactivated")]]   # delivered before State i: the latest State is i - 1's
    assert expected[0][1] > 0.0
    assert [(s["what"], s["t"]) for s in ctrl.switches] == expected
    assert [(s["what"], s["t"]) for s in stats["report"]["switches"]] == expected
