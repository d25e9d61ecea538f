"""The sequence editor's model: a sequence file as a graph of states and labelled transitions, checked by the
sequencer's own loader (file:line errors), saved back keeping comments (docs/studio.md).

The editor works on the file's own form (plain dicts: states, their pose, blend, gains, transitions with one
trigger each), so what it writes is what a person would; the drawn edges also show the transitions a mirrored
state inherits (`mirror_of`), marked as such, because the sequencer runs them.
"""

from __future__ import annotations

import contextlib
import json
import math
from pathlib import Path
from typing import Any

import yaml

from gambol.project import find_in, names_in, sequence_dir
from gambol.sequence.loader import SEQUENCES_DIR, TRIGGERS, find_sequence_file, load_book
from gambol.yamlio import YamlError
from gambol.yamlio import loads as load_yaml_text

from . import yamlsave


def plain(x: Any) -> Any:
    """ruamel / LineDict structures as plain dicts and lists (JSON for the page)."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [plain(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def sequence_files(project: Path) -> list[dict[str, str]]:
    """The sequence files the studio offers: the project's, then the shipped ones not overridden."""
    mine = names_in(sequence_dir(project))
    shipped = sorted(p.stem for p in SEQUENCES_DIR.glob("*.yaml"))
    return [{"name": n, "origin": "project"} for n in mine] + \
           [{"name": n, "origin": "shipped"} for n in shipped if n not in mine]


def _dict(x: Any) -> dict[str, Any]:
    return x if isinstance(x, dict) else {}


def _list(x: Any) -> list[Any]:
    return x if isinstance(x, list) else []


def label(t: dict[str, Any]) -> str:
    """What a transition's edge says: its event (and the timer guard)."""
    after = t.get("after")
    parts = []
    kind = next((k for k in TRIGGERS if k in t), None)
    if kind == "contact":
        c = _dict(t["contact"])
        parts.append(f"contact {c.get('a', '?')}/{c.get('b', '?')}"
                     + (f" >= {c['min_force']:g} N" if isinstance(c.get("min_force"), int | float) else ""))
    elif kind is not None:
        parts.append(f"{kind} {t[kind]}")
    if after is not None:
        a = f"{after:g}" if isinstance(after, int | float) else str(after)[:40]
        parts.insert(0, f"after {a} s" if kind else f"timer {a} s")
    if t.get("if"):
        parts.append(f"if {t['if']}")
    return ", ".join(parts) or "?"


def graph(doc: dict[str, Any], book: Any = None) -> dict[str, Any]:
    """{sequences: {name: {start, states: [..], edges: [{from, to, label, kind, index, mirrored}]}}}."""
    out: dict[str, Any] = {}   # a malformed part (the loader's errors say what) is drawn as far as it goes
    for sname, seq in _dict(_dict(doc).get("sequences")).items():
        seq = _dict(seq)
        states = _dict(seq.get("states"))
        edges = []
        for st_name, st in states.items():
            for i, t in enumerate(_list(_dict(st).get("transitions"))):
                if not isinstance(t, dict):
                    continue
                edges.append({"from": st_name, "to": t.get("to") or f"sequence {t.get('sequence')}",
                              "label": label(t), "kind": next((k for k in TRIGGERS if k in t), "timer"),
                              "index": i, "mirrored": False})
        for i, t in enumerate(_list(seq.get("transitions"))):
            if not isinstance(t, dict):
                continue
            edges.append({"from": "*", "to": t.get("to") or f"sequence {t.get('sequence')}", "label": label(t),
                          "kind": next((k for k in TRIGGERS if k in t), "timer"), "index": i, "mirrored": False})
        spec = book.sequences.get(sname) if book is not None else None
        if spec is not None:  # transitions a mirrored state inherits (the sequencer runs them)
            for st_name, st in states.items():
                if _dict(st).get("mirror_of") and not _dict(st).get("transitions") and st_name in spec.states:
                    for t in spec.states[st_name].transitions:
                        edges.append({"from": st_name, "to": t.to or f"sequence {t.sequence}",
                                      "label": _spec_label(t), "kind": t.trigger.kind if t.trigger else "timer",
                                      "index": -1, "mirrored": True})
        out[sname] = {"start": seq.get("start") or next(iter(states), None), "states": list(states), "edges": edges,
                      "doc": seq.get("doc", "")}
    return out


def _spec_label(t: Any) -> str:
    d: dict[str, Any] = {}
    if t.after is not None:
        d["after"] = t.after
    trig = t.trigger
    if trig is not None:
        if trig.kind == "contact" and trig.contact is not None:
            d["contact"] = {"a": trig.contact.a, "b": trig.contact.b, "min_force": trig.contact.min_force}
        else:
            d[trig.kind] = trig.name
    return label(d) + " (mirrored)"


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder.resolve())
        return True
    except ValueError:
        return False


def find_file(name: str, project: Path) -> Path:
    """The sequence file ``name`` names, only ever in the project folder or the shipped library: a bare name
    (`walk2d`, `walk2d.yaml`) in `<project>/sequences/` then the shipped ones; a path (relative to the project, or
    absolute) only when it resolves, links followed, to a .yaml file inside one of the two."""
    p = Path(name)
    shipped_names = ", ".join(sorted(q.stem for q in SEQUENCES_DIR.glob("*.yaml"))) or "none"
    if not name or "\0" in name:
        raise ValueError(f"sequence file {name!r}: no such file")
    if not p.is_absolute() and p.parent == Path("."):
        found = find_in(sequence_dir(project), p) or find_in(SEQUENCES_DIR, p)
        if found is None:
            raise ValueError(f"{name}: no such sequence file (in {sequence_dir(project)}, or shipped: "
                             f"{shipped_names})")
        return found
    resolved = (p if p.is_absolute() else project / p).resolve()
    if not (_inside(resolved, project) or _inside(resolved, SEQUENCES_DIR)):
        raise ValueError(f"{name}: the studio opens sequence files of the project ({project}) or the shipped "
                         f"library only ({shipped_names})")
    if resolved.suffix not in (".yaml", ".yml") or not resolved.is_file():
        raise ValueError(f"{name}: no such sequence file (a .yaml file)")
    return resolved


def open_file(name: str, catalog: Any, project: Path) -> dict[str, Any]:
    """A sequence file for the editor: its form, its graph, and the loader's verdict (file:line errors)."""
    path = find_file(name, project)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:   # a file edited by hand meanwhile: say which, not the codec's words alone
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); fix the file and open it again") \
            from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    result: dict[str, Any] = {"name": Path(path).stem, "path": str(path), "errors": [],
                              "origin": "project" if _inside(path.resolve(), project) else "shipped"}
    try:  # gambol's reader: `on:` stays the word on (YAML 1.1 would make it the key True), errors name the line
        doc = plain(load_yaml_text(text, str(path))) or {}
    except YamlError as exc:
        result.update(doc={}, graph={}, errors=[str(exc)])
        return result
    book = None
    try:
        book = load_book([path], catalog)
    except (YamlError, ValueError) as exc:
        result["errors"] = [str(exc)]
    result.update(doc=doc if isinstance(doc, dict) else {}, graph=graph(doc if isinstance(doc, dict) else {}, book))
    return result


def draft_path(project: Path) -> Path:
    """The sequence being edited and not saved yet (the page's copy, kept at every edit): a reload, a closed tab or
    a restarted studio brings it back."""
    return project / ".gambol-studio" / "sequence-draft.json"


def write_draft(project: Path, draft: dict[str, Any] | None) -> dict[str, Any]:
    """Keep the page's unsaved sequence (None: there is none any more: saved, or another file opened)."""
    p = draft_path(project)
    if draft is None:
        p.unlink(missing_ok=True)
    else:
        yamlsave.write_atomic(p, json.dumps(plain(draft)))
    return {"kept": draft is not None}


def read_draft(project: Path) -> tuple[dict[str, Any] | None, str | None]:
    """(the unsaved sequence of the last page, None) or (None, why it was set aside: unreadable)."""
    p = draft_path(project)
    if not p.is_file():
        return None, None
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        if not isinstance(d, dict) or not isinstance(d.get("doc"), dict) or not isinstance(d.get("name"), str):
            raise ValueError("not a draft of the studio's (doc, name)")
        return d, None
    except (ValueError, OSError) as exc:
        with contextlib.suppress(OSError):
            p.rename(p.with_suffix(".bad"))
        return None, f"{p}: the unsaved sequence kept there is unreadable ({str(exc)[:200]}); it was set aside"


def check(doc: dict[str, Any], catalog: Any, where: str) -> tuple[list[str], Any]:
    """Load ``doc`` as the sequencer would; ([], book) or (["file:line: message"], None)."""
    text = yaml.safe_dump(doc, sort_keys=False)
    try:
        return [], load_book([], catalog, texts={where: text})
    except (YamlError, ValueError) as exc:
        return [str(exc)], None


def save(name: str, doc: dict[str, Any], catalog: Any, project: Path) -> dict[str, Any]:
    """Check, then write ``<project>/sequences/<name>.yaml`` (never a shipped file)."""
    if not isinstance(name, str) or not name or not name.replace("_", "").replace("-", "").isalnum() \
            or not name.isascii() or len(name) > 200:
        raise ValueError(f"sequence file name {str(name)[:60]!r}: letters, digits, - and _ only (at most 200)")
    path = project / "sequences" / f"{name}.yaml"
    errors, _book = check(doc, catalog, str(path))
    if errors:
        raise ValueError(errors[0])
    if not path.is_file():  # a shipped file saved from the editor: start from its text, so its comments stay
        try:
            shipped = find_sequence_file(name)
            if not str(shipped).startswith(str(project)):
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(shipped.read_text())
        except (YamlError, ValueError):
            pass
    yamlsave.save_sequence_file(path, doc)
    return {"path": str(path)}
