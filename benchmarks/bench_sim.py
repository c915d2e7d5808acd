"""Speed of the headless campus: physics, cameras, real-time factor, a whole dataset.

    .venv/bin/python benchmarks/bench_sim.py [--frames 2500] [--skip-dataset]

Prints, for the 5-robot patrol: physics steps per second (bare mj_step and with the
patrol controllers), camera frames per second at 320x240 and at 80x60 render size,
the real-time factor, and the wall time of recording a dataset on one process and on
two (the baseline and the ratio, measured in the same run).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.gl import setup_gl  # noqa: E402

setup_gl("egl")

from sim.config import CameraConfig, SimConfig  # noqa: E402
from sim.dataset import record  # noqa: E402
from sim.simulation import CampusSim, preprocess  # noqa: E402


def bench_physics(ticks: int = 200) -> tuple[float, float]:
    import mujoco

    sim = CampusSim(SimConfig(seed=0), render=())
    n = ticks * sim.config.steps_per_frame
    start = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(sim.model, sim.data)
    bare = n / (time.perf_counter() - start)
    start = time.perf_counter()
    for _ in range(ticks):
        sim.advance()
    controlled = n / (time.perf_counter() - start)
    return bare, controlled


def bench_cameras(width: int, height: int, ticks: int = 40) -> float:
    sim = CampusSim(SimConfig(seed=0, camera=CameraConfig(width=width, height=height)))
    sim.capture()
    start = time.perf_counter()
    for _ in range(ticks):
        for f in sim.capture():
            preprocess(f.rgb)
    fps = ticks * len(sim.robot_ids) / (time.perf_counter() - start)
    sim.close()
    return fps


def bench_pipeline(ticks: int = 100) -> float:
    """Simulated seconds per wall second: physics, control, 5 cameras and preprocessing."""
    sim = CampusSim(SimConfig(seed=0))
    start = time.perf_counter()
    for tick in sim.frames(ticks):
        for f in tick:
            preprocess(f.rgb)
    elapsed = time.perf_counter() - start
    sim.close()
    return ticks / sim.config.fps / elapsed


def bench_dataset(frames: int, jobs: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        record(SimConfig(seed=0, frames=frames), Path(tmp) / "ds", jobs=jobs, progress=False)
        return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=2500, help="frames per robot of the dataset timing")
    parser.add_argument("--skip-dataset", action="store_true")
    args = parser.parse_args()

    bare, controlled = bench_physics()
    print(f"physics, 5 robots + campus: {bare:,.0f} mj_step/s bare, {controlled:,.0f} steps/s with patrol control "
          f"(timestep 5 ms: real-time factor {controlled * 0.005:.0f}x without cameras)")
    big = bench_cameras(320, 240)
    small = bench_cameras(80, 60)
    print(f"cameras: {big:.0f} frames/s at 320x240, {small:.0f} frames/s at 80x60 "
          f"(80x60 is {small / big:.2f}x faster), one process")
    rtf = bench_pipeline()
    print(f"whole patrol (physics + 5 cameras at 320x240 + preprocessing), one process: real-time factor {rtf:.2f}x "
          f"({rtf * 10:.1f} ticks/s)")
    if not args.skip_dataset:
        one = bench_dataset(args.frames, jobs=1)
        two = bench_dataset(args.frames, jobs=2)
        print(f"dataset of 5 robots x {args.frames} frames (npz, mp4, sheet, map): {one:.1f} s on 1 process, "
              f"{two:.1f} s on 2 processes (speed-up {one / two:.2f}x; target <= 90 s for 2500 frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
