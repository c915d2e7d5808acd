"""Live runs against team size: ticks per second, and what each round costs, part by part.

    .venv/bin/python benchmarks/bench_scale.py [--sizes 5,10,20,50] [--frames 60] [--out out/bench-scale]

For each team size n, on a campus of n areas (one robot each), all robots sighted,
period 15, the default render size (320x240):

* **the live loop**: ``LiveSource`` rendering on one process per core (``sim.farm``),
  feeding a ``Team``: ticks per second, as ``robot-team live`` reports it in result.json,
  against the 10 Hz of real time (the campus runs at 10 frames per simulated second);
* **the parts, one process, side by side**: per round, the physics of all n robots
  (``CampusSim.advance``), the rendering and preprocessing of the n cameras, the memories
  (every ``partial_fit``: the robots' own frames and the keyframes they receive), and the
  messages (the rest of the team's round: choosing and sending keyframes, delivering
  them). All-to-all sharing delivers n (n - 1) / period keyframes per round, so the
  memories' share grows as n squared.

Writes ``scale.png`` (ticks per second and stacked cost per round against n) and
``scale.json`` into ``--out``, and prints the table. The machine's speed swings from run
to run: the ratios within one run are what to compare.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sim.config import SimConfig  # noqa: E402
from sim.simulation import CampusSim, preprocess, to_float  # noqa: E402
from team.sources import LiveSource  # noqa: E402
from team.team import Team, TeamConfig  # noqa: E402

PARTS = ("physics", "rendering", "memories", "messages")
PERIOD = 15


def sim_config(n: int, frames: int) -> SimConfig:
    return SimConfig(seed=0, frames=frames, robots=tuple(range(1, n + 1)), areas=None if n == 5 else n)


def team_config(n: int, frames: int) -> TeamConfig:
    return TeamConfig(team=tuple(range(1, n + 1)), period=PERIOD, seed=0, rounds=frames, areas=n)


class _Timed:
    """A memory's partial_fit, timed (the benchmark's own instrument)."""

    def __init__(self, fit, clock):
        self.fit, self.clock = fit, clock

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        try:
            return self.fit(*args, **kwargs)
        finally:
            self.clock[0] += time.perf_counter() - start


def parts(n: int, frames: int) -> dict:
    """Seconds per round of each part, in this one process."""
    sim = CampusSim(sim_config(n, frames))
    team = Team(team_config(n, frames))
    fit_clock = [0.0]
    for robot in team.robots:
        robot.memory.partial_fit = _Timed(robot.memory.partial_fit, fit_clock)
    totals = dict.fromkeys(PARTS, 0.0)
    try:
        for _ in range(frames):
            t0 = time.perf_counter()
            shots = sim.capture()
            grey = {f.robot: to_float(preprocess(f.rgb)) for f in shots}
            t1 = time.perf_counter()
            sim.advance()
            t2 = time.perf_counter()
            fit_clock[0] = 0.0
            team.step(grey)
            t3 = time.perf_counter()
            totals["rendering"] += t1 - t0
            totals["physics"] += t2 - t1
            totals["memories"] += fit_clock[0]
            totals["messages"] += (t3 - t2) - fit_clock[0]
    finally:
        sim.close()
    return {k: v / frames for k, v in totals.items()}


def live_loop(n: int, frames: int, jobs: int | None) -> dict:
    """Ticks per second of a live run (the farm started beforehand, as robot-team live does)."""
    start = time.perf_counter()
    source = LiveSource(tuple(range(1, n + 1)), seed=0, rounds=frames, jobs=jobs or os.cpu_count() or 1, areas=n)
    boot = time.perf_counter() - start
    try:
        team = Team(team_config(n, frames))
        start = time.perf_counter()
        team.run(source, progress=False)
        seconds = time.perf_counter() - start
    finally:
        source.close()
    return {"ticks_per_s": frames / seconds, "seconds": seconds, "start_s": boot, "jobs": source.jobs,
            "waiting_for_frames_s": source.wait_s}


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = [r["n"] for r in rows]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot(ns, [r["live"]["ticks_per_s"] for r in rows], "o-", label=f"live, {rows[0]['live']['jobs']} render processes")
    ax1.plot(ns, [1 / sum(r["parts"].values()) for r in rows], "s--", label="one process (sum of the parts)")
    ax1.axhline(10, color="grey", lw=1, ls=":", label="real time (10 Hz)")
    ax1.set_xlabel("robots (one area each)")
    ax1.set_ylabel("ticks per second")
    ax1.set_xticks(ns)
    ax1.legend(fontsize=8)
    bottom = [0.0] * len(ns)
    for part in PARTS:
        ms = [1e3 * r["parts"][part] for r in rows]
        ax2.bar([str(n) for n in ns], ms, bottom=bottom, label=part)
        bottom = [b + m for b, m in zip(bottom, ms)]
    ax2.set_xlabel("robots")
    ax2.set_ylabel("ms per round, one process")
    ax2.legend(fontsize=8)
    fig.suptitle(f"Live runs against team size (period {PERIOD}, 320x240 renders)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="5,10,20,50")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--jobs", type=int, default=None, help="render processes of the live loop (default: one per core)")
    parser.add_argument("--out", default=str(ROOT / "out" / "bench-scale"))
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"{'robots':>6} {'live ticks/s':>12} {'x real time':>11} {'ms/round':>9}  "
          + "  ".join(f"{p:>9}" for p in PARTS))
    for n in sizes:
        p = parts(n, args.frames)
        live = live_loop(n, args.frames, args.jobs)
        rows.append({"n": n, "parts": p, "live": live})
        total = sum(p.values())
        print(f"{n:>6} {live['ticks_per_s']:>12.1f} {live['ticks_per_s'] / 10:>11.2f} {1e3 * total:>9.1f}  "
              + "  ".join(f"{100 * p[k] / total:>8.0f}%" for k in PARTS), flush=True)
    (out / "scale.json").write_text(json.dumps({"period": PERIOD, "frames": args.frames, "rows": rows}, indent=1))
    plot(rows, out / "scale.png")
    print(f"plot: {out / 'scale.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
