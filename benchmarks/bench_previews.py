"""What H.264 previews cost against mp4v, side by side, and what an MCAP export costs.

Usage::

    python benchmarks/bench_previews.py [DATASET_DIR] [--frames 500] [--repeats 3]

Previews: writes the same ``--frames`` RGB frames at 320x240 as H.264 (PyAV libx264,
``sim.video.H264Writer``) and as mp4v (OpenCV, ``sim.video.Mp4vWriter``), interleaved
``--repeats`` times, and prints the best time of each per frame, the ratio and the file
sizes. The frames are a dataset's own preview decoded (DATASET_DIR/robot1.mp4) when given,
else smooth synthetic scenes panned a pixel per frame (one SeedSequence).

``--record N`` also records a 5-robot N-frame dataset (``sim.dataset.record``, 2 processes)
with each preview codec, interleaved, best of ``--repeats``: what H.264 adds to a recording.

With DATASET_DIR it also times ``sim.export.export_dataset`` of the whole dataset to MCAP
(best of ``--repeats``) and prints the file's size.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sim.video import open_preview, read_frames  # noqa: E402


def synthetic(n: int) -> list:
    import cv2

    rng = np.random.default_rng(np.random.SeedSequence(2026))
    scene = cv2.GaussianBlur(rng.integers(0, 256, (240, 320 + n, 3), dtype=np.uint8), (0, 0), 6)
    return [np.ascontiguousarray(scene[:, k:k + 320]) for k in range(n)]


def write(codec: str, frames, path: Path) -> float:
    start = time.perf_counter()
    w = open_preview(path, 10.0, (320, 240), codec)
    for f in frames:
        w.write(f)
    w.release()
    return time.perf_counter() - start


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?")
    ap.add_argument("--frames", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--record", type=int, default=0, metavar="N", help="also record 5 x N frames with each codec")
    args = ap.parse_args()
    if args.dataset:
        frames = list(read_frames(Path(args.dataset) / "robot1.mp4", limit=args.frames))
        what = f"{len(frames)} frames of {args.dataset}/robot1.mp4"
    else:
        frames = synthetic(args.frames)
        what = f"{len(frames)} synthetic frames"
    best = {"h264": float("inf"), "mp4v": float("inf")}
    sizes = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            for codec in best:
                path = Path(tmp) / f"{codec}.mp4"
                best[codec] = min(best[codec], write(codec, frames, path))
                sizes[codec] = os.path.getsize(path)
        n = len(frames)
        print(f"previews, {what}, 320x240, best of {args.repeats}:")
        for codec, t in best.items():
            print(f"  {codec}: {1e3 * t / n:.2f} ms/frame ({n / t:.0f} frames/s), {sizes[codec] / n / 1024:.1f} KiB/frame")
        print(f"  H.264 / mp4v: {best['h264'] / best['mp4v']:.2f}x the time, {sizes['h264'] / sizes['mp4v']:.2f}x the size")
        if args.record:
            import sim.video
            from sim.config import SimConfig
            from sim.dataset import record

            real = sim.video.h264_missing_reason
            spent = {"h264": float("inf"), "mp4v": float("inf")}
            for k in range(args.repeats):
                for codec in spent:
                    sim.video.h264_missing_reason = real if codec == "h264" else (lambda w, h: "benchmark")
                    start = time.perf_counter()
                    record(SimConfig(seed=0, frames=args.record), Path(tmp) / f"rec_{codec}_{k}", jobs=2,
                           progress=False)
                    spent[codec] = min(spent[codec], time.perf_counter() - start)
            sim.video.h264_missing_reason = real
            print(f"recording 5 x {args.record} frames with previews, best of {args.repeats}: H.264 "
                  f"{spent['h264']:.1f} s, mp4v {spent['mp4v']:.1f} s ({spent['h264'] / spent['mp4v']:.2f}x)")
        if args.dataset:
            from sim.dataset import open_dataset
            from sim.export import export_dataset

            ds = open_dataset(args.dataset)
            ds.load(ds.robots[0])
            times = []
            for _ in range(args.repeats):
                out = Path(tmp) / "ds.mcap"
                start = time.perf_counter()
                export_dataset(ds, out, force=True, progress=False)
                times.append(time.perf_counter() - start)
            print(f"MCAP export of {args.dataset} ({len(ds.robots)} x {ds.frames} frames): best {min(times):.2f} s "
                  f"of {args.repeats}, {os.path.getsize(out) / 2**20:.1f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
