"""What holds the query matching where it is (issue 26, target 1): the speed of its matrix
product, and whether part of it could be skipped with the same bits.

    .venv/bin/python benchmarks/bench_match_parts.py [--repeats 20] [--tries 2]

A run's query trace matches every query frame against every memory at every sample
(:func:`memory.nearest.nearest`: one float64 matrix product per block of rows, then the
proven bound). Between two samples about half a memory's node vectors have not moved
(measured on a join run of a team of 5: 56% on average), so one could think of keeping the
products of the unmoved nodes and computing only the others. This prints:

* the product of one block of the trace (432 query rows of 4800 values against 50 and 200
  nodes) in float64, as the runs compute it, and in float32, in GFLOP/s, best of
  ``--repeats``: what the matching costs per frame and memory;
* for every subset size k from 1 to all but one of the nodes (``--tries`` random subsets of
  each), whether the product of the rows with only those nodes gives the same bits as the
  same columns of the whole product, and the sizes where it does not: there keeping the old
  columns would change the distances a run writes, which must stay byte-identical. Which
  sizes differ is the BLAS kernel's doing (its blocking), so it differs from CPU to CPU.

One BLAS thread (as robot-team runs), the CPU's own kernels unless ``OPENBLAS_CORETYPE``
says otherwise.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from timing import best_time  # noqa: E402  (benchmarks/timing.py, beside this script)


def ranges(ks: list) -> str:
    """[1, 5, 6, 7] -> "1, 5-7"."""
    out, start = [], None
    for i, k in enumerate(ks):
        if start is None:
            start = k
        if i + 1 == len(ks) or ks[i + 1] != k + 1:
            out.append(str(start) if start == k else f"{start}-{k}")
            start = None
    return ", ".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=20, help="timings of each product; the best kept")
    ap.add_argument("--tries", type=int, default=2, help="random node subsets tried per subset size")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.tries < 1:
        ap.error("--repeats and --tries must be at least 1")
    rng = np.random.default_rng(np.random.SeedSequence(26))
    rows, dim = 432, 4800         # memory.nearest's block of rows for 4800-d frames and 50 nodes
    X = rng.random((rows, dim))   # frames in [0, 1], as the query sets hold them
    print(f"one block of the query matching: {rows} rows x {dim} values, one BLAS thread "
          f"(OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'the CPU’s own')}), load average "
          f"{os.getloadavg()[0]:.1f}")
    for nodes in (50, 200):
        W = rng.random((nodes, dim))
        flops = 2.0 * rows * dim * nodes
        t64 = best_time(lambda: X @ W.T, args.repeats)
        X32, W32 = X.astype(np.float32), W.astype(np.float32)
        t32 = best_time(lambda: X32 @ W32.T, args.repeats)
        full = X @ W.T
        differ = set()
        for k in range(1, nodes):
            for _ in range(args.tries):
                cols = np.sort(rng.choice(nodes, k, replace=False))
                if not np.array_equal((X @ W[cols].T).view(np.uint64), full[:, cols].view(np.uint64)):
                    differ.add(k)
        print(f"  {nodes:3d} nodes: float64 {t64 * 1e3:6.2f} ms ({flops / t64 / 1e9:5.1f} GFLOP/s, "
              f"{t64 / rows * 1e6:5.2f} us per frame x memory); float32 {t32 * 1e3:6.2f} ms "
              f"({flops / t32 / 1e9:5.1f} GFLOP/s, {t64 / t32:.2f}x faster, other bits)")
        print(f"             the product with k of the {nodes} nodes gave other bits than the whole one's columns "
              f"for k = {ranges(sorted(differ)) or 'none'} ({args.tries} subsets of each k)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
