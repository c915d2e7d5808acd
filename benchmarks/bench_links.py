"""Cost of the link model (``--comms``) over the plain keyframe bus: a 5-robot team at period
5 replaying a recorded dataset (up to 2500 rounds), side by side in one process.

    .venv/bin/python benchmarks/bench_links.py [DATASET]

Without DATASET it records (once, then reuses) a 2500-frame dataset in out/bench-dataset,
as bench_team.py does. Best of 3, interleaved: no link model; ``range=1e9`` (the link
model's bookkeeping, nothing lost); ``range=30,loss=0.1,relay=2`` (draws and relays); and
``walls=on`` (a MuJoCo ray test per pair and round of delivery). Prints each as a ratio to
the plain bus.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core
os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from recorded import bench_dataset  # noqa: E402  (benchmarks/recorded.py, beside this script)
from team.sources import DatasetSource  # noqa: E402
from team.team import Team, TeamConfig  # noqa: E402

SPECS = ("", "range=1e9", "range=30,loss=0.1,relay=2", "walls=on")


def main() -> int:
    ds = bench_dataset(sys.argv[1] if len(sys.argv) > 1 else None)
    rounds = min(2500, ds.frames)
    team_ids = (1, 2, 3, 4, 5)
    source = DatasetSource(ds, team_ids, rounds)
    places = {spec: (source.places(walls="walls=on" in spec) if spec else None) for spec in SPECS}
    best = dict.fromkeys(SPECS, float("inf"))
    for _ in range(3):
        for spec in SPECS:
            config = TeamConfig(team=team_ids, period=5, seed=0, rounds=rounds, comms=spec)
            team = Team(config, places=places[spec])
            start = time.perf_counter()
            team.run(source, progress=False)
            best[spec] = min(best[spec], time.perf_counter() - start)
    base = best[""]
    print(f"team of 5, period 5, {rounds} rounds on {ds.path} (best of 3, side by side):")
    for spec in SPECS:
        print(f"  {('--comms ' + spec) if spec else 'no --comms':34s} {best[spec]:6.2f} s  {best[spec] / base:5.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
