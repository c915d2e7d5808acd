"""``sweep``, ``reproduce``, ``strategies`` and ``demo``: the paper's section 4 and past it, resumable."""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path

from common.errors import InputError
from common.files import write_text
from sim.areas import MAX_AREAS
from sim.dataset import open_dataset
from team.commands.learn import (add_comms_option, add_event_options, add_query_options, add_strategy_options, comms_of,
                                  events_of, strategy_of)
from team.commands.options import add_memory_options, answer_of, memory_of, memory_text
from team.commands.options import add_quiet, int_list, positive
from team.experiments.compare import CompareScale, compare_strategies
from team.experiments.engine import ENGINES, make_engine
from team.experiments.memories import DEMO as MEMORIES_DEMO
from team.experiments.memories import REPRODUCE as MEMORIES_AT_REPRODUCE
from team.experiments.memories import SCALES, open_pairs, recorded_pairs, run_study, with_headline
from team.experiments.queries import QuerySet
from team.experiments.reproduce import DEMO_SCALE, PAPER_PERIODS, PAPER_TEAMS, Scale, reproduce, training_dirs
from team.experiments.engine import run_specs
from team.experiments.sweep import (check_dataset_fits, curves, grid_specs, prepare_out, team_of,
                                    write_tables)
from team.strategies import STRATEGIES

DEFAULT_JOBS = os.cpu_count() or 1

#: The largest team of the memories study: one area of its campus stays unseen.
MAX_STUDY_TEAM = MAX_AREAS - 1


def cmd_sweep(args) -> int:
    ds = open_dataset(args.dataset)
    rounds = args.rounds or ds.frames
    memory = memory_of(args)  # checked whole (with --frame-skip) before any work
    queries = None
    if args.queries:
        qds = open_dataset(args.queries)
        for n in args.teams:
            QuerySet(qds, team_of(n), args.query_stride, training=ds)  # held out, with every robot: checked now
        queries = str(qds.path)
    specs = grid_specs(args.teams, args.periods, args.seeds, rounds, prefix="sweep", loop=args.loop,
                       frame_skip=args.frame_skip, events=events_of(args), queries=queries,
                       query_stride=args.query_stride, query_every=args.query_every, central=args.central,
                       **strategy_of(args), comms=comms_of(args), memory=memory_text(args), feature=memory["feature"],
                       answer=answer_of(args), keyframe_encoding=memory["keyframe_encoding"])
    for spec in specs:
        spec.config().validate()  # every event names a robot of every team, within the run
    check_dataset_fits(ds, rounds, args.loop, args.teams)
    with engine_of(args) as engine:
        engine.start()  # an unreachable scheduler fails before --out is touched
        out = prepare_out(Path(args.out), "sweep")
        start = time.perf_counter()
        results = run_specs(ds, out, specs, progress=not args.quiet, desc="sweep", engine=engine)
    robots_csv, teams_csv = write_tables(out, results, specs)
    print(f"{len(specs)} runs ({sum(len(s.team) for s in specs)} memories) in {time.perf_counter() - start:.1f} s: "
          f"{robots_csv}, {teams_csv}")
    for n, (periods, share) in curves(results, specs).items():
        means = ", ".join(f"p{int(p)} {m:.1f}" for p, m in zip(periods, share.mean(axis=0)))
        print(f"  team of {n}: mean share % over {share.shape[0]} seed(s): {means}")
    return 0


def engine_of(args):
    """The engine of --engine/--scheduler (a context manager that closes it on leaving): a
    LocalEngine of --jobs processes or a DaskEngine, connected by its first use (or ``start()``)."""
    return make_engine(args.engine, args.scheduler, jobs=args.jobs)


def memories_stage(out: Path, scale, count: int, first_seed: int, jobs: int, progress: bool, engine=None) -> Path:
    """``--memories``: the memories study on a finished reproduction's datasets (each with its
    query dataset) into ``out/memories``, and its headline table as the last section of
    ``out/report.md``."""
    pairs = [(open_dataset(out / d["train"]), open_dataset(out / d["queries"]))
             for d in training_dirs(count, first_seed)]
    study = run_study(out / "memories", scale, pairs, jobs=jobs, progress=progress, engine=engine)
    doc = json.loads((study / "cells.json").read_text())
    report = out / "report.md"
    write_text(report, with_headline(report.read_text(), doc, "memories/report.md"))
    return study


def cmd_reproduce(args) -> int:
    start = time.perf_counter()
    scale = Scale(seeds=args.seeds, datasets=args.datasets)
    with engine_of(args) as engine:
        out = reproduce(Path(args.out), scale, progress=not args.quiet, engine=engine)
        if args.memories:
            memories_stage(out, MEMORIES_AT_REPRODUCE, scale.datasets, scale.dataset_seed, args.jobs,
                           not args.quiet, engine)
    timings = json.loads((out / "timings.json").read_text())
    print(f"reproduced in {time.perf_counter() - start:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in timings.items())})")
    print(f"report: {out / 'report.md'}; Figure 5: {out / 'figure5.png'}; fits: {out / 'fits.json'}")
    return 0


def cmd_strategies(args) -> int:
    start = time.perf_counter()
    scale = CompareScale(strategies=tuple(args.strategies.split(",")) if args.strategies else CompareScale().strategies,
                         teams=tuple(args.teams), periods=tuple(args.periods), seeds=args.seeds,
                         datasets=args.datasets)
    with engine_of(args) as engine:
        out = compare_strategies(Path(args.out), scale, progress=not args.quiet, engine=engine)
    print(f"strategies compared in {time.perf_counter() - start:.0f} s: {out / 'strategies_report.md'}, "
          f"{out / 'strategies.png'}, {out / 'strategies_cells.csv'}")
    return 0


def cmd_demo(args) -> int:
    start = time.perf_counter()
    with make_engine("local", jobs=args.jobs) as engine:
        out = reproduce(Path(args.out), DEMO_SCALE, progress=not args.quiet, name="demo", engine=engine)
        if args.memories:
            memories_stage(out, MEMORIES_DEMO, DEMO_SCALE.datasets, DEMO_SCALE.dataset_seed, args.jobs,
                           not args.quiet, engine)
    print(f"demo finished in {time.perf_counter() - start:.0f} s. Look at:")
    print(f"  {out / 'report.md'}              our numbers beside the paper's")
    print(f"  {out / 'figure5.png'}            share % against sharing period (paper's Figure 5)")
    print(f"  {out / 'dataset' / 'contact_sheet.png'}  what the five cameras see")
    print(f"  {out / 'runs' / 'figures_n5_p15'}/robot3_memory.png  a memory graph (paper's Figure 1)")
    print(f"  {out / 'worth_vs_period.png'}      what sharing is worth: held-out queries against period")
    return 0


def cmd_memories(args) -> int:
    start = time.perf_counter()
    scale = SCALES[args.scale]
    if args.teams is not None:
        if max(args.teams) > MAX_STUDY_TEAM:
            raise InputError(f"--teams {','.join(map(str, args.teams))}: the study's teams have at most "
                             f"{MAX_STUDY_TEAM} robots (one area of its campus stays unseen); give smaller teams")
        scale = dataclasses.replace(scale, teams=tuple(args.teams))
    if (args.dataset is None) != (args.queries is None):
        raise InputError("give --dataset and --queries together (a training dataset of robots 1-5 and a held-out one "
                         "of another seed), or neither (the study records its own)")
    with engine_of(args) as engine:
        engine.start()
        if args.dataset is not None:
            pairs = open_pairs([args.dataset], [args.queries])
        else:
            pairs = recorded_pairs(Path(args.out), args.scale, progress=not args.quiet, teams=scale.teams,
                                   jobs=min(args.jobs, 2))
        out = run_study(Path(args.out), scale, pairs, jobs=args.jobs, progress=not args.quiet, engine=engine)
    print(f"memories study ({args.scale} scale) in {time.perf_counter() - start:.0f} s: {out / 'report.md'}, "
          f"{out / 'cells.csv'}, {out / 'recall_vs_bytes.png'}, {out / 'recall_vs_memory.png'}, "
          f"{out / 'sharing_effect.png'}")
    return 0


def add_engine_options(p) -> None:
    """--jobs, --engine and --scheduler: how many processes, and where the runs execute."""
    p.add_argument("--jobs", type=positive("--jobs"), default=DEFAULT_JOBS,
                   help=f"worker processes (default {DEFAULT_JOBS}: all cores; with --engine dask, the LocalCluster's)")
    p.add_argument("--engine", choices=ENGINES, default="local",
                   help="where the runs execute: local (this machine's processes, the default) or dask "
                        "(a dask.distributed cluster)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="with --engine dask: the running scheduler to send the runs to (default: start a "
                        "LocalCluster of --jobs processes)")


def add_commands(sub) -> None:
    jobs_help = f"worker processes (default {DEFAULT_JOBS}: all cores)"
    p = sub.add_parser("sweep", help="every team size x period x seed on a dataset (resumable)")
    p.add_argument("dataset")
    p.add_argument("--out", required=True)
    p.add_argument("--teams", type=int_list("--teams"), default=list(PAPER_TEAMS), help="team sizes (default 2,3,4,5)")
    p.add_argument("--periods", type=int_list("--periods"), default=list(PAPER_PERIODS), help="periods (default 5,15,...,55)")
    p.add_argument("--seeds", type=positive("--seeds"), default=1, help="learning seeds per configuration (default 1)")
    p.add_argument("--rounds", type=positive("--rounds"), default=None, help="rounds per run (default: the dataset's frames)")
    p.add_argument("--loop", action="store_true", help="replay the patrol for runs longer than the dataset")
    add_memory_options(p)
    add_strategy_options(p)
    add_event_options(p)
    add_comms_option(p)
    add_query_options(p)
    p.add_argument("--central", action="store_true",
                   help="also learn a central memory fed every keyframe sent (the paper's alternative)")
    add_engine_options(p)
    add_quiet(p)
    p.set_defaults(func=cmd_sweep, paths=("dataset", "out", "queries"))

    p = sub.add_parser("reproduce", help="the paper's section 4: dataset, grid, fine sweep, fits, figures, report")
    p.add_argument("--out", required=True)
    p.add_argument("--seeds", type=positive("--seeds"), default=5, help="learning seeds per configuration (default 5)")
    p.add_argument("--datasets", type=positive("--datasets"), default=3,
                   help="training datasets recorded with different seeds, each with a query dataset (default 3)")
    add_engine_options(p)
    add_quiet(p)
    p.add_argument("--memories", action="store_true",
                   help="then the memories study on the reproduction's datasets (every model on pixels at 50 nodes, "
                        "period 5, nearest and expert, 2 seeds each) into OUT/memories, its headline table the last "
                        "section of report.md (off by default: the default outputs stay as they were)")
    p.set_defaults(func=cmd_reproduce, paths=("out",))

    p = sub.add_parser("strategies", help="every sharing strategy on the paper's grid, with queries and a death")
    p.add_argument("--out", required=True)
    p.add_argument("--strategies", default=None, metavar="A,B,...",
                   help=f"strategies to compare, random among them (default all: {', '.join(STRATEGIES)})")
    p.add_argument("--teams", type=int_list("--teams"), default=list(PAPER_TEAMS), help="team sizes (default 2,3,4,5)")
    p.add_argument("--periods", type=int_list("--periods"), default=list(PAPER_PERIODS),
                   help="periods (default 5,15,...,55)")
    p.add_argument("--seeds", type=positive("--seeds"), default=2, help="learning seeds per cell (default 2)")
    p.add_argument("--datasets", type=positive("--datasets"), default=2,
                   help="training datasets, each with a held-out query dataset (default 2)")
    add_engine_options(p)
    add_quiet(p)
    p.set_defaults(func=cmd_strategies, paths=("out",))

    p = sub.add_parser("memories", help="one study of what each memory design is worth to the team (resumable)")
    p.add_argument("--out", required=True)
    p.add_argument("--scale", choices=sorted(SCALES), default="default",
                   help="the grid: default (every model, pixels, hog and phog, 50 and 200 nodes, periods 5, 15 and 55, "
                        "teams of 3, 3 seeds x 2 datasets) or demo (gng and frames, pixels, 50 nodes, period 5: a few minutes)")
    p.add_argument("--teams", type=int_list("--teams", minimum=2), default=None,
                   help="team sizes (default 3; a team of more than 4 makes the study record campuses of one "
                        "area more, so that an area stays unseen)")
    p.add_argument("--dataset", default=None, help="a training dataset of robots 1-5 (default: the study records its own)")
    p.add_argument("--queries", default=None, help="its held-out query dataset (another seed), with --dataset")
    add_engine_options(p)
    add_quiet(p)
    p.set_defaults(func=cmd_memories, paths=("out", "dataset", "queries"))

    p = sub.add_parser("demo", help="the reproduce pipeline at a small scale (a few minutes)")
    p.add_argument("--out", required=True)
    p.add_argument("--jobs", type=positive("--jobs"), default=DEFAULT_JOBS, help=jobs_help)
    p.add_argument("--memories", action="store_true",
                   help="then a small memories study (gng and frames, pixels, 50 nodes, period 5, one seed) on the "
                        "demo's dataset into OUT/memories, its headline table the last section of report.md")
    add_quiet(p)
    p.set_defaults(func=cmd_demo, paths=("out",))
