"""`gambol bench push --turned`: the held-out table, the 8 directions turned by 22.5 deg."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from gambol.reactive.scenarios import DIRECTIONS, TURNED_DIRECTIONS, push_spec


def test_the_turned_directions_lie_halfway_between_the_eight() -> None:
    assert list(TURNED_DIRECTIONS) == ["22.5", "67.5", "112.5", "157.5", "202.5", "247.5", "292.5", "337.5"]
    named = [math.degrees(math.atan2(dy, dx)) % 360 for dx, dy in DIRECTIONS.values()]
    for name, (dx, dy) in TURNED_DIRECTIONS.items():
        assert math.hypot(dx, dy) == pytest.approx(1.0)
        deg = math.degrees(math.atan2(dy, dx)) % 360
        assert deg == pytest.approx(float(name))
        assert min(abs((deg - n + 180) % 360 - 180) for n in named) == pytest.approx(22.5)
    p = push_spec("112.5", 200.0)
    assert p["force"][0] == pytest.approx(200 * math.cos(math.radians(112.5)))
    assert p["force"][1] == pytest.approx(200 * math.sin(math.radians(112.5))) and p["force"][2] == 0.0
    with pytest.raises(KeyError):
        push_spec("north", 100.0)


def test_bench_push_turned_searches_the_held_out_directions() -> None:
    from gambol.benches import push

    r = push.run(quick=True, progress=False, modes=("off",), turned=True)
    row = r["survived_n"]["off"]
    assert list(row) == list(TURNED_DIRECTIONS) and r["directions"].startswith("held out")
    # PD alone on the held Stand pose takes a small push and not a large one (measured, every direction)
    assert all(0 < f < r["search"]["limit_N"] for f in row.values()), row


def test_turned_is_only_for_the_push_bench() -> None:
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "bench", "bus", "--turned"], capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2 and "--turned are for `gambol bench push`" in out.stderr
    assert "Traceback" not in out.stderr
