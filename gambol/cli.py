"""The ``gambol`` command line: launch graphs, look inside running ones, poses, benchmarks, media."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from gambol.debug import debugging


def shipped_launch_files() -> dict[str, str]:
    """Name -> the `description:` of every shipped launch file (read as YAML, nothing else loaded)."""
    from importlib import resources

    import yaml

    out = {}
    for p in sorted(resources.files("gambol.launch").iterdir(), key=lambda p: p.name):
        if p.name.endswith(".yaml"):
            try:
                data = yaml.safe_load(p.read_text())
            except yaml.YAMLError:
                data = None
            out[p.name[:-5]] = str((data or {}).get("description") or "").strip() if isinstance(data, dict) else ""
    return out


def _print_launch_list() -> None:
    files = shipped_launch_files()
    width = max(len(n) for n in files)
    print("shipped launch files (run one: gambol launch NAME [--headless] [--lockstep] [--duration S]):")
    for name, desc in files.items():
        print(f"  {name:<{width}}  {desc}")


def _find_launch_file(name: str) -> Path:
    """A path, or a shipped launch file by name; an unknown name gets a 'did you mean'."""
    from gambol import launchfile
    from gambol.project import find_in, launch_dir
    from gambol.suggest import did_you_mean

    p = Path(name)
    if not p.exists() and p.parent == Path(".") and p.suffix in ("", ".yaml") and find_in(launch_dir(), p) is None:
        files = shipped_launch_files()
        if p.stem not in files:
            raise launchfile.LaunchError(f"{name}: no such launch file{did_you_mean(p.stem, files)} "
                                         f"(shipped: {', '.join(files)}; 'gambol launch --list' describes them)")
    return launchfile.find_launch_file(name)


def _cmd_launch(args: argparse.Namespace) -> int:
    if args.list or not args.file:
        _print_launch_list()
        return 0 if args.list else 2
    from gambol import launchfile, supervisor

    try:
        path = _find_launch_file(args.file)
        overrides = launchfile.parse_set(args.set or [])
        graph = launchfile.load(path, overrides, lockstep=True if args.lockstep else None)
        launchfile.check_duration(args.duration)
        for option, out, kind in (("--record", args.record, "log"), ("--report", args.report, "report")):
            if out:  # refused now, not after the run
                launchfile.check_output_path(out, option, kind=kind, inputs=(path,))
        if args.export and args.record:
            _check_exports(args.export, args.record, path)
    except (launchfile.LaunchError, ValueError) as exc:
        if debugging():
            raise
        print(f"gambol launch: {exc}", file=sys.stderr)
        return 2
    if args.export and not args.record:
        print("gambol launch: --export needs --record (the log the files are baked from)", file=sys.stderr)
        return 2
    if args.record:
        from gambol.recording import add_recorder

        add_recorder(graph, args.record, **({"export": list(args.export)} if args.export else {}))
    run_dir = supervisor.make_run_dir(args.run_dir)
    if args.in_process:  # every Python node in this process (gambol/inprocess.py)
        from gambol.inprocess import run_graph
    else:
        run_graph = supervisor.run_graph
    try:
        rc, report = run_graph(graph, run_dir, headless=args.headless, duration=args.duration, quiet=args.quiet)
    except supervisor.RunDirBusy as exc:
        print(f"gambol launch: {exc}", file=sys.stderr)
        return 2
    for what in report.get("missing", []):
        print(f"gambol: missing from this run: {what}", file=sys.stderr)
    if any(n.params.get("export") for n in graph.nodes):
        from gambol.motion.export import bake_recorder_exports

        report["exports"] = bake_recorder_exports(graph)
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(supervisor.report_text(report))  # strict JSON (docs/cli.md)
    summary = {k: report[k] for k in ("sim_time", "wall_time", "steps", "realtime_factor", "sim_per_wall")}
    # realtime_factor: the sim loop's own speed; sim_per_wall: sim_time / wall_time, start-up included
    print(f"gambol: {graph.name} ended: " + ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}"
                                                     for k, v in summary.items()), file=sys.stderr)
    bad = {n: s for n, s in report["nodes"].items() if s["status"] == "failed"}
    if bad:
        print(f"gambol: failed nodes: {bad}", file=sys.stderr)
    for c in report.get("failed_controllers", []):
        print(f"gambol: controller '{c['controller']}' of node '{c['node']}' failed at t={c['t']} "
              "(its error event says why)", file=sys.stderr)
    return rc


def _check_exports(exports: list[str], record: str, launch: Path) -> None:
    """`--export` files, refused before the run rather than after it: a format export cannot write, the log
    itself, the launch file, or the same file twice."""
    from gambol.launchfile import LaunchError
    from gambol.motion.export import FORMATS

    seen: set[Path] = set()
    for out in exports:
        p = Path(out)
        if p.suffix.lower() not in FORMATS:
            raise LaunchError(f"--export {out}: not a format export writes (by the file's ending: "
                              f"{', '.join(FORMATS)})")
        where = p.resolve()
        if where == Path(record).resolve():
            raise LaunchError(f"--export {out}: is the --record log itself; give another path")
        if where == launch.resolve():
            raise LaunchError(f"--export {out}: is the launch file this run reads; give another path")
        if where in seen:
            raise LaunchError(f"--export {out}: named twice")
        seen.add(where)
        if p.is_dir():
            raise LaunchError(f"--export {out}: is a directory, not a file")


def _jsonable(o: Any) -> Any:
    if hasattr(o, "tolist"):  # numpy arrays and scalars (numpy is not imported here: a fast CLI)
        return o.tolist()
    return str(o)


# -- introspection of a running graph: gambol/introspect.py -------------------------------------------
def _cmd_graph(args: argparse.Namespace) -> int:
    from gambol.introspect import load_graph

    g = load_graph(args.run_dir) if not args.file else None
    if args.file:
        from gambol import launchfile

        try:
            gr = launchfile.load(_find_launch_file(args.file))
        except launchfile.LaunchError as exc:  # the same file:line words as gambol launch, no traceback
            if debugging():
                raise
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

    try:
        d = make_keys(args.dir, args.clients, force=args.force)
    except (ValueError, OSError) as exc:
        print(f"gambol keys: {exc}", file=sys.stderr)
        return 2
    print(f"wrote CURVE keys to {d}: server.key, client.key, allowed/*.pub; name the folder as 'curve: {d}'")
    return 0


def bench_names() -> list[str]:
    """The benchmarks `gambol bench NAME` runs: the modules of bench/ with a top-level `run` (the others there,
    e.g. report_tables.py, tick_parts.py, are scripts and building blocks, not benchmarks)."""
    from gambol import benches

    return sorted(p.stem for p in Path(benches.__file__).parent.glob("*.py")
                  if not p.stem.startswith("_") and "\ndef run(" in p.read_text(encoding="utf-8"))


def _cmd_bench(args: argparse.Namespace) -> int:
    names = bench_names()
    if args.name not in names:  # not an import of whatever module the name finds: a helper has no run()
        print(f"gambol bench: unknown benchmark '{args.name}' (known: {', '.join(names)})", file=sys.stderr)
        return 2
    mod = importlib.import_module(f"gambol.benches.{args.name}")
    extra: dict[str, Any] = {"params_file": args.params} if args.params else {}     # push only: balance params
    if args.turned:
        extra["turned"] = True                                   # push only: the held-out directions
    if extra and args.name != "push":
        print("gambol bench: --params and --turned are for `gambol bench push`", file=sys.stderr)
        return 2
    result = mod.run(quick=args.quick, progress=not args.json, **extra)
    print(json.dumps(result, default=_jsonable, indent=None if args.json else 1))
    return 0


def _mount_optional(sub: argparse._SubParsersAction, name: str, module: str, help_: str,
                    only: str | None = None) -> None:
    """Sub-commands whose implementation lives in another module (added to the tree as it grows). With
    `only` (the sub-command being run) the others get a stub parser: their modules import mujoco or
    matplotlib, and `gambol node list` must not wait for them."""
    if only is not None and only != name:
        sub.add_parser(name, help=help_)
        return
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError:
        return
    p = sub.add_parser(name, help=help_)
    mod.add_arguments(p)
    p.set_defaults(func=mod.run)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The whole command tree; `only`: the sub-command about to run (the optional ones stay unimported)."""
    ap = argparse.ArgumentParser(prog="gambol", description=__doc__,
                                 epilog="--debug (anywhere, or GAMBOL_DEBUG=1): show tracebacks of errors")
    ap.add_argument("--debug", action="store_true", help="show the traceback of an error (also GAMBOL_DEBUG=1)")
    ap.add_argument("--project", metavar="DIR", help="an animator's project folder (poses, sequences, launch "
                    "files) layered over the shipped library (also GAMBOL_PROJECT; docs/studio.md)")
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("launch", help="start a graph from a launch file and supervise it")
    p.add_argument("file", nargs="?", help="launch file path or the name of a shipped one (stand, walk2d, play, ...)")
    p.add_argument("--list", action="store_true", help="list the shipped launch files with their descriptions")
    p.add_argument("--headless", action="store_true", help="no windows: skip gui nodes, render offscreen")
    p.add_argument("--lockstep", action="store_true", help="step physics only when every controller answered")
    p.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    p.add_argument("--report", help="write the run report (JSON) here")
    p.add_argument("--record", help="log every topic to this file")
    p.add_argument("--export", nargs="+", metavar="FILE", help="with --record: bake the log into these files when "
                   "the run ends (run.bvh, run.glb, run.rrd; docs/motion.md)")
    p.add_argument("--run-dir", help="directory for sockets, configs and graph.json (default: a fresh one)")
    p.add_argument("--set", action="append", metavar="NODE.PARAM=VALUE", help="override a param (YAML value)")
    p.add_argument("--quiet", action="store_true", help="print fewer events")
    p.add_argument("--in-process", action="store_true",
                   help="run every node in this one process (C++ nodes from their .so twins; docs/cpp.md)")
    p.set_defaults(func=_cmd_launch)

    from gambol import introspect

    introspect.add_arguments(sub.add_parser("node", help="nodes of the live graph"),
                             sub.add_parser("topic", help="topics of the live graph"))

    p = sub.add_parser("graph", help="a picture of the graph (text, mermaid or dot)")
    p.add_argument("file", nargs="?", help="a launch file (default: the running graph)")
    p.add_argument("--run-dir")
    p.add_argument("--format", choices=("text", "mermaid", "dot"), default="text")
    p.set_defaults(func=_cmd_graph)

    p = sub.add_parser("keys", help="make CURVE keys for a graph across hosts")
    p.add_argument("dir")
    p.add_argument("--clients", type=int, default=0, help="extra client keypairs to make (0 to 1000)")
    p.add_argument("--force", action="store_true", help="replace the keys DIR already holds (every host that has "
                   "the old ones is locked out)")
    p.set_defaults(func=_cmd_keys)

    p = sub.add_parser("bench", help="benchmarks (JSON)")
    p.add_argument("name", help="bus | sim | push | getup | input | walk | studio | demos | scale | batch | "
                   "push_roles")
    p.add_argument("--json", action="store_true", help="print one JSON object only")
    p.add_argument("--quick", action="store_true", help="a shorter run (for smoke tests)")
    p.add_argument("--params", help="push: balance params file (e.g. launch/params/stepping.yaml)")
    p.add_argument("--turned", action="store_true",
                   help="push: the held-out directions, the 8 turned by 22.5 deg")
    p.set_defaults(func=_cmd_bench)

    _mount_optional(sub, "studio", "gambol.studio.cli", "the studio: author poses and sequences on the live "
                    "character (docs/studio.md)", only)
    _mount_optional(sub, "pose", "gambol.sim.posetool", "list joints, show poses, solve IK, snapshot PNG", only)
    _mount_optional(sub, "replay", "gambol.recording", "re-publish a recorded log", only)
    _mount_optional(sub, "render", "gambol.media.render", "render a recorded log to mp4", only)
    _mount_optional(sub, "plot", "gambol.media.plot", "plot a recorded log to PNG", only)
    _mount_optional(sub, "export", "gambol.motion.export", "bake a recorded log to BVH, glTF (.glb) or Rerun (.rrd)",
                    only)
    _mount_optional(sub, "mocap", "gambol.motion.mocap", "import a BVH motion-capture clip for a character", only)
    _mount_optional(sub, "batch", "gambol.batch.batchcmd", "many lockstep runs over a grid of params, one table",
                    only)
    _mount_optional(sub, "tune", "gambol.batch.tunecmd", "tune controller params by CMA-ES over batch runs", only)
    return ap


# Errors a user causes (a bad name, file or value): their message says it all, no --debug hint needed.
_USER_ERRORS = (ValueError, KeyError, LookupError, OSError)


def _error_text(exc: BaseException) -> str:
    if isinstance(exc, KeyError) and type(exc) is KeyError:
        return f"unknown key {exc}"
    return str(exc) or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Every failure is one line on stderr (exit 1 or 2); `--debug` anywhere (or GAMBOL_DEBUG=1) shows the
    traceback instead."""
    from gambol.introspect import CliError

    argv = list(sys.argv[1:] if argv is None else argv)
    if "--debug" in argv:
        os.environ["GAMBOL_DEBUG"] = "1"  # also seen by commands that catch their own errors (debugging())
    debug = debugging()
    argv = [a for a in argv if a != "--debug"]
    skip = {i + 1 for i, a in enumerate(argv) if a == "--project"}  # its value is not the sub-command
    first = next((a for i, a in enumerate(argv) if not a.startswith("-") and i not in skip), None)
    help_wanted = first is None or any(a in ("-h", "--help") for a in argv[:1])
    args = build_parser(None if help_wanted else first).parse_args(argv)
    from gambol.project import ENV, check_project, use_project

    raw_project = args.project or os.environ.get(ENV, "").strip()
    if raw_project:   # a mistyped folder would leave the project silently out: refused, naming where it came from
        origin = f"--project {args.project}" if args.project else f"{ENV}={raw_project}"
        try:
            check_project(raw_project, origin, must_exist=args.cmd != "studio")   # the studio makes a new one
        except ValueError as exc:
            if debug:
                raise
            print(f"gambol: {exc}", file=sys.stderr)
            return 2
    if args.project:
        use_project(args.project)
    where = " ".join(x for x in (args.cmd, getattr(args, "ncmd", None) or getattr(args, "tcmd", None)
                                 or getattr(args, "pose_cmd", None)) if x)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"gambol {where}: interrupted", file=sys.stderr)
        return 130
    except CliError as exc:
        if debug:
            raise
        print(f"gambol {where}: {exc}", file=sys.stderr)
        return exc.code
    except Exception as exc:  # noqa: BLE001 - the one place that turns any failure into one line
        if debug:
            raise
        hint = "" if isinstance(exc, _USER_ERRORS) else f" ({type(exc).__name__}; --debug shows the traceback)"
        print(f"gambol {where}: error: {_error_text(exc)}{hint}", file=sys.stderr)
        return 2 if isinstance(exc, _USER_ERRORS) else 1


if __name__ == "__main__":
    sys.exit(main())
