"""launch/balance.yaml (Python node) and launch/balance_cpp.yaml (C++ node) through the real graph.

Both files pass the same tests: 150 N x 0.2 s torso pushes in five directions are survived (measured from the
run report: no `fall` event, the pelvis never below the fall threshold, the controller still active), the two
runs of one push end in the same place, and a balance node killed with SIGKILL is isolated: its targets lapse
after `expiry`, the joints go back to the lower layers, the report says the node failed, the sim goes on.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
import test_cpp_balance_support as support
import yaml

from gambol import codec
from gambol.reactive.scenarios import push_spec

ROOT = Path(__file__).resolve().parents[1]
PY_FILE = ROOT / "launch" / "balance.yaml"
CPP_FILE = ROOT / "launch" / "balance_cpp.yaml"
FILES = {"python": PY_FILE, "cpp": CPP_FILE}
PUSH_T = 2.0
WINDOW = 2.5          # s after the push start that must pass without a fall


@pytest.fixture(scope="session")
def balance_bin() -> Path:
    return support.built_balance_binary()


def _code_lines(path: Path) -> list[str]:
    return [line for line in path.read_text().splitlines() if not line.lstrip().startswith("#")]


def test_balance_cpp_yaml_is_balance_yaml_with_one_line_changed() -> None:
    py, cpp = _code_lines(PY_FILE), _code_lines(CPP_FILE)
    assert len(py) == len(cpp)
    changed = [(a, b) for a, b in zip(py, cpp, strict=True) if a != b]
    assert changed == [("    node: balance", "    exec: cpp/build/bin/gambol_balance")], changed
    a, b = yaml.safe_load(PY_FILE.read_text()), yaml.safe_load(CPP_FILE.read_text())
    node_b = next(n for n in b["nodes"] if n["id"] == "balance")
    assert node_b.pop("exec") == "cpp/build/bin/gambol_balance"
    node_b["node"] = "balance"
    assert a == b


def _launch(launch, which: str, *extra: str, file: Path | None = None):
    args = [str(file or FILES[which]), "--headless", "--lockstep", "--quiet", *extra]
    return launch(*args)


def _pushed_run(launch, which: str, direction: str) -> dict:
    push = push_spec(direction, 150.0, t=PUSH_T, duration=0.2)
    run = _launch(launch, which, "--duration", str(PUSH_T + WINDOW), "--set", f"sim.pushes={json.dumps([push])}")
    assert run.wait() == 0, run.output(tail=True)
    return run.report()


@pytest.mark.parametrize("direction", ["+x", "-x", "+y", "-y", "+x-y"])
@pytest.mark.parametrize("which", ["python", "cpp"])
def test_survives_a_150N_push(launch, balance_bin, which: str, direction: str) -> None:
    r = _pushed_run(launch, which, direction)
    m = r["measurements"]
    assert m["pushes"] == 1 and m["max_push_N"] == pytest.approx(150.0), "the push was applied"
    falls = [e for e in r["events"] if e["kind"] == "fall"]
    assert not falls, f"{which} {direction}: fell {falls}"
    assert m["min_root_height"] > 0.6 * m["standing_height"], m
    assert r["bodies"]["Pelvis"][2] > 0.6 * m["standing_height"]
    assert r["sim_time"] == pytest.approx(PUSH_T + WINDOW)
    node = r["node_reports"]["balance"]
    assert node["active"] is True and node["faulted"] is False, node
    assert node["updates"] >= m["ticks"], "it acted on every tick"
    assert r["nodes"]["balance"]["exit_code"] == 0
    assert not [e for e in r["events"] if e["kind"] == "error"], r["events"]


def test_python_and_cpp_graphs_end_in_the_same_place(launch, balance_bin) -> None:
    # a push that needs a step: the two closed loops diverge only by the last bits of the targets
    a = _pushed_run(launch, "python", "-x+y")
    b = _pushed_run(launch, "cpp", "-x+y")
    worst = max(abs(pa - pb) for body in a["bodies"] for pa, pb in zip(a["bodies"][body], b["bodies"][body],
                                                                             strict=True))
    assert worst < 1e-6, f"bodies differ by up to {worst:.3g} m"
    assert a["measurements"]["min_root_height"] == pytest.approx(b["measurements"]["min_root_height"], abs=1e-6)
    cpp_us = b["node_reports"]["balance"]["update_us_mean"]
    py_us = a["node_reports"]["balance"]["update_us_mean"]
    assert cpp_us < py_us, f"C++ update {cpp_us} us, Python {py_us} us"


def _owner_of(state: dict, joint: str) -> str:
    i = state["owner"][state["joint_names"].index(joint)]
    return state["layers"][i] if i >= 0 else "hold"


@pytest.mark.parametrize("which", ["cpp", "python"])
def test_a_killed_balance_node_lapses_to_the_lower_layers(launch, balance_bin, which: str, tmp_path: Path) -> None:
    # the shipped files respawn balance and run a hot standby (tests/test_reactive_failover.py); without them a
    # dead node is isolated and hands back to the lower layers
    from failover_support import without_recovery

    expiry = 0.1
    run = _launch(launch, which, "--duration", "6", "--set", "sim.pushes=[]", "--set", "sim.lockstep_timeout_s=0.5",
                  "--set", f"balance.expiry={expiry}", file=without_recovery(FILES[which], tmp_path))
    graph = run.wait_graph(predicate=lambda g: all(g["nodes"].get(n, {}).get("pid") for n in ("sim", "balance")))
    killed_at = lapsed_at = None
    with run.sim_messages(graph, "state") as messages:
        for topic, payload in messages:
            if topic != b"state":
                continue
            s = codec.decode("state", payload)
            owner = _owner_of(s, "right_knee")
            if killed_at is None and s["time"] >= 1.0 and owner == "reactive":
                os.kill(graph["nodes"]["balance"]["pid"], signal.SIGKILL)
                killed_at = s["time"]
            elif killed_at is not None and owner != "reactive":
                lapsed_at = s["time"]
                assert owner in ("hold", "keyframe"), owner
                break
    assert run.wait() == 1, run.output(tail=True)      # gambol launch: a node failed
    assert "failed nodes" in run.output() and "'balance'" in run.output()
    r = run.report()
    assert r["nodes"]["balance"]["status"] == "failed" and r["nodes"]["balance"]["exit_code"] == -signal.SIGKILL
    assert r["nodes"]["sim"]["exit_code"] == 0 and r["sim_time"] == pytest.approx(6.0), "the sim went on"
    stall = [e for e in r["events"] if e["kind"] == "error" and e.get("node") == "balance"]
    assert stall, "the sim reports the silent participant"
    lapse = [e for e in r["events"] if e["kind"] == "layer" and e["layer"] == "reactive" and e["state"] == "lapsed"]
    assert lapse, "the reactive layer lapsed"
    # its last targets were stamped before the tick it did not answer: they lapse `expiry` later
    assert stall[0]["t"] <= lapse[0]["t"] <= stall[0]["t"] + expiry + 0.011, (stall[0], lapse[0])
    assert lapsed_at == pytest.approx(lapse[0]["t"], abs=0.011)
    # the lower layers (the held Stand pose) keep it standing
    assert r["measurements"]["falls"] == 0
    assert r["bodies"]["Pelvis"][2] > 0.9 * r["measurements"]["standing_height"]
