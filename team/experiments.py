"""The paper's section 4 from one command: sweep, reproduce, demo.

- ``sweep``: every team size x period x seed on a recorded dataset, in parallel,
  resumable (a run directory with a valid result.json is not redone), into
  ``results.csv`` (one row per robot per run) and ``teams.csv`` (one row per run);
- ``reproduce``: the dataset, the paper's grid (teams of 2-5, periods 5-55: 24 runs,
  84 memories), the fine sweep (3 robots, periods 2-40), a blind-robot run, a study of
  what the trend depends on, the fits, the figures and ``report.md``;
- ``demo``: the same pipeline at a small scale.

Seeds: one recorded dataset (its own seed) is replayed by K learning seeds 0..K-1; a
learning seed sets the memories' random start nodes and the robots' choice of cluster.
"""

from __future__ import annotations

import csv
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from sim.config import ROBOT_AREAS

PAPER_TEAMS = (2, 3, 4, 5)
PAPER_PERIODS = (5, 15, 25, 35, 45, 55)
FINE_PERIODS = tuple(range(2, 41, 2))
PAPER_LOG_R2 = {2: 0.8, 3: 0.6, 4: 0.2, 5: 0.8}
PAPER_RANKING = ["poly3", "log", "power", "exp", "linear"]


@dataclass(frozen=True)
class RunSpec:
    """One team run of an experiment; ``name`` is its directory under ``runs/``."""
    name: str
    team: tuple
    period: int
    seed: int
    rounds: int
    loop: bool = False
    frame_skip: bool = False
    blind: bool = False
    figures: bool = False
    instrument: bool = False
    log_messages: bool = False
    tags: dict = field(default_factory=dict)


def team_of(size: int) -> tuple:
    if size not in (1, 2, 3, 4, 5):
        raise ValueError(f"unknown team size {size}: the campus has robots 1-5, so sizes are 1-5")
    return tuple(range(1, size + 1))


def _gng_dict(frame_skip: bool) -> dict:
    from memory import GNGParams

    params = GNGParams()
    if frame_skip:
        params = GNGParams(**{**params.to_dict(), "skip_same_winner": True})
    return params.to_dict()


_DATASETS = {}  # per worker process: each dataset is read and checked once, not once per run


def _execute(dataset_path: str, spec: RunSpec, run_dir: str) -> dict:
    """Run one spec (in a worker process); returns its result."""
    from sim.dataset import open_dataset
    from team.run import run_team
    from team.sources import DatasetSource
    from team.team import TeamConfig

    key = (dataset_path, os.stat(Path(dataset_path) / "manifest.json").st_mtime_ns)  # a re-recorded one is new
    if key not in _DATASETS:
        _DATASETS[key] = open_dataset(dataset_path)
    ds = _DATASETS[key]
    config = TeamConfig(team=spec.team, period=spec.period, blind=spec.blind, seed=spec.seed,
                        rounds=spec.rounds, gng=_gng_dict(spec.frame_skip))
    source = DatasetSource(ds, spec.team, spec.rounds, loop=spec.loop)
    return run_team(config, source, Path(run_dir), figures=spec.figures, progress=False,
                    instrument=spec.instrument, log_messages=spec.log_messages,
                    extra={"spec": {**asdict(spec), "team": list(spec.team)},
                           "dataset": {"path": str(ds.path), "seed": ds.manifest["seed"], "frames": ds.frames,
                                       "loop": spec.loop}})


def run_specs(dataset_path, out: Path, specs, jobs: int = 2, progress: bool = True, desc: str = "runs") -> dict:
    """Run every spec not already complete under ``out/runs``; results by spec name."""
    from tqdm import tqdm

    from team.run import load_result

    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    results, todo = {}, []
    for spec in specs:
        done = load_result(out / "runs" / spec.name)
        if done is not None and done.get("spec", {}).get("rounds") == spec.rounds:
            results[spec.name] = done
        else:
            todo.append(spec)
    bar = tqdm(total=len(specs), initial=len(specs) - len(todo), desc=desc, unit="run", disable=not progress,
               dynamic_ncols=True, leave=False)
    try:
        if jobs <= 1:
            for spec in todo:
                results[spec.name] = _execute(str(dataset_path), spec, str(out / "runs" / spec.name))
                bar.update(1)
        elif todo:
            import multiprocessing as mp

            # Longest runs first, so the last worker is not left with a long tail.
            todo.sort(key=lambda s: -s.rounds * len(s.team) * (1 + (len(s.team) - 1) / s.period))
            with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
                futures = {pool.submit(_execute, str(dataset_path), s, str(out / "runs" / s.name)): s for s in todo}
                for fut in as_completed(futures):
                    results[futures[fut].name] = fut.result()
                    bar.update(1)
    finally:
        bar.close()
    return results


# ------------------------------------------------------------------ tables


ROBOT_COLUMNS = ["seed", "team_size", "period", "robot", "area", "nodes", "not_own", "share_percent"]
TEAM_COLUMNS = ["seed", "team_size", "period", "team_share_percent", "team_share_percent_late"]


def _write_csv(path: Path, columns, rows) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for row in rows:
            w.writerow([row[c] for c in columns])
    os.replace(tmp, path)


def write_tables(out: Path, results: dict, specs, prefix: str = "") -> tuple[Path, Path]:
    robot_rows, team_rows = [], []
    for spec in specs:
        r = results[spec.name]
        base = {"seed": spec.seed, "team_size": len(spec.team), "period": spec.period}
        for rob in r["robots"]:
            if rob["blind"]:
                continue
            robot_rows.append({**base, "robot": rob["id"], "area": rob["area"], "nodes": rob["nodes"],
                               "not_own": rob["not_own"], "share_percent": f"{rob['share_percent']:.4f}"})
        team_rows.append({**base, "team_share_percent": f"{r['team_share_percent']:.4f}",
                          "team_share_percent_late": f"{r['team_share_percent_late']:.4f}"})
    key = lambda row: (row["team_size"], row["period"], row["seed"], row.get("robot", 0))  # noqa: E731
    robots_csv, teams_csv = out / f"{prefix}results.csv", out / f"{prefix}teams.csv"
    _write_csv(robots_csv, ROBOT_COLUMNS, sorted(robot_rows, key=key))
    _write_csv(teams_csv, TEAM_COLUMNS, sorted(team_rows, key=key))
    return robots_csv, teams_csv


def grid_specs(teams, periods, seeds, rounds, prefix="grid", **kw) -> list:
    if not periods:
        raise ValueError("the period list is empty: give e.g. --periods 5,15,25")
    if not teams:
        raise ValueError("the team-size list is empty: give e.g. --teams 2,3,4,5")
    for p in periods:
        if p <= 0:
            raise ValueError(f"period {p} must be a positive number of rounds")
    for n in teams:
        team_of(n)
    if seeds <= 0:
        raise ValueError(f"--seeds must be positive, got {seeds}")
    return [RunSpec(f"{prefix}_n{n}_p{p}_s{s}", team_of(n), p, s, rounds, **kw)
            for n in teams for p in periods for s in range(seeds)]


def curves(results: dict, specs, key: str = "team_share_percent") -> dict:
    """{team size: (periods [P], share [seeds, P])} from the runs of a grid."""
    table = {}
    for spec in specs:
        table.setdefault(len(spec.team), {}).setdefault(spec.period, {})[spec.seed] = results[spec.name][key]
    out = {}
    for n, by_period in sorted(table.items()):
        periods = sorted(by_period)
        seeds = sorted(by_period[periods[0]])
        out[n] = (np.array(periods, dtype=float), np.array([[by_period[p][s] for p in periods] for s in seeds]))
    return out


# ------------------------------------------------------------------ sweep command


def _check_dataset_long_enough(ds, rounds: int, loop: bool, team_sizes) -> None:
    if rounds > ds.frames and not loop:
        raise ValueError(f"the dataset has {ds.frames} frames per robot, too short for {rounds} rounds: "
                         f"record a longer one (robot-team dataset --frames {rounds}) or pass --loop")
    missing = [r for n in team_sizes for r in team_of(n) if r not in ds.robots]
    if missing:
        raise ValueError(f"robot {missing[0]} is not in dataset {ds.path} (needed for team size {max(team_sizes)})")


def cmd_sweep(args) -> int:
    from sim.dataset import open_dataset

    ds = open_dataset(args.dataset)
    rounds = args.rounds or ds.frames
    _check_dataset_long_enough(ds, rounds, args.loop, args.teams)
    specs = grid_specs(args.teams, args.periods, args.seeds, rounds, prefix="sweep", loop=args.loop,
                       frame_skip=args.frame_skip)
    out = Path(args.out)
    start = time.perf_counter()
    results = run_specs(ds.path, out, specs, jobs=args.jobs, progress=not args.quiet, desc="sweep")
    robots_csv, teams_csv = write_tables(out, results, specs)
    print(f"{len(specs)} runs ({sum(len(s.team) for s in specs)} memories) in {time.perf_counter() - start:.1f} s: "
          f"{robots_csv}, {teams_csv}")
    for n, (periods, share) in curves(results, specs).items():
        means = ", ".join(f"p{int(p)} {m:.1f}" for p, m in zip(periods, share.mean(axis=0)))
        print(f"  team of {n}: mean share % over {share.shape[0]} seed(s): {means}")
    return 0


# ------------------------------------------------------------------ reproduce


@dataclass(frozen=True)
class Scale:
    """How big a reproduction is: the paper's (reproduce) or a small one (demo)."""
    frames: int = 2500
    dataset_seed: int = 0
    seeds: int = 5
    teams: tuple = PAPER_TEAMS
    periods: tuple = PAPER_PERIODS
    fine_periods: tuple = FINE_PERIODS
    study_teams: tuple = (3, 5)
    study_periods: tuple = (5, 25, 55)
    study_seeds: int = 3
    study_lengths: tuple = (2500, 5000, 10000)


DEMO_SCALE = Scale(frames=1200, seeds=2, teams=PAPER_TEAMS, periods=PAPER_PERIODS,
                   fine_periods=tuple(range(2, 41, 4)), study_teams=(3, 5), study_periods=(5, 25, 55), study_seeds=2,
                   study_lengths=(1200, 4800))


def ensure_dataset(path: Path, frames: int, seed: int = 0, progress: bool = True):
    """The experiment's dataset: reused when a valid one of that size is already there."""
    from sim.config import SimConfig
    from sim.dataset import DatasetError, open_dataset, record

    path = Path(path)
    try:
        ds = open_dataset(path)
        if ds.frames == frames and ds.manifest["seed"] == seed and set(ds.robots) >= set(ROBOT_AREAS):
            for r in ds.robots:
                ds.load(r)  # checksums
            return ds, 0.0
    except DatasetError:
        pass
    start = time.perf_counter()
    record(SimConfig(seed=seed, frames=frames), path, force=True, progress=progress)
    return open_dataset(path), time.perf_counter() - start


def reproduce(out: Path, scale: Scale, jobs: int = 2, progress: bool = True, name: str = "reproduce") -> Path:
    from team.report import write_report

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    timings = {}
    ds, timings["dataset"] = ensure_dataset(out / "dataset", scale.frames, seed=scale.dataset_seed,
                                           progress=progress)
    rounds = scale.frames

    grid = grid_specs(scale.teams, scale.periods, scale.seeds, rounds, prefix="grid")
    fine = grid_specs((3,), scale.fine_periods, scale.seeds, rounds, prefix="fine")
    showcase = [RunSpec("figures_n5_p15", team_of(5), 15, 0, rounds, figures=True, log_messages=True),
                RunSpec("blind_n4_p15", team_of(4), 15, 0, rounds, blind=True, figures=True, log_messages=True)]
    blind_seeds = [RunSpec(f"blind_n4_p15_s{s}", team_of(4), 15, s, rounds, blind=True)
                   for s in range(1, scale.seeds)]
    study = []
    for length in scale.study_lengths:
        for skip in (False, True):
            specs = grid_specs(scale.study_teams, scale.study_periods, scale.study_seeds, length,
                               prefix=f"study_L{length}_{'skip' if skip else 'noskip'}",
                               loop=length > rounds, frame_skip=skip, tags={"length": length, "skip": skip})
            # The flows of foreign nodes are counted on seed 0 (counting doubles a run's cost).
            study += [replace(s, instrument=s.seed == 0) for s in specs]

    stages = [("grid", grid), ("fine sweep", fine), ("blind and figures", showcase + blind_seeds), ("study", study)]
    results = {}
    for stage, specs in stages:
        start = time.perf_counter()
        results.update(run_specs(ds.path, out, specs, jobs=jobs, progress=progress, desc=stage))
        timings[stage] = time.perf_counter() - start
    write_tables(out, results, grid)
    write_tables(out, results, fine, prefix="fine_sweep_")
    start = time.perf_counter()
    write_report(out, ds, scale, results, grid=grid, fine=fine, showcase=showcase, blind=[showcase[1]] + blind_seeds,
                 study=study, timings=timings, name=name)
    timings["figures and report"] = time.perf_counter() - start
    _write_timings(out, timings)
    return out


def _write_timings(out: Path, timings: dict) -> None:
    from team.run import write_json_atomic

    write_json_atomic(out / "timings.json", {k: round(v, 2) for k, v in timings.items()}, sort_keys=False)


def cmd_reproduce(args) -> int:
    scale = Scale(seeds=args.seeds)
    start = time.perf_counter()
    out = reproduce(Path(args.out), scale, jobs=args.jobs, progress=not args.quiet)
    timings = json.loads((out / "timings.json").read_text())
    print(f"reproduced in {time.perf_counter() - start:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in timings.items())})")
    print(f"report: {out / 'report.md'}; Figure 5: {out / 'figure5.png'}; fits: {out / 'fits.json'}")
    return 0


def cmd_demo(args) -> int:
    start = time.perf_counter()
    out = reproduce(Path(args.out), DEMO_SCALE, jobs=args.jobs, progress=not args.quiet, name="demo")
    print(f"demo finished in {time.perf_counter() - start:.0f} s. Look at:")
    print(f"  {out / 'report.md'}              our numbers beside the paper's")
    print(f"  {out / 'figure5.png'}            share % against sharing period (paper's Figure 5)")
    print(f"  {out / 'dataset' / 'contact_sheet.png'}  what the five cameras see")
    print(f"  {out / 'runs' / 'figures_n5_p15'}/robot3_memory.png  a memory graph (paper's Figure 1)")
    return 0


def add_commands(sub) -> None:
    from team.cli import _int_list as _ints

    p = sub.add_parser("sweep", help="every team size x period x seed on a dataset (resumable)")
    p.add_argument("dataset")
    p.add_argument("--out", required=True)
    p.add_argument("--teams", type=_ints("--teams"), default=list(PAPER_TEAMS), help="team sizes (default 2,3,4,5)")
    p.add_argument("--periods", type=_ints("--periods"), default=list(PAPER_PERIODS), help="periods (default 5,15,...,55)")
    p.add_argument("--seeds", type=int, default=1, help="learning seeds per configuration (default 1)")
    p.add_argument("--rounds", type=int, default=None, help="rounds per run (default: the dataset's frames)")
    p.add_argument("--loop", action="store_true", help="replay the patrol for runs longer than the dataset")
    p.add_argument("--frame-skip", action="store_true", help="the paper's optional frame skipping")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("reproduce", help="the paper's section 4: dataset, grid, fine sweep, fits, figures, report")
    p.add_argument("--out", required=True)
    p.add_argument("--seeds", type=int, default=5, help="learning seeds per configuration (default 5)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("demo", help="the reproduce pipeline at a small scale (a few minutes)")
    p.add_argument("--out", required=True)
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_demo)
