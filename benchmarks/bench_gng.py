"""Speed of the GNG memory against minigng (PyPI) and the compute floor, in one run.

Usage::

    python benchmarks/bench_gng.py [DATASET_DIR] [--frames 2500] [--repeats 5]

DATASET_DIR is a recorded dataset (robot1.npz with ``frames`` uint8 [N, 60, 80]); its
frames / 255 are the stream. Without it a synthetic stream is made: smooth random scenes
panned one pixel per frame with a little sensor noise and brightness drift, cut to
another scene now and then, all from one SeedSequence.

Prints microseconds per input and inputs per second, with the paper's parameters, for

* this package's GrowingNeuralGas (``partial_fit`` per frame, provenance "robot1"), with
  its compiled step (``kernel="numba"``, the default) and with the numpy reference
  (``kernel="numpy"``), whose memories are checked identical to the compiled one's;
* minigng's MiniGNG with the same parameters as far as it has them (``pip install -e
  .[bench]``);
* the compute floor: the nearest-node search alone over 50 nodes, a GEMV with cached
  squared norms and an argmin;

then the ratios, and the cost per input at 50, 200 and 1000 max nodes (inserting every
input so that the memory fills). Each figure is the best of ``--repeats`` runs,
interleaved: the machine is shared and the best run is the least disturbed one.
Multi-threaded OpenBLAS can be erratic for the larger memories on a small virtual
machine; compare a run with ``OPENBLAS_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import gc
import os
import platform
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from memory import GNGParams, GrowingNeuralGas

HEIGHT, WIDTH = 60, 80
DIM = HEIGHT * WIDTH
SEED = 20240611


def synthetic_stream(n_frames: int, seed: int = SEED) -> np.ndarray:
    """float32 [n_frames, 4800] in [0, 1]: panned smooth scenes with cuts."""
    scene_rng, walk_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    n_scenes, pano_w = 12, 4 * WIDTH
    scenes = []
    for _ in range(n_scenes):
        # A smooth panorama: coarse random grid, bilinearly upsampled (own numpy code).
        coarse = scene_rng.random((7, 33))
        ys = np.linspace(0, coarse.shape[0] - 1, HEIGHT)
        xs = np.linspace(0, coarse.shape[1] - 1, pano_w)
        y0 = np.minimum(ys.astype(int), coarse.shape[0] - 2)
        x0 = np.minimum(xs.astype(int), coarse.shape[1] - 2)
        fy, fx = (ys - y0)[:, None], (xs - x0)[None, :]
        c = coarse
        pano = ((1 - fy) * ((1 - fx) * c[y0][:, x0] + fx * c[y0][:, x0 + 1])
                + fy * ((1 - fx) * c[y0 + 1][:, x0] + fx * c[y0 + 1][:, x0 + 1]))
        scenes.append(pano)
    frames = np.empty((n_frames, DIM), dtype=np.float32)
    scene, offset, gain = 0, 0, 1.0
    for t in range(n_frames):
        if walk_rng.random() < 1 / 150:  # a scene cut
            scene = int(walk_rng.integers(n_scenes))
            offset = int(walk_rng.integers(pano_w))
        offset = (offset + 1) % pano_w
        gain = float(np.clip(gain + walk_rng.normal(0, 0.01), 0.8, 1.2))
        cols = (np.arange(WIDTH) + offset) % pano_w
        image = scenes[scene][:, cols] * gain + walk_rng.normal(0, 0.01, (HEIGHT, WIDTH))
        frames[t] = np.clip(image, 0, 1).ravel()
    return frames


def dataset_stream(directory: Path, n_frames: int) -> np.ndarray:
    with np.load(directory / "robot1.npz", allow_pickle=False) as data:
        frames = data["frames"]
    if frames.ndim != 3 or frames.shape[1:] != (HEIGHT, WIDTH) or frames.dtype != np.uint8:
        sys.exit(f"{directory}/robot1.npz: frames must be uint8 [N, 60, 80], got "
                 f"{frames.dtype} {frames.shape}")
    return (frames[:n_frames].reshape(-1, DIM) / 255.0).astype(np.float32)


def time_ours(stream: np.ndarray, params: GNGParams, kernel: str = "numba",
              clock=time.perf_counter) -> tuple[float, int, GrowingNeuralGas]:
    """Seconds per input of ``partial_fit`` on ``stream`` by ``clock`` (wall; ``time.process_time``
    for CPU seconds), the nodes reached and the memory."""
    gc.collect()  # no collection of earlier garbage inside the timing
    gng = GrowingNeuralGas(DIM, ["robot1", "noise"], params, random_state=0, kernel=kernel)
    fit = gng.partial_fit
    t0 = clock()
    for x in stream:
        fit(x, "robot1")
    return (clock() - t0) / len(stream), gng.n_nodes_, gng


def time_minigng(stream: np.ndarray, params: GNGParams) -> float:
    from minigng import MiniGNG

    gc.collect()  # no collection of earlier garbage inside the timing
    mg = MiniGNG(n_epochs=1, sigma=params.insert_every, max_units=params.max_nodes,
                 eps_b=params.eps_b, eps_n=params.eps_n, max_edge_age=params.max_edge_age,
                 alpha=params.alpha, d=1.0 - params.error_decay, untangle=False,
                 shuffle=False)  # shuffle=False: learn the stream in order, as we do
    # MiniGNG starts from two input rows it picks itself; give it two random vectors,
    # as Algorithm 1 (and our memory) starts. It orders them with numpy's global
    # generator internally; nothing here depends on that order.
    start = np.random.default_rng(0).random((2, DIM), dtype=np.float32)
    mg.init_model(start)
    t0 = time.perf_counter()
    mg.partial_fit(stream)  # one pass, one signal at a time, in order
    return (time.perf_counter() - t0) / len(stream)


def time_floor(stream: np.ndarray, n_nodes: int, clock=time.perf_counter) -> float:
    """Nearest-node search alone: GEMV with cached squared norms, then argmin; seconds per
    input by ``clock`` (wall; ``time.process_time`` for CPU seconds)."""
    gc.collect()  # no collection of earlier garbage inside the timing
    rng = np.random.default_rng(1)
    weights = stream[rng.choice(len(stream), n_nodes, replace=len(stream) < n_nodes)].copy()
    sq_norms = np.einsum("ij,ij->i", weights, weights).astype(np.float64)
    dots = np.empty(n_nodes, dtype=np.float32)
    rank = np.empty(n_nodes, dtype=np.float64)
    sink = 0
    t0 = clock()
    for x in stream:
        np.matmul(weights, x, out=dots)
        np.multiply(dots, -2.0, out=rank)
        np.add(rank, sq_norms, out=rank)
        sink += int(rank.argmin())
    return (clock() - t0) / len(stream)


def time_full_memory(stream: np.ndarray, max_nodes: int, n_timed: int, kernel: str = "numba") -> tuple[float, int]:
    """us per input once the memory has (nearly) filled, inserting every input."""
    gc.collect()  # no collection of earlier garbage inside the timing
    params = GNGParams(max_nodes=max_nodes, insert_every=1)
    gng = GrowingNeuralGas(DIM, ["robot1", "noise"], params, random_state=0, kernel=kernel)
    i = 0
    while gng.n_nodes_ < max_nodes and i < 4 * max_nodes + len(stream):
        gng.partial_fit(stream[i % len(stream)], "robot1")
        i += 1
    t0 = time.perf_counter()
    for k in range(n_timed):
        gng.partial_fit(stream[(i + k) % len(stream)], "robot1")
    return (time.perf_counter() - t0) / n_timed, gng.n_nodes_


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", nargs="?", type=Path, help="recorded dataset directory")
    parser.add_argument("--frames", type=int, default=2500)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)

    if args.dataset is not None:
        stream = dataset_stream(args.dataset, args.frames)
        origin = f"{args.dataset}/robot1.npz, frames / 255"
    else:
        stream = synthetic_stream(args.frames)
        origin = f"synthetic (panned smooth scenes with cuts, seed {SEED})"
    params = GNGParams()
    threads = {k: os.environ[k] for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS") if k in os.environ}
    print(f"GNG benchmark: {len(stream)} frames of {DIM}-d float32, {origin}")
    print(f"paper parameters: {params}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} cores, "
          f"BLAS threads env: {threads or 'unset (BLAS default)'}; best of {args.repeats} runs")
    print()

    # Interleaved repeats, so that a disturbance of the shared machine hits all three
    # alike; the best of each is reported.
    try:
        mini_version = version("minigng")  # the bench extra installs it
    except PackageNotFoundError:
        mini_version = None
    GrowingNeuralGas(DIM, ["robot1", "noise"], params, random_state=0).partial_fit(stream[0], "robot1")  # load
    ours_runs, ref_runs, floor_runs, mini_runs = [], [], [], []
    for _ in range(args.repeats):
        ours_runs.append(time_ours(stream, params))
        ref_runs.append(time_ours(stream, params, kernel="numpy"))
        floor_runs.append(time_floor(stream, 50))
        if mini_version is not None:
            mini_runs.append(time_minigng(stream, params))
    ours, nodes = min(r[:2] for r in ours_runs)
    ref = min(r[0] for r in ref_runs)
    a, b = ours_runs[0][2], ref_runs[0][2]
    identical = all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("_rows", "_istate", "_fstate"))
    floor = min(floor_runs)
    mini = min(mini_runs) if mini_runs else None

    def row(name: str, seconds: float) -> str:
        return f"  {name:<38} {seconds * 1e6:9.1f} {1.0 / seconds:11.0f}"

    print(f"  {'':<38} {'us/input':>9} {'inputs/s':>11}")
    print(row(f"memory.GrowingNeuralGas ({nodes} nodes)", ours))
    print(row("  the same, kernel='numpy' (reference)", ref))
    if mini is not None:
        print(row(f"minigng {mini_version} MiniGNG", mini))
    else:
        print("  minigng: not installed (pip install -e .[bench]); no comparison")
    print(row("floor: GEMV + cached norms + argmin, 50", floor))
    print()
    if mini is not None:
        print(f"  speedup over minigng: {mini / ours:5.2f}x   (target >= 3x)")
    print(f"  ours / floor:         {ours / floor:5.2f}x   (target <= 1.5x)")
    print(f"  reference / floor:    {ref / floor:5.2f}x   (the numpy kernel: {ref / ours:.2f}x the compiled one's "
          f"time; memories identical bit for bit: {identical})")
    print()
    print("cost per input as the memory grows (insert_every=1 so that it fills; other "
          "parameters the paper's):")
    print(f"  {'max_nodes':>9} {'nodes':>6} {'us/input':>9} {'floor us':>9} {'ours/floor':>10} {'numpy us':>9}")
    for max_nodes in (50, 200, 1000):
        n_timed = 2000 if max_nodes <= 200 else 500
        runs, floors, refs = [], [], []
        for _ in range(args.repeats):
            runs.append(time_full_memory(stream, max_nodes, n_timed))
            refs.append(time_full_memory(stream, max_nodes, n_timed, kernel="numpy"))
            floors.append(time_floor(stream[:n_timed], max(runs[-1][1], 2)))
        per_input, reached = min(runs)
        floor_n = min(floors)
        ref_n = min(refs)[0]
        print(f"  {max_nodes:>9} {reached:>6} {per_input * 1e6:9.1f} {floor_n * 1e6:9.1f} "
              f"{per_input / floor_n:10.2f} {ref_n * 1e6:9.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
