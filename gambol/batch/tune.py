"""`gambol tune`: CMA-ES (the `cma` package) over declared node params within their declared ranges; every
candidate evaluated by batch runs on the training scenarios, the best checked against the launch file's own
values on held-out scenarios; the tuned values written as a params file a launch file includes
(`params_files: [tuned.params.yaml]`), the history as CSV and a plot (docs/batch.md "Tuning")."""

from __future__ import annotations

import csv
import io
import json
import math
import shlex
import statistics
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gambol.batch import core
from gambol.batch import grid as grid_mod
from gambol.batch.expr import Expr, ExprError

AGGREGATES = {"min": min, "max": max, "mean": statistics.fmean, "median": statistics.median}
PENALTY = 1e6   # a failed run's objective in the minimised space: worse than any real value
MAX_POPSIZE = 1000
MAX_GENERATIONS = 10_000
MAX_CMA_SEED = 2**32 - 1   # numpy's seeds; 0 is not one: cma takes it for "a seed from the clock"


class TuneError(ValueError):
    """A tune that cannot start: an undeclared param, a range outside the declared one, a bad objective."""


@dataclass
class TParam:
    node: str
    name: str
    lo: float
    hi: float
    is_int: bool
    start: float            # the launch file's value (after --set), clipped into [lo, hi]
    base: Any               # the launch file's value as it is (the baseline of the held-out check)

    @property
    def key(self) -> str:
        return f"{self.node}.{self.name}"

    def value(self, u: float) -> float | int:
        """From CMA's [0, 1] to the param's range: rounded to 6 decimals (more for a range narrower than 0.01,
        so a range like 1e-7..2e-7 is not rounded to 0), never outside LO..HI."""
        v = self.lo + min(1.0, max(0.0, float(u))) * (self.hi - self.lo)
        if self.is_int:
            return int(round(v))   # LO and HI are whole numbers (parse_param): inside them
        width = self.hi - self.lo
        digits = 6 if width >= 0.01 else 4 - math.floor(math.log10(width))
        return min(self.hi, max(self.lo, round(v, digits)))

    def unit(self, v: float) -> float:
        return (min(self.hi, max(self.lo, v)) - self.lo) / (self.hi - self.lo)


def declared_params(spec: Any) -> dict[str, Any]:
    """The params a node declares, with their types and bounds (Python node class or an exec's --describe)."""
    from gambol import launchfile
    from gambol.params import Param

    if len(spec.argv) > 3 and spec.argv[1:3] == ["-m", "gambol.runner"]:
        return dict(launchfile.load_node_class(spec.argv[3]).PARAMS)
    return {name: Param(d.get("type", "any"), d.get("default"), min=d.get("min"), max=d.get("max"))
            for name, d in (spec.describe.get("params") or {}).items()}


def parse_param(item: str, graph: Any) -> TParam:
    """`NODE.PARAM=LO..HI`, checked against the node's declaration: a float or int param, the range inside
    its declared min/max."""
    head = f"--param {item!r}"
    if "=" not in item or ".." not in item.split("=", 1)[1]:
        raise TuneError(f"{head}: expected NODE.PARAM=LO..HI, like balance.kp_com=1.5..4")
    key, rng = item.split("=", 1)
    node_id, _, name = key.partition(".")
    if not node_id or not name:
        raise TuneError(f"{head}: expected NODE.PARAM=LO..HI, like balance.kp_com=1.5..4")
    try:
        spec = graph.node(node_id)
    except KeyError:
        raise TuneError(f"{head}: no node '{node_id}' in {graph.file} (nodes: "
                        f"{', '.join(n.id for n in graph.nodes)})") from None
    declared = declared_params(spec)
    if name not in declared:
        raise TuneError(f"{head}: node '{node_id}' declares no param '{name}' (declared: "
                        f"{', '.join(sorted(declared))})")
    p = declared[name]
    if p.type not in ("float", "int"):
        raise TuneError(f"{head}: {key} is a {p.type} param; only float and int params can be tuned")
    try:
        lo, hi = (float(x) for x in rng.split("..", 1))
    except ValueError:
        raise TuneError(f"{head}: LO..HI must be two numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise TuneError(f"{head}: the range must be finite with LO < HI")
    if not math.isfinite(hi - lo):
        raise TuneError(f"{head}: the range is wider than a float holds")
    if p.type == "int" and not (lo.is_integer() and hi.is_integer()):
        raise TuneError(f"{head}: {key} is an int param: LO and HI must be whole numbers")
    if p.min is not None and lo < p.min:
        raise TuneError(f"{head}: LO {lo:g} is below {key}'s declared minimum {p.min:g}")
    if p.max is not None and hi > p.max:
        raise TuneError(f"{head}: HI {hi:g} is above {key}'s declared maximum {p.max:g}")
    base = spec.params.get(name, p.default)
    start = float(base) if isinstance(base, (int, float)) and not isinstance(base, bool) else (lo + hi) / 2
    return TParam(node_id, name, lo, hi, p.type == "int", min(hi, max(lo, start)), base)


@dataclass
class Scenarios:
    runs: list[grid_mod.Run]
    label_keys: list[str]


def scenarios(grid_items: list[str], seeds: str | None, sets: dict[str, Any], option: str = "--grid",
              seeds_option: str = "--seeds") -> Scenarios:
    """``option``/``seeds_option``: the arguments the items came from (--holdout, --holdout-seeds), for errors."""
    axes = grid_mod.parse_grid(grid_items, option)
    runs = grid_mod.build_runs(axes, sets, grid_mod.parse_seeds(seeds, seeds_option), option=option,
                               seeds_option=seeds_option)
    return Scenarios(runs, [a.key for a in axes] + (["sim.seed"] if seeds else []))


def check_search(generations: int, popsize: int, sigma: float, seed: int) -> None:
    """The CMA-ES settings of a tune, each refused naming its option."""
    if not 1 <= generations <= MAX_GENERATIONS:
        raise TuneError(f"--generations {generations}: must be 1 to {MAX_GENERATIONS}")
    if not 2 <= popsize <= MAX_POPSIZE:
        raise TuneError(f"--popsize {popsize}: must be 2 to {MAX_POPSIZE}")
    if not (math.isfinite(sigma) and 0 < sigma <= 1):
        raise TuneError(f"--sigma {sigma:g}: must be > 0 and at most 1 (a fraction of each param's range)")
    if not 1 <= seed <= MAX_CMA_SEED:
        raise TuneError(f"--cma-seed {seed}: must be 1 to 2**32 - 1")


class Tuner:
    def __init__(self, launch: Path, params: list[TParam], objective: Expr, aggregate: str, goal: str,
                 train: Scenarios, holdout: Scenarios, duration: float | None, runner: str,
                 timeout: float | None, backend: core.Backend, out: Path, progress: bool = True,
                 log: Any = print) -> None:
        self.launch, self.params, self.objective = launch, params, objective
        self.aggregate, self.goal = aggregate, goal
        self.train, self.holdout = train, holdout
        self.duration, self.runner, self.timeout = duration, runner, timeout
        self.backend, self.out, self.progress, self.log = backend, out, progress, log
        self.history: list[dict[str, Any]] = []
        self.counts = {"runs": 0, "failed": 0, "nonfinite": 0}  # of the search's training runs
        self.best: tuple[float, dict[str, Any], float | None] | None = None   # (cost, values, objective) so far
        self.first_error = ""   # the first failed training run's error: said when no candidate gets a value

    # -- evaluating candidates ---------------------------------------------------------------------------
    def _runs(self, cands: list[dict[str, Any]], sc: Scenarios) -> tuple[list[grid_mod.Run], list[str]]:
        runs = []
        for ci, values in enumerate(cands):
            for s in sc.runs:
                labels = {"candidate": ci, **{k: v for k, v in values.items()}, **s.labels}
                runs.append(grid_mod.Run(len(runs), {**s.overrides, **values}, labels=labels))
        return runs, ["candidate", *[p.key for p in self.params], *sc.label_keys]

    def evaluate(self, cands: list[dict[str, Any]], sc: Scenarios, folder: str) -> list[dict[str, Any]]:
        """Run every candidate on every scenario (one batch); per candidate: the per-run values and the
        aggregate (None when any run failed; a run whose objective is NaN or infinite counts as failed, and
        in ``nonfinite``)."""
        runs, labels = self._runs(cands, sc)
        plan = core.plan_of(self.launch, runs, labels, self.duration, self.runner, self.objective.fields,
                            self.timeout)
        res = core.run(plan, self.backend, self.out / folder, progress=self.progress)
        if res.interrupted or res.stop_asked:
            raise KeyboardInterrupt
        per: list[dict[str, Any]] = [{"values": [], "failed": 0, "nonfinite": 0} for _ in cands]
        for r, row in zip(runs, res.rows, strict=True):
            c = per[r.labels["candidate"]]
            if row["status"] != "ok":
                if not self.first_error:
                    self.first_error = (f"run {r.index} of {self.out / folder} {row['status']}: "
                                        f"{str(row.get('error') or '')[:300]}")
                c["failed"] += 1
                c["values"].append(None)
                continue
            path = self.out / folder / "runs" / r.key / "report.json"
            try:
                report = json.loads(path.read_bytes().decode())
                value = self.objective(report)  # a field a report lacks: ExprError, the tune stops
            except ValueError as exc:  # ExprError too: naming the run whose report it was
                raise TuneError(f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__} (run {r.index} "
                                f"of {self.out / folder}: {path})") from None
            except OSError as exc:
                raise TuneError(f"{path}: cannot read run {r.index}'s report: {exc.strerror or exc}") from None
            if not math.isfinite(value):   # 0/0, 1/0: no value to compare; the run is a failed one
                if not self.first_error:
                    self.first_error = f"run {r.index} of {self.out / folder}: the objective is {value}"
                c["failed"] += 1
                c["nonfinite"] += 1
                value = None
            c["values"].append(value)
        for c in per:
            vals = c["values"]
            agg = None if c["failed"] or not vals else AGGREGATES[self.aggregate](vals)
            c["objective"] = agg if agg is None or math.isfinite(agg) else None
        return per

    def _cost(self, objective: float | None) -> float:
        """CMA minimises: the goal's sign; a candidate with a failed run gets the penalty."""
        if objective is None or not math.isfinite(objective):
            return PENALTY
        return -objective if self.goal == "max" else objective

    def values_of(self, x: list[float]) -> dict[str, Any]:
        return {p.key: p.value(u) for p, u in zip(self.params, x, strict=False)}

    def baseline(self) -> dict[str, Any]:
        return {p.key: p.base for p in self.params}

    # -- the search --------------------------------------------------------------------------------------
    def run(self, generations: int, popsize: int, sigma: float, seed: int) -> dict[str, Any]:
        try:
            import cma
        except ImportError:
            raise TuneError("gambol tune needs the cma package: pip install 'gambol[tune]'") from None
        x0 = [p.unit(p.start) for p in self.params]
        dim_pad = len(x0) < 2  # cma's strategy needs two dimensions: a one-param tune gets a dummy second one
        es = cma.CMAEvolutionStrategy(x0 + ([0.5] if dim_pad else []), sigma,
                                      {"bounds": [0.0, 1.0], "popsize": popsize, "seed": seed, "verbose": -9})
        best: tuple[float, dict[str, Any], float | None] | None = None
        t0 = time.monotonic()
        for g in range(generations):
            xs = es.ask()
            cands = [self.values_of(list(x)) for x in xs]
            per = self.evaluate(cands, self.train, f"gen-{g:03d}")
            for key in ("failed", "nonfinite"):
                self.counts[key] += sum(c[key] for c in per)
            self.counts["runs"] += len(per) * len(self.train.runs)
            costs = [self._cost(c["objective"]) for c in per]
            real = [x for x, c in zip(costs, per, strict=True) if c["objective"] is not None]
            if real and max(real) >= PENALTY:  # objectives beyond 1e6: a failed candidate must still rank last
                worst = max(real)
                costs = [worst + abs(worst) * 1e-6 + 1 if c["objective"] is None else x
                         for x, c in zip(costs, per, strict=True)]
            es.tell(xs, costs)
            for ci, (cand, c) in enumerate(zip(cands, per, strict=True)):
                self.history.append({"generation": g, "candidate": ci, **cand, "objective": c["objective"],
                                     "failed_runs": c["failed"]})
                cost = self._cost(c["objective"])
                if best is None or (c["objective"] is not None and (best[2] is None or cost < best[0])):
                    best = (cost, cand, c["objective"])
            self.best = best
            objs = [c["objective"] for c in per if c["objective"] is not None]
            top = (max(objs) if self.goal == "max" else min(objs)) if objs else None
            nonfinite = sum(c["nonfinite"] for c in per)
            failed = sum(c["failed"] for c in per) - nonfinite
            self.log(f"gambol tune: generation {g + 1}/{generations}: best {_fmt(top)}"
                     f", median {_fmt(statistics.median(objs)) if objs else '-'}; best so far {_fmt(best[2])} "
                     f"({time.monotonic() - t0:.0f} s)"
                     + (f"; {failed} of {len(per) * len(self.train.runs)} runs failed" if failed else "")
                     + (f"; {nonfinite} runs gave a non-finite objective (counted as failed)" if nonfinite else ""))
            if best[2] is None:  # no candidate has a value: the search has nothing to go on; more is the same
                n = self.counts
                raise TuneError(f"no candidate got an objective in generation {g + 1}: of its {n['runs']} training "
                                f"runs, {n['nonfinite']} gave a non-finite objective ({self.objective.text!r}) and "
                                f"{n['failed'] - n['nonfinite']} failed (first: {self.first_error}; the reports and "
                                f"worker logs are in {self.out}); stopped, no params written")
        assert best is not None
        base_train = self.evaluate([self.baseline()], self.train, "baseline-train")[0]
        checks = self.evaluate([self.baseline(), best[1]], self.holdout, "holdout")
        return {"best": best[1], "train": {"tuned": best[2], "baseline": base_train["objective"]},
                "holdout": {"baseline": checks[0], "tuned": checks[1]}}


def _fmt(v: float | None) -> str:
    return "failed" if v is None else f"{v:.4g}"


def write_outputs(out: Path, tuner: Tuner, result: dict[str, Any], argv: list[str]) -> list[Path]:
    files = []
    # the params file: NODE: {PARAM: VALUE}, for `params_files:` in a launch file
    by_node: dict[str, dict[str, Any]] = {}
    for p in tuner.params:
        by_node.setdefault(p.node, {})[p.name] = result["best"][p.key]
    hold = result["holdout"]
    lines = [f"# gambol {shlex.join(argv)}",
             f"# objective: {tuner.aggregate} of ({tuner.objective.text}) ({tuner.goal}imised); training: "
             f"{_fmt(result['train']['tuned'])} (launch file's values: {_fmt(result['train']['baseline'])}); "
             f"held out: {_fmt(hold['tuned']['objective'])} (launch file's values: "
             f"{_fmt(hold['baseline']['objective'])})",
             "# use it: params_files: [this file] in the launch file (docs/batch.md)"]
    for node, ps in by_node.items():
        lines.append(f"{node}:")
        lines += [f"  {k}: {json.dumps(v)}" for k, v in ps.items()]
    core._write_atomic(out / "tuned.params.yaml", "\n".join(lines) + "\n")
    files.append(out / "tuned.params.yaml")
    files.append(write_history(out, tuner))
    core._write_atomic(out / "result.json", json.dumps(result, indent=1))
    files.append(out / "result.json")
    png = plot(out, tuner, result)
    if png is not None:
        files.append(png)
    return files


def write_history(out: Path, tuner: Tuner) -> Path:
    """history.csv: every candidate of the generations run so far (whole or not at all)."""
    keys = ["generation", "candidate", *[p.key for p in tuner.params], "objective", "failed_runs"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, keys, lineterminator="\n")
    w.writeheader()
    w.writerows(tuner.history)
    core._write_atomic(out / "history.csv", buf.getvalue())
    return out / "history.csv"


def flat(tuner: Tuner) -> float | None:
    """The objective when every candidate of the search got the same one (a constant objective), else None."""
    objs = {h["objective"] for h in tuner.history if h["objective"] is not None}
    n = sum(h["objective"] is not None for h in tuner.history)
    return next(iter(objs)) if len(objs) == 1 and n > 1 else None


PLOT_MISSING = "no objective.png: matplotlib is not installed (pip install 'gambol[media]')"


def plot(out: Path, tuner: Tuner, result: dict[str, Any]) -> Path | None:
    """The objective by generation: every candidate, the generation's best, the launch file's value. None
    without matplotlib (an earlier tune's objective.png there is removed: it would not be this tune's)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker
    except ImportError:
        (out / "objective.png").unlink(missing_ok=True)
        return None
    gens = sorted({h["generation"] for h in tuner.history})
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=100)
    pts = [(h["generation"] + 1, h["objective"]) for h in tuner.history if h["objective"] is not None]
    if pts:
        ax.scatter(*zip(*pts, strict=True), s=12, alpha=0.4, label="candidates")
    pick = max if tuner.goal == "max" else min
    bests = []
    for g in gens:
        objs = [h["objective"] for h in tuner.history if h["generation"] == g and h["objective"] is not None]
        bests.append(pick(objs) if objs else math.nan)
    ax.plot([g + 1 for g in gens], bests, "o-", label="generation's best")
    if result["train"]["baseline"] is not None:
        ax.axhline(result["train"]["baseline"], color="gray", ls="--", label="launch file's values")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_xlabel("generation")
    ax.set_ylabel(f"objective ({tuner.aggregate} over the training runs)")
    title = textwrap.fill(f"gambol tune: {tuner.aggregate} of {textwrap.shorten(tuner.objective.text, 120)}", 75)
    ax.set_title(title, fontsize=9)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    tmp = out / ".objective.png.tmp"
    try:
        fig.savefig(tmp, format="png")
        tmp.replace(out / "objective.png")
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return out / "objective.png"


__all__ = ["Expr", "ExprError", "TParam", "TuneError", "Tuner", "parse_param", "scenarios", "write_outputs"]
