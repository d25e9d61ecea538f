"""Helpers for tests, benchmarks and demos: bounded polling loops (no sleeps) and the script that
recorded the shipped session ``assets/input/sessions/demo.yaml``."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from gambol.input.session import SESSIONS_DIR
from gambol.input.source import InputSource
from gambol.input.virtual import VirtualPad

DEMO_SESSION = SESSIONS_DIR / "demo.yaml"
Poll = tuple[list[dict], list[dict], list[dict]]


class SimClock:
    """A clock that moves only when told: lockstep polling at a fixed rate."""

    def __init__(self, dt: float = 0.004, t: float = 0.0):
        self.dt, self.t = dt, t

    def tick(self) -> float:
        self.t = round(self.t + self.dt, 9)
        return self.t


def poll_until(src: InputSource, clock: SimClock, done: Callable[[Poll], bool], max_polls: int = 200,
               into: list[Poll] | None = None) -> Poll:
    """Poll (advancing the clock) until ``done(result)``; raises after ``max_polls`` polls. SDL
    delivers a virtual pad change on the next event pump, so one or two polls normally do."""
    for _ in range(max_polls):
        result = src.poll(clock.tick())
        if into is not None:
            into.append(result)
        if done(result):
            return result
    raise TimeoutError(f"condition not met within {max_polls} polls")


def has_action(name: str) -> Callable[[Poll], bool]:
    return lambda r: any(a["name"] == name for a in r[1])


def has_event(what: str) -> Callable[[Poll], bool]:
    return lambda r: any(e["data"]["what"] == what for e in r[2])


# The demo session: press a select button, toggle mode, move the right stick, unplug, replug.
DEMO_SCRIPT: list[tuple[float, str, object, object]] = [
    (0.00, "plug", None, None),
    (0.20, "button", "a", 1), (0.30, "button", "a", 0),          # select_pose Punch
    (0.50, "button", "start", 1), (0.58, "button", "start", 0),  # toggle_mode
    *[(0.80 + 0.04 * k, "axis", "rightx", 0.1 * k) for k in range(1, 9)],  # lean right, 0.1 .. 0.8
    (1.20, "axis", "righty", -0.5),                                  # and forward
    (1.40, "axis", "rightx", 0.0), (1.40, "axis", "righty", 0.0),     # release: neutral
    (1.60, "button", "rightshoulder", 1),                            # held while unplugged
    (1.70, "unplug", None, None),
    (2.10, "plug", None, None),
    (2.30, "button", "b", 1), (2.36, "button", "b", 0),             # select_pose Kick
    (2.60, "end", None, None),
]


def record_demo_session(path: str | Path = DEMO_SESSION, rate: float = 250.0) -> Path:
    """Play DEMO_SCRIPT on a virtual pad at ``rate`` polls per second and record what InputSource
    sees (the session file is made by the real recorder through the real SDL path)."""
    clock = SimClock(1.0 / rate)
    src = InputSource(backends=("sdl",), record=path, raw_period=0)
    pad = VirtualPad()
    try:
        script = list(DEMO_SCRIPT)
        src.poll(0.0)
        while script:
            t = clock.tick()
            while script and script[0][0] <= t + 1e-9:
                _, kind, name, value = script.pop(0)
                if kind == "plug":
                    pad.attach()
                elif kind == "unplug":
                    pad.detach()
                elif kind == "button":
                    pad.set_button(name, value)  # type: ignore[arg-type]
                elif kind == "axis":
                    pad.set_axis(name, value)  # type: ignore[arg-type]
            src.poll(t)
    finally:
        src.close()
        pad.detach()
    return Path(path)


if __name__ == "__main__":
    print(record_demo_session())
