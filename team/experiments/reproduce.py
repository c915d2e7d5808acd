"""The paper's section 4 from one command: ``reproduce``, and ``demo`` at a small scale.

The dataset, the paper's grid (teams of 2-5, periods 5-55: 24 runs, 84 memories), the
fine sweep (3 robots, periods 2-40), a blind-robot run, a study of what the trend
depends on, the fits, the figures and ``report.md``.

Seeds: one recorded dataset (its own seed) is replayed by K learning seeds 0..K-1; a
learning seed sets the memories' random start nodes and the robots' choice of cluster.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

from common.files import write_json
from sim.config import ROBOT_AREAS, SimConfig
from sim.dataset import DatasetError, open_dataset, record
from team.experiments.report import write_report
from team.experiments.sweep import RunSpec, SweepError, grid_specs, prepare_out, run_specs, team_of, write_tables

PAPER_TEAMS = (2, 3, 4, 5)
PAPER_PERIODS = (5, 15, 25, 35, 45, 55)
FINE_PERIODS = tuple(range(2, 41, 2))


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

    def validate(self) -> None:
        if self.seeds <= 0:
            raise SweepError(f"--seeds must be a positive number of learning seeds, got {self.seeds}")
        if self.frames <= 0:
            raise SweepError(f"the dataset needs a positive number of frames, got {self.frames}")


DEMO_SCALE = Scale(frames=1200, seeds=2, teams=PAPER_TEAMS, periods=PAPER_PERIODS,
                   fine_periods=tuple(range(2, 41, 4)), study_teams=(3, 5), study_periods=(5, 25, 55), study_seeds=2,
                   study_lengths=(1200, 4 * 1200))


def ensure_dataset(path: Path, frames: int, seed: int = 0, progress: bool = True):
    """The experiment's dataset: reused when a valid one of that size is already there."""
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


def plan(scale: Scale) -> dict:
    """Every run of a reproduction, by stage."""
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
    return {"grid": grid, "fine": fine, "showcase": showcase, "blind_seeds": blind_seeds, "study": study}


def reproduce(out: Path, scale: Scale, jobs: int = 2, progress: bool = True, name: str = "reproduce") -> Path:
    scale.validate()
    runs = plan(scale)  # every argument is checked before any work
    out = prepare_out(Path(out), name)
    timings = {}
    ds, timings["dataset"] = ensure_dataset(out / "dataset", scale.frames, seed=scale.dataset_seed,
                                           progress=progress)
    stages = [("grid", runs["grid"]), ("fine sweep", runs["fine"]),
              ("blind and figures", runs["showcase"] + runs["blind_seeds"]), ("study", runs["study"])]
    results = {}
    for stage, specs in stages:
        start = time.perf_counter()
        results.update(run_specs(ds, out, specs, jobs=jobs, progress=progress, desc=stage))
        timings[stage] = time.perf_counter() - start
    write_tables(out, results, runs["grid"])
    write_tables(out, results, runs["fine"], prefix="fine_sweep_")
    start = time.perf_counter()
    showcase = runs["showcase"]
    write_report(out, ds, scale, results, grid=runs["grid"], fine=runs["fine"], showcase=showcase,
                 blind=[showcase[1]] + runs["blind_seeds"], study=runs["study"], timings=timings, name=name)
    timings["figures and report"] = time.perf_counter() - start
    write_json(out / "timings.json", {k: round(v, 2) for k, v in timings.items()}, sort_keys=False)
    return out
