"""The benchmarks' datasets: the one given on the command line, or one recorded once under
out/ and reused by later runs (imported by the bench_*.py scripts, beside them)."""

from __future__ import annotations

from pathlib import Path

from sim.config import SimConfig
from sim.dataset import open_dataset, record

ROOT = Path(__file__).resolve().parent.parent


def bench_dataset(given=None, name: str = "bench-dataset", seed: int = 0, frames: int = 2500, **record_kw):
    """``given`` opened, or out/NAME (recorded the first time with ``seed`` and ``frames``)."""
    if given:
        return open_dataset(given)
    path = ROOT / "out" / name
    try:
        return open_dataset(path)
    except ValueError:
        print(f"recording a {frames}-frame dataset into {path} (once)...")
        record(SimConfig(seed=seed, frames=frames), path, force=True, **record_kw)
        return open_dataset(path)
