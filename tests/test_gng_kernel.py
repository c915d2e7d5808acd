"""The compiled GNG step (memory/kernel.py) against the numpy reference (memory/numpy_step.py),
the team's windows of rounds run robot by robot, the dataset source's block conversion, and
numba's cache where the package directory cannot be written."""

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from memory import GNGParams, GrowingNeuralGas
from memory import kernel as compiled
from sim.simulation import to_float
from team import sources as sources_module
from team.sources import DatasetSource
from team.team import Team, TeamConfig, TeamObserver

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ("robot1", "robot2", "robot3", "noise")


def recorded_stream(dataset, n: int, seed: int = 5):
    """(x, provenance) pairs from the recorded frames of robots 1-3: each robot's frames in
    turn, mixed with keyframe-like inputs (means of a few frames) of mixed provenance."""
    frames = {r: to_float(dataset.load(r)["frames"]) for r in (1, 2, 3)}
    rng = np.random.default_rng(seed)
    stream = []
    for t in range(n):
        r = 1 + (t // 40) % 3
        k = t % len(frames[r])
        if t % 4 == 3:
            picks = rng.integers(len(frames[r]), size=3)
            x = frames[r][picks].mean(axis=0).astype(np.float32)
            q = rng.dirichlet(np.ones(len(SOURCES)))
        else:
            x, q = frames[r][k], f"robot{r}"
        stream.append((x, q))
    return stream


def state(gng):
    return gng.n_nodes_, gng.edges_.tolist(), gng.edge_ages_.tolist(), gng.n_inputs_, gng.n_skipped_


@pytest.mark.parametrize("params", [GNGParams(), GNGParams(max_nodes=12, insert_every=3, skip_same_winner=True,
                                                           skip_distance=40.0, start="data")],
                         ids=["paper", "small-skipping-data-start"])
def test_compiled_step_learns_what_the_numpy_reference_does_step_by_step(small_dataset, params):
    stream = recorded_stream(small_dataset, 900)
    fast = GrowingNeuralGas(4800, SOURCES, params, random_state=11)
    ref = GrowingNeuralGas(4800, SOURCES, params, random_state=11, kernel="numpy")
    assert fast.kernel == "numba" and ref.kernel == "numpy"
    inserted = removed = 0
    for t, (x, q) in enumerate(stream):
        if fast.n_nodes_ >= 2:
            assert fast.winner(x)[0] == ref.winner(x)[0], t  # the same winner, before learning
        before = fast.n_nodes_
        fast.partial_fit(x, q)
        ref.partial_fit(x, q)
        assert state(fast) == state(ref), t  # same nodes, edges and ages, counters: every step
        inserted += fast.n_nodes_ > before
        removed += fast.n_nodes_ < before
        if t % 3 == 0 or t == len(stream) - 1:
            np.testing.assert_allclose(fast.weights_, ref.weights_, rtol=1e-6, atol=1e-6, err_msg=str(t))
            np.testing.assert_allclose(fast.provenance_, ref.provenance_, rtol=1e-6, atol=1e-6, err_msg=str(t))
            np.testing.assert_allclose(fast.errors_, ref.errors_, rtol=1e-6, err_msg=str(t))
            assert [c.tolist() for c in fast.clusters()] == [c.tolist() for c in ref.clusters()], t
        if t % 50 == 0:
            for c in range(len(ref.clusters())):
                for a, b in zip(fast.keyframe(c), ref.keyframe(c)):
                    np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7)
    assert inserted > 0 and removed > 0  # the stream exercised insertion and removal
    if params.skip_same_winner:
        assert 0 < fast.n_skipped_ < len(stream)


def test_the_kernels_are_bit_identical_on_this_machine_and_the_compiled_memory_file_loads(small_dataset, tmp_path):
    # Not required by the design (only the GEMV's summation may differ): on this
    # machine both BLAS entry points sum alike, so the two kernels agree bit for bit.
    stream = recorded_stream(small_dataset, 500, seed=9)
    fast = GrowingNeuralGas(4800, SOURCES, GNGParams(), random_state=3)
    ref = GrowingNeuralGas(4800, SOURCES, GNGParams(), random_state=3, kernel="numpy")
    for x, q in stream[:300]:
        fast.partial_fit(x, q)
        ref.partial_fit(x, q)
    assert len(fast.clusters()) > 1
    for c in range(len(fast.clusters())):  # keyframes too: they are what the robots send
        for a, b in zip(fast.keyframe(c), ref.keyframe(c)):
            assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b)
    fast.save(tmp_path / "fast.npz", own="robot1")
    ref.save(tmp_path / "ref.npz", own="robot1")
    assert (tmp_path / "fast.npz").read_bytes() == (tmp_path / "ref.npz").read_bytes()
    # A loaded memory continues under either kernel exactly as the one never saved.
    again = GrowingNeuralGas.load(tmp_path / "fast.npz", kernel="numpy")
    for x, q in stream[300:]:
        fast.partial_fit(x, q)
        again.partial_fit(x, q)
    assert np.array_equal(fast.weights_, again.weights_) and state(fast) == state(again)
    with pytest.raises(ValueError, match="kernel must be one of 'numba', 'numpy'"):
        GrowingNeuralGas(4800, SOURCES, kernel="cuda")


def test_compiled_step_refuses_nan_and_changes_nothing(small_dataset):
    gng = GrowingNeuralGas(4800, SOURCES, random_state=0)
    x = to_float(small_dataset.load(1)["frames"][0]).copy()
    gng.partial_fit(x, "robot1")
    before = (gng._rows.copy(), gng._istate.copy(), gng._fstate.copy())
    x[17] = np.nan
    with pytest.raises(ValueError, match="NaN or inf"):
        gng.partial_fit(x, "robot1")
    with pytest.raises(ValueError, match="NaN or inf"):
        gng.partial_fit(np.full(4800, 1e39), "robot1")  # float64 beyond float32
    assert all(np.array_equal(a, b) for a, b in zip(before, (gng._rows, gng._istate, gng._fstate)))
    gng.partial_fit(np.full(9600, 0.5, dtype=np.float32)[::2], "robot2")  # strided float32: copied
    gng.partial_fit(np.linspace(0, 1, 9600)[::2], "robot2")  # float64, strided
    gng.partial_fit(np.frombuffer(np.full(4800, 0.25, dtype=np.float32).tobytes(), dtype=np.float32), "robot3")
    gng.partial_fit(np.full(4800, 0.75, dtype=">f4"), "robot3")  # read-only, big-endian: copied
    assert gng.n_inputs_ == 5
    assert {(not sig[0].mutable) or sig[0].layout != "C" for sig in compiled.fit_step.signatures} == {False}


def test_a_provenance_tuple_is_checked_once_per_length_and_learns_as_its_vector(small_dataset):
    frames = to_float(small_dataset.load(2)["frames"][:60])
    q = tuple(np.random.default_rng(1).dirichlet(np.ones(4)).tolist())
    a = GrowingNeuralGas(4800, SOURCES, random_state=0)
    b = GrowingNeuralGas(4800, SOURCES, random_state=0, kernel="numpy")
    for x in frames:
        a.partial_fit(x, q)  # the same tuple object every time: checked once
        b.partial_fit(x, np.asarray(q))
    assert np.array_equal(a.provenance_, b.provenance_) and np.array_equal(a.weights_, b.weights_)
    three = GrowingNeuralGas(4800, ("robot1", "robot2", "noise"), random_state=0)
    for _ in range(2):  # the tuple checked for 4 sources is still refused by a memory of 3
        with pytest.raises(ValueError, match=r"provenance has shape \(4,\), expected \(3,\)"):
            three.partial_fit(frames[0], q)
    bad = (0.5, 0.5, 0.5, -0.5)
    for _ in range(2):  # a bad tuple is refused every time (never kept)
        with pytest.raises(ValueError, match="negative component"):
            a.partial_fit(frames[0], bad)


def test_team_windows_of_rounds_give_the_memories_messages_and_fates_of_round_by_round(small_dataset):
    configs = [TeamConfig(team=(1, 2, 3, 4, 5), period=5, seed=0, rounds=200),
               TeamConfig(team=(1, 2, 3), period=7, seed=1, rounds=200, blind=True, events=((103, 2, "kill"),)),
               TeamConfig(team=(1, 2, 4), period=4, seed=2, rounds=190, events=((50, 4, "join"), (121, 1, "kill")))]
    for config in configs:
        source = DatasetSource(small_dataset, config.team, config.rounds)
        windows = Team(config)
        assert windows._window_end(0, config.rounds) == min(config.period, config.rounds)
        windows.run(source, progress=False)
        rounds = Team(config).run(source, progress=False, windows=False)
        observed = Team(config, observers=[TeamObserver()])
        assert observed._window_end(0, config.rounds) == 1  # observers see every round
        observed.run(source, progress=False)
        for other in (rounds, observed):
            assert other.round == windows.round == config.rounds
            assert other.bus.sent == windows.bus.sent > 0
            assert other.bus.fate_log() == windows.bus.fate_log()
            for a, b in zip(windows.robots, other.robots):
                assert (a.received, a.active, a.died_round, a.joined_round) == (
                    b.received, b.active, b.died_round, b.joined_round)
                for key in ("_rows", "_istate", "_fstate"):
                    assert np.array_equal(getattr(a.memory, key), getattr(b.memory, key)), (a.name, key)


def test_to_float_gives_float32_of_the_grey_level_over_255_for_every_level_and_shape():
    levels = np.arange(256, dtype=np.uint8)
    expected = levels.astype(np.float32) / np.float32(255.0)  # the definition, in numpy
    for frames in (levels.reshape(16, 16), np.tile(levels.reshape(16, 16), (3, 1, 1)),
                   np.tile(levels.reshape(16, 16), (2, 3, 1, 1))[:, :, ::2, ::-1]):  # a strided view too
        out = to_float(frames)
        assert out.dtype == np.float32 and out.shape == (*frames.shape[:-2], frames.shape[-2] * frames.shape[-1])
        assert np.array_equal(out, frames.reshape(*frames.shape[:-2], -1).astype(np.float32) / np.float32(255.0))
    assert np.array_equal(to_float(levels.reshape(16, 16)), expected)
    assert np.array_equal(to_float(np.full((2, 2), 3.0)), np.full(4, np.float32(3.0) / np.float32(255.0)))


def test_dataset_source_converts_blocks_as_frame_by_frame_and_never_overwrites(small_dataset, monkeypatch):
    monkeypatch.setattr(sources_module, "CONVERT_BLOCK_BYTES", 3 * 7 * 4800 * 4)  # 7 rounds of 3 robots
    source = DatasetSource(small_dataset, (1, 2, 3), 450, loop=True)
    assert source._block == 7
    raw = {r: small_dataset.load(r)["frames"] for r in (1, 2, 3)}
    handed = []
    for t in list(range(0, 30)) + list(range(190, 215)) + [3, 199, 0]:  # block edges, the loop, going back
        frames = source(t)
        for r in (1, 2, 3):
            assert frames[r].dtype == np.float32 and frames[r].shape == (4800,)
            assert np.array_equal(frames[r], to_float(raw[r][t % 200]))
        handed.append((t, {r: (f, f.copy()) for r, f in frames.items()}))
    for t, frames in handed:  # later blocks did not overwrite what was handed out
        for r, (f, copy) in frames.items():
            assert np.array_equal(f, copy)


def _memory_digest_script() -> str:
    return textwrap.dedent("""
        import hashlib, sys
        import numpy as np
        from common.jit import numba
        from memory import GNGParams, GrowingNeuralGas
        rng = np.random.default_rng(4)
        centres = rng.random((5, 300), dtype=np.float32)
        gng = GrowingNeuralGas(300, ("a", "b", "noise"), GNGParams(), random_state=2)
        for t in range(700):
            x = np.clip(centres[t // 20 % 5] + rng.normal(0, 0.05, 300).astype(np.float32), 0, 1)
            gng.partial_fit(x, "a" if t % 3 else rng.dirichlet([1, 1, 1]))
        gng.winner(x); gng.keyframe(len(gng.clusters()) - 1)
        h = hashlib.sha256()
        for a in (gng._rows, gng._istate, gng._fstate, np.concatenate(gng.clusters())):
            h.update(a.tobytes())
        print("cache", numba.config.CACHE_DIR or "in-tree")
        print("digest", h.hexdigest())
    """)


def test_numba_cache_without_a_writable_package_or_home_two_processes_at_once(tmp_path):
    # The package copied where its __pycache__ cannot be made (a file is in the way, which
    # stops root too), and the user-wide cache likewise: the kernel falls back to a cache
    # in the temporary directory. Two processes compile into it at once, then a third loads it.
    pkg = tmp_path / "pkg"
    for name in ("memory", "common"):
        shutil.copytree(ROOT / name, pkg / name, ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "memory" / "__pycache__").write_text("not a directory")
    (tmp_path / "xdg").write_text("not a directory")
    (tmp_path / "tmp").mkdir()
    script = tmp_path / "learn.py"
    script.write_text(_memory_digest_script())
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(PYTHONPATH=str(pkg), XDG_CACHE_HOME=str(tmp_path / "xdg"), HOME=str(tmp_path / "xdg"),
               TMPDIR=str(tmp_path / "tmp"), OPENBLAS_NUM_THREADS="1", NUMBA_DEBUG_CACHE="1")

    def start():
        return subprocess.Popen([sys.executable, str(script)], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)

    def finish(proc):
        try:
            out, err = proc.communicate(timeout=600)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise
        assert proc.returncode == 0, err
        return out

    first, second = start(), start()
    outs = [finish(first), finish(second)]
    cache = tmp_path / "tmp" / f"robot-team-numba-{os.getuid()}"
    digests = {line for out in outs for line in out.splitlines() if line.startswith("digest")}
    assert len(digests) == 1
    assert all(f"cache {cache}" in out for out in outs)
    assert any(p.suffix == ".nbi" for p in cache.rglob("*"))
    third = finish(start())
    assert {line for line in third.splitlines() if line.startswith("digest")} == digests
    assert "data loaded" in third and "data saved" not in third  # from the cache, not compiled again
    # And the same memory as this process's own kernel learns (in-tree cache).
    here = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                          env={**{k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")},
                               "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"})
    assert here.returncode == 0, here.stderr
    assert {line for line in here.stdout.splitlines() if line.startswith("digest")} == digests
