"""Time of each stage of the paper's reproduction, from nothing (the datasets included),
on this machine, beside the target of 180 s for the whole at 5 seeds.

    .venv/bin/python benchmarks/bench_reproduce.py [--seeds 5] [--datasets 3] [--frames 2500] [--out DIR]

Runs ``reproduce`` into a fresh directory (default a temporary one) and prints what it
recorded in ``timings.json``: every recording and every stage's runs (grid, fine sweep,
blind runs and figures, study, death and join, one-pass grid) in CPU seconds (they share
one pool of workers, so their wall times overlap), the datasets and the runs as a whole,
the worth numbers and the figures and report in wall seconds; then the wall and CPU
seconds of the whole (this process and its workers). The CPU seconds add up across the
cores: on 2 cores the wall time is at least half of them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from team.experiments.reproduce import Scale, reproduce  # noqa: E402

TARGET_S = 180.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--datasets", type=int, default=3)
    parser.add_argument("--frames", type=int, default=2500)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", default=None, help="keep the outputs here (default: a temporary directory)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        if args.out and out.exists() and any(out.iterdir()):
            print(f"{out} is not empty: stages already done there would not be timed", file=sys.stderr)
            return 2
        start, cpu0 = time.perf_counter(), time.process_time()
        reproduce(out, Scale(seeds=args.seeds, datasets=args.datasets, frames=args.frames), jobs=args.jobs,
                  progress=False)
        total = time.perf_counter() - start
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu_self = time.process_time() - cpu0
        cpu_children = children.ru_utime + children.ru_stime
        timings = json.loads((out / "timings.json").read_text())
    print(f"reproduce, {args.seeds} seeds x {args.datasets} datasets of {args.frames} frames, {args.jobs} processes "
          f"(load average before the end: {os.getloadavg()[0]:.1f}):")
    for stage, seconds in timings.items():
        unit = "wall" if "wall" in stage or stage in ("worth numbers", "figures and report") else "CPU "
        print(f"  {stage:<28} {seconds:7.1f} s {unit}")
    print(f"  {'CPU, this process + workers':<28} {cpu_self + cpu_children:7.1f} s  ({cpu_self:.1f} + {cpu_children:.1f})")
    print(f"  {'total (wall)':<28} {total:7.1f} s  (target <= {TARGET_S:.0f} s at 5 seeds: {total / TARGET_S:.2f}x of it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
