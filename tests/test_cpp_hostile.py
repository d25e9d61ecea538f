"""The C++ nodes as a careless user and as an attacker: bad params, config files and command lines refused with
one line and exit 2 (never an abort), list and dict params whose shape `--describe` declares, ControllerCommands
the node cannot act on warned about (counted, rate-limited), forged, broken and huge messages counted while the
node goes on, a frame over ZeroMQ's ceiling that used to cut the sender off for good, and a balance node killed
mid-run and respawned by the shipped launch file."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from cpp_support import WAIT, built_bin_dir, ep
from test_cpp_balance_support import (
    built_balance_binary,
    command,
    cpp_balance,
    encode_states,
    record_states,
)

from gambol import codec
from gambol.suggest import did_you_mean

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def balance_bin() -> Path:
    return built_balance_binary()


@pytest.fixture(scope="module")
def states() -> list[dict[str, Any]]:
    return record_states([], 0.05)   # 5 quiet ticks of the real sim


@pytest.fixture
def run_dir() -> Iterator[Path]:
    d = Path(tempfile.mkdtemp(prefix="gbhost-", dir="/tmp"))   # ipc:// paths must stay short
    try:
        yield d
    finally:
        subprocess.run(["rm", "-rf", str(d)], check=False)


def _run(binary: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(binary), *args], capture_output=True, text=True, timeout=WAIT,
                          stdin=subprocess.DEVNULL)


def _configured(binary: Path, run_dir: Path, params: dict[str, Any] | None = None,
                text: str | None = None) -> subprocess.CompletedProcess:
    cfg = run_dir / "c.json"
    cfg.write_text(text if text is not None else json.dumps(
        {"id": "balance", "run_dir": str(run_dir), "bind": ep(run_dir, "balance"), "params": params or {}}))
    return _run(binary, "--config", str(cfg))


def _one_line_refusal(out: subprocess.CompletedProcess) -> str:
    assert out.returncode == 2, (out.returncode, out.stderr)   # refused: not an abort (-6) or a crash (-11)
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert "terminate called" not in out.stderr
    return lines[0]


# -- params: shapes declared in --describe, refused at params (before configure), naming the param ------------
def test_describe_declares_the_list_lengths_and_the_posture_values(balance_bin: Path) -> None:
    desc = json.loads(_run(balance_bin, "--describe").stdout)["params"]
    assert (desc["com_offset"]["length"], desc["sole_center"]["length"], desc["sole_half"]["length"]) == (2, 3, 2)
    assert desc["posture"]["values"] == {"type": "float", "min": -180.0, "max": 180.0}
    assert "length" not in desc["claims"], "only the params with a fixed count declare one"


@pytest.mark.parametrize(("params", "needle"), [
    ({"com_offset": [1.0, 2.0, 3.0]}, "bad params: param 'com_offset': expected 2 finite numbers, x, y (m); "
                                      "got [1.0,2.0,3.0]"),
    ({"com_offset": [0.0]}, "bad params: param 'com_offset': expected 2 finite numbers"),
    ({"sole_center": [0.05, 0.0]}, "bad params: param 'sole_center': sole_center needs 3 numbers"),
    ({"posture": {"waist_y": "abc"}}, "bad params: param 'posture': 'waist_y': expected float, got str (\"abc\")"),
    ({"posture": {"waist_y": 200.0}}, "bad params: param 'posture': 'waist_y': 200.0 is above the maximum 180.0"),
    ({"posture": {"neck_y": 2.0}}, "param 'posture': joint 'neck_y' is not among its claims"),
    ({"sole_half": [0.12, 0.0]}, "sole_center needs 3 numbers and sole_half 2 (finite, sole_half > 0)"),
    ({"expirz": 0.1}, "unknown param 'expirz' (did you mean 'expiry'?) (known: "),
    ({"expiry": 1e300}, "param 'expiry': 1e+300 is above the maximum 5.0"),
    ({"kp_com": -1.0}, "param 'kp_com': -1.0 is below the minimum 0.0"),
    ({"max_steps": "3"}, "param 'max_steps': expected int, got str"),
    ({"stepping": 0}, "param 'stepping': expected bool, got int"),
])
def test_bad_params_are_one_line_and_exit_2(balance_bin: Path, run_dir: Path, params: dict, needle: str) -> None:
    line = _one_line_refusal(_configured(balance_bin, run_dir, params))
    assert needle in line, line


def test_a_posture_joint_it_does_not_claim_is_refused_like_python(balance_bin: Path, run_dir: Path) -> None:
    from gambol.params import ParamError
    from gambol.reactive.balance import BalanceController

    with pytest.raises(ParamError) as exc:
        BalanceController({"posture": {"neck_y": 2.0}}, label="balance")
    line = _one_line_refusal(_configured(balance_bin, run_dir, {"posture": {"neck_y": 2.0}}))
    assert str(exc.value) in line, (str(exc.value), line)


def test_did_you_mean_is_pythons(balance_bin: Path, run_dir: Path) -> None:
    desc = json.loads(_run(balance_bin, "--describe").stdout)["params"]
    for typo in ("kpcom", "Hip_P", "swing", "stance", "max_stepz", "xyzzy"):
        line = _one_line_refusal(_configured(balance_bin, run_dir, {typo: 1}))
        assert f"unknown param '{typo}'{did_you_mean(typo, list(desc))} (known: " in line, line


def test_a_megabyte_long_unknown_param_is_refused_at_once_and_not_echoed(balance_bin: Path, run_dir: Path) -> None:
    line = _one_line_refusal(_configured(balance_bin, run_dir, {"k" * (4 << 20): 1}))
    assert len(line) < 2000 and "unknown param 'kkk" in line and "...' (known: " in line, line[:300]


# -- config files and command lines ----------------------------------------------------------------------------
@pytest.mark.parametrize(("args", "needle"), [
    (["--config"], "--config needs a FILE"),
    (["--bogus"], "unknown argument '--bogus'"),
    (["--config", "/nonexistent/c.json"], "node config /nonexistent/c.json: cannot read it: No such file"),
    (["--config", "/tmp"], "node config /tmp: is a folder, not a file"),
])
def test_a_bad_command_line_is_one_line_and_exit_2(balance_bin: Path, args: list[str], needle: str) -> None:
    line = _one_line_refusal(_run(balance_bin, *args))
    assert needle in line, line


@pytest.mark.parametrize(("text", "needle"), [
    ('{"id": "balance", "params": {"kp_com": 1e400}}', "not JSON: [json.exception.out_of_range.406] number overflow "
                                                        "parsing '1e400'"),
    # what Python's json writes for a .nan / .inf param (gambol launch --set 'balance.com_offset=[.nan, 0]')
    ('{"id": "balance", "params": {"kp_com": NaN}}', "'kp_com' holds NaN, a non-finite number JSON cannot carry"),
    ('{"id": "balance", "params": {"com_offset": [0.0,\n -Infinity]}}', "'com_offset' holds -Infinity"),
    ('{"id": "balance", "params": {"x": Nope}}', "not JSON: [json.exception.parse_error.101]"),
    ("", "not JSON"),
])
def test_a_config_file_that_is_not_json_is_refused_not_an_abort(balance_bin: Path, run_dir: Path, text: str,
                                                               needle: str) -> None:
    line = _one_line_refusal(_configured(balance_bin, run_dir, text=text))
    assert needle in line and str(run_dir / "c.json") in line, line


# -- ControllerCommands it cannot act on ---------------------------------------------------------------------------
OPS = ["activate", "deactivate", "toggle", "select"]


def _before(state: dict[str, Any]) -> float:
    """A command's stamp: before the State's time (lockstep delivers it with that State, not the next)."""
    return float(state["time"]) - 0.005


def test_an_unknown_op_is_warned_about_counted_and_rate_limited(balance_bin: Path, states: list) -> None:
    payloads = encode_states(states)
    # (the test's normalised events drop `message`: read them raw)
    with cpp_balance(balance_bin) as node:
        got: list[dict[str, Any]] = []
        orig = node.sim.recv

        def recv(timeout: float = WAIT) -> tuple[str, dict[str, Any]]:
            topic, msg = orig(timeout)
            if topic == "events" and msg["event"] == "warning":
                got.append(msg["data"])
            return topic, msg

        node.sim.recv = recv
        out = node.tick(payloads[0], states[0]["tick"], [command("activte"), command("select", name="walk"),
                                                         command("frobnicate", target="*"),
                                                         command("frobnicate", target="other")],
                        _before(states[0]))
        assert len(out.targets) == 1, "it goes on driving"
        prefix = "balance: ControllerCommand from director ignored: "
        assert [d["message"] for d in got] == [
            prefix + f"unknown op 'activte'{did_you_mean('activte', OPS)} (ops: activate, deactivate, toggle, select)",
            prefix + f"op 'select': no 'walk' here{did_you_mean('walk', ['balance'])} (names: balance)",
        ], "one sent to * or to another node may be meant for another node: left alone"
        assert all(d["controller"] == "balance" for d in got)
        node.tick(payloads[1], states[1]["tick"], [command("bogus")] * 25, _before(states[1]))
        assert len(got) == 20, "the first 20 refusals are events, the rest only counted"
        stats = node.stop()
        log = node.output()
    assert stats["report"]["refused_commands"] == 2 + 25
    assert stats["report"]["active"] is True
    assert log.count("ControllerCommand from director ignored") == 20
    assert "the next refused commands are only counted: report 'refused_commands'" in log


def test_an_unknown_op_is_warned_about_by_an_automatic_node_too(balance_bin: Path, states: list) -> None:
    """Python's refuse_command does not depend on `activation`: a node that ignores lifecycle commands still
    says it did not understand one."""
    with cpp_balance(balance_bin, {"activation": "automatic"}) as node:
        node.tick(encode_states(states)[0], states[0]["tick"], [command("toggel"), command("toggle")],
                  _before(states[0]))
        stats = node.stop()
        log = node.output()
    assert stats["report"]["refused_commands"] == 1, "the toggle is not refused, only not obeyed"
    assert stats["report"]["active"] is True
    assert "unknown op 'toggel' (did you mean 'toggle'?)" in log


# -- hostile messages on the bus ---------------------------------------------------------------------------------
def _raw(kind: str, seq: int, source: str, fields: dict[str, Any]) -> bytes:
    body = {k: (v.tobytes() if isinstance(v, np.ndarray) else v) for k, v in fields.items()}
    return msgpack.packb({"kind": kind, "seq": seq, "stamp": float(fields.get("time", 0.0)), "source": source,
                          **body}, use_bin_type=True)


def test_hostile_states_are_counted_and_the_node_goes_on(balance_bin: Path, states: list) -> None:
    s0 = {**states[0], "barrier": {}}
    with cpp_balance(balance_bin) as node:
        payloads = encode_states(states)
        assert len(node.tick(payloads[0], states[0]["tick"]).targets) == 1
        node.sim.send("state", _raw("State", 2, "sim", {**s0, "com": np.array([np.nan, 0.0, 0.9])}))
        node.sim.send("state", _raw("State", 3, "sim", {**s0, "body_pos": s0["body_pos"][:6]}))
        node.sim.send("state", _raw("State", 4, "sim", {k: v for k, v in s0.items() if k != "joint_names"}))
        node.sim.send("state", codec.encode("Ping", 5, 0.0, "sim", {"n": 1}))            # a wrong kind
        node.sim.send("state", b"\x00" * (10 << 20))                                    # 10 MB: over max_bytes
        node.sim.send("state", codec.encode("State", 99, float(s0["time"]), "director", s0))  # a forged source
        node.sim.send("state", b"\x81")                                                 # truncated msgpack
        # seq 6 is the next: the broken ones above were counted as what they were, not as gaps
        out = node.tick(codec.encode("State", 6, float(states[1]["time"]), "sim", {**states[1], "barrier": {}}),
                        states[1]["tick"])
        assert len(out.targets) == 1, "a valid State after the hostile ones is answered"
        # seq jumping back (the sim restarted): the new baseline, answered
        out = node.tick(codec.encode("State", 1, float(states[2]["time"]), "sim", {**states[2], "barrier": {}}),
                        states[2]["tick"])
        assert len(out.targets) == 1
        stats = node.stop()
        log = node.output()
    st = stats["topics"]["state"]
    assert (st["malformed"], st["oversize"], st["forged"], st["restarts"]) == (5, 1, 1, 1), st
    assert st["received"] == 3 and st["dropped"] == 5 + 1 + 1 and st["gaps"] == 0, st
    assert stats["callback_errors"] == 0 and stats["report"]["faulted"] is False
    for needle in ("field 'com': value 0 of 3 is nan, not finite", "field 'body_pos': 6 values, expected",
                   "field 'joint_names'", "expected State on this topic, got Ping", "over the topic's max_bytes",
                   "claiming source 'director' came from 'sim'"):
        assert needle in log, (needle, log)


def test_a_frame_over_the_ceiling_does_not_cut_the_sender_off(balance_bin: Path, states: list) -> None:
    """A frame over ZMQ_MAXMSGSIZE (16 MB) makes libzmq close the connection and never reconnect: the C++ node
    heard nothing more from the sim for the rest of the run, and counted nothing (as gambol/bus.py
    check_connections now: counted, logged, reconnected)."""
    with cpp_balance(balance_bin) as node:
        payloads = encode_states(states)
        node.tick(payloads[0], states[0]["tick"])
        node.sim.send("state", b"\x00" * (20 << 20))
        node.sim.wait_subscription("state", count=2)   # the node connected again: its SUB subscribes anew
        out = node.tick(payloads[1], states[1]["tick"])
        assert len(out.targets) == 1, "the sim is heard again"
        stats = node.stop()
        log = node.output()
    assert stats["bus"] == {"connection_cuts": 1} and stats["report"]["bus"] == {"connection_cuts": 1}
    assert "the connection from 'sim'" in log and "reconnected" in log
    assert any("ZMQ_MAXMSGSIZE" in e for e in stats["bus_errors"])


def test_a_flood_of_huge_frames_is_counted_each_time(balance_bin: Path, states: list) -> None:
    with cpp_balance(balance_bin) as node:
        payloads = encode_states(states)
        node.tick(payloads[0], states[0]["tick"])
        for n in (2, 3):
            node.sim.send("state", b"\x00" * (17 << 20))
            node.sim.wait_subscription("state", count=n)
        assert len(node.tick(payloads[1], states[1]["tick"]).targets) == 1
        stats = node.stop()
        log = node.output()
    assert stats["bus"]["connection_cuts"] == 2
    assert log.count("was closed by ZeroMQ") == 1, "logged once (then every 100th), counted each time"


# -- a node killed mid-run: the shipped file respawns it ------------------------------------------------------------
def test_balance_cpp_killed_mid_run_is_respawned_and_the_run_goes_on(launch) -> None:
    built_bin_dir()
    run = launch("balance_cpp", "--headless", "--lockstep", "--quiet", "--duration", "3",
                 "--set", "sim.lockstep_timeout_s=0.5")
    graph = run.wait_graph(120, lambda g: all(g["nodes"].get(n, {}).get("pid") for n in ("sim", "balance")))
    first = graph["nodes"]["balance"]["pid"]
    with run.sim_messages(graph, "state") as messages:
        for topic, payload in messages:
            if topic == b"state" and codec.decode("state", payload)["time"] >= 1.0:
                os.kill(first, signal.SIGKILL)
                break
    graph = run.wait_graph(120, lambda g: g["nodes"]["balance"].get("pid") not in (None, first))
    assert run.wait(180) == 0, run.output(tail=True)
    r = run.report()
    assert r["sim_time"] == pytest.approx(3.0), "the sim went on"
    assert r["nodes"]["balance"]["restarts"] == 1, r["nodes"]["balance"]
    assert r["node_reports"]["balance"]["language"] == "c++"


# -- the shapes the C++ node declares, checked at launch (gambol.params.Param length/values) ------------------------
@pytest.mark.parametrize("value, words", [
    ("[1, 2, 3]", "param 'com_offset': expected 2 finite numbers, got [1, 2, 3]"),
    ("[1, .nan]", "param 'com_offset': expected 2 finite numbers, got [1, nan]"),
    ("[a, b]", "param 'com_offset': expected 2 finite numbers"),
])
def test_a_bad_list_shape_is_refused_at_launch_not_by_the_running_node(value: str, words: str) -> None:
    """A C++ node's com_offset of the wrong shape was refused only by the node at its configure (exit 2, the run
    going on without it); its --describe says the length, and `gambol launch` refuses it before anything starts,
    as it does for the Python node."""
    built_bin_dir()
    r = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", "balance_cpp", "--headless", "--lockstep",
                        "--duration", "0.2", "--set", f"balance.com_offset={value}"], capture_output=True, text=True,
                       timeout=WAIT, cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"})
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and words in lines[0], r.stderr
    assert "node 'balance'" in lines[0] and "graph 'balance" not in r.stdout + r.stderr    # nothing started


def test_a_posture_value_out_of_range_is_refused_at_launch() -> None:
    built_bin_dir()
    r = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", "balance_cpp", "--headless", "--lockstep",
                        "--duration", "0.2", "--set", "balance.posture={waist_y: 200}"], capture_output=True,
                       text=True, timeout=WAIT, cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 2 and "param 'posture.waist_y': 200.0 is above the maximum 180.0" in r.stderr, r.stderr
