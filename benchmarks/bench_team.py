"""Overhead of the team over its memories: a 5-robot team replaying 2500 frames at period 5.

    .venv/bin/python benchmarks/bench_team.py [DATASET]

Without DATASET it records (once, then reuses) a 2500-frame dataset in
out/bench-dataset. Prints rounds per second of the team (Algorithm 2: own frames,
keyframes, cluster choice, broadcasts, tracing) and, side by side in the same process,
the time of feeding the same inputs to bare GNGs, so the team's own cost is visible.
Target: the 2500-round replay in under 3 s on one core.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from memory import GNGParams, GrowingNeuralGas  # noqa: E402
from recorded import bench_dataset  # noqa: E402  (benchmarks/recorded.py, beside this script)
from sim.simulation import to_float  # noqa: E402
from team.sources import DatasetSource  # noqa: E402
from team.experiments.observers import ForeignFlows, ShareTrace  # noqa: E402
from team.team import Team, TeamConfig, TeamObserver  # noqa: E402


def main() -> int:
    ds = bench_dataset(sys.argv[1] if len(sys.argv) > 1 else None)
    rounds = min(2500, ds.frames)
    team_ids = (1, 2, 3, 4, 5)
    source = DatasetSource(ds, team_ids, rounds)
    config = TeamConfig(team=team_ids, period=5, seed=0, rounds=rounds)

    # Observers side by side, best of 3 each, interleaved: none, a no-op observer (the
    # cost of the hooks themselves), and the experiments' share trace and flow counters.
    kinds = {"no observers": lambda: [], "a no-op observer": lambda: [TeamObserver()],
             "share trace + foreign flows": lambda: [ShareTrace(config), ForeignFlows(config)]}
    best = dict.fromkeys(kinds, float("inf"))
    for _ in range(3):
        for name, make in kinds.items():
            team = Team(config, observers=make())
            start = time.perf_counter()
            team.run(source, progress=False)
            best[name] = min(best[name], time.perf_counter() - start)
    t_team = best["no observers"]
    team = Team(config)
    team.run(source, progress=False)
    inputs = sum(r.memory.n_inputs_ for r in team.robots)

    # The same number of inputs into bare memories: each robot's own frames, then as
    # many keyframe-like inputs (frames of the teammates) as it received.
    frames = {r: to_float(source.frames[r]) for r in team_ids}
    sources = config.sources
    start = time.perf_counter()
    for robot in team.robots:
        gng = GrowingNeuralGas(dim=4800, sources=list(sources), params=GNGParams(), random_state=0)
        own = frames[robot.id]
        others = np.vstack([frames[r] for r in team_ids if r != robot.id])
        for k in range(rounds):
            gng.partial_fit(own[k], provenance=robot.name)
        for k in range(robot.received):
            gng.partial_fit(others[k % len(others)], provenance=robot.name)
    t_bare = time.perf_counter() - start

    print(f"team of 5, period 5, {rounds} rounds: {t_team:.2f} s = {rounds / t_team:,.0f} rounds/s "
          f"({inputs:,} GNG inputs, {team.bus.sent} broadcasts; target < 3 s on one core)")
    print(f"the same {inputs:,} inputs into bare GNGs: {t_bare:.2f} s = {inputs / t_bare * 1e-3:,.1f} k inputs/s "
          f"({t_bare / inputs * 1e6:.1f} us/input)")
    print(f"team overhead: {t_team / t_bare:.2f}x the bare memories' time "
          f"({(t_team - t_bare) / rounds * 1e6:+.0f} us per round for keyframes, clusters, messages and tracing)")
    for name, t in best.items():
        print(f"  {name:28s} {t:.2f} s  ({t / t_team:.2f}x no observers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
