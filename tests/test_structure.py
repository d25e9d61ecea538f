"""The code's shape (issue 12): nodes are shims, and no module reaches into another package's private names.

- every nodes/*.py only wires a controller or device to the runtime: at most 80 lines, no `import mujoco`,
  no reading of another node's files (graph.json, *.config.json);
- across the whole package: no `obj._name` (obj not self / cls / super()) for a private name that is only
  defined in another package, and no `from x import _name` from another package.

A private name is "defined" in a package where a file of it defines it: `def _name`, `class _name`, a
module-level `_name = ...` or an attribute assignment `x._name = ...`. The package of a file is its folder.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
NODES = ROOT / "nodes"
# the folders that install as the gambol namespace (setup.py)
SOURCE_DIRS = ("gambol", "nodes", "messages", "launch", "controllers", "bench")
MAX_NODE_LINES = 80
OTHER_NODES_FILES = ("graph.json", "config.json")

# Private names of the standard library and of MuJoCo that have no public equivalent, by (object, name).
FOREIGN_OK = {
    ("os", "_exit"),                      # exit without running atexit handlers (the chaos node's crash)
    ("sys", "_current_frames"),           # documented in sys: where a hung script's thread is (the script host)
    ("argparse", "_SubParsersAction"),    # the type of add_subparsers()' result, for annotations
    ("model", "_address"), ("data", "_address"),   # MjModel/MjData C pointers (the C state packer)
}
# Cross-package private access allowed by exception: none (a new one fails the test).
KNOWN: set[tuple[str, str]] = set()


def _files(root: Path) -> list[Path]:
    out: list[Path] = []
    for d in SOURCE_DIRS:
        out += sorted(p for p in (root / d).rglob("*.py") if "build" not in p.parts)
    return out


def _package(path: Path, root: Path) -> str:
    return str(path.parent.relative_to(root))


def _module_package(module: str, importer: Path, level: int, root: Path) -> str:
    """The folder of the module `from MODULE import ...` names (relative imports: the importer's)."""
    if level:
        return _package(importer, root)
    parts = module.split(".")
    if parts[0] == "gambol" and len(parts) > 1 and parts[1] in ("nodes", "messages", "launch", "controllers"):
        parts = parts[1:]
    p = root.joinpath(*parts)
    if p.is_dir():
        return str(p.relative_to(root))
    return str(p.parent.relative_to(root)) if p.with_suffix(".py").exists() else module


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _definitions(trees: dict[Path, ast.AST], root: Path) -> dict[str, set[str]]:
    where: dict[str, set[str]] = defaultdict(set)
    for path, tree in trees.items():
        pkg = _package(path, root)
        for n in ast.walk(tree):
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) and _private(n.name):
                where[n.name].add(pkg)
            elif isinstance(n, ast.Assign | ast.AnnAssign | ast.AugAssign):
                targets = n.targets if isinstance(n, ast.Assign) else [n.target]
                for t in targets:
                    for e in ast.walk(t):
                        if isinstance(e, ast.Attribute) and _private(e.attr):
                            where[e.attr].add(pkg)
                        elif isinstance(e, ast.Name) and _private(e.id):
                            where[e.id].add(pkg)
            elif isinstance(n, ast.arg) and _private(n.arg):
                where[n.arg].add(pkg)
    return where


def private_access_violations(root: Path = ROOT) -> list[str]:
    trees = {p: ast.parse(p.read_text(), str(p)) for p in _files(root)}
    defined = _definitions(trees, root)
    bad: list[str] = []
    for path, tree in trees.items():
        rel, pkg = str(path.relative_to(root)), _package(path, root)
        for n in ast.walk(tree):
            if isinstance(n, ast.Attribute) and _private(n.attr):
                v = n.value
                if isinstance(v, ast.Name) and v.id in ("self", "cls"):
                    continue
                if isinstance(v, ast.Call) and isinstance(v.func, ast.Name) and v.func.id == "super":
                    continue
                obj = v.id if isinstance(v, ast.Name) else v.attr if isinstance(v, ast.Attribute) else ""
                if (obj, n.attr) in FOREIGN_OK or (rel, n.attr) in KNOWN:
                    continue
                if pkg not in defined.get(n.attr, set()):
                    bad.append(f"{rel}:{n.lineno}: {ast.unparse(n)} (defined in {sorted(defined.get(n.attr, []))})")
            elif isinstance(n, ast.ImportFrom):
                src = _module_package(n.module or "", path, n.level, root)
                for a in n.names:
                    if _private(a.name) and src != pkg and (rel, a.name) not in KNOWN:
                        bad.append(f"{rel}:{n.lineno}: from {n.module} import {a.name}")
    return bad


def test_no_module_reaches_into_another_packages_private_names() -> None:
    bad = private_access_violations()
    assert not bad, "private names used across packages:\n" + "\n".join(bad)


def test_the_scan_finds_what_it_must(tmp_path: Path) -> None:
    # the rule on a made-up tree: the same accesses are fine inside the package and refused from another one
    (tmp_path / "gambol" / "sim").mkdir(parents=True)
    (tmp_path / "gambol" / "reactive").mkdir()
    (tmp_path / "gambol" / "sim" / "w.py").write_text(
        "_TABLE = {}\n\nclass W:\n    def __init__(self):\n        self._secret = 1\n")
    (tmp_path / "gambol" / "sim" / "near.py").write_text(
        "from gambol.sim.w import _TABLE\n\ndef f(w):\n    return w._secret, _TABLE\n")
    (tmp_path / "gambol" / "reactive" / "far.py").write_text(
        "from gambol.sim.w import _TABLE\n\ndef f(w):\n    return w._secret, _TABLE, super()._x, self._y\n")
    bad = private_access_violations(tmp_path)
    assert sorted(b.split(":")[0] + ":" + b.split(":")[1] for b in bad) == ["gambol/reactive/far.py:1",
                                                                             "gambol/reactive/far.py:4"], bad
    assert any("w._secret" in b for b in bad) and any("import _TABLE" in b for b in bad)


NODE_FILES = [p for p in sorted(NODES.glob("*.py")) if p.name != "__init__.py"]


@pytest.mark.parametrize("path", NODE_FILES, ids=lambda p: p.name)
def test_node_files_are_shims(path: Path) -> None:
    text = path.read_text()
    lines = text.count("\n")
    assert lines <= MAX_NODE_LINES, f"{path.name}: {lines} lines (a node only wires a controller or device)"
    tree = ast.parse(text)
    for n in ast.walk(tree):
        if isinstance(n, ast.Import):
            assert not any(a.name.split(".")[0] == "mujoco" for a in n.names), f"{path.name}:{n.lineno}: import mujoco"
        elif isinstance(n, ast.ImportFrom):
            assert (n.module or "").split(".")[0] != "mujoco", f"{path.name}:{n.lineno}: from mujoco import"
        elif isinstance(n, ast.Constant) and isinstance(n.value, str):
            for name in OTHER_NODES_FILES:
                assert name not in n.value, f"{path.name}:{n.lineno}: reads another node's file ({n.value!r})"
