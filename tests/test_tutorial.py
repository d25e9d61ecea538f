"""docs/controllers.md is tested as written: its code blocks are the shipped files, and they run.

- every block whose first line names a file (`# file: PATH`, `// file: PATH`) is that file, byte for byte;
- the controller is under 30 lines; its params come from the one schema (Python reads it, C++ is generated);
- the harness block runs, and the head nods as asked (measured from the simulation);
- the graph runs (launch/nod.yaml), and the C++ port (launch/nod_cpp.yaml, built by CMake) gives the same
  lockstep state_hash, with the head measured nodding from the recorded States.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from cpp_support import built_bin_dir

from gambol.control import ControllerRuntime, Outbox
from gambol.params import ParamError
from gambol.recording import LogReader

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "controllers.md"
BLOCK = re.compile(r"```(\w+)\n(.*?)```", re.S)
FILE_TAG = re.compile(r"^(?:#|//) file: (\S+)\n")


def _blocks() -> list[tuple[str, str]]:
    return BLOCK.findall(DOC.read_text())


def test_the_docs_show_the_shipped_files() -> None:
    tagged = [(m.group(1), body[m.end():]) for _lang, body in _blocks() if (m := FILE_TAG.match(body))]
    names = [name for name, _ in tagged]
    assert names == ["gambol/examples/nod.params.yaml", "gambol/examples/nod.py", "launch/nod.yaml",
                     "cpp/nodes/nod/node.cmake", "cpp/nodes/nod/nod.cpp"], names
    for name, body in tagged:
        assert body == (ROOT / name).read_text(), f"docs/controllers.md: the block of {name} is not the file"


def test_the_controller_is_under_30_lines_and_declares_its_params_once() -> None:
    assert len((ROOT / "gambol" / "examples" / "nod.py").read_text().splitlines()) < 30
    from gambol.examples.nod import NODE, Nod

    assert set(Nod.PARAMS) == {"amplitude_deg", "frequency"} and Nod.PARAMS["amplitude_deg"].max == 40.0
    assert {"active", "activation", "claims", "amplitude_deg"} <= set(NODE.PARAMS)
    with pytest.raises(ParamError, match="param 'amplitude_deg'.*above the maximum"):
        Nod({"amplitude_deg": 90.0})


def test_the_runtime_drives_it_and_refuses_what_it_does_not_claim() -> None:
    from gambol.examples.nod import Nod

    nod, out = Nod({}), Outbox("nod")
    rt = ControllerRuntime(nod, "nod", claims=["neck_y", "neck_x"])
    state = {"time": 0.25, "tick": 25, "joint_names": ["neck_x", "neck_y", "right_knee"]}
    rt.on_state(state, out)
    (topic, _kind, f), = out.take()
    assert topic == "targets" and f["joints"] == ["neck_x", "neck_y"] and f["layer"] == "reactive"
    rt.on_command({"op": "deactivate", "target": "nod", "source": "t"}, out)
    msgs = out.take()
    assert [m[0] for m in msgs] == ["events", "targets"] and msgs[1][2]["release"]   # the event, then the release
    assert msgs[0][2]["data"] == {"controller": "nod", "what": "deactivated", "reason": "command from t"}
    # a target outside the claims faults it: error, failed, released, off
    rt.on_command({"op": "activate", "target": "nod", "source": "t"}, out)
    assert nod.joints == ["neck_x", "neck_y"]
    nod.joints = ["right_knee"]          # (as if its step named a joint it does not claim)
    rt.on_state({**state, "time": 0.26}, out)
    kinds = [(m[0], m[2].get("event"), m[2].get("data", {}).get("what")) for m in out.take()]
    assert ("events", "error", None) in kinds and ("events", "controller", "failed") in kinds
    assert rt.faulted and not rt.active


def test_the_harness_block_runs_and_the_head_nods() -> None:
    code = next(body for _lang, body in _blocks() if body.startswith("# run: harness"))
    scope: dict = {}
    exec(compile(code, f"{DOC}:harness", "exec"), scope)  # noqa: S102 - the tutorial's own code
    angles = np.asarray(scope["angles"])
    late = angles[len(angles) // 3:]                         # 1 s on: past the first swing
    amp = math.radians(20.0)
    assert 0.8 * amp < late.max() < 1.2 * amp and -1.2 * amp < late.min() < -0.8 * amp, (late.min(), late.max())


def _neck_from_log(log: Path) -> tuple[np.ndarray, np.ndarray]:
    reader = LogReader(log)
    t, q = [], []
    for rec in reader.records(["state"]):
        s = rec.decode()
        t.append(s["time"])
        q.append(s["q"][list(s["joint_names"]).index("neck_y")])
    reader.close()
    return np.asarray(t), np.asarray(q)


def _nods(t: np.ndarray, q: np.ndarray, amplitude_deg: float, frequency: float) -> None:
    late = t >= 1.0
    amp = math.radians(amplitude_deg)
    assert 0.8 * amp < q[late].max() < 1.2 * amp and -1.2 * amp < q[late].min() < -0.8 * amp
    cross = t[1:][np.sign(q[:-1]) != np.sign(q[1:])]   # zero crossings: two per period (at ~1 s, ~2 s for 0.5 Hz)
    assert len(cross) >= 2, cross
    assert np.all(np.abs(np.diff(cross) - 0.5 / frequency) < 0.1), cross


def test_the_graph_and_the_cpp_port_nod_alike(launch, tmp_path) -> None:
    runs = {}
    for name in ("nod", "nod_cpp"):
        if name == "nod_cpp":
            built_bin_dir()                        # CMake builds gambol_nod (its params generated from the YAML)
        log = tmp_path / f"{name}.log"
        run = launch(str(ROOT / "launch" / f"{name}.yaml"), "--headless", "--lockstep", "--duration", "3",
                     "--record", str(log))
        assert run.wait(240) == 0, run.output(tail=True)
        r = run.report()
        assert not [e for e in r["events"] if e["kind"] == "error"], r["events"]
        t, q = _neck_from_log(log)
        _nods(t, q, 15.0, 0.5)
        runs[name] = (r["measurements"]["state_hash"], q)
    assert runs["nod"][0] == runs["nod_cpp"][0], "the C++ port must compute the same targets, bit for bit"
    assert np.array_equal(runs["nod"][1], runs["nod_cpp"][1])
