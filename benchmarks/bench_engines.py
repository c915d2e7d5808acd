"""The same sweep on the local engine and on the dask engine (a LocalCluster of as many
workers as local processes), side by side, and whether their tables are byte-identical.

    .venv/bin/python benchmarks/bench_engines.py [DATASET] [--frames 500] [--repeats 2] [--jobs 2]

Without DATASET it records a five-robot dataset of ``--frames`` frames into a temporary
directory first. Each repeat runs ``robot-team sweep`` (the paper's grid: teams 2-5,
periods 5-55, one seed, every frame a round) once per engine, alternating, in a fresh
process each; it prints the best wall time of each (interpreter, cluster start and
runs), the run phase the sweep reports (the local one includes the pool's start, the
dask one not the cluster's), the CPU time of the sweep and all its processes (steadier
than wall time on a shared machine), and the dask/local ratios.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def sweep(dataset: Path, out: Path, jobs: int, engine: str) -> tuple[float, float, float]:
    """(wall s, the run phase the sweep reports, CPU s of the sweep and every process under it)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    cpu = _children_cpu()
    start = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "team", "sweep", str(dataset), "--out", str(out), "--jobs", str(jobs),
                          "--engine", engine, "--quiet"], env=env, capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - start
    if res.returncode != 0:
        raise SystemExit(f"the {engine} sweep failed: {res.stderr.strip()}")
    runs = float(re.search(r"memories\) in ([0-9.]+) s", res.stdout).group(1))
    return wall, runs, _children_cpu() - cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", nargs="?", default=None)
    parser.add_argument("--frames", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-engines-") as tmp:
        tmp = Path(tmp)
        dataset = Path(args.dataset) if args.dataset else tmp / "dataset"
        if args.dataset is None:
            subprocess.run([sys.executable, "-m", "team", "dataset", "--out", str(dataset), "--frames",
                            str(args.frames), "--seed", "0", "--quiet"], check=True, timeout=3600,
                           env={**os.environ, "PYTHONPATH": str(ROOT)})
        best = {"local": [float("inf")] * 3, "dask": [float("inf")] * 3}
        tables = {}
        for k in range(args.repeats):
            for engine in ("local", "dask"):
                out = tmp / f"{engine}{k}"
                wall, runs, cpu = sweep(dataset, out, args.jobs, engine)
                best[engine] = [min(b, x) for b, x in zip(best[engine], (wall, runs, cpu))]
                tables.setdefault(engine, (out / "results.csv").read_bytes() + (out / "teams.csv").read_bytes())
                print(f"  repeat {k + 1}, {engine:5}: {wall:6.1f} s wall, runs {runs:6.1f} s, CPU {cpu:6.1f} s",
                      flush=True)
    same = tables["local"] == tables["dask"]
    (lw, lr, lc), (dw, dr, dc) = best["local"], best["dask"]
    print(f"sweep of 24 runs on {dataset.name} ({args.jobs} processes / workers), best of {args.repeats}:")
    print(f"  local engine: {lw:6.1f} s wall, runs {lr:6.1f} s, CPU {lc:6.1f} s")
    print(f"  dask engine:  {dw:6.1f} s wall, runs {dr:6.1f} s, CPU {dc:6.1f} s (LocalCluster)")
    print(f"  dask / local: {dw / lw:.2f}x wall, {dr / lr:.2f}x runs, {dc / lc:.2f}x CPU; results.csv and teams.csv "
          f"{'byte-identical' if same else 'DIFFER'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
