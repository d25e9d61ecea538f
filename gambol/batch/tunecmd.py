"""`gambol tune FILE --param NODE.PARAM=LO..HI ... --objective EXPR [--seeds ...] [--holdout ...]`."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

from gambol.batch import core, grid, tune
from gambol.batch.batchcmd import add_common, check_jobs, runner_of
from gambol.batch.expr import Expr, ExprError


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_common(p)
    p.add_argument("--param", action="append", default=[], metavar="NODE.PARAM=LO..HI", required=True,
                   help="a declared float/int param and its search range (inside the declared min/max)")
    p.add_argument("--objective", required=True, metavar="EXPR",
                   help="per run, over report fields: e.g. 'measurements.falls == 0' or "
                        "'measurements.min_root_height'")
    p.add_argument("--aggregate", choices=sorted(tune.AGGREGATES), default="mean",
                   help="over a candidate's runs (default mean; min: the worst scenario)")
    p.add_argument("--goal", choices=("max", "min"), default="max", help="maximise (default) or minimise")
    p.add_argument("--grid", action="append", default=[], metavar="NODE.PARAM=YAML_LIST",
                   help="training scenarios (as gambol batch's --grid; push.direction, push.force, ...)")
    p.add_argument("--seeds", help="training seeds: N, A..B or A,B,C")
    p.add_argument("--holdout", action="append", default=[], metavar="NODE.PARAM=YAML_LIST",
                   help="held-out scenarios (default: the training grid)")
    p.add_argument("--holdout-seeds", help="held-out seeds (default: the training seeds)")
    p.add_argument("--generations", type=int, default=8, help=f"1 to {tune.MAX_GENERATIONS}")
    p.add_argument("--popsize", type=int, default=8, help=f"candidates a generation, 2 to {tune.MAX_POPSIZE}")
    p.add_argument("--sigma", type=float, default=0.25,
                   help="CMA's initial step, as a fraction of each range (> 0, at most 1)")
    p.add_argument("--cma-seed", type=int, default=1,
                   help=f"CMA's random seed, 1 to {tune.MAX_CMA_SEED} (the same seed: the same tune)")
    p.add_argument("--out", help="folder for the runs, history, plot and tuned.params.yaml (default: tune-DATE)")


def run(args: argparse.Namespace) -> int:
    from gambol import launchfile

    out = Path(args.out or f"tune-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        path = launchfile.find_launch_file(args.file).resolve()
        sets = grid.parse_sets(args.set)
        graph = launchfile.load(path, launchfile.parse_set([f"{k}={json.dumps(v)}"
                                                            for k, v in grid.expand(sets).items()]), lockstep=True)
        params = [tune.parse_param(item, graph) for item in args.param]
        if len({p.key for p in params}) != len(params):
            raise tune.TuneError("--param: a param is given twice")
        for p in params:
            if p.key in sets:
                raise tune.TuneError(f"--param {p.key}: also given by --set")
        objective = Expr(args.objective)
        tune.check_search(args.generations, args.popsize, args.sigma, args.cma_seed)
        check_jobs(args)
        core.check_out(out)
        # held-out scenarios default to the training ones: an error names the option that gave them
        ho_grid, ho_opt = (args.holdout, "--holdout") if args.holdout else (args.grid, "--grid")
        ho_seeds, ho_seeds_opt = ((args.holdout_seeds, "--holdout-seeds") if args.holdout_seeds
                                  else (args.seeds, "--seeds"))
        train = tune.scenarios(args.grid, args.seeds, sets)
        holdout = tune.scenarios(ho_grid, ho_seeds, sets, option=ho_opt, seeds_option=ho_seeds_opt)
        # a tuned param that is also a scenario key would silently replace the scenario's values
        swept: dict[str, str] = {}   # NODE.PARAM -> what sweeps it
        for opt, items, seeds_opt, seeds in (("--grid", args.grid, "--seeds", args.seeds),
                                             (ho_opt, ho_grid, ho_seeds_opt, ho_seeds)):
            for a in grid.parse_grid(items, opt):
                swept.setdefault(a.key, f"a {opt} axis")
            if seeds:
                swept.setdefault("sim.seed", f"given by {seeds_opt}")
        for p in params:
            if p.key in swept:
                raise tune.TuneError(f"--param {p.key}: also {swept[p.key]}; a param is tuned or swept, not both")
        if args.popsize * len(train.runs) > grid.MAX_RUNS:
            raise tune.TuneError(f"--popsize {args.popsize} x {len(train.runs)} training runs: more than the "
                                 f"{grid.MAX_RUNS} runs a generation takes")
        shown = None if args.no_progress else sys.stderr  # a big grid's check says how far it got (as batch)
        core.validate(path, train.runs, grid.parse_grid(args.grid), progress=shown, who="gambol tune")
        core.validate(path, holdout.runs, grid.parse_grid(ho_grid, ho_opt), ho_opt, progress=shown,
                      who="gambol tune")
        runner = runner_of(args)
        # the duration and --timeout, refused now rather than when the first generation starts
        probe = core.plan_of(path, train.runs[:1], [], args.duration, runner, [], args.timeout)
        if args.ray:
            from gambol.batch.raybackend import RayBackend

            backend: core.Backend = RayBackend(args.ray, probe, jobs=args.jobs)
        else:
            backend = core.LocalBackend(args.jobs or os.cpu_count() or 1, fresh=args.fresh_workers)
    except (tune.TuneError, ExprError, grid.GridError, core.BatchError, ValueError) as exc:
        print(f"gambol tune: {exc}", file=sys.stderr)
        return 2
    same = [r.overrides for r in holdout.runs] == [r.overrides for r in train.runs]
    print(f"gambol tune: {len(params)} params, {args.generations} generations x {args.popsize} candidates x "
          f"{len(train.runs)} training runs; {len(holdout.runs)} held-out runs"
          + (" (the same as the training ones: give --holdout/--holdout-seeds for a real check)" if same else ""),
          file=sys.stderr)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        backend.close()
        print(f"gambol tune: --out {out}: cannot write there: {exc.strerror or exc}", file=sys.stderr)
        return 2
    tuner = tune.Tuner(path, params, objective, args.aggregate, args.goal, train, holdout, args.duration, runner,
                       args.timeout, backend, out, progress=not args.no_progress,
                       log=lambda s: print(s, file=sys.stderr))
    # Ctrl-C and SIGTERM (a scheduler ending the job) between generations too, not only inside a batch of runs
    # (whose own handler stops it cleanly): the finished generations are kept and said. SIGINT explicitly: a
    # process started in the background of a script inherits it ignored
    previous = {sig: signal.signal(sig, _as_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)} \
        if threading.current_thread() is threading.main_thread() else {}
    try:
        result = tuner.run(args.generations, args.popsize, args.sigma, args.cma_seed)
    except core.BatchIOError as exc:   # the folder could not be written mid-tune: not a refused input
        print(f"gambol tune: {exc}; the runs recorded before are kept: free space and the same command resumes",
              file=sys.stderr)
        return 1
    except (tune.TuneError, ExprError, core.BatchError) as exc:
        print(f"gambol tune: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gambol tune: interrupted; the same command resumes (finished runs are kept)"
              + _partial(out, tuner), file=sys.stderr)
        return 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        backend.close()
    replaced = (out / "tuned.params.yaml").exists()
    try:
        files = tune.write_outputs(out, tuner, result, sys.argv[1:])
    except OSError as exc:
        print(f"gambol tune: {exc.filename2 or exc.filename or out}: cannot write: {exc.strerror or exc}; the runs "
              "are kept: the same command writes the results again", file=sys.stderr)
        return 1
    if replaced:
        print(f"gambol tune: {out / 'tuned.params.yaml'}: replaced the earlier tune's", file=sys.stderr)
    if not any(f.name == "objective.png" for f in files):
        print(f"gambol tune: {tune.PLOT_MISSING}", file=sys.stderr)
    same = tune.flat(tuner)
    if same is not None:
        print(f"gambol tune: every candidate got the same objective ({tune._fmt(same)}): the objective does not "
              "depend on these params here, so the tuned values are no better than any others", file=sys.stderr)
    hb, ht = result["holdout"]["baseline"]["objective"], result["holdout"]["tuned"]["objective"]
    print(f"gambol tune: best {result['best']}; training {tune._fmt(result['train']['tuned'])} (launch file's "
          f"values {tune._fmt(result['train']['baseline'])}); held out {tune._fmt(ht)} (launch file's values "
          f"{tune._fmt(hb)})", file=sys.stderr)
    wins = ht is not None and (hb is None or (ht > hb if args.goal == "max" else ht < hb))
    print(f"gambol tune: the tuned values {'win' if wins else 'do not win'} on the held-out scenarios; wrote "
          + ", ".join(str(f) for f in files), file=sys.stderr)
    return 0


def _as_interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def _partial(out: Path, tuner: tune.Tuner) -> str:
    """What an interrupted tune leaves: the finished generations' history and the best candidate so far."""
    if not tuner.history:
        return ""
    try:
        path = tune.write_history(out, tuner)
    except OSError as exc:
        return f"; history not written: {exc.strerror or exc}"
    gens = tuner.history[-1]["generation"] + 1
    best = tuner.best
    got = f"best so far {best[1]} ({tune._fmt(best[2])})" if best is not None and best[2] is not None \
        else "no candidate with an objective yet"
    return f"; after {gens} finished generation{'s' * (gens != 1)}: {got}; their candidates in {path}"
