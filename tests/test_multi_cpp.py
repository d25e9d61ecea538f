"""The C++ reactive base bound to one character (docs/multi.md, docs/protocol.md section 12): the C++ balance
node drives red (`red/state` in, `red/targets` out) beside the Python one driving blue, in one lockstep graph."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
import test_cpp_balance_support as support


@pytest.fixture(scope="module")
def balance_bin() -> Path:
    return support.built_balance_binary()


def test_cpp_and_python_balance_each_bound_to_a_character(launch, balance_bin: Path, tmp_path: Path) -> None:
    f = tmp_path / "pair.yaml"
    f.write_text(textwrap.dedent(f"""\
        name: pair
        duration: 4
        nodes:
          - id: sim
            node: sim
            params:
              initial_pose: Stand
              characters:
                - {{id: red, pos: [0, 0], pushes: [{{t: 1.5, body: Torso, force: [150, 0, 0], duration: 0.2}}]}}
                - {{id: blue, pos: [0, 2], pushes: [{{t: 1.5, body: Torso, force: [150, 0, 0], duration: 0.2}}]}}
              claims: {{}}
          - id: red_balance
            exec: {balance_bin}
            character: red
          - id: blue_balance
            node: balance
            character: blue
        """))
    run = launch(str(f), "--headless", "--lockstep")
    assert run.wait(300) == 0, run.output()
    rep = run.report()
    m = rep["measurements"]
    assert m["rejected_commands"] == 0 and m["lockstep_stalls"] == 0
    for who in ("red", "blue"):
        c = m["characters"][who]
        assert c["falls"] == 0 and c["stale_targets"] == 0 and c["pushes"] == 1, (who, c)
        assert c["min_root_height"] > 0.8 * m["standing_height"][who]
        active = [e for e in rep["events"] if e["kind"] == "layer" and e.get("character") == who
                  and e.get("layer") == "reactive" and e["state"] == "active"]
        assert active, f"{who}'s reactive layer never drove"
    # each node published only its character's targets, under its character's name
    stats = rep["topic_stats_by_node"]
    assert stats["red_balance"]["red/targets"]["published"] > 300
    assert stats["blue_balance"]["blue/targets"]["published"] > 300
    assert "targets" not in stats["red_balance"] and "blue/targets" not in stats["red_balance"]
