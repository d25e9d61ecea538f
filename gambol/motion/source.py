"""Frames of a recorded log for the exporters: the character's model rebuilt from the sim's params in the
log header (as `gambol render` does), and the `State` at or just before each frame time, read one at a time
through the log's index (a long log is never loaded whole)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .skeleton import Skeleton


@dataclass
class LogFrames:
    path: Path
    sim_id: str
    params: dict[str, Any]
    model: Any                     # gambol.sim.model.CharacterModel
    skeleton: Skeleton
    times: np.ndarray
    states: list[tuple[float, int]]
    reader: Any
    events: list[tuple[float, dict[str, Any]]]
    at: float | None = None        # the time of the frame iter_states gave last (for an error's message)

    def iter_states(self) -> Iterator[dict[str, Any]]:
        from gambol.media.render import states_for_frames

        for t, st in zip(self.times, states_for_frames(self.reader, self.states, self.times), strict=False):
            self.at = float(t)
            yield st

    def close(self) -> None:
        self.reader.close()


def open_log(path: str | Path, *, fps: float = 30.0, start: float | None = None, end: float | None = None,
             character: str | None = None, with_events: bool = False) -> LogFrames:
    """The frames to export. ``character``: of a log of several characters, the one to take (its id, `red`);
    else the id of the sim node whose character to take (default: the log's simulation node, id ``sim``)."""
    from gambol.media.render import check_fps, check_span, frame_times, span_words, state_index
    from gambol.recording import LogReader, log_character
    from gambol.sim.model import CharacterModel

    check_fps(fps)
    check_span(start, end, "--from", "--to")
    reader = LogReader(path)
    try:
        sim_id, topic, params = log_character(reader.header, character, path, "export")
        states = state_index(reader, sim_id, start, end, topic)
        if not states:
            whose = f"{sim_id!r}" + (f" on {topic}" if topic != "state" else "")
            raise ValueError(f"{path}: no state messages from {whose}{span_words(start, end)}")
        times = frame_times(states, fps, start, end)
        try:
            cm = CharacterModel(params.get("scene", "flat"), params.get("character", "humanoid"),
                                physics_dt=1.0 / float(params.get("physics_rate", 500.0)))
        except (ValueError, OSError) as exc:   # a character file gone since the run, a forged header
            raise ValueError(f"{path}: cannot rebuild the character of {sim_id!r} from the log header: {exc}") from None
        events: list[tuple[float, dict[str, Any]]] = []
        if with_events:
            from gambol.codec import decode

            for rec in reader.records(topics=["events"], start=start, end=end):
                try:
                    events.append((rec.stamp, decode(rec.topic, rec.payload)))
                except Exception:  # noqa: BLE001 - a bad event is left out of an export, not fatal
                    continue
        return LogFrames(Path(path), sim_id, params, cm, Skeleton.from_model(cm), times, states, reader, events)
    except BaseException:
        reader.close()
        raise
