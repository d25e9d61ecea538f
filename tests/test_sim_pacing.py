"""The sim's realtime pause / single step / speed commands (gambol/sim/pacing.py); the real loop under a
viewer window is tests/test_viewer_controls.py."""

from __future__ import annotations

from gambol.sim.pacing import Pacing


def _cmd(name: str, **args) -> dict:
    return {"target": "sim", "op": "command", "name": name, "args": args, "source": "viewer"}


def test_pause_step_resume_and_speed() -> None:
    events: list[tuple[str, dict]] = []
    p = Pacing(1.0, lockstep=False)
    emit = lambda kind, **d: events.append((kind, d))  # noqa: E731
    assert not p.hold()
    p.apply(_cmd("toggle_pause"), emit)
    assert p.paused and p.hold() and p.hold()           # paused: the loop waits, again and again
    p.apply(_cmd("step", ticks=2), emit)
    assert [p.hold(), p.hold(), p.hold()] == [False, False, True]   # two ticks, then paused again
    p.apply(_cmd("toggle_pause"), emit)
    assert not p.paused and not p.hold()
    p.apply(_cmd("speed", realtime_factor=0.25), emit)
    assert p.factor == 0.25
    p.apply(_cmd("speed", realtime_factor=1000), emit)
    assert p.factor == 16.0                              # clamped
    assert [d["what"] for _k, d in events] == ["pause", "step", "resume", "speed", "speed"]
    assert all(k == "sim" and d["by"] == "viewer" for k, d in events)
    assert p.counts == {"pause": 1, "resume": 1, "step": 1, "speed": 2, "ignored": 0}


def test_a_step_while_running_pauses_first_and_bad_input_is_said() -> None:
    events: list[dict] = []
    p = Pacing(1.0, lockstep=False)
    p.apply(_cmd("step"), lambda kind, **d: events.append(d))
    assert p.paused and not p.hold() and p.hold()
    p.apply(_cmd("speed", realtime_factor="fast"), lambda kind, **d: events.append(d))
    assert events[-1]["what"] == "ignored" and "realtime_factor" in events[-1]["reason"] and p.factor == 1.0


def test_lockstep_ignores_the_clock_commands() -> None:
    events: list[dict] = []
    p = Pacing(1.0, lockstep=True)
    for name in ("pause", "step", "speed"):
        p.apply(_cmd(name, realtime_factor=0.5), lambda kind, **d: events.append(d))
    assert not p.paused and p.factor == 1.0 and not p.hold()
    assert [e["what"] for e in events] == ["ignored"] * 3
    assert Pacing.handles(_cmd("pause")) and not Pacing.handles(_cmd("reset"))
    assert not Pacing.handles({"target": "fall", "op": "command", "name": "pause"})
