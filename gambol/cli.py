"""The ``gambol`` command line: launch graphs, look inside running ones, poses, benchmarks, media."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np


def _cmd_launch(args: argparse.Namespace) -> int:
    from gambol import launchfile, supervisor

    try:
        path = launchfile.find_launch_file(args.file)
        overrides = launchfile.parse_set(args.set or [])
        graph = launchfile.load(path, overrides, lockstep=True if args.lockstep else None)
        launchfile.check_duration(args.duration)
        for option, out in (("--record", args.record), ("--report", args.report)):
            if out:  # refused now, not after the run
                launchfile.check_output_path(out, option)
    except (launchfile.LaunchError, ValueError) as exc:
        print(f"gambol launch: {exc}", file=sys.stderr)
        return 2
    if args.record:
        from gambol.recording import add_recorder

        add_recorder(graph, args.record)
    run_dir = supervisor.make_run_dir(args.run_dir)
    try:
        rc, report = supervisor.run_graph(graph, run_dir, headless=args.headless, duration=args.duration,
                                          quiet=args.quiet)
    except supervisor.RunDirBusy as exc:
        print(f"gambol launch: {exc}", file=sys.stderr)
        return 2
    for what in report.get("missing", []):
        print(f"gambol: missing from this run: {what}", file=sys.stderr)
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(report, indent=1, default=_jsonable))
    summary = {k: report[k] for k in ("sim_time", "wall_time", "steps", "realtime_factor")}
    print(f"gambol: {graph.name} ended: " + ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                                                     for k, v in summary.items()), file=sys.stderr)
    bad = {n: s for n, s in report["nodes"].items() if s["status"] == "failed"}
    if bad:
        print(f"gambol: failed nodes: {bad}", file=sys.stderr)
    return rc


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


# -- introspection of a running graph ------------------------------------------------------------------
def _graph_json(run_dir: str | None) -> dict[str, Any]:
    from gambol.supervisor import default_run_base

    d = Path(run_dir) if run_dir else default_run_base() / "latest"
    p = d / "graph.json"
    if not p.exists():
        raise SystemExit(f"gambol: no running graph found at {d} (start one with 'gambol launch', "
                         "or pass --run-dir)")
    return json.loads(p.read_text())


def _alive(pid: int | None) -> bool:
    if not pid:
        return False
    try:
        os.kill(pid, 0)
        return True
    except OSError:
        return False


def _cmd_node_list(args: argparse.Namespace) -> int:
    g = _graph_json(args.run_dir)
    print(f"{'node':<16} {'pid':>8} {'alive':<6} {'status':<11} {'restarts':>8}  executable")
    for nid, n in g["nodes"].items():
        print(f"{nid:<16} {n['pid'] or '-':>8} {str(_alive(n['pid'])):<6} {n['status']:<11} {n['restarts']:>8}  "
              f"{n['executable']}")
    return 0


def _cmd_topic_list(args: argparse.Namespace) -> int:
    g = _graph_json(args.run_dir)
    for t, info in sorted(g["topics"].items()):
        if t.startswith("_") and not args.all:
            continue
        print(f"{t:<16} publishers: {','.join(info['publishers']) or '-':<28} "
              f"subscribers: {','.join(info['subscribers']) or '-'}")
    return 0


def _subscribe(g: dict[str, Any], topic: str):
    from gambol.bus import Bus

    info = g["topics"].get(topic)
    if not info or not info["endpoints"]:
        raise SystemExit(f"gambol: no node publishes '{topic}' (topics: {', '.join(sorted(g['topics']))})")
    return Bus(f"_cli{os.getpid()}", None, {topic: info["endpoints"]})


def _readable(msg: dict[str, Any], width: int = 8) -> dict[str, Any]:
    out = {}
    for k, v in msg.items():
        if isinstance(v, np.ndarray):
            vals = [round(float(x), 4) for x in v[:width]]
            out[k] = vals + (["…"] if len(v) > width else [])
        else:
            out[k] = v
    return out


def _cmd_topic_echo(args: argparse.Namespace) -> int:
    bus = _subscribe(_graph_json(args.run_dir), args.topic)
    n = 0
    stop = False

    def on_sig(*_: Any) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGINT, on_sig)
    try:
        while not stop and (args.count == 0 or n < args.count):
            for _topic, msg in bus.poll(200):
                print(json.dumps(_readable(msg), default=_jsonable), flush=True)
                n += 1
                if args.count and n >= args.count:
                    break
    finally:
        bus.close()
    return 0


def _cmd_topic_hz(args: argparse.Namespace) -> int:
    bus = _subscribe(_graph_json(args.run_dir), args.topic)
    stamps: list[float] = []
    t_end = time.monotonic() + args.window
    try:
        while time.monotonic() < t_end:
            for _t, _m in bus.poll(100):
                stamps.append(time.monotonic())
    finally:
        st = bus.stats[args.topic]
        bus.close()
    if len(stamps) < 2:
        print(f"{args.topic}: {len(stamps)} message(s) in {args.window:.1f} s")
        return 0
    dt = np.diff(stamps)
    out = {"topic": args.topic, "rate_hz": float(1 / dt.mean()), "jitter_ms": float(dt.std() * 1e3),
           "min_ms": float(dt.min() * 1e3), "max_ms": float(dt.max() * 1e3), "messages": len(stamps),
           "gaps": st.dropped, "superseded": st.superseded}
    print(json.dumps(out))
    return 0


def _cmd_graph(args: argparse.Namespace) -> int:
    g = _graph_json(args.run_dir) if not args.file else None
    if args.file:
        from gambol import launchfile

        try:
            gr = launchfile.load(launchfile.find_launch_file(args.file))
        except launchfile.LaunchError as exc:  # the same file:line words as gambol launch, no traceback
            print(f"gambol graph: {exc}", file=sys.stderr)
            return 2
        edges = [(p.id, t, n.id) for n in gr.nodes for t in n.inputs for p in gr.nodes
                 if t in p.outputs and p.id != n.id]
        names = [n.id for n in gr.nodes]
    else:
        assert g is not None
        names = list(g["nodes"])
        edges = [(p, t, s) for t, info in g["topics"].items() if not t.startswith("_")
                 for p in info["publishers"] for s in info["subscribers"] if p != s]
    if args.format == "mermaid":
        print("graph LR")
        for p, t, s in sorted(set(edges)):
            print(f"  {p} -->|{t}| {s}")
    elif args.format == "dot":
        print("digraph gambol {\n  rankdir=LR;")
        for nme in names:
            print(f'  "{nme}" [shape=box];')
        for p, t, s in sorted(set(edges)):
            print(f'  "{p}" -> "{s}" [label="{t}"];')
        print("}")
    else:
        for p, t, s in sorted(set(edges)):
            print(f"{p:>14} --{t}--> {s}")
    return 0


def _cmd_keys(args: argparse.Namespace) -> int:
    from gambol.keys import make_keys

    d = make_keys(args.dir, args.clients)
    print(f"wrote CURVE keys to {d}: server.key, client.key, allowed/*.pub; name the folder as 'curve: {d}'")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    try:
        mod = importlib.import_module(f"gambol.benches.{args.name}")
    except ModuleNotFoundError:
        from gambol import benches

        names = sorted(p.stem for p in Path(benches.__file__).parent.glob("*.py") if not p.stem.startswith("_"))
        print(f"gambol bench: unknown benchmark '{args.name}' (known: {', '.join(names)})", file=sys.stderr)
        return 2
    result = mod.run(quick=args.quick, progress=not args.json)
    print(json.dumps(result, default=_jsonable, indent=None if args.json else 1))
    return 0


def _mount_optional(sub: argparse._SubParsersAction, name: str, module: str, help_: str) -> None:
    """Sub-commands whose implementation lives in another module (added to the tree as it grows)."""
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError:
        return
    p = sub.add_parser(name, help=help_)
    mod.add_arguments(p)
    p.set_defaults(func=mod.run)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gambol", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("launch", help="start a graph from a launch file and supervise it")
    p.add_argument("file", help="launch file path or the name of a shipped one (stand, walk2d, play, ...)")
    p.add_argument("--headless", action="store_true", help="no windows: skip gui nodes, render offscreen")
    p.add_argument("--lockstep", action="store_true", help="step physics only when every controller answered")
    p.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    p.add_argument("--report", help="write the run report (JSON) here")
    p.add_argument("--record", help="log every topic to this file")
    p.add_argument("--run-dir", help="directory for sockets, configs and graph.json (default: a fresh one)")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="override a param (YAML value)")
    p.add_argument("--quiet", action="store_true", help="print fewer events")
    p.set_defaults(func=_cmd_launch)

    p = sub.add_parser("node", help="nodes of a running graph")
    nsub = p.add_subparsers(dest="ncmd", required=True)
    q = nsub.add_parser("list")
    q.add_argument("--run-dir")
    q.set_defaults(func=_cmd_node_list)

    p = sub.add_parser("topic", help="topics of a running graph")
    tsub = p.add_subparsers(dest="tcmd", required=True)
    q = tsub.add_parser("list")
    q.add_argument("--run-dir")
    q.add_argument("--all", action="store_true", help="include internal topics (_hb, _ack)")
    q.set_defaults(func=_cmd_topic_list)
    q = tsub.add_parser("echo")
    q.add_argument("topic")
    q.add_argument("--run-dir")
    q.add_argument("--count", type=int, default=0, help="stop after N messages")
    q.set_defaults(func=_cmd_topic_echo)
    q = tsub.add_parser("hz")
    q.add_argument("topic")
    q.add_argument("--run-dir")
    q.add_argument("--window", type=float, default=3.0, help="seconds to measure")
    q.set_defaults(func=_cmd_topic_hz)

    p = sub.add_parser("graph", help="a picture of the graph (text, mermaid or dot)")
    p.add_argument("file", nargs="?", help="a launch file (default: the running graph)")
    p.add_argument("--run-dir")
    p.add_argument("--format", choices=("text", "mermaid", "dot"), default="text")
    p.set_defaults(func=_cmd_graph)

    p = sub.add_parser("keys", help="make CURVE keys for a graph across hosts")
    p.add_argument("dir")
    p.add_argument("--clients", type=int, default=0, help="extra client keypairs to make")
    p.set_defaults(func=_cmd_keys)

    p = sub.add_parser("bench", help="benchmarks (JSON)")
    p.add_argument("name", help="bus | sim | push | input | walk")
    p.add_argument("--json", action="store_true", help="print one JSON object only")
    p.add_argument("--quick", action="store_true", help="a shorter run (for smoke tests)")
    p.set_defaults(func=_cmd_bench)

    _mount_optional(sub, "pose", "gambol.sim.posetool", "list joints, show poses, solve IK, snapshot PNG")
    _mount_optional(sub, "replay", "gambol.recording", "re-publish a recorded log")
    _mount_optional(sub, "render", "gambol.media.render", "render a recorded log to mp4")
    _mount_optional(sub, "plot", "gambol.media.plot", "plot a recorded log to PNG")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
