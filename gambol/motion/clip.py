"""A reference clip: joint angles sampled at a fixed rate, for the sequencer to stream every tick.

On disk: ``NAME.yaml`` (the header: ``{format: gambol-clip, version: 1, character, frame_time, frames, joints,
data: NAME.npy, source}``) beside ``NAME.npy`` (float32, frames x joints, radians). The reader memory-maps the
array, so a clip of any length costs the pages it touches, never the whole clip; the writer appends frame by
frame into a memory-mapped file of the announced size.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

FORMAT = "gambol-clip"


class ClipError(ValueError):
    pass


class ClipWriter:
    def __init__(self, header_path: str | Path, joints: list[str], frame_time: float, frames: int, *,
                 character: str = "", source: str = "", lead: list[float] | None = None, root: bool = False) -> None:
        from numpy.lib.format import open_memmap

        self.path = Path(header_path)
        self.data_path = self.path.with_suffix(".npy")
        self.joints = list(joints)
        self.frame_time = float(frame_time)
        self.capacity = max(1, int(frames))
        self.character, self.source = character, source
        self.lead = [float(x) for x in lead] if lead is not None else [0.0] * len(self.joints)
        self.root = root   # three more columns: the clip's root position (m), for following its travel
        self.width = len(joints) + (3 if root else 0)
        self._arr = open_memmap(self.data_path, mode="w+", dtype=np.float32, shape=(self.capacity, self.width))
        self.frames = 0

    def add(self, q: np.ndarray, root: np.ndarray | None = None) -> None:
        if self.frames >= self.capacity:
            raise ClipError(f"{self.path}: more frames than the {self.capacity} announced")
        self._arr[self.frames, :len(self.joints)] = q
        if self.root:
            assert root is not None
            self._arr[self.frames, len(self.joints):] = root
        self.frames += 1

    def close(self) -> None:
        self._arr.flush()
        del self._arr
        if self.frames != self.capacity:  # fewer frames than announced: rewrite the array at its true size
            from numpy.lib.format import open_memmap

            full = np.load(self.data_path, mmap_mode="r")
            tmp = self.data_path.with_suffix(".tmp.npy")
            out = open_memmap(tmp, mode="w+", dtype=np.float32, shape=(self.frames, self.width))
            for i in range(0, self.frames, 4096):
                out[i:i + 4096] = full[i:min(self.frames, i + 4096)]
            out.flush()
            del out, full
            tmp.replace(self.data_path)
        header = {"format": FORMAT, "version": 1, "character": self.character, "frame_time": self.frame_time,
                  "frames": self.frames, "joints": self.joints, "data": self.data_path.name, "source": self.source,
                  "lead": [round(x, 6) for x in self.lead], "root": self.root}
        self.path.write_text(yaml.safe_dump(header, sort_keys=False, width=120))


MAX_HEADER_BYTES = 16 * 1024 * 1024   # a header is a few kB (its frames are in the .npy): more is not one


def _header_text(path: Path) -> str:
    """The text of a clip header: a regular UTF-8 file of at most MAX_HEADER_BYTES. A device (/dev/zero), a FIFO
    or a folder is refused without reading (it would never end, or block); a binary file names itself."""
    import os
    import stat

    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise ClipError(f"{path}: not a clip header ({kind})")
    with open(path, "rb") as f:
        data = f.read(MAX_HEADER_BYTES + 1)
    if len(data) > MAX_HEADER_BYTES:
        raise ClipError(f"{path}: not a clip header (more than {MAX_HEADER_BYTES // (1024 * 1024)} MiB)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ClipError(f"{path}: not a clip header (a binary file: byte {exc.object[exc.start]:#04x} at "
                        f"{exc.start} is not UTF-8 text)") from None


class Clip:
    """A clip opened for sampling: ``sample(t)`` interpolates linearly between the frames around ``t``."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            head = yaml.safe_load(_header_text(self.path))
        except OSError as exc:
            raise ClipError(f"{self.path}: cannot read the clip: {exc.strerror or exc}") from None
        except yaml.YAMLError as exc:   # one line: where and what (PyYAML's text spans several)
            mark = getattr(exc, "problem_mark", None)
            at = f":{mark.line + 1}" if mark is not None else ""
            what = " ".join(str(getattr(exc, "problem", None) or exc).split())
            raise ClipError(f"{self.path}{at}: not a clip header (not YAML: {what})") from None
        if head is None:
            raise ClipError(f"{self.path}: an empty file, not a clip header (format: {FORMAT})")
        if not isinstance(head, dict) or head.get("format") != FORMAT:
            raise ClipError(f"{self.path}: not a gambol clip header (format: {FORMAT})")
        self.header: dict[str, Any] = head
        joints, frame_time, data_name = head.get("joints") or [], head.get("frame_time"), head.get("data")
        if not isinstance(joints, list):
            raise ClipError(f"{self.path}: `joints` must be a list of joint names, got {joints!r:.60}")
        try:   # a number (or a numeric string: YAML 1.1 reads `1e-2` as one), as float() always took it
            dt = math.nan if isinstance(frame_time, bool) else float(frame_time)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            dt = math.nan
        if not (math.isfinite(dt) and dt > 0):
            raise ClipError(f"{self.path}: `frame_time` must be a number of seconds > 0, got {frame_time!r:.60}")
        if not isinstance(data_name, str) or not data_name:
            raise ClipError(f"{self.path}: `data` must name the clip's .npy file, got {data_name!r:.60}")
        self.joints: list[str] = [str(j) for j in joints]
        self.frame_time = dt
        data = self.path.parent / data_name
        try:
            self.data = np.load(data, mmap_mode="r")  # paged in as it plays, never read whole
        except (OSError, ValueError) as exc:
            raise ClipError(f"{self.path}: cannot open its data {data}: {exc}") from None
        self.has_root = bool(head.get("root", False))
        self.nj = len(self.joints)
        if self.data.ndim != 2 or self.data.shape[1] != self.nj + (3 if self.has_root else 0) or self.data.shape[0] < 1:
            raise ClipError(f"{data}: shape {self.data.shape} does not match {len(self.joints)} joints")
        self.frames = int(self.data.shape[0])
        lead = head.get("lead") or [0.0] * len(self.joints)
        if len(lead) != len(self.joints):
            raise ClipError(f"{self.path}: `lead` has {len(lead)} values for {len(self.joints)} joints")
        self.lead = np.asarray(lead, dtype=float)

    @property
    def duration(self) -> float:
        return (self.frames - 1) * self.frame_time

    def sample(self, t: float, loop: bool = False, lead: bool = False) -> np.ndarray:
        """Angles at ``t``; with ``lead`` each joint's plus lead_j times its velocity in the clip: a PD joint
        (tau = ks (target - q) - kd dq) trails its target by about kd/ks seconds, so a target that runs
        that much ahead lets the joint follow the clip itself."""
        if lead and self.frames > 1:
            q = self.sample(t, loop)
            h = self.frame_time
            dq = (self.sample(t + h / 2, loop) - self.sample(t - h / 2, loop)) / h
            return q + self.lead * dq
        return self._row(t, loop)[:self.nj]

    def root_track(self, t: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The clip's root position (m) and velocity (m/s) at ``t``, or None for a clip without them."""
        if not self.has_root:
            return None
        h = self.frame_time
        p = self._row(t, False)[self.nj:]
        v = (self._row(t + h / 2, False)[self.nj:] - self._row(t - h / 2, False)[self.nj:]) / h
        return p, v

    def _row(self, t: float, loop: bool) -> np.ndarray:
        if loop and self.duration > 0:
            t = t % self.duration
        f = min(max(t / self.frame_time, 0.0), self.frames - 1.0)
        i = int(f)
        a = f - i
        q0 = np.asarray(self.data[i], dtype=float)
        if a <= 1e-9 or i + 1 >= self.frames:
            return q0
        return q0 + (np.asarray(self.data[i + 1], dtype=float) - q0) * a
