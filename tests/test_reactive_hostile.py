"""The reactive controllers against careless and hostile input (sweep 13, brief I): params that configure
refuses are refused at launch naming the param (exit 2, no traceback); commands a controller cannot act on
are reported, not dropped; get up while standing does not throw the character down; a fall controller lying
still does not flap on and off; the chain on a character whose pelvis frame is not z-up (dm_cmu)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gambol.control import Outbox
from gambol.launchfile import LaunchError, load
from gambol.reactive.balance import BalanceController
from gambol.reactive.chain import ReactiveChain
from gambol.reactive.fall import ProtectiveFallController
from gambol.reactive.getup import GetUpController
from gambol.reactive.scenarios import lay_down
from gambol.sim.harness import Harness
from gambol.sim.world import World

ROOT = Path(__file__).resolve().parents[1]
BALANCE = ROOT / "launch" / "balance.yaml"
FALL = ROOT / "launch" / "fall.yaml"


# -- params configure refuses: at launch, naming the param ---------------------------------------------------
@pytest.mark.parametrize(("params", "expect"), [
    ({"sole_center": [1, 2]}, "param 'sole_center': sole_center needs 3 numbers"),
    ({"sole_center": ["a", 1, 2]}, "param 'sole_center': sole_center needs 3 numbers"),
    ({"sole_half": [0, 0]}, "param 'sole_half': sole_center needs 3 numbers and sole_half 2 (finite"),
    ({"com_offset": [1]}, "param 'com_offset': expected 2 finite numbers"),   # was broadcast, silently
    ({"posture": {"waist_y": "abc"}}, "param 'posture': joint 'waist_y'"),
    ({"posture": {"waist_y": 1e9}}, "within -180..180"),
    ({"posture": {"nojoint": 3}}, "joint 'nojoint' is not among its claims"),
])
def test_balance_params_configure_refuses_are_launch_errors(params: dict, expect: str) -> None:
    with pytest.raises(LaunchError, match="--set 'balance") as err:
        load(BALANCE, {"balance": params})
    assert expect in str(err.value) and "\n" not in str(err.value)


def test_a_chain_stage_param_is_refused_at_launch_with_a_did_you_mean() -> None:
    with pytest.raises(LaunchError) as err:
        load(FALL, {"reactive": {"balance": {"kp_comm": 1.0}}})
    assert "reactive.balance: unknown param 'kp_comm' (did you mean 'kp_com'" in str(err.value)
    with pytest.raises(LaunchError, match=r"reactive.getup: prone\[0\].*unknown key 'bogus'"):
        load(FALL, {"reactive": {"getup": {"prone": [{"pose": {}, "bogus": 1}]}}})
    for phases, expect in (([], "prone: a sequence needs at least one phase"),
                           ([{"pose": 5}], "pose must be a map JOINT: degrees"),
                           ([{"pose": {"kneee": 5}}], "unknown joint 'kneee' (did you mean 'knee'?)"),
                           ([{"pose": {"knee": "abc"}}], "'knee' must be a finite number of degrees"),
                           ([{"pose": {}, "hold": float("nan")}], "hold must be a finite number >= 0"),
                           ([{"pose": {}, "until": 5}], "until must be a map"),
                           ([{"pose": {}, "until": {"only_feet": 1}}], "until only_feet must be true or false"),
                           ([{"pose": {}, "on_timeout": "again"}], "on_timeout must be next or restart")):
        with pytest.raises(LaunchError) as err:      # read only once a get-up runs: refused at launch
            load(FALL, {"reactive": {"getup": {"prone": phases}}})
        assert "reactive.getup: prone" in str(err.value) and expect in str(err.value), str(err.value)
    with pytest.raises(LaunchError, match="stages must be distinct names"):
        load(FALL, {"reactive": {"stages": []}})


def test_a_params_file_with_an_alias_bomb_gives_a_short_message(tmp_path: Path) -> None:
    levels = ["&a [x, x, x, x, x, x, x, x, x]"] + [f"&{c} [{', '.join([f'*{p}'] * 9)}]"
                                                   for p, c in zip("abcde", "bcdef", strict=True)]
    (tmp_path / "bomb.yaml").write_text(f"balance:\n  com_offset: [{', '.join(levels)}]\n")
    text = BALANCE.read_text().replace("\nnodes:", f"\nparams_files: [{tmp_path / 'bomb.yaml'}]\nnodes:", 1)
    (tmp_path / "lf.yaml").write_text(text)
    with pytest.raises(LaunchError) as err:
        load(tmp_path / "lf.yaml")
    assert "bomb.yaml:2: node 'balance': balance: param 'com_offset'" in str(err.value)
    assert len(str(err.value)) < 300


def test_the_cli_refuses_a_configure_error_with_exit_2_and_no_traceback() -> None:
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    env.pop("GAMBOL_DEBUG", None)
    proc = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(BALANCE), "--headless", "--lockstep",
                           "--duration", "0.1", "--set", "balance.sole_center=[1, 2]"],
                          capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr and "param 'sole_center'" in proc.stderr
    assert "graph 'balance' running" not in proc.stdout + proc.stderr      # refused before anything started


# -- commands it cannot act on: reported ----------------------------------------------------------------------
def _warnings(out: Outbox) -> list[str]:
    return [f["data"]["message"] for topic, _k, f in out.take() if topic == "events" and f["event"] == "warning"]


def test_commands_a_controller_cannot_act_on_are_warned_about() -> None:
    chain = ReactiveChain({})
    harness = Harness(World("flat"), [("reactive", chain)])
    harness.run(0.2)
    rt, out = harness.runtimes["reactive"], Outbox("reactive")
    rt.on_command({"op": "select", "name": "dance", "target": "reactive", "source": "t"}, out)
    assert _warnings(out) == ["reactive: ControllerCommand from t ignored: op 'select': no 'dance' here "
                              "(did you mean 'balance'?) (names: balance, fall, getup, idle)"]
    rt.on_command({"op": "explode", "target": "reactive", "source": "t"}, out)
    assert "unknown op 'explode'" in _warnings(out)[0]
    rt.on_command({"op": "toggle", "name": "nod", "target": "reactive", "source": "t"}, out)
    assert "op 'toggle': no 'nod' here" in _warnings(out)[0]
    rt.on_command({"op": "select", "name": "dance", "target": "*", "source": "t"}, out)   # maybe another's
    assert _warnings(out) == []
    assert chain.stage == "balance" and chain.active
    # 100 toggles within one tick: each one switches and is reported; an even count leaves it as it was
    for _ in range(100):
        rt.on_command({"op": "toggle", "target": "reactive", "source": "t"}, out)
    switched = [f for topic, _k, f in out.take() if topic == "events" and f["event"] == "controller"]
    assert len([f for f in switched if f["data"]["controller"] == "reactive"]) >= 100 and chain.active

    balance = BalanceController({})
    h2 = Harness(World("flat"), [("balance", balance)])
    h2.run(0.1)
    out = Outbox("balance")
    h2.runtimes["balance"].on_command({"op": "select", "name": "x", "target": "balance", "source": "t"}, out)
    assert _warnings(out) == ["balance: ControllerCommand from t ignored: op 'select': no 'x' here (names: balance)"]
    # a lifecycle op naming another controller: ignored without a word, as the C++ port does (parity)
    h2.runtimes["balance"].on_command({"op": "deactivate", "name": "fall", "target": "balance", "source": "t"}, out)
    assert _warnings(out) == [] and balance.active


# -- physical outcomes ------------------------------------------------------------------------------------------
def test_get_up_while_standing_is_done_at_once_and_leaves_the_character_standing() -> None:
    world = World("flat")
    getup = GetUpController({"active": True})
    harness = Harness(world, [("getup", getup)])
    harness.run(3.0)
    assert getup.done and not getup.failed
    assert float(getup.view.pos("Pelvis")[2]) > 0.9 * getup.view.standing_height      # it threw it down before
    done = [e for e in harness.events if e["kind"] == "getup" and e.get("what") == "getup_done"]
    assert done and done[0]["reason"] == "already standing"

    chain = ReactiveChain({})
    harness = Harness(World("flat"), [("reactive", chain)])
    harness.run(0.3)
    chain.on_command({"op": "select", "name": "getup", "target": "reactive", "source": "t"}, Outbox("reactive"))
    harness.run(2.0)
    assert [(h.get("selected"), h["reason"]) for h in chain.history][-2:] == [("getup", "selected"),
                                                                               ("balance", "getup_done")]
    assert float(chain.view.pos("Pelvis")[2]) > 0.9 * chain.view.standing_height


def test_a_fall_controller_lying_still_does_not_switch_on_and_off() -> None:
    world = World("flat")
    lay_down(world, "prone")
    fall = ProtectiveFallController({})
    harness = Harness(world, [("fall", fall)])
    harness.run(3.0)
    switches = [e["what"] for e in harness.events if e["kind"] == "controller" and e.get("controller") == "fall"]
    assert fall.settled and not fall.active
    assert switches.count("activated") == 0 and switches.count("deactivated") == 1, switches


def test_the_chain_on_dm_cmu_keeps_balance_and_claims_its_leg_joints() -> None:
    """dm_cmu's pelvis (root) has y up: its standing tilt is no fall, and balance's ankle strategy claims the
    character's own leg joints (not the humanoid's `*_knee` globs, which match none of dm_cmu's)."""
    ch = "dm_cmu"
    chain = ReactiveChain({"balance": {"character": ch}, "fall": {"character": ch}, "getup": {"character": ch}})
    world = World("flat", ch, initial_pose="Stand")
    harness = Harness(world, [("reactive", chain)])
    harness.run(1.0)
    assert not [e for e in harness.events if e["kind"] == "error"], harness.events
    assert chain.stage == "balance" and chain.stages["balance"].active
    assert [(h.get("selected"), h["reason"]) for h in chain.history] == [("balance", "picked up at start")]
    assert chain.stages["fall"].fall_reason(chain.view) == ""        # standing: no tilt (it read 85 deg)
    fall = ProtectiveFallController({"character": ch, "active": False})
    assert fall.auto_condition(chain.view) is None


def test_params_of_another_character_fail_once_with_a_message_saying_so(tmp_path: Path) -> None:
    """balance's params for dm_humanoid in the humanoid's sim, inactive (its auto_condition reads the bodies
    outside the runtime's guard): one error naming the param, not a KeyError in every State's callback."""
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    report = tmp_path / "r.json"
    proc = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(BALANCE), "--headless", "--lockstep",
                           "--in-process", "--quiet", "--duration", "0.3", "--report", str(report),
                           "--set", "balance.character=dm_humanoid", "--set", "balance.active=false"],
                          capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert "Traceback" not in proc.stderr and "callback error" not in proc.stdout + proc.stderr, proc.stderr
    import json
    r = json.loads(report.read_text())
    errors = [e for e in r["events"] if e["kind"] == "error" and e.get("node") == "balance"]
    assert len(errors) == 1, errors
    assert "param 'character' is 'dm_humanoid'" in errors[0]["message"] and "no such body" in errors[0]["message"]
    assert r["sim_time"] == pytest.approx(0.3)        # the rest of the graph went on

    chain = ReactiveChain({"balance": {"character": "dm_humanoid"}})
    harness = Harness(World("flat"), [("reactive", chain)])
    harness.run(0.1)
    errors = [e for e in harness.events if e["kind"] == "error"]
    assert len(errors) == 1 and "reactive.balance: param 'character' is 'dm_humanoid'" in errors[0]["message"]
