"""Load run of the zenoh transport: N robot processes in lockstep at period 1 on loopback.

    .venv/bin/python benchmarks/bench_net.py [--robots 20] [--rounds 300] [--dataset DIR]

Every robot sends one keyframe to every teammate every round (period 1) and a round
marker, over zenoh peers on 127.0.0.1 with explicit endpoints (``robot-team net``'s
launcher). Robots beyond the campus's five reuse the five cameras' frames (robot 7 sees
robot 1's, ...; id 6 is the blind robot's and is skipped). It counts every message sent
and received (each keyframe and marker must reach all N - 1 teammates: the benchmark fails
otherwise), the delivery latency (send to receipt, both clocks of this machine; p50 and
p99 over every keyframe and marker received, the first 20000 per robot) and the rounds per
second, beside the same team (same ids, period and frames) stepped in one process.
Without --dataset it records a 200-frame dataset (seed 3) into out/bench-net-dataset once.
Choose --rounds so that the run takes the time you want (the issue's load run: 20 robots
for about 60 s).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from recorded import bench_dataset  # noqa: E402  (benchmarks/recorded.py, beside this script)
from team.net.launcher import Launcher, make_key_file  # noqa: E402
from team.sources import DatasetSource  # noqa: E402
from team.team import BLIND_ID, Team, TeamConfig  # noqa: E402


def robot_ids(n: int) -> tuple:
    ids = [r for r in range(1, n + 2) if r != BLIND_ID]
    return tuple(ids[:n])


def camera_of(rid: int) -> int:
    k = rid - 1 if rid < BLIND_ID else rid - 2
    return k % 5 + 1


def in_process(ds, team: tuple, rounds: int, seed: int) -> float:
    """Rounds per second of the same team stepped in one process."""
    config = TeamConfig(team=team, period=1, seed=seed, rounds=rounds)
    source = DatasetSource(ds, (1, 2, 3, 4, 5), rounds, loop=True)
    t = Team(config)
    start = time.perf_counter()
    for r in range(rounds):
        frames = source(r)
        t.step({rid: frames[camera_of(rid)] for rid in team})
    return rounds / (time.perf_counter() - start)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=20)
    p.add_argument("--rounds", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dataset", default=None)
    args = p.parse_args()
    ds = bench_dataset(args.dataset, "bench-net-dataset", seed=3, frames=200, previews=False, progress=False)
    team = robot_ids(args.robots)
    work = Path(tempfile.mkdtemp(prefix="bench-net-"))
    key = make_key_file(work)
    launcher = Launcher(dataset=ds.path, team=team, period=1, seed=args.seed, rounds=args.rounds, loop=True,
                        work=work, key_file=key, lockstep=True, checkpoint_every=10 ** 6,
                        cameras={r: camera_of(r) for r in team}, timeout=3600, say=lambda line: None)
    print(f"{len(team)} robot processes ({','.join(map(str, team))}), lockstep, period 1, {args.rounds} rounds...")
    start = time.perf_counter()
    launcher.run()
    net_seconds = time.perf_counter() - start
    reports = {}
    for rid in team:
        reports[rid] = json.loads((work / f"robot{rid}" / f"robot{rid}.inc0.json").read_text())
    sent = {k: sum(r["sent"][k] for r in reports.values()) for k in ("keyframe", "marker")}
    received = {k: sum(r["received"][k] for r in reports.values()) for k in ("keyframe", "marker")}
    rejected = sum(sum(r["rejected"].values()) for r in reports.values())
    expected = {k: v * (len(team) - 1) for k, v in sent.items()}
    lat = np.concatenate([np.asarray(r["latency_ns"], dtype=np.float64) for r in reports.values()]) / 1e6
    # rounds/s of the run itself: from the first robot's first round to the last robot's last
    span = max(s.last_round_at for s in launcher.robots.values()) - min(s.first_round_at
                                                                        for s in launcher.robots.values())
    rps_net = (args.rounds - 1) / span
    rps_local = in_process(ds, team, args.rounds, args.seed)
    print(f"keyframes sent {sent['keyframe']}, received {received['keyframe']} (expected {expected['keyframe']}: "
          f"each to {len(team) - 1} teammates); markers sent {sent['marker']}, received {received['marker']} "
          f"(expected {expected['marker']}); rejected {rejected}")
    print(f"delivery latency over {lat.size} messages: p50 {np.percentile(lat, 50):.2f} ms, "
          f"p99 {np.percentile(lat, 99):.2f} ms")
    print(f"rounds/s: zenoh processes {rps_net:.1f} ({span:.1f} s of rounds; {net_seconds:.1f} s with start-up), "
          f"in-process team {rps_local:.1f}: zenoh / in-process {rps_net / rps_local:.2f}")
    shutil.rmtree(work, ignore_errors=True)
    ok = received == expected and rejected == 0
    if not ok:
        print("FAIL: not every message sent was received (or some were rejected)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
