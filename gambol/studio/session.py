"""The pose editor's model: the character's pose library as editable documents, undo/redo, IK, balance,
mirror, save into the project folder, and an autosave journal (docs/studio.md).

No bus and no web here: the studio node and the tests drive it directly. Angles are degrees, as in the files.
Every edit is journalled (``<project>/.gambol-studio/journal.json``) before it returns, so a crash or a closed
window loses nothing: the next session restores the unsaved poses from it.
"""

from __future__ import annotations

import contextlib
import copy
import json
import math
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gambol.sim.ik import ik_solve
from gambol.sim.model import CharacterModel, PosedModel
from gambol.sim.poses import (
    MAX_NAME_CHARS,
    POSE_KEYS,
    PoseLibrary,
    pose_files_in,
    project_pose_files,
    read_pose_files,
)
from gambol.yamlio import YamlError

from . import yamlsave

EFFECTORS = ("right_hand", "left_hand", "right_foot", "left_foot", "head")
UNDO_DEPTH = 200
MAX_HISTORIES = 64        # pages (tabs) whose undo history is kept; past this, the least recently used is dropped
MAX_THUMBS = 256          # poses per thumbnail request (each is a kinematics pass under the session's lock)
MAX_DOC_CHARS = 4096      # a pose's `doc:` text
MAX_IK_M = 100.0          # an IK target this far from the character's frame (metres) is a mistake, not a reach
NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def _short(x: object, n: int = 60) -> str:
    """repr of ``x``, cut to ``n`` characters (a 100 KB name in a message helps no one)."""
    text = repr(x)
    return text if len(text) <= n else text[:n] + f"... ({len(str(x))} characters)"


def _degrees(joint: str, value: object) -> float:
    """A joint angle from the page: a finite number, or StudioError naming the joint."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise StudioError(f"{joint}: {_short(value)} is not a finite number of degrees")
    return float(value)


def _optional_number(what: str, value: object) -> float | None:
    """None (or an empty field) or a finite number; StudioError naming ``what`` otherwise."""
    if value is None or value == "":
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise StudioError(f"{what}: must be a finite number, got {_short(value)}")
    return float(value)


@contextlib.contextmanager
def _without_project():
    import os

    from gambol.project import ENV

    saved = os.environ.pop(ENV, None)
    try:
        yield
    finally:
        if saved is not None:
            os.environ[ENV] = saved


class StudioError(ValueError):
    """An edit refused: the message says why (shown in the studio, the session goes on)."""


@dataclass
class PoseDoc:
    """One pose as the editor holds it: every joint it sets (degrees), its gains and settings."""

    name: str
    angles: dict[str, float]
    gains: dict[str, dict[str, float]] = field(default_factory=dict)   # joint -> {ks?, kd?}
    pose_gain: float = 1.0
    blend: float | None = None
    doc: str = ""
    base: str | None = None
    source: str = ""          # file:line it was loaded from ("" for a new pose)
    dirty: bool = False
    renamed_from: str | None = None

    def as_json(self) -> dict[str, Any]:
        return {"name": self.name, "angles": self.angles, "gains": self.gains, "pose_gain": self.pose_gain,
                "blend": self.blend, "doc": self.doc, "base": self.base, "source": self.source, "dirty": self.dirty}

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> PoseDoc:
        return cls(name=str(d["name"]), angles={str(k): float(v) for k, v in d["angles"].items()},
                   gains={str(k): dict(v) for k, v in (d.get("gains") or {}).items()},
                   pose_gain=float(d.get("pose_gain", 1.0)), blend=d.get("blend"), doc=str(d.get("doc") or ""),
                   base=d.get("base"), source=str(d.get("source") or ""), dirty=bool(d.get("dirty", True)))


@dataclass
class History:
    """One page's (tab's) undo and redo: (name, before, after) of each edit it made."""

    undo: list[tuple[str, PoseDoc | None, PoseDoc | None]] = field(default_factory=list)
    redo: list[tuple[str, PoseDoc | None, PoseDoc | None]] = field(default_factory=list)


class Session:
    """The studio's editing state for one character, in one project folder.

    Undo and redo are per page: ``client`` (set by `as_client` for the request being handled) names the page, and
    its own edits are all its undo takes back (only the values each changed: another page's later changes of other
    joints stay); an undo or redo that would overwrite a value another page changed since (an edit, a save) is
    refused, saying so (docs/studio.md)."""

    def __init__(self, project: str | Path, character: str = "humanoid", scene: str = "flat"):
        self.project = Path(project).resolve()
        self.character, self.scene = character, scene
        self.lock = threading.RLock()   # the web thread edits, the node thread reads the preview
        with _without_project():  # the project's files are loaded (and their mistakes shown) by reload()
            self.model = CharacterModel(scene, character)
        self.cname = self.model.source.name
        self.preview = PosedModel(self.model, angles={})
        j = self.model.joints
        self.joint_names: list[str] = list(self.model.joint_names)
        self.lo_deg = {n: math.degrees(float(v)) for n, v in zip(self.joint_names, j.lo, strict=True)}
        self.hi_deg = {n: math.degrees(float(v)) for n, v in zip(self.joint_names, j.hi, strict=True)}
        self.limbs: dict[str, list[str]] = {k: list(v) for k, v in j.limbs.items()}
        described = {d["name"]: d for d in self.preview.describe()["joints"]}
        self.joint_info = [{"name": n, "lo": self.lo_deg[n], "hi": self.hi_deg[n],
                            "ks": described.get(n, {}).get("ks"), "kd": described.get(n, {}).get("kd")}
                           for n in self.joint_names]
        self.docs: dict[str, PoseDoc] = {}
        self.load_errors: list[str] = []
        self.shipped_names: set[str] = set()
        self.reload()
        self.current: str | None = "Stand" if "Stand" in self.docs else next(iter(self.docs), None)
        self.client = ""            # the page whose request is being handled (`as_client`): whose history
        self.histories: dict[str, History] = {}
        self.changes: dict[str, list[tuple[str, str]]] = {}   # pose -> its last changes: (page, "edited"|"saved")
        self.version = 0            # +1 per edit: the node re-sends the preview when it changes
        self.restored = self._restore_journal()

    # ---- pages (tabs) and their histories ----------------------------------------------------------------
    @contextlib.contextmanager
    def as_client(self, client: str):
        """Handle a request of the page ``client`` (its tab id): its edits go to its own undo history."""
        with self.lock:
            saved, self.client = self.client, str(client)
            try:
                yield self
            finally:
                self.client = saved

    def history(self) -> History:
        """The undo history of the page being served (made on its first use; the least recently used past
        MAX_HISTORIES pages is dropped)."""
        h = self.histories.pop(self.client, None) or History()
        self.histories[self.client] = h          # last: the most recently used
        while len(self.histories) > MAX_HISTORIES:
            del self.histories[next(iter(self.histories))]
        return h

    @property
    def undo_stack(self) -> list[tuple[str, PoseDoc | None, PoseDoc | None]]:
        return self.history().undo

    @property
    def redo_stack(self) -> list[tuple[str, PoseDoc | None, PoseDoc | None]]:
        return self.history().redo

    def _same_content(self, a: PoseDoc | None, b: PoseDoc | None) -> bool:
        """Whether two versions of a pose hold the same angles (over Stand's), gains and settings (a save read
        back is the same content: angles are kept to 0.001 deg)."""
        if a is None or b is None:
            return a is b
        stand = self.docs["Stand"].angles if "Stand" in self.docs else {}
        fa, fb = {**stand, **a.angles}, {**stand, **b.angles}
        if fa.keys() != fb.keys() or any(abs(fa[j] - fb[j]) > 0.0015 for j in fa):
            return False
        if a.gains.keys() != b.gains.keys() or any(
                a.gains[j].keys() != b.gains[j].keys()
                or any(not math.isclose(a.gains[j][k], b.gains[j][k], rel_tol=1e-9) for k in a.gains[j])
                for j in a.gains):
            return False
        return (math.isclose(a.pose_gain, b.pose_gain, rel_tol=1e-9) and a.blend == b.blend
                and (a.doc or "") == (b.doc or "") and a.base == b.base)

    def _take_back(self, what: str, name: str, done: PoseDoc | None, undone: PoseDoc | None) -> PoseDoc | None:
        """The pose with one edit of this page (``undone`` -> ``done``) taken back: only what that edit changed,
        so another page's later changes of other joints or settings stay. StudioError when another page changed
        one of those values since (taking it back would overwrite that change), or the pose itself (made, deleted,
        renamed: then the whole pose must be as the edit left it)."""
        cur = self.docs.get(name)
        if done is None or undone is None or cur is None:
            if not self._same_content(cur, done):
                self._refuse(what, name, [])
            return copy.deepcopy(undone)

        def close(a: float | None, b: float | None) -> bool:
            return (a is None and b is None) or (a is not None and b is not None and abs(a - b) <= 0.0015)

        out, clash = copy.deepcopy(cur), []
        for j in dict.fromkeys([*done.angles, *undone.angles]):
            d, u = done.angles.get(j), undone.angles.get(j)
            if close(d, u):
                continue
            if not close(cur.angles.get(j), d):
                clash.append(j)
            elif u is None:
                out.angles.pop(j, None)
            else:
                out.angles[j] = u
        for j in dict.fromkeys([*done.gains, *undone.gains]):
            d, u = done.gains.get(j), undone.gains.get(j)
            if d == u:
                continue
            if cur.gains.get(j) != d:
                clash.append(f"{j} ks/kd")
            elif u is None:
                out.gains.pop(j, None)
            else:
                out.gains[j] = dict(u)
        for key in ("pose_gain", "blend", "doc", "base"):
            d, u = getattr(done, key), getattr(undone, key)
            if d == u:
                continue
            if getattr(cur, key) != d:
                clash.append(key.replace("_", " "))
            else:
                setattr(out, key, u)
        if clash:
            self._refuse(what, name, clash)
        out.dirty = undone.dirty if self._same_content(out, undone) else True
        return out

    def _refuse(self, what: str, name: str, clash: list[str]) -> None:
        """StudioError: this page's edit cannot be taken back without overwriting another page's later change."""
        how = next((k for c, k in reversed(self.changes.get(name, [])) if c != self.client), None)
        shown = ", ".join(clash[:6]) + (f" and {len(clash) - 6} more" if len(clash) > 6 else "")
        subject = f"{shown} of {name}" if clash else name
        if name not in self.docs:
            why = f"{name} was deleted or renamed since this page's edit"
        elif how is None:
            why = f"{subject} changed since this page's edit (the library was read again)"
        else:
            why = f"{subject} {'was' if len(clash) < 2 else 'were'} {how} by another page since this page's edit"
        raise StudioError(f"not {what}ne: {why}; {what}ing it here would overwrite that (each page {what}es only "
                          "its own edits)")

    def _changed(self, name: str, how: str) -> None:
        log = self.changes.setdefault(name, [])
        log.append((self.client, how))
        del log[:-UNDO_DEPTH]

    # ---- paths ---------------------------------------------------------------------------------------
    @property
    def pose_folder(self) -> Path:
        return self.project / "poses" / self.cname

    @property
    def journal_path(self) -> Path:
        return self.project / ".gambol-studio" / f"journal-{self.cname}.json"

    def default_file(self) -> Path:
        return self.pose_folder / "studio.yaml"

    # ---- loading -------------------------------------------------------------------------------------
    def library(self) -> PoseLibrary:
        """The library as saved (shipped + project files), freshly read: what every other tool loads."""
        cm = self.model
        lib = PoseLibrary(cm.joint_names, cm.joints.lo, cm.joints.hi, cm.mirror, aliases=cm.roles.joint_aliases())
        shipped = cm.source.poses_dir
        files = (read_pose_files(pose_files_in(shipped)) if shipped is not None and shipped.is_dir() else [])
        return lib.load_parsed(files + self._project_files())

    def live_library(self) -> PoseLibrary:
        """The library as edited, saved or not: what a sequence run from the editor uses."""
        from gambol.sim.poses import Pose

        with self.lock:
            cm = self.model
            lib = PoseLibrary(cm.joint_names, cm.joints.lo, cm.joints.hi, cm.mirror, aliases=cm.roles.joint_aliases())
            for name, doc in self.docs.items():
                names = [j for j in self.joint_names if j in doc.angles]
                lib.poses[name] = Pose(
                    name=name, joints=tuple(names), q_rad=np.radians([doc.angles[j] for j in names]),
                    ks=np.array([doc.gains.get(j, {}).get("ks", math.nan) for j in names], dtype=float),
                    kd=np.array([doc.gains.get(j, {}).get("kd", math.nan) for j in names], dtype=float),
                    pose_gain=doc.pose_gain, blend=doc.blend, doc=doc.doc, source=doc.source or "(studio)",
                    base=doc.base)
            return lib

    def _project_files(self) -> list:
        import os

        from gambol.project import ENV

        saved = os.environ.get(ENV)
        os.environ[ENV] = str(self.project)
        try:
            return project_pose_files(self.cname)
        finally:
            if saved is None:
                os.environ.pop(ENV, None)
            else:
                os.environ[ENV] = saved

    def reload(self) -> None:
        """Read the library again; a file with a mistake is reported (file:line) and the rest stays usable."""
        try:
            lib = self.library()
            self.load_errors = []
        except YamlError as exc:
            self.load_errors = [str(exc)]
            try:  # the shipped library alone, so the editor still works
                cm = self.model
                lib = PoseLibrary(cm.joint_names, cm.joints.lo, cm.joints.hi, cm.mirror,
                                  aliases=cm.roles.joint_aliases())
                if cm.source.poses_dir is not None:
                    lib.load_dir(cm.source.poses_dir)
            except YamlError as exc2:
                self.load_errors.append(str(exc2))
                return
        self.warnings = list(lib.warnings)
        project_root = str(self.project)
        keep = {n: d for n, d in self.docs.items() if d.dirty}
        self.docs = {}
        for name in lib.names():
            p = lib.get(name)
            gains = {}
            for j, ks, kd in zip(p.joints, p.ks, p.kd, strict=True):
                g = {k: float(v) for k, v in (("ks", ks), ("kd", kd)) if not math.isnan(v)}
                if g:
                    gains[j] = g
            self.docs[name] = PoseDoc(name=name, angles={j: round(d, 3) for j, d in p.degrees().items()},
                                      gains=gains, pose_gain=p.pose_gain, blend=p.blend, doc=p.doc, base=p.base,
                                      source=p.source)
            if not p.source.startswith(project_root):
                self.shipped_names.add(name)
        self.docs.update(keep)
        self.lib = lib

    # ---- queries -------------------------------------------------------------------------------------
    def pose_list(self) -> list[dict[str, Any]]:
        with self.lock:
            return [{"name": n, "dirty": d.dirty, "origin": self.origin(n), "doc": d.doc}
                    for n, d in sorted(self.docs.items())]

    def origin(self, name: str) -> str:
        d = self.docs.get(name)
        if d is None:
            return ""
        if d.source.startswith(str(self.project)):
            return "project"
        return "shipped" if d.source else "new"

    def get(self, name: str | None = None) -> PoseDoc:
        name = name or self.current
        if name is None or name not in self.docs:
            raise StudioError(f"no pose {_short(name)} (poses: {', '.join(sorted(self.docs))})")
        return self.docs[name]

    def full_angles_deg(self, name: str | None = None) -> dict[str, float]:
        """Every joint: the pose's angles over Stand's (what the preview shows for a pose listing a few)."""
        doc = self.get(name)
        out = dict(self.docs["Stand"].angles) if "Stand" in self.docs else {}
        out.update(doc.angles)
        return out

    def preview_target(self) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray, float, str]:
        """(joints, q rad, ks, kd (NaN: default), pose_gain, pose name) of the current pose."""
        with self.lock:
            doc = self.get()
            angles = self.full_angles_deg()
            names = [j for j in self.joint_names if j in angles]
            q = np.radians([angles[j] for j in names])
            ks = np.array([doc.gains.get(j, {}).get("ks", math.nan) for j in names], dtype=float)
            kd = np.array([doc.gains.get(j, {}).get("kd", math.nan) for j in names], dtype=float)
            return names, q, ks, kd, float(doc.pose_gain), doc.name

    def state(self, name: str | None = None) -> dict[str, Any]:
        """What the pose editor shows: of the current pose, or of ``name`` (a page showing another pose than the
        one last opened, in another page, asks for its own; a pose no longer there: the current one)."""
        with self.lock:
            shown = name if name in self.docs else self.current
            doc = self.get(shown) if shown else None
            return {"current": shown, "pose": doc.as_json() if doc else None,
                    "full": self.full_angles_deg(shown) if doc else {}, "origin": self.origin(shown or ""),
                    "poses": self.pose_list(), "can_undo": bool(self.undo_stack), "can_redo": bool(self.redo_stack),
                    "errors": self.load_errors, "version": self.version, "restored": self.restored}

    # ---- edits ---------------------------------------------------------------------------------------
    def _edit(self, name: str, after: PoseDoc | None, before: PoseDoc | None = None, record: bool = True) -> None:
        bad = sorted(j for j, v in (after.angles.items() if after is not None else ()) if not math.isfinite(v))
        if bad:   # the last net: no edit puts a NaN into a pose (a save could not write it, JSON cannot carry it)
            raise StudioError(f"{name}: {', '.join(bad)}: not a finite angle; the edit is refused")
        before = before if before is not None else copy.deepcopy(self.docs.get(name))
        if after is None:
            self.docs.pop(name, None)
        else:
            after.dirty = True
            self.docs[name] = after
        self._changed(name, "edited")
        if record:
            self.undo_stack.append((name, before, copy.deepcopy(after)))
            del self.undo_stack[:-UNDO_DEPTH]
            self.redo_stack.clear()
        self.version += 1
        self._write_journal()

    def focus(self, name: str) -> None:
        """Make ``name`` the current pose before an edit of the page that shows it (two pages on one studio)."""
        with self.lock:
            if name not in self.docs:
                raise StudioError(f"pose {_short(name)} is not in the library any more (deleted or renamed in "
                                  "another page?): not changed")
            if self.current != name:
                self.current = name
                self.version += 1

    def open(self, name: str) -> dict[str, Any]:
        with self.lock:
            self.get(name)
            self.current = name
            self.version += 1
            return self.state()

    def new(self, name: str, base: str | None = "Stand") -> dict[str, Any]:
        with self.lock:
            self._check_name(name)
            src = self.get(base) if base else None
            doc = PoseDoc(name=name, angles=dict(self.full_angles_deg(base)) if src else {},
                          gains=copy.deepcopy(src.gains) if src else {}, base=base,
                          pose_gain=src.pose_gain if src else 1.0)
            self._edit(name, doc, before=None)
            self.current = name
            return self.state()

    def duplicate(self, name: str, new_name: str) -> dict[str, Any]:
        with self.lock:
            self._check_name(new_name)
            doc = copy.deepcopy(self.get(name))
            doc.name, doc.source, doc.renamed_from = new_name, "", None
            self._edit(new_name, doc, before=None)
            self.current = new_name
            return self.state()

    def rename(self, name: str, new_name: str) -> dict[str, Any]:
        with self.lock:
            self._check_name(new_name)
            doc = self.get(name)
            if self.origin(name) == "shipped":
                raise StudioError(f"{name} is a shipped pose: duplicate it to make your own")
            moved = copy.deepcopy(doc)
            moved.name, moved.renamed_from = new_name, (doc.renamed_from or name) if doc.source else None
            self._edit(name, None)
            self._edit(new_name, moved, before=None)
            self.current = new_name
            return self.state()

    def delete(self, name: str) -> dict[str, Any]:
        with self.lock:
            doc = self.get(name)
            origin = self.origin(name)
            if origin == "shipped":
                raise StudioError(f"{name} is a shipped pose; it cannot be deleted (save a pose of that name "
                                  "to override it in your project)")
            if origin == "project":
                path = Path(doc.source.rsplit(":", 1)[0])
                yamlsave.delete_pose(path, name)
            self._edit(name, None)
            if self.current == name:
                self.current = "Stand" if "Stand" in self.docs else next(iter(self.docs), None)
            return self.state()

    def _check_name(self, name: str) -> None:
        """A new pose's name: ASCII letters, digits and _, starting with a letter, 1..MAX_NAME_CHARS long and not a
        pose key (the limits a `pose` event's name has: gambol.sim.poses.pose_from_event)."""
        if not isinstance(name, str) or not NAME_RE.fullmatch(name):
            raise StudioError(f"pose name {_short(name)}: letters, digits and _ only, starting with a letter")
        if len(name) > MAX_NAME_CHARS:
            raise StudioError(f"pose name {_short(name)}: at most {MAX_NAME_CHARS} characters")
        if name in POSE_KEYS:
            raise StudioError(f"pose name {name!r} is a pose key ({', '.join(sorted(POSE_KEYS))}): choose another")
        if name in self.docs:
            raise StudioError(f"a pose named {name!r} exists already")

    def _mutate(self) -> PoseDoc:
        doc = self.get()
        return copy.deepcopy(doc)

    def set_joint(self, joint: str, degrees: float) -> dict[str, Any]:
        with self.lock:
            if joint not in self.lo_deg:
                raise StudioError(f"unknown joint {_short(joint)}")
            degrees = _degrees(joint, degrees)
            doc = self._mutate()
            doc.angles = {**self.full_angles_deg(), **doc.angles}
            doc.angles[joint] = round(min(max(float(degrees), self.lo_deg[joint]), self.hi_deg[joint]), 3)
            self._edit(doc.name, doc)
            return self.state()

    def set_joints(self, angles: dict[str, float]) -> dict[str, Any]:
        with self.lock:
            if not isinstance(angles, dict):
                raise StudioError(f"angles must map joint -> degrees, got {type(angles).__name__}")
            checked = {}
            for j, v in angles.items():   # all checked before any is set: a bad one changes nothing
                if j not in self.lo_deg:
                    raise StudioError(f"unknown joint {_short(j)}")
                checked[j] = _degrees(j, v)
            doc = self._mutate()
            doc.angles = {**self.full_angles_deg(), **doc.angles}
            for j, v in checked.items():
                doc.angles[j] = round(min(max(v, self.lo_deg[j]), self.hi_deg[j]), 3)
            self._edit(doc.name, doc)
            return self.state()

    def set_gain(self, joint: str, ks: float | None, kd: float | None) -> dict[str, Any]:
        with self.lock:
            if joint not in self.lo_deg:
                raise StudioError(f"unknown joint {_short(joint)}")
            doc = self._mutate()
            g: dict[str, float] = {}
            for k, v in (("ks", ks), ("kd", kd)):
                v = _optional_number(f"{joint} {k}", v)
                if v is None:
                    continue
                if v < 0:
                    raise StudioError(f"{joint} {k}: must be a number >= 0, got {v!r}")
                g[k] = v
            if g:
                doc.gains[joint] = g
            else:
                doc.gains.pop(joint, None)
            self._edit(doc.name, doc)
            return self.state()

    def set_setting(self, key: str, value: Any) -> dict[str, Any]:
        with self.lock:
            doc = self._mutate()
            if key == "pose_gain":
                v = _optional_number("pose gain", value)
                if v is None or v < 0 or v > 100:
                    raise StudioError(f"pose gain must be between 0 and 100, got {_short(value)}")
                doc.pose_gain = v
            elif key == "blend":
                doc.blend = _optional_number("blend", value)
                if doc.blend is not None and not 0 <= doc.blend <= 10:
                    raise StudioError(f"blend must be between 0 and 10 s, got {value!r}")
            elif key == "doc":
                if not isinstance(value, str) or len(value) > MAX_DOC_CHARS:
                    raise StudioError(f"doc must be a text of at most {MAX_DOC_CHARS} characters, got {_short(value)}")
                doc.doc = value
            else:
                raise StudioError(f"unknown pose setting {_short(key)}")
            self._edit(doc.name, doc)
            return self.state()

    def mirror(self, direction: str = "left_to_right") -> dict[str, Any]:
        """Copy one side onto the other through the character's mirror map (signs included)."""
        with self.lock:
            src_prefix = "left_" if direction == "left_to_right" else "right_"
            doc = self._mutate()
            full = {**self.full_angles_deg(), **doc.angles}
            for j, deg in list(full.items()):
                if not j.startswith(src_prefix):
                    continue
                target, sign = self.model.mirror.get(j, (j, 1.0))
                if target != j and target in self.lo_deg:
                    full[target] = round(min(max(sign * deg, self.lo_deg[target]), self.hi_deg[target]), 3)
                    if j in doc.gains:
                        doc.gains[target] = dict(doc.gains[j])
            doc.angles = full
            self._edit(doc.name, doc)
            return self.state()

    def undo(self) -> dict[str, Any]:
        with self.lock:
            if not self.undo_stack:
                raise StudioError("nothing to undo (of this page's edits)")
            name, before, after = self.undo_stack[-1]
            doc = self._take_back("undo", name, after, before)   # refused: nothing changes, the step stays
            self.undo_stack.pop()
            self.redo_stack.append((name, before, after))
            self._apply(name, doc)
            return self.state()

    def redo(self) -> dict[str, Any]:
        with self.lock:
            if not self.redo_stack:
                raise StudioError("nothing to redo (of this page's edits)")
            name, before, after = self.redo_stack[-1]
            doc = self._take_back("redo", name, before, after)
            self.redo_stack.pop()
            self.undo_stack.append((name, before, after))
            self._apply(name, doc)
            return self.state()

    def _apply(self, name: str, doc: PoseDoc | None) -> None:
        if doc is None:
            self.docs.pop(name, None)
            if self.current == name:
                self.current = "Stand" if "Stand" in self.docs else next(iter(self.docs), None)
        else:
            self.docs[name] = copy.deepcopy(doc)
            self.current = name
        self._changed(name, "edited")
        self.version += 1
        self._write_journal()

    # ---- IK and balance --------------------------------------------------------------------------------
    def _place(self, angles_deg: dict[str, float]) -> None:
        from gambol.sim.posetool import place_static

        place_static(self.preview, {j: math.radians(v) for j, v in angles_deg.items()})

    def effector_position(self, effector: str) -> list[float]:
        """Where the effector is with the character placed flat-footed in the current pose (the IK frame)."""
        with self.lock:
            self._place(self.full_angles_deg())
            site, _chain = self.model.effector(effector)
            return [float(v) for v in self.preview.site_position(site)] if self.model.site_id(site) >= 0 else \
                [float(v) for v in self.preview.data.xpos[self.model.body_id(site)]]

    def ik(self, effector: str, target: list[float]) -> dict[str, Any]:
        """Move the effector's chain so it reaches ``target`` (the IK frame); the rest of the pose stays."""
        with self.lock:
            if effector not in EFFECTORS:
                raise StudioError(f"unknown effector {effector!r} (effectors: {', '.join(EFFECTORS)})")
            t = [float(v) for v in target]
            if len(t) != 3 or not all(math.isfinite(v) and abs(v) <= MAX_IK_M for v in t):
                raise StudioError(f"IK target must be three numbers (x, y, z metres, each within +-{MAX_IK_M:g}), "
                                  f"got {_short(target, 80)}")
            full = self.full_angles_deg()
            self._place(full)
            site, chain = self.model.effector(effector)
            res = ik_solve(self.model.model, self.preview.data.qpos.copy(), site, t, chain,
                           ranges=self.model.ranges())
            doc = self._mutate()
            doc.angles = {**full, **doc.angles}
            for j, q in res.angles.items():
                doc.angles[j] = round(math.degrees(q), 3)
            self._edit(doc.name, doc)
            out = self.state()
            out["ik"] = {"error_m": float(res.error), "reached": bool(res.reached), "chain": list(chain)}
            return out

    def balance(self, name: str | None = None) -> dict[str, Any]:
        """`gambol pose check` of the current (unsaved) pose, or of ``name``: COM margin over the feet placed flat."""
        from gambol.sim.posetool import static_balance

        with self.lock:
            angles = {j: math.radians(v) for j, v in self.full_angles_deg(name).items()}
            r = static_balance(angles, world=self.preview)  # type: ignore[arg-type]
            return {"margin_cm": None if math.isnan(r["margin"]) else round(100 * r["margin"], 2),
                    "support_points": r["support_points"], "com": r["com"], "support": r["support"]}

    def thumbnails(self, names: list[str]) -> dict[str, list[list[float]]]:
        """A side-view stick figure per pose (forward, up; metres): the sequence graph's state thumbnails."""
        import mujoco

        if len(names) > MAX_THUMBS:
            raise StudioError(f"{len(names)} poses asked for: at most {MAX_THUMBS} per request (ask again for the "
                              "rest)")
        out: dict[str, list[list[float]]] = {}
        with self.lock:
            m, d = self.model.model, self.preview.data
            bodies = [self.model.body_id(b) for b in self.model.character_bodies]
            for name in dict.fromkeys(names):
                if name not in self.docs:
                    continue
                self._place(self.full_angles_deg(name))
                mujoco.mj_kinematics(m, d)
                root = d.xpos[self.model.root_id]
                segs = []
                for b in bodies:
                    p = int(m.body_parentid[b])
                    if p in bodies:
                        segs.append([round(float(d.xpos[p][0] - root[0]), 3), round(float(d.xpos[p][2]), 3),
                                     round(float(d.xpos[b][0] - root[0]), 3), round(float(d.xpos[b][2]), 3)])
                out[name] = segs
        return out

    # ---- saving --------------------------------------------------------------------------------------
    def save(self, name: str | None = None) -> dict[str, Any]:
        """Write the pose into its project file (a shipped pose: into the project's studio.yaml, overriding
        it by name), then reload the library as every tool does; an error names file:line and nothing is lost."""
        with self.lock:
            doc = self.get(name)
            path = self.default_file()
            if self.origin(doc.name) == "project" or (doc.renamed_from and doc.source):
                path = Path(doc.source.rsplit(":", 1)[0])
            joints = self._listed_joints(doc)
            yamlsave.save_pose(path, doc.name, joints, pose_gain=doc.pose_gain, blend=doc.blend,
                               doc=doc.doc or None, base=doc.base if doc.base in self.docs else None,
                               rename_from=doc.renamed_from)
            doc.dirty = False
            doc.renamed_from = None
            self._changed(doc.name, "saved")
            self.reload()
            if self.load_errors:
                self.docs[doc.name].dirty = True
                raise StudioError("saved, but the library does not load: " + "; ".join(self.load_errors))
            self._write_journal()
            self.version += 1
            out = self.state()
            out["saved"] = str(path)
            return out

    def _listed_joints(self, doc: PoseDoc) -> dict[str, dict[str, float]]:
        """The joints the file lists: all of them, or with a base only those that differ from it."""
        ref: dict[str, float] = {}
        if doc.base and doc.base in self.docs and doc.base != doc.name:
            ref = self.full_angles_deg(doc.base)
        out: dict[str, dict[str, float]] = {}
        for j in self.joint_names:
            if j not in doc.angles:
                continue
            g = doc.gains.get(j, {})
            base_g = self.docs[doc.base].gains.get(j, {}) if ref else {}
            if ref and j in ref and abs(ref[j] - doc.angles[j]) < 0.005 and g == base_g:
                continue
            out[j] = {"angle": doc.angles[j], **g}
        if not out and doc.angles:  # a pose must set a joint
            j = next(iter(doc.angles))
            out[j] = {"angle": doc.angles[j]}
        return out

    # ---- journal -------------------------------------------------------------------------------------
    def _write_journal(self) -> None:
        dirty = [d.as_json() | {"renamed_from": d.renamed_from} for d in self.docs.values() if d.dirty]
        deleted = [n for n in self.shipped_names | {d.name for d in self.docs.values()} if n not in self.docs]
        body = {"character": self.cname, "current": self.current, "dirty": dirty, "deleted": sorted(deleted)}
        yamlsave.write_atomic(self.journal_path, json.dumps(body, indent=1))

    def _restore_journal(self) -> int:
        """Unsaved poses of the last session (crash, closed window) back as they were; returns how many."""
        p = self.journal_path
        if not p.is_file():
            return 0
        try:
            body = json.loads(p.read_text())
            n = 0
            for d in body.get("dirty", []):
                doc = PoseDoc.from_json(d)
                bad = sorted(j for j, v in doc.angles.items() if not math.isfinite(v))
                if bad:
                    raise ValueError(f"pose {_short(doc.name)}: {', '.join(bad)} not a finite angle")
                doc.renamed_from = d.get("renamed_from")
                doc.dirty = True
                self.docs[doc.name] = doc
                n += 1
            if body.get("current") in self.docs:
                self.current = body["current"]
            return n
        except (ValueError, KeyError, TypeError) as exc:
            self.load_errors.append(f"{p}: the autosave journal is unreadable ({exc}); it was set aside")
            p.rename(p.with_suffix(".bad"))
            return 0
