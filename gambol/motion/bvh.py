"""BVH (Biovision hierarchy): a streaming writer for gambol's skeletons and a streaming reader for any clip.

Files are written Y-up in metres (gambol.motion.rot.G2Y), one JOINT per MJCF body, the root with
``Xposition Yposition Zposition Yrotation Xrotation Zrotation`` and every other joint with
``Yrotation Xrotation Zrotation`` (R = R_Y @ R_X @ R_Z, degrees). The reader takes any channel order and
channel set, reads the hierarchy at once and the MOTION section one frame at a time (:meth:`BvhClip.frames`),
so a clip larger than memory streams; a syntax error is a :class:`BvhError` naming ``file:line``.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import numpy as np

from .rot import G2Y, euler_to_mat, mat_to_euler_yxz, unwrap_deg
from .skeleton import Skeleton

ROT_ORDER = "YXZ"
_FRAMES_FIELD = 12  # the frame count is patched in place at the end: a fixed-width field
MAX_DEPTH = 256     # JOINTs nested in each other (a human skeleton is about 10 deep)
MAX_JOINTS = 10_000  # joints of one hierarchy (a skeleton has tens to a few hundred; a million is an attack)
# Frame Time: BVH files hold 1/24 to 1/1000 s; a frame time outside these bounds is not a clip's
MIN_FRAME_TIME, MAX_FRAME_TIME = 1e-5, 10.0
_FRAMES_SLACK = 10_000  # frames a `Frames:` count may announce beyond what the file can hold (see read_bvh)


class BvhError(ValueError):
    """A BVH file that cannot be read; the message starts with ``file:line:``."""


# =================================================================================================
# writing
# =================================================================================================
class BvhWriter:
    """``BvhWriter(path, skeleton, fps)``, then ``frame(positions, rotations)`` per frame, then ``close()``."""

    def __init__(self, path: str | Path, skeleton: Skeleton, fps: float) -> None:
        self.path = Path(path)
        self.sk = skeleton
        self.fps = float(fps)
        self.frames = 0
        self._prev: np.ndarray | None = None
        self._fh: IO[str] = open(self.path, "w", encoding="ascii")  # noqa: SIM115 - closed by close()
        self._fh.write("HIERARCHY\n")
        self._write_bone(0, 0)
        self._fh.write("MOTION\nFrames: ")
        self._frames_at = self._fh.tell()
        self._fh.write(" " * _FRAMES_FIELD + "\n")
        self._fh.write(f"Frame Time: {1.0 / self.fps:.8f}\n")

    def _write_bone(self, i: int, depth: int) -> None:
        b = self.sk.bones[i]
        pad = "  " * depth
        off = G2Y @ (b.offset if b.parent >= 0 else np.zeros(3))
        kind = "ROOT" if b.parent < 0 else "JOINT"
        self._fh.write(f"{pad}{kind} {b.name}\n{pad}{{\n")
        self._fh.write(f"{pad}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}\n")
        if b.parent < 0:
            self._fh.write(f"{pad}  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n")
        else:
            self._fh.write(f"{pad}  CHANNELS 3 Yrotation Xrotation Zrotation\n")
        for c in b.children:
            self._write_bone(c, depth + 1)
        if not b.children:
            tip = G2Y @ b.tip
            self._fh.write(f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET {tip[0]:.6f} {tip[1]:.6f} {tip[2]:.6f}\n"
                           f"{pad}  }}\n")
        self._fh.write(f"{pad}}}\n")

    def frame(self, positions: np.ndarray, rotations: np.ndarray) -> None:
        """World positions (n, 3) and rotations (n, 3, 3) of the bones, gambol frame."""
        local = self.sk.local_rotations(rotations)
        angles = np.array([mat_to_euler_yxz(G2Y @ r @ G2Y.T) for r in local]).reshape(-1)
        angles = unwrap_deg(self._prev, angles)
        self._prev = angles
        root = G2Y @ positions[0]
        vals = [*root, *angles]
        self._fh.write(" ".join(f"{v:.6f}" for v in vals) + "\n")
        self.frames += 1

    def close(self) -> None:
        if self._fh.closed:
            return
        self._fh.seek(self._frames_at)
        self._fh.write(str(self.frames).ljust(_FRAMES_FIELD))
        self._fh.close()


# =================================================================================================
# reading
# =================================================================================================
@dataclass
class BvhJoint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]
    line: int
    children: list[int] = field(default_factory=list)
    end_site: np.ndarray | None = None


@dataclass
class BvhClip:
    path: Path
    joints: list[BvhJoint]
    n_frames: int
    frame_time: float
    motion_line: int      # line number of the first frame

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def n_channels(self) -> int:
        return sum(len(j.channels) for j in self.joints)

    @property
    def duration(self) -> float:
        return max(0, self.n_frames - 1) * self.frame_time

    def frames(self) -> Iterator[np.ndarray]:
        """Channel values of each frame, read from the file one line at a time (never the whole clip)."""
        n = self.n_channels
        with open(self.path, encoding="utf-8", errors="replace") as fh:
            for _ in range(self.motion_line - 1):
                fh.readline()
            lineno = self.motion_line - 1
            got = 0
            for text in fh:
                lineno += 1
                parts = text.split()
                if not parts:
                    continue
                if got >= self.n_frames:
                    raise BvhError(f"{self.path}:{lineno}: more frames than 'Frames: {self.n_frames}'")
                if len(parts) != n:
                    raise BvhError(f"{self.path}:{lineno}: frame {got + 1} has {len(parts)} values, the hierarchy "
                                   f"has {n} channels")
                try:
                    vals = np.array([float(p) for p in parts])
                except ValueError:
                    bad = next(p for p in parts if not _is_float(p))
                    raise BvhError(f"{self.path}:{lineno}: frame {got + 1}: {bad!r} is not a number") from None
                if not np.isfinite(vals).all():
                    bad = parts[int(np.argmin(np.isfinite(vals)))]
                    raise BvhError(f"{self.path}:{lineno}: frame {got + 1}: {bad!r} is not a finite number")
                got += 1
                yield vals
            if got < self.n_frames:
                raise BvhError(f"{self.path}:{lineno + 1}: the file ends after {got} of {self.n_frames} frames")

    def pose(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One frame's (root translation, per-joint local rotation (n, 3, 3), per-joint translation channels (n, 3))
        in the file's own axes and units."""
        rots = np.empty((len(self.joints), 3, 3))
        trans = np.zeros((len(self.joints), 3))
        k = 0
        for i, j in enumerate(self.joints):
            order, ang = "", []
            for c in j.channels:
                v = values[k]
                k += 1
                if c.endswith("rotation"):
                    order += c[0].upper()
                    ang.append(v)
                else:
                    trans[i, "XYZ".index(c[0].upper())] = v
            rots[i] = euler_to_mat(order, ang) if order else np.eye(3)
        return trans[0].copy(), rots, trans

    def world(self, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World positions (n, 3) and rotations (n, 3, 3) of every joint in the file's axes and units."""
        _, local, trans = self.pose(values)
        pos = np.empty((len(self.joints), 3))
        rot = np.empty_like(local)
        for i, j in enumerate(self.joints):
            has_pos = any(c.endswith("position") for c in j.channels)
            off = trans[i] if has_pos else j.offset
            if j.parent < 0:
                pos[i] = off if has_pos else j.offset
                rot[i] = local[i]
            else:
                p = j.parent
                pos[i] = pos[p] + rot[p] @ off
                rot[i] = rot[p] @ local[i]
        return pos, rot


_CHANNELS = {f"{a}{k}" for a in "XYZ" for k in ("position", "rotation")}


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


class _Tokens:
    """Whitespace tokens of the hierarchy with their line numbers (the MOTION section is left to frames())."""

    def __init__(self, path: Path, fh: IO[str]) -> None:
        self.path, self.fh = path, fh
        self.line = 0
        self.chars = 0   # characters read (at most the bytes: what is left of the file bounds the frames)
        self.buf: list[str] = []
        self.names: set[str] = set()  # of the joints so far

    def next(self, what: str) -> str:
        while not self.buf:
            text = self.fh.readline()
            if not text:
                raise BvhError(f"{self.path}:{self.line}: the file ends where {what} was expected")
            self.line += 1
            self.chars += len(text)
            self.buf = text.split()
        return self.buf.pop(0)

    def rest_of_line(self) -> list[str]:
        out, self.buf = self.buf, []
        return out

    def error(self, msg: str) -> BvhError:
        return BvhError(f"{self.path}:{self.line}: {msg}")

    def expect(self, word: str) -> None:
        tok = self.next(repr(word))
        if tok != word:
            raise self.error(f"expected {word!r}, found {tok!r}")

    def number(self, what: str) -> float:
        tok = self.next(what)
        if not _is_float(tok):
            raise self.error(f"{what}: {tok!r} is not a number")
        value = float(tok)
        if not np.isfinite(value):
            raise self.error(f"{what}: {tok!r} is not a finite number")
        return value


def read_bvh(path: str | Path) -> BvhClip:
    """Parse the hierarchy and the MOTION header; frames stream from :meth:`BvhClip.frames`."""
    import stat

    path = Path(path)
    try:
        if not stat.S_ISREG(path.stat().st_mode):   # a FIFO would block open() until a writer came; a folder
            kind = "a folder" if path.is_dir() else "not a regular file"
            raise BvhError(f"{path}: not a BVH file ({kind})")
        with open(path, "rb") as raw:
            lead = raw.read(4)
        # utf-8-sig: a byte-order mark (Windows tools write one) is skipped; newline="": a line ends at CR LF,
        # LF or a lone CR (old Mac files) and keeps its ending, so the characters read count the file's bytes
        fh = open(path, encoding="utf-8-sig", errors="replace", newline="")  # noqa: SIM115 - closed below
    except OSError as exc:
        raise BvhError(f"{path}: cannot read: {exc.strerror or exc}") from None
    with fh:
        t = _Tokens(path, fh)
        if lead.startswith((b"\xff\xfe", b"\xfe\xff")):
            raise BvhError(f"{path}:1: UTF-16 text; a BVH file is ASCII (or UTF-8): save it as UTF-8")
        if t.next("HIERARCHY") != "HIERARCHY":
            raise t.error("a BVH file starts with HIERARCHY")
        joints: list[BvhJoint] = []
        tok = t.next("ROOT")
        if tok != "ROOT":
            raise t.error(f"expected ROOT, found {tok!r}")
        _joint(t, joints, -1, 0)
        tok = t.next("MOTION")
        if tok != "MOTION":
            raise t.error(f"expected MOTION (or the end of the hierarchy was misplaced), found {tok!r}")
        t.expect("Frames:")
        nf = t.number("the frame count")
        frames_line = t.line
        if nf < 0 or nf != int(nf):
            raise t.error(f"the frame count must be a whole number >= 0, not {nf:g}")
        t.expect("Frame")
        t.expect("Time:")
        ft = t.number("the frame time")
        if ft <= 0:
            raise t.error(f"the frame time must be > 0, not {ft:g}")
        if not MIN_FRAME_TIME <= ft <= MAX_FRAME_TIME:
            raise t.error(f"the frame time {ft:g} s is not a clip's ({MIN_FRAME_TIME:g} to {MAX_FRAME_TIME:g} s a "
                          "frame)")
        if t.buf:
            raise t.error(f"unexpected {t.buf[0]!r} after the frame time")
        motion_line = t.line + 1
        # every frame is a line of at least one character and a separator per channel: a count far beyond what
        # the rest of the file can hold is refused here, before anything is sized by it (a few more than it
        # holds: frames() says where the file ends, which says more)
        n_ch = sum(len(j.channels) for j in joints)
        room = max(0, path.stat().st_size - t.chars + 1) // (2 * max(1, n_ch))
        if nf > room + _FRAMES_SLACK:
            raise BvhError(f"{path}:{frames_line}: 'Frames: {nf:.0f}', but the rest of the file holds at most "
                           f"{room} frames of the hierarchy's {n_ch} channels")
    return BvhClip(path, joints, int(nf), ft, motion_line)


def _joint(t: _Tokens, joints: list[BvhJoint], parent: int, depth: int) -> None:
    if depth > MAX_DEPTH:
        raise t.error(f"hierarchy nested too deeply (more than {MAX_DEPTH} levels of JOINT)")
    name_parts = t.rest_of_line()
    if not name_parts:
        raise t.error("a joint needs a name")
    line = t.line
    name = " ".join(name_parts)
    if name in t.names:
        raise t.error(f"joint {name!r} appears twice")
    if len(joints) >= MAX_JOINTS:
        raise t.error(f"more than {MAX_JOINTS} joints in the hierarchy (a skeleton has tens to hundreds)")
    t.names.add(name)
    t.expect("{")
    t.expect("OFFSET")
    off = np.array([t.number("OFFSET x"), t.number("OFFSET y"), t.number("OFFSET z")])
    t.expect("CHANNELS")
    n = t.number("the channel count")
    if n < 0 or n != int(n) or n > 6:
        raise t.error(f"the channel count must be 0 to 6, not {n:g}")
    chans = []
    for _ in range(int(n)):
        c = t.next("a channel name")
        if c not in _CHANNELS:
            raise t.error(f"unknown channel {c!r} (channels: Xposition ... Zrotation)")
        chans.append(c)
    me = len(joints)
    joints.append(BvhJoint(name, parent, off, chans, line))
    if parent >= 0:
        joints[parent].children.append(me)
    while True:
        tok = t.next("JOINT, End Site or '}'")
        if tok == "}":
            return
        if tok == "JOINT":
            _joint(t, joints, me, depth + 1)
        elif tok == "End":
            t.expect("Site")
            t.expect("{")
            t.expect("OFFSET")
            joints[me].end_site = np.array([t.number("OFFSET x"), t.number("OFFSET y"), t.number("OFFSET z")])
            t.expect("}")
        else:
            raise t.error(f"expected JOINT, End Site or '}}', found {tok!r}")


def write_bvh(path: str | Path, skeleton: Skeleton, fps: float,
              poses: Iterator[tuple[np.ndarray, np.ndarray]]) -> int:
    """Write every (positions, rotations) of ``poses``; returns the frame count."""
    w = BvhWriter(path, skeleton, fps)
    try:
        for pos, rot in poses:
            w.frame(pos, rot)
    finally:
        w.close()
    return w.frames
