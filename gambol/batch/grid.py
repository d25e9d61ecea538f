"""The runs of a batch: the cartesian product of `--grid NODE.PARAM=YAML_LIST` axes (and `sim.seed` 0..N-1),
each run a list of `--set` overrides with a key that names it in the manifest (docs/batch.md).

Push scenarios: the sim takes pushes as a list (`sim.pushes`), which is awkward to sweep. The keys
`push.direction` (one of gambol.reactive.scenarios.DIRECTIONS, or an angle in degrees from +x towards +y),
`push.force` (N), `push.t` (s), `push.duration` (s) and `push.body` are a scenario of the batch, not a node's
params: a run that names any of them gets `sim.pushes` = one push built from them (defaults: +x, 150 N, t 2 s,
0.2 s, Torso), in place of the launch file's pushes.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

from gambol import yamlio

PUSH_KEYS = ("direction", "force", "t", "duration", "body")
PUSH_DEFAULTS: dict[str, Any] = {"direction": "+x", "force": 150.0, "t": 2.0, "duration": 0.2, "body": "Torso"}
# the 8 horizontal directions of `gambol bench push` (gambol/reactive/scenarios.py), as angles: that module
# imports MuJoCo, which a batch's parent process does not need
DIRECTION_DEG = {"+x": 0.0, "+x+y": 45.0, "+y": 90.0, "-x+y": 135.0, "-x": 180.0, "-x-y": 225.0, "-y": 270.0,
                 "+x-y": 315.0}


# the most runs one batch (or one generation of a tune) makes: 100000 runs of a few seconds are days on one
# machine; `gambol batch --max-runs N` raises it (counted before any run is built: a huge grid is refused at once)
MAX_RUNS = 100_000


class GridError(ValueError):
    """A mistake in a --grid/--set/--seeds argument, naming the argument."""


def _non_finite(value: Any) -> float | None:
    """The first NaN or infinity in a YAML value (lists and mappings searched), else None."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, float) and not math.isfinite(v):
            return v
        if isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, dict):
            stack.extend(v.values())
    return None


@dataclass
class Axis:
    key: str                  # NODE.PARAM
    values: list[Any]
    arg: str                  # the argument that gave it (for errors)


@dataclass
class Run:
    index: int
    overrides: dict[str, Any]           # NODE.PARAM -> value, in grid order (the scenario keys unexpanded)
    key: str = ""
    labels: dict[str, Any] = field(default_factory=dict)  # the grid's own values (the table's columns)

    def set_args(self) -> list[str]:
        """The `--set NODE.PARAM=VALUE` arguments of this run, scenario keys expanded."""
        return [f"{k}={json.dumps(v)}" for k, v in expand(self.overrides).items()]


def _split_key(item: str, option: str) -> tuple[str, str]:
    if "=" not in item:
        raise GridError(f"{option} {item!r}: expected NODE.PARAM=VALUE")
    key, raw = item.split("=", 1)
    node, _, param = key.partition(".")
    if not node or not param or not re.fullmatch(r"[A-Za-z0-9_\-]+", node):
        raise GridError(f"{option} {item!r}: expected NODE.PARAM=VALUE (like sim.seed=3)")
    return key, raw


def _yaml(raw: str, where: str) -> Any:
    try:
        return yamlio.plain(yamlio.loads(raw, where))
    except yamlio.YamlError as exc:
        raise GridError(f"{where}: not a YAML value: {exc}") from None


def parse_grid(items: list[str], option: str = "--grid") -> list[Axis]:
    """``option``: the argument the items came from (gambol tune's --holdout takes the same), for errors."""
    axes: list[Axis] = []
    for item in items:
        key, raw = _split_key(item, option)
        values = _yaml(raw, f"{option} {key}")
        if not isinstance(values, list) or not values:
            raise GridError(f"{option} {item!r}: the value is a non-empty YAML list, like [1, 2, 3]")
        bad = _non_finite(values)
        if bad is not None:
            raise GridError(f"{option} {key}: must be a finite number, got {bad}")
        if any(a.key == key for a in axes):
            raise GridError(f"{option} {item!r}: {key} is already a grid axis")
        axes.append(Axis(key, values, item))
    return axes


def parse_sets(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, raw = _split_key(item, "--set")
        out[key] = _yaml(raw, f"--set {key}")
        bad = _non_finite(out[key])
        if bad is not None:
            raise GridError(f"--set {key}: must be a finite number, got {bad}")
    return out


def parse_seeds(text: str | int | None, option: str = "--seeds", limit: int = MAX_RUNS) -> list[int]:
    """`N` (0..N-1), `a..b` (inclusive) or `a,b,c`; more than ``limit`` seeds are refused before any is made."""
    if text is None:
        return []
    s = str(text).strip()
    try:
        if ".." in s:
            lo, hi = (int(x) for x in s.split("..", 1))
            if hi < lo:
                raise ValueError
        elif "," in s:
            seeds = [int(x) for x in s.split(",")]   # an empty element ('1,,2', '3,') is a mistake too
        else:
            n = int(s)
    except ValueError:
        raise GridError(f"{option} {s!r}: expected N (0..N-1), A..B or A,B,C") from None
    if "," in s and ".." not in s:
        seen: set[int] = set()
        for x in seeds:
            if x in seen:
                raise GridError(f"{option} {s!r}: seed {x} is given twice (the same run twice)")
            seen.add(x)
        if min(seeds) < 0:
            raise GridError(f"{option} {s!r}: a seed is >= 0, got {min(seeds)}")
        _check_count(len(seeds), f"{option} {s!r}: {len(seeds)} seeds", limit)
        return seeds
    if ".." in s and lo < 0:
        raise GridError(f"{option} {s!r}: a seed is >= 0, got {lo}")
    if ".." in s:
        _check_count(hi - lo + 1, f"{option} {s!r}: {hi - lo + 1} seeds", limit)
        return list(range(lo, hi + 1))
    if n < 1:
        raise GridError(f"{option} {s!r}: at least 1")
    _check_count(n, f"{option} {s!r}: {n} seeds", limit)
    return list(range(n))


def _check_count(n: int, what: str, limit: int) -> None:
    if n > limit:
        raise GridError(f"{what}: more than the {limit} runs a batch takes (gambol batch --max-runs N raises "
                        "the limit)")


def count_runs(axes: list[Axis], seeds: list[int]) -> int:
    """How many runs the grid makes, without making them."""
    return math.prod(len(a.values) for a in axes) * (len(seeds) or 1)


def build_runs(axes: list[Axis], sets: dict[str, Any], seeds: list[int], *, option: str = "--grid",
               seeds_option: str = "--seeds", limit: int = MAX_RUNS) -> list[Run]:
    """Every combination, the first axis varying slowest and the seed fastest (row order of the table); more
    than ``limit`` runs are refused before any is made."""
    for a in axes:
        if a.key in sets:
            raise GridError(f"{option} {a.arg!r}: {a.key} is also given by --set")
        if seeds and a.key == "sim.seed":
            raise GridError(f"{option} {a.arg!r}: sim.seed is also given by {seeds_option}")
    if seeds and "sim.seed" in sets:
        raise GridError(f"{seeds_option} and --set sim.seed=...: give the seed one way")
    n = count_runs(axes, seeds)
    sizes = [str(len(a.values)) for a in axes] + ([f"{len(seeds)} seeds"] if seeds else [])
    _check_count(n, f"{n} runs ({' x '.join(sizes)})", limit)
    combos = itertools.product(*[a.values for a in axes], *([seeds] if seeds else []))
    runs = []
    for i, combo in enumerate(combos):
        labels = {a.key: v for a, v in zip(axes, combo, strict=False)}
        if seeds:
            labels["sim.seed"] = combo[-1]
        overrides = {**sets, **labels}
        expand(overrides)  # refused now, naming the value, not in a worker
        runs.append(Run(i, overrides, labels=labels))
    return runs


def push_vector(direction: Any, force: float) -> list[float]:
    if isinstance(direction, str):
        if direction not in DIRECTION_DEG:
            raise GridError(f"push.direction {direction!r}: one of {', '.join(DIRECTION_DEG)} or an angle in degrees")
        deg = DIRECTION_DEG[direction]
    elif isinstance(direction, (int, float)) and not isinstance(direction, bool) and math.isfinite(direction):
        deg = float(direction)
    else:
        raise GridError(f"push.direction {direction!r}: one of {', '.join(DIRECTION_DEG)} or an angle in degrees")
    rad = math.radians(deg)
    # exact zeros on the axes (cos 90 deg is 6e-17): the same vector as bench/push.py's push_spec
    dx = 0.0 if deg % 180 == 90 else math.cos(rad)
    dy = 0.0 if deg % 180 == 0 else math.sin(rad)
    if deg % 90 == 45:  # the diagonals: sqrt(0.5) with signs, as DIRECTIONS has them
        dx, dy = math.copysign(math.sqrt(0.5), dx), math.copysign(math.sqrt(0.5), dy)
    return [force * dx, force * dy, 0.0]


def expand(overrides: dict[str, Any]) -> dict[str, Any]:
    """`push.*` scenario keys turned into one `sim.pushes` entry; other keys unchanged."""
    push = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("push.")}
    out = {k: v for k, v in overrides.items() if not k.startswith("push.")}
    if not push:
        return out
    unknown = sorted(set(push) - set(PUSH_KEYS))
    if unknown:
        raise GridError(f"push.{unknown[0]}: not a push scenario key (known: "
                        f"{', '.join('push.' + k for k in PUSH_KEYS)})")
    if "sim.pushes" in out:
        raise GridError("push.* scenario keys and sim.pushes: give the pushes one way")
    p = {**PUSH_DEFAULTS, **push}
    for k in ("force", "t", "duration"):
        v = p[k]
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            raise GridError(f"push.{k} {v!r}: a finite number >= 0")
    if not isinstance(p["body"], str):
        raise GridError(f"push.body {p['body']!r}: a body name")
    out["sim.pushes"] = [{"t": float(p["t"]), "body": p["body"], "force": push_vector(p["direction"],
                                                                                     float(p["force"])),
                          "duration": float(p["duration"])}]
    return out


def canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def run_key(overrides: dict[str, Any], context: dict[str, Any]) -> str:
    """Names a run in the manifest and its folder: its overrides (expanded: two spellings of one push are one
    run) and what else decides its outcome (the launch file's text, the duration, the runner)."""
    text = canonical({"set": expand(overrides), **context})
    return hashlib.sha256(text.encode()).hexdigest()[:16]
