"""`gambol bench demos`: each demo as a graph and in process, beside bare physics measured in the same run."""

from __future__ import annotations

import pytest
from gambol.benches import demos


@pytest.fixture(autouse=True)
def _env(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")


def test_bench_demos_fields() -> None:
    out = demos.measure("hold", duration=1.0, rounds=1, bare_s=0.2)
    for k in ("graph_rtf", "in_process_rtf", "bare_rtf"):
        assert out[k] > 0
    assert out["graph_ratio"] == pytest.approx(out["graph_rtf"] / out["bare_rtf"], rel=0.02)
    assert out["in_process_ratio"] == pytest.approx(out["in_process_rtf"] / out["bare_rtf"], rel=0.02)
    assert len(out["runs"]["bare"]) == 3  # before, between and after the two runs


def test_bench_demos_lists_every_shipped_headless_demo() -> None:
    from gambol.cli import shipped_launch_files

    shipped = set(shipped_launch_files())
    assert set(demos.PY_DEMOS + demos.CPP_DEMOS) <= shipped
    # what is left out needs a pad and a window (play, spar_play), or has no sim (chatter)
    assert shipped - set(demos.PY_DEMOS + demos.CPP_DEMOS) <= {"play", "spar_play", "chatter"}


def test_tick_parts_accounts_for_the_tick() -> None:
    from gambol.benches.tick_parts import measure

    out = measure("hold", seconds=0.5)
    parts = out["cpu_us_per_tick"]
    assert {"mj_step", "world", "state_build", "apply", "decode", "runtime", "ctl:hold"} <= set(parts)
    assert out["cpu_total_us_per_tick"] == pytest.approx(sum(parts.values()), rel=0.01)
    assert abs(sum(out["cpu_share"].values()) - 1.0) < 0.01


def test_bench_demos_bare_physics_of_spar_has_both_characters() -> None:
    """spar's bare figure is the physics its sim steps: the scene with both humanoids in one model (one humanoid's
    physics costs half as much and made spar's ratios look twice as far off)."""
    from gambol.sim.multi import MultiWorld

    bare = demos._bare_world("spar")
    assert isinstance(bare, MultiWorld)
    assert bare.order == ["red", "blue"]
    single = demos._bare_world("hold")
    assert bare.model.nbody == 2 * single.model.nbody - 1      # the world body once, each humanoid's bodies
    assert bare.model.nv == 2 * single.model.nv


def test_tick_parts_counts_a_multiworld_tick_as_world() -> None:
    from gambol.benches.tick_parts import measure

    out = measure("spar", seconds=0.3)
    parts = out["cpu_us_per_tick"]
    assert {"mj_step", "world", "state_build", "ctl:red_combo", "ctl:blue_reactive"} <= set(parts)
    assert out["cpu_total_us_per_tick"] == pytest.approx(sum(parts.values()), rel=0.01)


def test_bench_demos_says_which_c_paths_ran(monkeypatch) -> None:
    """A figure taken without the optional C extensions is not comparable with one taken with them: the JSON
    says which ran, and says "python" when one is missing."""
    from gambol import codec

    assert demos.c_paths()["message_checks"] == ("c" if codec._msgcheck is not None else "python")
    monkeypatch.setattr(codec, "_msgcheck", None)
    paths = demos.c_paths()
    assert paths["message_checks"] == "python"
    assert set(paths) == {"state_packer", "sim_tick", "message_checks"} and set(paths.values()) <= {"c", "python"}
