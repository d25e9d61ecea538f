"""`gambol bench walk`: one JSON object, the unpushed walks measured and every push cell filled in."""

from __future__ import annotations

import json
import math
import subprocess
import sys


def test_bench_walk_quick_prints_one_json_object_with_every_cell() -> None:
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "bench", "walk", "--quick", "--json"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    assert result["benchmark"] == "walk" and set(result["walks"]) == {"walk2d", "walk3d"}
    for name, walk in result["walks"].items():
        assert not walk["unpushed"]["fell"] and walk["unpushed"]["x"] > 3.0, (name, walk["unpushed"])
        directions = {"forward", "back"} if name == "walk2d" else {"forward", "back", "left", "right"}
        assert set(walk["survived"]) == directions
        # issue 20: the trials' wall time per simulated second beside bare mj_step of the same scene
        speed = walk["speed"]
        assert speed["blocks"] > 0 and speed["wall_per_sim_s"] > 0 and speed["bare_wall_per_sim_s"] > 0
        assert speed["ratio"] > 0 and math.isfinite(speed["ratio"])
        for cells in walk["survived"].values():
            for cell in cells.values():
                ok, n = (int(v) for v in cell.split("/"))
                assert n == len(result["phases_s"]) and 0 <= ok <= n
