"""The team's replay against its memories and the compute floor: 5 robots, period 5, 2500 rounds.

    .venv/bin/python benchmarks/bench_team.py [DATASET] [--repeats 3]

Without DATASET it records (once, then reuses) a 2500-frame dataset in out/bench-dataset.
One core (OPENBLAS_NUM_THREADS=1 unless set). Side by side in one process, interleaved,
best of ``--repeats``:

* the replay (``Team.run`` without observers: Algorithm 2, own frames, keyframes, cluster
  choice, broadcasts), rounds between broadcasts run robot by robot (the default);
* the same replay round by round (``Team.run(windows=False)``), the baseline the
  windows are measured against; the memories are checked byte-identical;
* the replay round by round with the numpy reference step (``kernel="numpy"``), the
  baseline of the compiled step;
* the replay with a no-op observer, and with the experiments' share trace and flow
  counters (both run round by round: observers see every round);
* bare GNGs fed the very inputs the team's memories got (recorded once by an observer,
  each robot's in its order, with its memory's start nodes: the resulting memories are
  checked byte-identical to the team's), robot after robot;
* the compute floor of those inputs: per input one GEMV of the robot's final 50 nodes
  with cached squared norms and an argmin, in the same order;
* the GNG inputs inside a replay: a replay (windows, no observers) with every
  ``partial_fit`` call timed, their sum.

Targets (issue 13): the replay at most 1 s on one core (not counting the interpreter's
start-up or the dataset's loading); one GNG input at most 1.5x the floor.
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from memory import GrowingNeuralGas  # noqa: E402
from recorded import bench_dataset  # noqa: E402  (benchmarks/recorded.py, beside this script)
from team.sources import DatasetSource  # noqa: E402
from team.experiments.observers import ForeignFlows, ShareTrace  # noqa: E402
from team.team import Team, TeamConfig, TeamObserver  # noqa: E402

REPLAY_TARGET_S = 1.0
FLOOR_TARGET = 1.5


class Recorder(TeamObserver):
    """Every memory input, per robot in its order: (x, provenance)."""

    def __init__(self):
        self.inputs = {}

    def before_input(self, robot, x, q, kind):
        self.inputs.setdefault(robot.id, []).append((x, q))


def same_memories(a, b) -> bool:
    return all(np.array_equal(ra.memory._rows, rb.memory._rows) and np.array_equal(ra.memory._istate, rb.memory._istate)
               and np.array_equal(ra.memory._fstate, rb.memory._fstate) for ra, rb in zip(a.robots, b.robots))


def time_bare(config: TeamConfig, inputs: dict) -> tuple[float, list]:
    gc.collect()
    streams = config.streams()
    memories = [GrowingNeuralGas(dim=4800, sources=list(config.sources), params=config.gng,
                                 random_state=streams[rid][0]) for rid in config.members]
    start = time.perf_counter()
    for rid, memory in zip(config.members, memories):
        fit = memory.partial_fit
        for x, q in inputs[rid]:
            fit(x, q)
    return time.perf_counter() - start, memories


def time_floor(team: Team, inputs: dict) -> float:
    gc.collect()
    start = time.perf_counter()
    for robot in team.robots:
        weights = np.ascontiguousarray(robot.memory.weights_)
        sq_norms = np.einsum("ij,ij->i", weights, weights).astype(np.float64)
        dots = np.empty(len(weights), dtype=np.float32)
        rank = np.empty(len(weights), dtype=np.float64)
        sink = 0
        for x, _ in inputs[robot.id]:
            np.matmul(weights, x, out=dots)
            np.multiply(dots, -2.0, out=rank)
            np.add(rank, sq_norms, out=rank)
            sink += int(rank.argmin())
    return time.perf_counter() - start


def time_inputs_inside(config: TeamConfig, source) -> tuple[float, float]:
    """A replay (windows, no observers) with each partial_fit call timed: (the calls' total, the replay's)."""
    gc.collect()
    team = Team(config)
    spent = [0.0]
    clock = time.perf_counter
    for robot in team.robots:
        def timed(x, provenance, fit=robot.memory.partial_fit):
            t0 = clock()
            fit(x, provenance)
            spent[0] += clock() - t0
        robot.memory.partial_fit = timed  # the instance's attribute: Robot.learn calls it
    start = clock()
    team.run(source, progress=False)
    return spent[0], clock() - start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", nargs="?", help="recorded dataset directory (default: out/bench-dataset)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    ds = bench_dataset(args.dataset)
    rounds = min(2500, ds.frames)
    team_ids = (1, 2, 3, 4, 5)
    source = DatasetSource(ds, team_ids, rounds)
    config = TeamConfig(team=team_ids, period=5, seed=0, rounds=rounds)
    Team(config).run(source, progress=False)  # warm: the compiled kernel loaded, the frames read

    recorder = Recorder()
    recorded = Team(config, observers=[recorder]).run(source, progress=False)
    inputs = recorder.inputs
    n_inputs = sum(len(v) for v in inputs.values())

    kinds = {
        "replay (windows robot by robot)": (lambda: [], True),
        "replay round by round": (lambda: [], False),
        "round by round, numpy kernel": ("numpy", False),
        "a no-op observer": (lambda: [TeamObserver()], True),
        "share trace + foreign flows": (lambda: [ShareTrace(config), ForeignFlows(config)], True),
    }
    best = dict.fromkeys(kinds, float("inf"))
    best_bare = best_floor = float("inf")
    best_inside = (float("inf"), float("inf"))
    identical = True
    for _ in range(args.repeats):
        for name, (make, windows) in kinds.items():
            if make == "numpy":  # the same team, its memories with the reference step
                team = Team(config)
                streams = config.streams()
                for robot in team.robots:
                    robot.memory = GrowingNeuralGas(dim=4800, sources=list(config.sources), params=config.gng,
                                                    random_state=streams[robot.id][0], kernel="numpy")
            else:
                team = Team(config, observers=make())
            gc.collect()
            start = time.perf_counter()
            team.run(source, progress=False, windows=windows)
            best[name] = min(best[name], time.perf_counter() - start)
            identical &= same_memories(team, recorded)
        t_bare, memories = time_bare(config, inputs)
        best_bare = min(best_bare, t_bare)
        identical &= all(np.array_equal(m._rows, r.memory._rows) and np.array_equal(m._istate, r.memory._istate)
                         for m, r in zip(memories, recorded.robots))
        best_floor = min(best_floor, time_floor(recorded, inputs))
        inside = time_inputs_inside(config, source)
        best_inside = min(best_inside, inside)

    t_team = best["replay (windows robot by robot)"]
    us = 1e6 / n_inputs
    print(f"team of 5, period 5, {rounds} rounds, {n_inputs:,} GNG inputs, {recorded.bus.sent} broadcasts; "
          f"one core (OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}), best of {args.repeats}, "
          f"interleaved; memories byte-identical in every run: {identical}")
    print()
    print(f"  {'':34} {'s':>6} {'us/input':>9} {'x floor':>8}")
    for name, t in best.items():
        print(f"  {name:34} {t:6.2f} {t * us:9.1f} {t / best_floor:8.2f}")
    print(f"  {'bare GNGs, the same inputs':34} {best_bare:6.2f} {best_bare * us:9.1f} {best_bare / best_floor:8.2f}")
    print(f"  {'floor: GEMV + norms + argmin, 50':34} {best_floor:6.2f} {best_floor * us:9.1f} {1.0:8.2f}")
    print(f"  {'partial_fit calls inside a replay':34} {best_inside[0]:6.2f} {best_inside[0] * us:9.1f} "
          f"{best_inside[0] / best_floor:8.2f}   (each call timed; that replay took {best_inside[1]:.2f} s)")
    print()
    print(f"  replay: {t_team:.2f} s (target <= {REPLAY_TARGET_S:.0f} s); {rounds / t_team:,.0f} rounds/s")
    print(f"  replay per input / floor:     {t_team / best_floor:5.2f}x  (the whole replay, keyframes, clusters "
          f"and messages included: not the target's measure, the next line is)")
    print(f"  GNG input inside the replay / floor: {best_inside[0] / best_floor:5.2f}x  (target <= {FLOOR_TARGET}x)")
    print(f"  bare GNG per input / floor:   {best_bare / best_floor:5.2f}x  (target <= {FLOOR_TARGET}x)")
    print(f"  replay / bare GNGs:           {t_team / best_bare:5.2f}x  "
          f"({(t_team - best_bare) / rounds * 1e6:+.0f} us per round for the team's own work)")
    print(f"  windows against round by round: {best['replay round by round'] / t_team:5.2f}x faster")
    print(f"  compiled step against numpy, round by round: "
          f"{best['round by round, numpy kernel'] / best['replay round by round']:5.2f}x faster; the replay "
          f"against numpy round by round: {best['round by round, numpy kernel'] / t_team:5.2f}x faster")
    for name in ("a no-op observer", "share trace + foreign flows"):
        print(f"  {name:30s} {best[name] / best['replay round by round']:5.2f}x the replay round by round")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
