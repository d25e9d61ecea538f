"""Run one Python node as a process: ``python -m gambol.runner MODULE[:CLASS] [--config F] [--describe]``."""

from __future__ import annotations

import argparse
import functools
import importlib
import inspect
import json
import logging
import os
import sys
from typing import Any

from gambol.node import Node, die_with_parent
from gambol.params import ParamError


def resolve_module(name: str) -> str:
    """Short node names (``sim``) mean ``gambol.nodes.sim``; a short name that is no shipped node is a module of
    that name (a user's ``my_node.py``, found next to the launch file or in the project's ``nodes/``)."""
    module = name.split(":")[0]
    if "." in module:
        return module
    return f"gambol.nodes.{module}" if module in shipped_nodes() or not module else module


@functools.lru_cache(maxsize=1)
def shipped_nodes() -> list[str]:
    """The names of the shipped nodes (the modules of gambol.nodes), without importing them."""
    import pkgutil

    import gambol.nodes

    return sorted(m.name for m in pkgutil.iter_modules(gambol.nodes.__path__) if not m.name.startswith("_"))


def load_node_class(spec: str) -> type[Node]:
    """``pkg.module`` (its ``NODE`` attribute or only Node subclass) or ``pkg.module:Class``."""
    module_name = resolve_module(spec)
    cls_name = spec.split(":")[1] if ":" in spec else None
    module = importlib.import_module(module_name)
    found = [c for _, c in inspect.getmembers(module, inspect.isclass)
             if issubclass(c, Node) and c is not Node and c.__module__ == module.__name__]
    where = getattr(module, "__file__", None) or module_name
    if cls_name:
        if not hasattr(module, cls_name):
            from gambol.suggest import did_you_mean

            names = [c.__name__ for c in found]
            raise ImportError(f"{where}: no class '{cls_name}'{did_you_mean(cls_name, names)} (its Node classes: "
                              f"{', '.join(names) or 'none'})")
        cls = getattr(module, cls_name)
    elif hasattr(module, "NODE"):
        cls = module.NODE
    else:
        if len(found) != 1:
            names = ", ".join(c.__name__ for c in found)
            raise ImportError(f"{where}: defines no Node subclass (class MyNode(gambol.node.Node)) nor NODE = ..."
                              if not found else
                              f"{where}: defines {len(found)} Node subclasses ({names}): set NODE = one of them, "
                              f"or name it in the launch file ({module_name}:{found[0].__name__})")
        cls = found[0]
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        what = f"class {cls.__name__}" if isinstance(cls, type) else f"{type(cls).__name__} {cls!r:.60}"
        name = cls_name or "NODE"
        raise ImportError(f"{where}: {name} is {what}, not a gambol Node class (class MyNode(gambol.node.Node), or "
                          "gambol.control.controller_node(MyController))")
    return cls


def setup_logging(node_id: str) -> None:
    level = os.environ.get("GAMBOL_LOG", "INFO").upper()
    logging.basicConfig(stream=sys.stderr, level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="gambol-node")
    ap.add_argument("node", help="module[:Class], e.g. sim or gambol.nodes.sim")
    ap.add_argument("--config", default=os.environ.get("GAMBOL_NODE_CONFIG"))
    ap.add_argument("--describe", action="store_true")
    args = ap.parse_args(argv)
    if not args.describe:
        die_with_parent()  # before the imports of the node's module (mujoco ...): no phase outlives the graph
    cls = load_node_class(args.node)
    if args.describe:
        print(json.dumps(cls.describe()))
        return 0
    if not args.config:
        print("gambol-node: no config (set GAMBOL_NODE_CONFIG or pass --config)", file=sys.stderr)
        return 2
    with open(args.config) as fh:
        config: dict[str, Any] = json.load(fh)
    setup_logging(config.get("id", "node"))
    try:
        node = cls(config)
    except ParamError as exc:
        logging.getLogger(config.get("id", "node")).error("bad params: %s", exc)
        return 2
    prof_dir = os.environ.get("GAMBOL_PROFILE_DIR")
    if prof_dir:  # profile this node's whole run: python -m pstats DIR/ID.prof
        import cProfile

        prof = cProfile.Profile()
        try:
            return prof.runcall(node.run)
        finally:
            os.makedirs(prof_dir, exist_ok=True)
            prof.dump_stats(os.path.join(prof_dir, f"{config.get('id', 'node')}.prof"))
    return node.run()


if __name__ == "__main__":
    sys.exit(main())
