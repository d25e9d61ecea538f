"""Saving poses and sequences into YAML files a person also edits: comments, key order and layout kept.

ruamel.yaml's round-trip mode reads a file into maps that remember their comments and order; we change only
the values that were edited (a joint's angle, a gain) and add what is new at the end, so a diff of the file
shows the edit and nothing else. A file that does not exist yet is created with a header comment.
"""

from __future__ import annotations

import io
import math
import os
from pathlib import Path
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap

HEADER = "# Written by gambol studio (docs/studio.md); comments and order you add are kept.\n"


def _yaml() -> YAML:
    y = YAML()  # round trip
    y.preserve_quotes = True
    y.width = 120
    y.indent(mapping=2, sequence=4, offset=2)
    return y


def load_roundtrip(path: Path) -> CommentedMap:
    if not path.is_file() or not path.read_text().strip():
        return CommentedMap()
    data = _yaml().load(path.read_text())
    return data if isinstance(data, CommentedMap) else CommentedMap()


def dump_text(data: Any) -> str:
    buf = io.StringIO()
    _yaml().dump(data, buf)
    return buf.getvalue()


def write_atomic(path: Path, text: str) -> None:
    """Write via a temporary file and rename: a crash mid-save never leaves a truncated pose file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _num(v: float) -> float | int:
    r = round(float(v), 2)
    return int(r) if r == int(r) and abs(r) < 1e9 else r


def pose_entry_update(entry: CommentedMap, joints: dict[str, dict[str, float]], *, pose_gain: float | None,
                      blend: float | None, doc: str | None, base: str | None) -> None:
    """Update one pose entry in place. ``joints``: joint -> {angle (deg), ks?, kd?}: what the entry lists."""
    if doc is not None and (doc or "doc" in entry):
        entry["doc"] = doc
    if base is not None and "base" not in entry and "mirror_of" not in entry:
        entry.insert(1 if "doc" in entry else 0, "base", base)
    if pose_gain is not None and (pose_gain != 1.0 or "pose_gain" in entry):
        entry["pose_gain"] = _num(pose_gain)
    if blend is not None:
        entry["blend"] = _num(blend)
    old = entry.get("joints")
    if not isinstance(old, CommentedMap):
        old = CommentedMap()
        entry["joints"] = old
    for j in list(old):
        if j not in joints:
            del old[j]
    for j, v in joints.items():
        gains = {k: v[k] for k in ("ks", "kd") if k in v and v[k] is not None and not math.isnan(v[k])}
        cur = old.get(j)
        if isinstance(cur, dict) or gains:
            m = cur if isinstance(cur, CommentedMap) else CommentedMap()
            m["angle"] = _num(v["angle"])
            for k in ("ks", "kd"):
                if k in gains:
                    m[k] = _num(gains[k])
                elif k in m:
                    del m[k]
            if len(m) == 1:          # only the angle is left: the plain form
                old[j] = m["angle"]
            else:
                m.fa.set_flow_style()
                old[j] = m
        else:
            old[j] = _num(v["angle"])


def save_pose(path: Path, name: str, joints: dict[str, dict[str, float]], *, pose_gain: float | None = None,
              blend: float | None = None, doc: str | None = None, base: str | None = None,
              rename_from: str | None = None) -> str:
    """Put pose ``name`` into the library file ``path`` (created if missing); returns the text written."""
    data = load_roundtrip(path)
    if "joints" in data and not isinstance(data.get("joints"), type(None)) and "name" in data:
        raise ValueError(f"{path}: a one-pose file; the studio saves into library files")
    if rename_from and rename_from in data and rename_from != name:
        keys = list(data.keys())
        pos = keys.index(rename_from)
        entry = data.pop(rename_from)
        data.insert(pos, name, entry)
    entry = data.get(name)
    if not isinstance(entry, CommentedMap):
        entry = CommentedMap()
        data[name] = entry
    pose_entry_update(entry, joints, pose_gain=pose_gain, blend=blend, doc=doc, base=base)
    text = dump_text(data)
    if not path.is_file():
        text = HEADER + text
    write_atomic(path, text)
    return text


def delete_pose(path: Path, name: str) -> None:
    data = load_roundtrip(path)
    if name in data:
        del data[name]
        write_atomic(path, dump_text(data) if len(data) else HEADER)


def save_sequence_file(path: Path, doc: dict[str, Any]) -> str:
    """Write a sequence file from the editor's form of it, keeping the comments of an existing file where the
    same keys survive (states and transitions are rewritten from the graph)."""
    data = load_roundtrip(path)
    _merge(data, doc)
    text = dump_text(data)
    if not path.is_file():
        text = HEADER + text
    write_atomic(path, text)
    return text


def _merge(dst: CommentedMap, src: dict[str, Any]) -> None:
    """dst becomes equal to src; maps present in both are merged recursively (their comments survive)."""
    for k in list(dst):
        if k not in src:
            del dst[k]
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), CommentedMap):
            _merge(dst[k], v)
        elif isinstance(v, dict):
            m = CommentedMap()
            _merge(m, v)
            dst[k] = m
        elif dst.get(k) != v:
            dst[k] = v
