"""A progress bar with an ETA on stderr: redrawn in place on a terminal, one line a run otherwise (logs)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


def _hms(s: float) -> str:
    s = max(0, int(round(s)))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class Progress:
    def __init__(self, total: int, already: int, stream: TextIO | None = None, enabled: bool = True,
                 width: int = 28) -> None:
        self.total, self.done, self.failed = total, already, 0
        self.already = already
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.t0 = time.monotonic()

    def eta_s(self) -> float | None:
        """Remaining runs at this session's pace so far (runs skipped by a resume excluded)."""
        ran = self.done - self.already
        if ran <= 0:
            return None
        return (time.monotonic() - self.t0) / ran * (self.total - self.done)

    def line(self, note: str = "") -> str:
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        eta = self.eta_s()
        return (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total}"
                + (f" ({self.failed} failed)" if self.failed else "")
                + f"  {_hms(time.monotonic() - self.t0)} elapsed"
                + (f", ETA {_hms(eta)}" if eta is not None and self.done < self.total else "")
                + (f"  {note}" if note else ""))

    def update(self, ok: bool, note: str = "") -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        self.show(note)

    def show(self, note: str = "") -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r\x1b[K" + self.line(note))
        else:
            self.stream.write(self.line(note) + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
