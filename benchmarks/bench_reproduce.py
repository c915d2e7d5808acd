"""Time of each stage of the paper's reproduction (dataset, grid, fine sweep, blind runs
and figures, study, figures and report), from scratch, on this machine.

    .venv/bin/python benchmarks/bench_reproduce.py [--seeds 5] [--out DIR]

Runs ``robot-team reproduce`` into a fresh directory (default a temporary one) and
prints the stage times it recorded in ``timings.json``, beside the target of 10 minutes
for the whole at 5 seeds.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from team.experiments.reproduce import Scale, reproduce  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", default=None, help="keep the outputs here (default: a temporary directory)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-reproduce-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        if args.out and out.exists() and any(out.iterdir()):
            print(f"{out} is not empty: stages already done there would not be timed", file=sys.stderr)
            return 2
        start = time.perf_counter()
        reproduce(out, Scale(seeds=args.seeds), jobs=args.jobs, progress=False)
        total = time.perf_counter() - start
        import json

        timings = json.loads((out / "timings.json").read_text())
    print(f"reproduce, {args.seeds} seeds, {args.jobs} processes:")
    for stage, seconds in timings.items():
        print(f"  {stage:<20} {seconds:7.1f} s  ({100 * seconds / total:4.1f}%)")
    print(f"  {'total':<20} {total:7.1f} s  (target <= 600 s at 5 seeds: {total / 600:.2f}x of it)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
