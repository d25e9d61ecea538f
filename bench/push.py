"""Benchmark: the largest 0.2 s torso push the standing humanoid survives, in 8 horizontal directions.

Modes: `off` (no reactive controller: PD on the held Stand pose), `python` (gambol.reactive.balance) and `cpp`
(cpp/build/bin/gambol_balance, when that binary exists). python and off run in the in-process lockstep Harness
(the same command application as the sim node); cpp runs through a real lockstep graph
(`gambol launch launch/balance_cpp.yaml --lockstep --headless`), one launch per trial.

Survived = within `window` s after the push starts, the pelvis never drops below 60 % of the standing height
(the sim's `fall`) and nothing but the feet touches the ground. Survival is not monotonic in the force (a
mid-size push can trigger an awkward step that a bigger one does not), so the search is: scan upward in
`step` N increments until the first failure, then bisect the last interval down to `resolution` N; the
result is the largest force survived with every scanned force below it also survived.

speed (issue 20): per mode, the trials' wall time per simulated second (`wall_per_sim_s`; for cpp the whole
launch, process start included) against bare mj_step of the same scene (`bare_wall_per_sim_s`, a 0.5 s block
after every trial, bench/_baseline.py), and `ratio` = the first / the second.

Run: gambol bench push [--json] [--quick] [--params FILE]   (prints one JSON object; FILE: balance params,
e.g. launch/params/stepping.yaml, for the python and cpp modes)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Any

from gambol.benches._baseline import PhysicsMeter

from gambol.reactive.balance import BalanceController
from gambol.reactive.scenarios import DIRECTIONS, TURNED_DIRECTIONS, push_spec
from gambol.reactive.stateview import StateView
from gambol.sim.harness import Harness
from gambol.sim.world import World

ROOT = Path(__file__).resolve().parents[1]
# where the C++ build puts the balance node (launch/balance_cpp.yaml names the first)
CPP_BINARIES = (ROOT / "cpp" / "build" / "bin" / "gambol_balance", ROOT / "cpp" / "build" / "gambol_balance")
CPP_LAUNCH = ROOT / "launch" / "balance_cpp.yaml"
PUSH_T = 2.0          # s: the push starts after the stance has settled
DURATION = 0.2        # s


def survives(force: float, direction: str, mode: str, window: float = 3.0, seed: int = 0,
             params: dict[str, Any] | None = None, stats: dict[str, Any] | None = None,
             meter: PhysicsMeter | None = None) -> bool:
    """One in-process lockstep trial (mode python or off); ``meter`` times its ticks against bare physics."""
    world = World("flat", seed=seed, pushes=[push_spec(direction, force, t=PUSH_T, duration=DURATION)])
    controllers = []
    ctl = None
    if mode == "python":
        ctl = BalanceController(params or {})
        controllers.append(("balance", ctl))
    harness = Harness(world, controllers)
    character = frozenset(world.character_bodies)
    feet = {"RightFoot", "LeftFoot"}
    low = 0.6 * world.standing_height
    ok = True
    with meter.block(world) if meter is not None else nullcontext():
        while world.time < PUSH_T + window - 1e-9:
            state = harness.tick()
            if world.time < PUSH_T:
                continue
            view = StateView(state)
            if view.pos("Pelvis")[2] < low or (view.bodies_touching_ground(character) - feet):
                ok = False
                break
    if stats is not None and ctl is not None:
        stats["updates"] = stats.get("updates", 0) + ctl.updates
        stats["seconds"] = stats.get("seconds", 0.0) + ctl.update_s_total
    return ok


def largest_survived(trial, step: float, resolution: float, limit: float) -> float:
    """Scan 0, step, 2 step, ... until the first failure, then bisect that interval to `resolution`."""
    good = 0.0
    f = step
    while f <= limit + 1e-9:
        if not trial(f):
            bad = f
            while bad - good > resolution:
                mid = 0.5 * (good + bad)
                if trial(mid):
                    good = mid
                else:
                    bad = mid
            return round(good, 1)
        good = f
        f += step
    return round(good, 1)


_SCENE: list[World] = []


def _bare_scene() -> World:
    """The standing humanoid on flat ground, for the bare-physics baseline of trials run in other processes."""
    if not _SCENE:
        _SCENE.append(World("flat", initial_pose="Stand"))
    return _SCENE[0]


# -- the C++ hook --------------------------------------------------------------------------------------
def cpp_binary() -> Path | None:
    return next((b for b in CPP_BINARIES if b.is_file() and os.access(b, os.X_OK)), None)


def cpp_available() -> bool:
    return cpp_binary() is not None and CPP_LAUNCH.is_file()


def cpp_survives(force: float, direction: str, window: float = 3.0, stats: dict[str, Any] | None = None,
                 meter: PhysicsMeter | None = None, params: dict[str, Any] | None = None) -> bool:
    """One trial through the real graph: launch/balance_cpp.yaml in lockstep with the push set by --set.
    ``meter``: the launch's wall time (process start included) per simulated second against bare physics."""
    push = push_spec(direction, force, t=PUSH_T, duration=DURATION)
    with tempfile.TemporaryDirectory(prefix="gbp", dir="/tmp") as tmp:
        report = Path(tmp) / "report.json"
        cmd = [sys.executable, "-P", "-m", "gambol.cli", "launch", str(CPP_LAUNCH), "--headless", "--lockstep",
               "--quiet", "--duration", str(PUSH_T + window), "--report", str(report), "--run-dir",
               str(Path(tmp) / "run"), "--set", f"sim.pushes={json.dumps([push])}",
               "--set", 'sim.watch=[["skeleton", "world"]]']
        # the balance params (a params file's balance: section) as --set on the C++ node, JSON being YAML
        cmd += [a for k, v in (params or {}).items() for a in ("--set", f"balance.{k}={json.dumps(v)}")]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
        wall = time.perf_counter() - t0
        if not report.exists():
            raise RuntimeError(f"cpp trial: no report (rc {proc.returncode}): {proc.stdout[-2000:]}")
        r = json.loads(report.read_text())
    if meter is not None:
        scene = _bare_scene()
        meter.add(wall, PUSH_T + window, scene.model, scene.data)
    node = next((v for k, v in (r.get("node_reports") or {}).items() if k != "sim"), {})
    if stats is not None and node.get("updates"):
        stats["updates"] = stats.get("updates", 0) + int(node["updates"])
        stats["seconds"] = stats.get("seconds", 0.0) + float(node.get("update_us_mean", 0.0)) * 1e-6 * int(
            node["updates"])
    fell = any(e.get("kind") == "fall" for e in r.get("events", []))
    feet = {"RightFoot", "LeftFoot"}
    touched = any(e.get("kind") == "contact_begin" and {e.get("a"), e.get("b")} & {"world"} and
                  ({e.get("a"), e.get("b")} - {"world"}) - feet for e in r.get("events", []))
    return not fell and not touched


def load_params(path: str | Path) -> dict[str, Any]:
    """The balance params of a params file (`balance: {PARAM: VALUE}`, docs/batch.md; a flat mapping is taken
    as the balance node's own), checked against the controller's declarations: a bad name or value is a
    ValueError naming the file."""
    import yaml

    path = Path(path)
    if not path.exists() and not path.is_absolute() and path.parts[:1] == ("launch",):
        # the shipped params files, as the docs name them (launch/params/stepping.yaml), from any folder: an
        # installed gambol has them in its package (gambol.launch), not in a launch/ folder beside the user
        from importlib import resources

        shipped = resources.files("gambol.launch").joinpath(*path.parts[1:])
        if shipped.is_file():
            path = Path(str(shipped))
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:  # missing, binary or not YAML: name the file
        raise ValueError(f"{path}: cannot read the params file: {exc}") from None
    params = doc.get("balance", doc) if isinstance(doc, dict) else None
    if not isinstance(params, dict):
        raise ValueError(f"{path}: a params file is a mapping `balance: {{PARAM: VALUE}}`")
    try:
        BalanceController(dict(params))
    except Exception as exc:        # a ParamError or a ValueError of configure(): said with the file's name
        raise ValueError(f"{path}: {exc}") from None
    return dict(params)


def run(quick: bool = False, progress: bool = True, modes: tuple[str, ...] | None = None,
        params_file: str | Path | None = None, turned: bool = False) -> dict[str, Any]:
    """``modes``: a subset of off, python, cpp (default: all, cpp when built). ``params_file``: balance params
    for the python and cpp modes (e.g. launch/params/stepping.yaml); default: the controller's defaults.
    ``turned``: the held-out directions (the 8 turned by 22.5 deg) instead of the 8 the params were chosen on."""
    directions = TURNED_DIRECTIONS if turned else DIRECTIONS
    params = load_params(params_file) if params_file else {}
    step, resolution, limit = (50.0, 12.5, 400.0) if quick else (25.0, 5.0, 600.0)
    t0 = time.monotonic()
    out: dict[str, Any] = {"benchmark": "push", "quick": quick, "push_duration_s": DURATION, "body": "Torso",
                           "window_s": 3.0, "search": {"step_N": step, "resolution_N": resolution, "limit_N": limit},
                           "mode": {"off": "in-process lockstep Harness, PD on the held Stand pose",
                                    "python": "in-process lockstep Harness, gambol.reactive.balance",
                                    "cpp": ("real lockstep graph, launch/balance_cpp.yaml" if cpp_available()
                                            else "absent (cpp/build/bin/gambol_balance not built)")},
                           "params": params, "survived_n": {}, "tick_us": {}, "speed": {},
                           "directions": ("held out: the 8 turned by 22.5 deg (deg from +x towards +y)" if turned
                                          else "the 8 of +-x, +-y and the diagonals")}
    available = ["off", "python"] + (["cpp"] if cpp_available() else [])
    for mode in [m for m in available if modes is None or m in modes]:
        stats: dict[str, Any] = {}
        row: dict[str, float] = {}
        meter = PhysicsMeter()  # wall time per simulated second of the trials vs bare mj_step, interleaved
        for name in directions:
            if mode == "cpp":
                def trial(f, name=name, stats=stats, meter=meter):
                    return cpp_survives(f, name, stats=stats, meter=meter, params=params)
            else:
                def trial(f, name=name, mode=mode, stats=stats, meter=meter):
                    return survives(f, name, mode, stats=stats, meter=meter, params=params)
            row[name] = largest_survived(trial, step, resolution, limit)
            if progress:
                print(f"push {mode:6s} {name:5s} {row[name]:6.1f} N  ({time.monotonic() - t0:.0f} s)", file=sys.stderr)
        out["survived_n"][mode] = row
        out["speed"][mode] = meter.report()
        if mode != "off":
            n = stats.get("updates", 0)
            out["tick_us"][mode] = round(1e6 * stats.get("seconds", 0.0) / n, 2) if n else None
    if "cpp" not in out["survived_n"]:
        out["survived_n"]["cpp"] = None
        out["tick_us"]["cpp"] = None
        out["speed"]["cpp"] = None
    out["min_survived_n"] = {m: (min(r.values()) if r else None) for m, r in out["survived_n"].items()}
    out["wall_s"] = round(time.monotonic() - t0, 1)
    return out


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    pfile = sys.argv[sys.argv.index("--params") + 1] if "--params" in sys.argv[:-1] else None
    print(json.dumps(run(quick=quick, progress="--json" not in sys.argv, params_file=pfile,
                         turned="--turned" in sys.argv)))
