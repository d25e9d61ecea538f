"""Input conditioning: deadzones (radial for sticks, per axis for triggers and other axes), response
curves, sticky buttons and edge detection."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gambol.input.device import DeviceState
from gambol.input.names import STICKS, TRIGGERS, hat_button_names


@dataclass(frozen=True)
class Curve:
    """Response curve on [0, 1]: linear, or expo ``(1 - k) x + k x^3`` (k in [0, 1]: 0 = linear,
    1 = cubic; fine control near centre, full output at the end)."""

    kind: str = "linear"
    k: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("linear", "expo"):
            raise ValueError(f"unknown curve {self.kind!r} (linear | expo)")
        if not 0.0 <= self.k <= 1.0:
            raise ValueError(f"expo parameter k must be in [0, 1], got {self.k}")

    def __call__(self, x: float) -> float:
        if self.kind == "linear" or self.k == 0.0:
            return x
        return (1.0 - self.k) * x + self.k * x * x * x


LINEAR = Curve()


@dataclass(frozen=True)
class ConditioningConfig:
    stick_deadzone: float = 0.12  # radial, fraction of full deflection
    trigger_deadzone: float = 0.05
    axis_deadzone: float = 0.05  # axes that are neither stick nor trigger
    curve: Curve = LINEAR
    curves: dict[str, Curve] = field(default_factory=dict)  # by stick (left/right) or axis name
    sticky: frozenset[str] = frozenset()  # buttons that latch: press on, press again off

    def __post_init__(self) -> None:
        for name in ("stick_deadzone", "trigger_deadzone", "axis_deadzone"):
            v = getattr(self, name)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"{name} must be in [0, 1), got {v}")


def radial_deadzone(x: float, y: float, deadzone: float, curve: Curve = LINEAR) -> tuple[float, float]:
    """Zero inside the circle of radius ``deadzone``; outside, the magnitude is rescaled so output
    starts at 0 at the deadzone edge and reaches 1 at full deflection (direction kept)."""
    r = math.hypot(x, y)
    if r <= deadzone:
        return 0.0, 0.0
    m = curve(min(1.0, (r - deadzone) / (1.0 - deadzone)))
    s = m / r
    return max(-1.0, min(1.0, x * s)), max(-1.0, min(1.0, y * s))


def axis_deadzone(v: float, deadzone: float, curve: Curve = LINEAR) -> float:
    a = abs(v)
    if a <= deadzone:
        return 0.0
    m = curve(min(1.0, (a - deadzone) / (1.0 - deadzone)))
    return m if v > 0 else -m


@dataclass
class Conditioned:
    """One device after conditioning: what InputRaw carries, plus digital edges for the mapper."""

    axes: list[float]
    buttons: list[int]
    hats: list[tuple[int, int]]
    axis: dict[str, float]  # by name
    digital: dict[str, int]  # buttons and hat directions by name
    pressed: set[str]
    released: set[str]


class _Plan:
    """Precomputed index work for one device layout."""

    def __init__(self, state: DeviceState, cfg: ConditioningConfig):
        names = state.axis_names
        index = {n: i for i, n in enumerate(names)}
        self.sticks: list[tuple[int, int, Curve]] = []
        paired: set[int] = set()
        for stick, (xn, yn) in STICKS.items():
            if xn in index and yn in index:
                self.sticks.append((index[xn], index[yn], cfg.curves.get(stick, cfg.curve)))
                paired |= {index[xn], index[yn]}
        self.singles: list[tuple[int, float, Curve, bool]] = []
        for i, n in enumerate(names):
            if i in paired:
                continue
            trig = n in TRIGGERS
            dz = cfg.trigger_deadzone if trig else cfg.axis_deadzone
            self.singles.append((i, dz, cfg.curves.get(n, cfg.curve), trig))
        self.hat_names = [hat_button_names(h) for h in range(state.nhats)]
        self.sticky = [i for i, n in enumerate(state.button_names) if n in cfg.sticky]
        self.sticky_set = frozenset(self.sticky)


class Conditioner:
    """Conditions DeviceStates; keeps per-device memory (sticky latches, previous digital state)."""

    def __init__(self, cfg: ConditioningConfig | None = None):
        self.cfg = cfg or ConditioningConfig()
        self._plans: dict[tuple, _Plan] = {}
        self._latch: dict[int, dict[int, int]] = {}
        self._prev_down: dict[int, list[int]] = {}
        self._prev_digital: dict[int, dict[str, int]] = {}

    def _plan(self, state: DeviceState) -> _Plan:
        key = (state.axis_names, state.button_names, state.nhats)
        plan = self._plans.get(key)
        if plan is None:
            plan = self._plans[key] = _Plan(state, self.cfg)
        return plan

    def release_latches(self, device_id: int) -> None:
        """The pad went away: sticky buttons let go (the next conditioning reports their release)."""
        self._latch.pop(device_id, None)
        self._prev_down.pop(device_id, None)

    def condition(self, device_id: int, state: DeviceState) -> Conditioned:
        cfg, plan = self.cfg, self._plan(state)
        raw = state.axes
        axes = list(raw)
        for ix, iy, curve in plan.sticks:
            axes[ix], axes[iy] = radial_deadzone(raw[ix], raw[iy], cfg.stick_deadzone, curve)
        for i, dz, curve, trig in plan.singles:
            v = raw[i]
            axes[i] = (axis_deadzone(max(0.0, v), dz, curve) if trig else axis_deadzone(v, dz, curve))

        # A press that came and went between two polls still counts: as a press and a release.
        down = state.buttons
        taps, state.taps = state.taps, set()
        buttons = list(down)
        if plan.sticky:
            prev_raw = self._prev_down.get(device_id) or [0] * len(down)
            latch = self._latch.setdefault(device_id, {})
            for i in plan.sticky:
                if (down[i] and not prev_raw[i]) or i in taps:
                    latch[i] = 0 if latch.get(i) else 1
                buttons[i] = latch.get(i, 0)
            self._prev_down[device_id] = list(down)

        digital = dict(zip(state.button_names, buttons, strict=True))
        for h, (hx, hy) in enumerate(state.hats):
            up, dn, lf, rt = plan.hat_names[h]
            digital[up], digital[dn] = int(hy > 0), int(hy < 0)
            digital[lf], digital[rt] = int(hx < 0), int(hx > 0)

        prev_digital = self._prev_digital.get(device_id, {})
        pressed = {n for n, v in digital.items() if v and not prev_digital.get(n)}
        released = {n for n, v in digital.items() if not v and prev_digital.get(n)}
        for i in taps:
            if not down[i] and i not in plan.sticky_set:
                n = state.button_names[i]
                pressed.add(n)
                released.add(n)
        self._prev_digital[device_id] = digital
        return Conditioned(axes, buttons, list(state.hats), dict(zip(state.axis_names, axes, strict=True)),
                           digital, pressed, released)
