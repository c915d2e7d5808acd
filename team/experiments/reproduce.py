"""The paper's section 4 from one command: ``reproduce``, and ``demo`` at a small scale.

The datasets, the paper's grid (teams of 2-5, periods 5-55: 24 runs, 84 memories), the
fine sweep (3 robots, periods 2-40), a blind-robot run, a study of what the trend
depends on, the fits, the figures and ``report.md``; and what sharing is worth: held-out
queries with the no-sharing and central baselines, a robot's death, a late joiner, and
the grid again on one-pass recordings (the paper's single walks).

Seeds: D training datasets (seeds ``dataset_seed`` + 0..D-1, the first in ``dataset/``,
the others in ``dataset_d<k>/``) are each replayed by K learning seeds 0..K-1; a
learning seed sets the memories' random start nodes and the robots' choice of cluster.
Each training dataset has its held-out query dataset (``queries_d<k>/``, seed
``QUERY_SEED_OFFSET`` + its seed: the same places seen anew) and its one-pass twin
(``one_pass_d<k>/``: the same seed, the route driven once). The grid and the fine sweep
run on every training dataset, so their intervals are over seeds and datasets; the
blind-robot runs and the study run on the first dataset only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

from common.files import write_json
from sim.config import ConfigError, SimConfig
from sim.simulation import lap_speeds
from sim.dataset import DatasetError, open_dataset, record
from team.experiments.report import write_report
from team.experiments.engine import engine_or_local
from team.experiments.engine import run_groups
from team.experiments.sweep import RunSpec, SweepError, grid_specs, prepare_out, team_of, write_tables
from team.experiments.worth import render_worth, worth_numbers

PAPER_TEAMS = (2, 3, 4, 5)
PAPER_PERIODS = (5, 15, 25, 35, 45, 55)
FINE_PERIODS = tuple(range(2, 41, 2))
QUERY_SEED_OFFSET = 1000  # a query dataset's seed: this plus its training dataset's seed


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
    datasets: int = 3                 # training datasets (each with its query dataset)
    event_teams: tuple = (3, 5)       # a robot's death and a late joiner
    event_periods: tuple = (5, 25, 55)
    event_seeds: int = 3
    one_pass: bool = True             # the grid again on one-pass recordings

    @property
    def query_frames(self) -> int:
        """Frames of a query dataset: half a training recording, about one pass of the route."""
        return max(1, self.frames // 2)

    def validate(self) -> None:
        if self.seeds <= 0:
            raise SweepError(f"--seeds must be a positive number of learning seeds, got {self.seeds}")
        if self.datasets <= 0:
            raise SweepError(f"--datasets must be a positive number of training datasets, got {self.datasets}")
        if self.one_pass:
            try:
                lap_speeds(SimConfig(frames=self.frames, laps=1.0))
            except ConfigError:
                raise SweepError(f"the one-pass recordings cannot drive a whole route in {self.frames} frames "
                                 f"(the longest route needs more at the robots' top speed): use more frames, or "
                                 f"leave the one-pass grid out") from None
        if self.frames <= 0:
            raise SweepError(f"the dataset needs a positive number of frames, got {self.frames}")


DEMO_SCALE = Scale(frames=1200, seeds=2, teams=PAPER_TEAMS, periods=PAPER_PERIODS,
                   fine_periods=tuple(range(2, 41, 4)), study_teams=(3, 5), study_periods=(5, 25, 55), study_seeds=2,
                   study_lengths=(1200, 4 * 1200), datasets=1, event_teams=(3,), event_periods=(5, 25, 55),
                   event_seeds=2, one_pass=False)  # one pass of the road takes more than 1200 frames


def ensure_dataset(path: Path, frames: int, seed: int = 0, progress: bool = True, laps: float | None = None):
    """An experiment's dataset: reused when a valid one of that recording is already there."""
    path = Path(path)
    config = SimConfig(seed=seed, frames=frames) if laps is None else SimConfig(seed=seed, frames=frames, laps=laps)
    try:
        ds = open_dataset(path)
        if ds.manifest.get("config") == config.to_dict() and set(ds.robots) >= set(config.robot_ids):
            for r in ds.robots:
                ds.load(r)  # checksums
            return ds, 0.0
    except DatasetError:
        pass
    start = time.perf_counter()
    record(config, path, jobs=None, force=True, progress=progress)
    return open_dataset(path), time.perf_counter() - start


def _reusable(path: Path, config: SimConfig) -> bool:
    """Whether ``path`` holds a valid dataset of that recording (ensure_dataset's test)."""
    try:
        ds = open_dataset(path)
        if ds.manifest.get("config") == config.to_dict() and set(ds.robots) >= set(config.robot_ids):
            for r in ds.robots:
                ds.load(r)  # checksums
            return True
    except DatasetError:
        pass
    return False


def _record_one(config: SimConfig, path: str) -> float:
    """A pool worker's recording: all the cameras in this one process; its CPU seconds."""
    start = time.process_time()
    record(config, Path(path), jobs=1, force=True, progress=False)
    return time.process_time() - start


def record_datasets(recordings, pool=None, progress: bool = True):
    """Record each ``(key, directory, SimConfig)`` of ``recordings`` that is not already
    there (as :func:`ensure_dataset` would); yields (key, seconds) per recording, 0.0 for
    one reused. With ``pool`` (a :class:`team.experiments.sweep.RunPool`), each recording
    runs on one worker, the longest first, and the seconds are its CPU seconds; without,
    one after another as ``robot-team dataset`` records (its wall seconds). The frames are
    the same either way (each process runs all the physics)."""
    todo = []
    for key, path, config in recordings:
        if _reusable(path, config):
            yield key, 0.0
        else:
            todo.append((key, path, config))
    if pool is None or len(todo) < 2:
        for key, path, config in todo:
            yield key, ensure_dataset(path, config.frames, seed=config.seed, progress=progress, laps=config.laps)[1]
        return
    from tqdm import tqdm

    todo.sort(key=lambda t: -t[2].frames * len(t[2].robots))
    done = []
    bar = tqdm(total=len(todo), desc="datasets", unit="dataset", disable=not progress, dynamic_ncols=True,
               leave=False)
    try:
        pool.call([(_record_one, (config, str(path)), key) for key, path, config in todo],
                  lambda key, seconds: (done.append((key, seconds)), bar.update(1)))
    finally:
        bar.close()
    yield from done


def ensure_training_datasets(out: Path, count: int, first_seed: int, frames: int, progress: bool = True):
    """``count`` training datasets of ``frames`` frames in ``out`` (``training_dirs``), each
    with its held-out query dataset of half as many, reused when already recorded: returns
    ({k: training Dataset}, {k: query dataset directory}, seconds spent recording)."""
    training, queries, seconds = {}, {}, 0.0
    for d in training_dirs(count, first_seed):
        k = d["index"]
        training[k], t = ensure_dataset(out / d["train"], frames, seed=d["seed"], progress=progress)
        _, t2 = ensure_dataset(out / d["queries"], max(1, frames // 2), seed=d["query_seed"], progress=progress)
        queries[k] = out / d["queries"]
        seconds += t + t2
    return training, queries, seconds


def dataset_dirs(scale: Scale) -> list[dict]:
    """Per training dataset: its directory names and seed."""
    return training_dirs(scale.datasets, scale.dataset_seed)


def training_dirs(count: int, first_seed: int = 0) -> list[dict]:
    """Per training dataset k (seed ``first_seed`` + k): its directory, its query
    dataset's and its one-pass twin's, and their seeds."""
    out = []
    for k in range(count):
        seed = first_seed + k
        out.append({"index": k, "seed": seed, "train": "dataset" if k == 0 else f"dataset_d{k}",
                    "queries": f"queries_d{k}", "query_seed": QUERY_SEED_OFFSET + seed, "one_pass": f"one_pass_d{k}"})
    return out


def plan(scale: Scale, out: Path = Path(".")) -> dict:
    """Every run of a reproduction, by stage; the grid, fine sweep, event and one-pass
    runs of dataset k carry ``tags["dataset"] = k`` and run on that dataset."""
    rounds = scale.frames
    grid, fine, deaths, joins, one_pass = [], [], [], [], []
    for d in dataset_dirs(scale):
        k, tag = d["index"], {"dataset": d["index"]}
        queries = str(Path(out) / d["queries"])
        infix = "" if k == 0 else f"_d{k}"
        grid += grid_specs(scale.teams, scale.periods, scale.seeds, rounds, prefix=f"grid{infix}", queries=queries,
                           central=True, tags=tag)
        fine += grid_specs((3,), scale.fine_periods, scale.seeds, rounds, prefix=f"fine{infix}", tags=tag)
        every = max(1, rounds // 20)
        for n in scale.event_teams:
            for p in scale.event_periods:
                for s in range(scale.event_seeds):
                    # Robot 1 dies half-way; in the join runs, robot n joins a quarter of the way in.
                    deaths.append(RunSpec(f"death{infix}_n{n}_p{p}_s{s}", team_of(n), p, s, rounds,
                                          events=((rounds // 2, 1, "kill"),), queries=queries, query_every=every,
                                          tags={**tag, "event": "kill"}))
                    # A joiner is traced five times as often: its first rounds are the question.
                    joins.append(RunSpec(f"join{infix}_n{n}_p{p}_s{s}", team_of(n), p, s, rounds,
                                         events=((rounds // 4, n, "join"),), queries=queries,
                                         query_every=max(1, every // 5),
                                         tags={**tag, "event": "join"}))
        if scale.one_pass:
            one_pass += grid_specs(scale.teams, scale.periods, scale.seeds, rounds, prefix=f"onepass_d{k}",
                                   queries=queries, tags={**tag, "one_pass": True})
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
    return {"grid": grid, "fine": fine, "showcase": showcase, "blind_seeds": blind_seeds, "study": study,
            "deaths": deaths, "joins": joins, "one_pass": one_pass}


def reproduce(out: Path, scale: Scale, jobs: int = 2, progress: bool = True, name: str = "reproduce",
              engine=None) -> Path:
    """``engine``: where the runs go (:mod:`team.experiments.engine`; None: a
    ``LocalEngine`` of ``jobs`` processes), started here before any work, so that an
    unreachable scheduler fails at once, and closed once the runs are done (an engine
    starts again on its next use).

    Not a :class:`team.experiments.study.Study`: its datasets are recorded on the pool of
    workers that then runs every stage at once, each stage timed by its runs' CPU seconds,
    and :func:`team.experiments.report.write_report` writes its tables, summary and figures."""
    scale.validate()
    plan(scale)  # every argument is checked before any work
    out = prepare_out(Path(out), name)
    with engine_or_local(engine, jobs) as engine:
        engine.start()
        runs = plan(scale, out)
        timings = {"dataset": 0.0, "more training datasets": 0.0, "query datasets": 0.0, "one-pass datasets": 0.0}
        recordings = []  # (timing key, directory, config)
        for d in dataset_dirs(scale):
            k = d["index"]
            recordings.append(("dataset" if k == 0 else "more training datasets", out / d["train"],
                               SimConfig(seed=d["seed"], frames=scale.frames)))
            recordings.append(("query datasets", out / d["queries"], SimConfig(seed=d["query_seed"],
                                                                                frames=scale.query_frames)))
            if scale.one_pass:
                recordings.append(("one-pass datasets", out / d["one_pass"],
                                   SimConfig(seed=d["seed"], frames=scale.frames, laps=1.0)))
        # One pool of workers for everything (a local engine's): the missing datasets are
        # recorded first, each by one worker (two recordings at once cost less than one on two
        # processes, which both run the physics), then every stage's runs go to the same workers at once, the costliest
        # first (the workers start and read each dataset once, and no stage waits for another's
        # last run). Each stage is timed by the CPU seconds of its runs or recordings, the whole
        # by the wall clock.
        start = time.perf_counter()
        for key, seconds in record_datasets(recordings, engine.pool, progress=progress):
            timings[key] += seconds
        timings["datasets (wall)"] = time.perf_counter() - start
        training = {d["index"]: open_dataset(out / d["train"]) for d in dataset_dirs(scale)}
        one_pass = ({d["index"]: open_dataset(out / d["one_pass"]) for d in dataset_dirs(scale)}
                    if scale.one_pass else {})
        ds = training[0]
        stages = [("grid", runs["grid"], training), ("fine sweep", runs["fine"], training),
                  ("blind and figures", runs["showcase"] + runs["blind_seeds"], {0: ds}),
                  ("study", runs["study"], {0: ds}), ("death and join", runs["deaths"] + runs["joins"], training),
                  ("one-pass grid", runs["one_pass"], one_pass)]
        groups = {}  # by dataset: every stage's runs on it
        for stage, specs, datasets in stages:
            for k, dset in datasets.items():
                mine = [s for s in specs if s.tags.get("dataset", 0) == k]
                if mine:
                    groups.setdefault(str(dset.path), (dset, []))[1].extend(mine)
        cpu = {}
        start = time.perf_counter()
        results = run_groups(out, list(groups.values()), progress=progress, desc="runs", engine=engine, cpu=cpu)
        engine.close()  # the runs are done: the engine's workers go before the figures and report (it starts again if used)
    for stage, specs, _ in stages:
        if specs:
            timings[stage] = sum(cpu.get(s.name, 0.0) for s in specs)  # CPU seconds of the stage's runs
    timings["runs (wall)"] = time.perf_counter() - start
    write_tables(out, results, runs["grid"])
    write_tables(out, results, runs["fine"], prefix="fine_sweep_")
    start = time.perf_counter()
    showcase = runs["showcase"]
    worth = worth_numbers(out, results, runs, training, dataset_dirs(scale))
    timings["worth numbers"] = time.perf_counter() - start
    start = time.perf_counter()
    write_report(out, ds, scale, results, grid=runs["grid"], fine=runs["fine"], showcase=showcase,
                 blind=[showcase[1]] + runs["blind_seeds"], study=runs["study"], timings=timings, name=name,
                 worth=worth, worth_markdown=render_worth(worth), datasets=len(training))
    timings["figures and report"] = time.perf_counter() - start
    write_json(out / "timings.json", {k: round(v, 2) for k, v in timings.items()}, sort_keys=False)
    return out
