"""The benchmarks' timers (imported by the bench_*.py scripts, beside them): the best of
repeated calls, and one fresh process's CPU and wall seconds."""

from __future__ import annotations

import resource
import subprocess
import time


def best_time(fn, repeats: int, n: int = 1) -> float:
    """Seconds per call of ``fn``, the best of ``repeats`` batches of ``n`` calls."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, time.perf_counter() - start)
    return best / n


def child_cpu_wall(cmd: list, **run_kw) -> tuple[float, float]:
    """(CPU s, wall s) of one process running ``cmd`` to its end (``subprocess.run`` with
    ``run_kw``); its CPU is its user + system time (``RUSAGE_CHILDREN``)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, **run_kw)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), wall
