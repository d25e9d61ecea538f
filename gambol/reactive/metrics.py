"""Measurements of falls and recoveries from a stream of States (used by tests, the push bench and docs).

Nothing here is asserted: it records what the simulation did, tick by tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .geometry import tilt_of
from .stateview import StateView


@dataclass
class FallRecorder:
    """First ground contact per body, the head's speed when it first touches the ground, the lowest pelvis.

    `character`: the character's body names (contacts with anything else count as ground contacts).
    The head speed is the finite difference of the Head position over the tick before the contact."""

    character: frozenset[str]
    head: str = "Head"
    pelvis: str = "Pelvis"
    first_contact: dict[str, float] = field(default_factory=dict)
    head_impact_speed: float | None = None
    head_peak_speed: float = 0.0
    min_pelvis: float = math.inf
    _prev_head: np.ndarray | None = None
    _prev_t: float | None = None
    _head_speed: float = 0.0

    def add(self, state: dict[str, Any] | StateView) -> None:
        view = state if isinstance(state, StateView) else StateView(state)
        head = view.pos(self.head)
        if self._prev_head is not None and self._prev_t is not None and view.time > self._prev_t:
            self._head_speed = float(np.linalg.norm(head - self._prev_head) / (view.time - self._prev_t))
            self.head_peak_speed = max(self.head_peak_speed, self._head_speed)
        self._prev_head, self._prev_t = head, view.time
        self.min_pelvis = min(self.min_pelvis, float(view.pos(self.pelvis)[2]))
        for body in view.bodies_touching_ground(self.character):
            if body not in self.first_contact:
                self.first_contact[body] = view.time
                if body == self.head:
                    self.head_impact_speed = self._head_speed

    def first_of(self, bodies: list[str] | tuple[str, ...]) -> float:
        times = [self.first_contact[b] for b in bodies if b in self.first_contact]
        return min(times) if times else math.inf

    def summary(self) -> dict[str, Any]:
        return {"first_contact": dict(sorted(self.first_contact.items(), key=lambda kv: kv[1])),
                "head_impact_speed": self.head_impact_speed, "head_peak_speed": round(self.head_peak_speed, 4),
                "min_pelvis": round(self.min_pelvis, 4)}


def standing(view: StateView, feet: tuple[str, ...], character: frozenset[str], height_fraction: float = 0.9,
             pelvis: str = "Pelvis") -> bool:
    """Root above height_fraction * standing_height and only the feet on the ground."""
    h = view.standing_height or 1.0
    if float(view.pos(pelvis)[2]) < height_fraction * h:
        return False
    touching = view.bodies_touching_ground(character)
    return bool(touching) and touching <= set(feet)


def upright(view: StateView, pelvis: str = "Pelvis", max_tilt_deg: float = 20.0) -> bool:
    return math.degrees(tilt_of(view.rot(pelvis))) < max_tilt_deg
