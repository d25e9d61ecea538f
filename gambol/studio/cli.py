"""`gambol studio [--character NAME|PATH] [--scene NAME] [--project DIR] [LAUNCH]` (docs/studio.md).

Starts the graph the studio needs (the sim in realtime plus the studio node; with LAUNCH, that launch file's
nodes plus the studio node), prints the studio's URL (with this run's token) and opens it in a browser, and
supervises the graph until Ctrl-C (or --duration): every process it started is ended on exit, as by
`gambol launch`.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
import webbrowser
from pathlib import Path
from typing import Any

import yaml


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("launch", nargs="?", help="a launch file (path or name) to run under the studio; default: the "
                   "sim alone, standing")
    p.add_argument("--character", default="humanoid", help="character name or path (default humanoid)")
    p.add_argument("--scene", default="flat", help="scene name or MJCF path (default flat)")
    p.add_argument("--project", dest="studio_project", metavar="DIR",
                   help="project folder (same as gambol --project DIR; default: the current directory)")
    p.add_argument("--port", type=int, default=0, help="port of the web page (default: any free one)")
    p.add_argument("--no-browser", action="store_true", help="print the URL, do not open a browser")
    p.add_argument("--duration", type=float, help="stop after this many simulated seconds (tests)")
    p.add_argument("--run-dir", help="directory for sockets and configs (default: a fresh one)")
    p.add_argument("--report", help="write the run report (JSON) here when the studio ends")


def studio_graph_spec(args: argparse.Namespace, project: Path) -> dict[str, Any]:
    """The launch file the studio runs, as a dict."""
    studio = {"id": "studio", "node": "gambol.studio.node",
              "params": {"character": args.character, "scene": args.scene, "project": str(project),
                         "port": int(args.port)}}
    if args.launch:
        from gambol.launchfile import find_launch_file

        path = find_launch_file(args.launch)
        spec = yaml.safe_load(path.read_text()) or {}
        spec.pop("duration", None)
        spec["lockstep"] = False
        nodes = [n for n in spec.get("nodes") or [] if n.get("id") != "studio"]
        for n in nodes:
            if n.get("id") == "sim":
                studio["params"]["scene"] = (n.get("params") or {}).get("scene", args.scene)
                studio["params"]["character"] = (n.get("params") or {}).get("character", args.character)
        studio["params"]["mode"] = "off"   # the launch file's controllers show; the animator turns the preview on
        spec["nodes"] = nodes + [studio]
        spec["name"] = f"studio-{spec.get('name', path.stem)}"
        return spec
    sim = {"id": "sim", "node": "sim", "params": {"scene": args.scene, "character": args.character,
                                                  "initial_pose": "Stand", "seed": 0}}
    if not project_poses_load(args.character, project):
        # a project pose file with a mistake would stop the sim at configure: the sim starts from the shipped
        # library (the studio sends the poses it edits itself) and the studio shows the error with its line
        sim["env"] = {"GAMBOL_PROJECT": ""}
    return {"name": "studio", "description": "gambol studio: the sim in realtime and the studio node",
            "nodes": [sim, studio]}


def project_poses_load(character: str, project: Path) -> bool:
    import os

    from gambol.sim.model import CharacterModel
    from gambol.yamlio import YamlError

    saved = os.environ.get("GAMBOL_PROJECT")
    os.environ["GAMBOL_PROJECT"] = str(project)
    try:
        CharacterModel("flat", character)  # loads the project's poses over the shipped ones, as the sim will
        return True
    except (YamlError, ValueError):
        return False
    finally:
        if saved is None:
            os.environ.pop("GAMBOL_PROJECT", None)
        else:
            os.environ["GAMBOL_PROJECT"] = saved


def studio_overrides(args: argparse.Namespace) -> Any:
    """The studio's own options as overrides of the launch file it writes, so that a bad value is blamed on the
    option (``--port 99999``), not on a line of that temporary file."""
    from gambol.launchfile import Overrides

    ov = Overrides()
    ov.add("studio", "port", int(args.port), f"--port {args.port}")
    if not args.launch:  # with a LAUNCH file its sim's character and scene are the file's
        for node in ("sim", "studio"):
            ov.add(node, "character", args.character, f"--character {args.character}")
            ov.add(node, "scene", args.scene, f"--scene {args.scene}")
    return ov


def run(args: argparse.Namespace) -> int:
    from gambol import launchfile, supervisor
    from gambol.project import project_dir, use_project

    project = Path(args.studio_project).resolve() if args.studio_project else (project_dir() or Path.cwd())
    use_project(project)  # every node of the graph (sim, sequencer, ...) sees the project's poses
    try:
        spec = studio_graph_spec(args, project)
        tmp = Path(tempfile.mkdtemp(prefix="gambol-studio-"))
        lf = tmp / "studio.yaml"
        lf.write_text(yaml.safe_dump(spec, sort_keys=False))
        if not project_poses_load(args.character, project):
            use_project(None)   # checked against the shipped poses, as the sim will start (studio_graph_spec)
        graph = launchfile.load(lf, studio_overrides(args), lockstep=None)
        use_project(project)
        launchfile.check_duration(args.duration)
    except (launchfile.LaunchError, ValueError) as exc:
        print(f"gambol studio: {exc}", file=sys.stderr)
        return 2
    run_dir = supervisor.make_run_dir(args.run_dir)
    url_file = Path(run_dir) / "studio.url"
    done = threading.Event()

    def announce() -> None:
        while not done.is_set():
            if url_file.is_file() and url_file.read_text().strip():
                url = url_file.read_text().strip()
                print(f"gambol studio: open {url}  (project {project}; Ctrl-C ends the studio)", file=sys.stderr,
                      flush=True)
                if not args.no_browser:
                    webbrowser.open(url)
                return
            time.sleep(0.1)

    threading.Thread(target=announce, daemon=True).start()
    try:
        rc, report = supervisor.run_graph(graph, run_dir, headless=True, duration=args.duration, quiet=True)
    except supervisor.RunDirBusy as exc:
        print(f"gambol studio: {exc}", file=sys.stderr)
        return 2
    finally:
        done.set()
    if args.report:
        import json

        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(report, indent=1,
                                                default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o)))
    return rc
