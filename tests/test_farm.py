"""The render farm: the campus rendered by several processes gives the recorded frames."""

import os
import subprocess
import sys

import numpy as np
from conftest import ROOT, ctrl_c_as_a_terminal_gives_it

from sim.config import SimConfig
from sim.farm import RenderFarm, split_robots
from team.sources import LiveSource


def test_split_covers_every_camera_once():
    assert split_robots((1, 2, 3, 4, 5), 2) == [(1, 3, 5), (2, 4)]
    assert split_robots((4,), 3) == [(4,)]
    groups = split_robots(tuple(range(1, 21)), 3)
    assert sorted(r for g in groups for r in g) == list(range(1, 21))


def test_two_processes_render_the_recorded_dataset_byte_for_byte(small_dataset):
    # small_dataset is seed 3, 200 frames, robots 1-5 (recorded by sim.dataset.record).
    n = 40
    config = SimConfig(seed=3, frames=n)
    with RenderFarm(config, jobs=2) as farm:
        assert farm.jobs == 2
        ticks = list(farm)
    assert len(ticks) == n
    for r in config.robots:
        np.testing.assert_array_equal(np.stack([t.frames[r] for t in ticks]), small_dataset.load(r)["frames"][:n])
        np.testing.assert_array_equal(np.stack([t.poses[r] for t in ticks]), small_dataset.load(r)["poses"][:n])
    assert all(t > 0 for t in farm.cpu["render"])


def test_a_live_source_on_two_processes_feeds_the_team_what_one_process_does():
    one = LiveSource((2, 4), seed=5, rounds=12, jobs=1)
    two = LiveSource((2, 4), seed=5, rounds=12, jobs=2)
    try:
        assert two.jobs == 2 and one.jobs == 1
        for k in range(12):
            a, b = one(k), two(k)
            assert set(a) == set(b) == {2, 4}
            for r in a:
                assert a[r].dtype == np.float32 and a[r].shape == (4800,)
                np.testing.assert_array_equal(a[r], b[r])
    finally:
        one.close()
        two.close()


def test_closing_a_farm_early_stops_its_processes():
    # 500 ticks of work left when it is closed after 3: close() must not wait for them.
    farm = RenderFarm(SimConfig(seed=0, frames=503, robots=(1, 2)), jobs=2)
    for _ in range(3):
        next(farm)
    farm.close()
    assert all(not p.is_alive() for p in farm._procs)
    assert all(p.exitcode == 0 for p in farm._procs)  # stopped by the flag, not terminated


def test_a_farm_renders_a_campus_of_more_areas_as_one_process_does():
    # The config crosses to the processes as a dict: the campus of N areas must survive it.
    from sim.simulation import CampusSim, preprocess

    config = SimConfig(seed=2, frames=4, robots=(6, 7, 9), areas=9)
    sim = CampusSim(config)
    try:
        expected = []
        for _ in range(config.frames):
            expected.append({f.robot: preprocess(f.rgb) for f in sim.capture()})
            sim.advance()
    finally:
        sim.close()
    with RenderFarm(config, jobs=2) as farm:
        ticks = list(farm)
    for tick, want in zip(ticks, expected, strict=True):
        assert set(tick.frames) == {6, 7, 9}
        for r in want:
            np.testing.assert_array_equal(tick.frames[r], want[r])


_CTRL_C_WHILE_STARTING = r"""
import multiprocessing as mp, os, signal, sys
from sim.farm import start_processes

def child(q):  # what the child starts with, and what it does once it runs (as the farm's do)
    blocked = signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, set())
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    q.put(blocked)

class Pressed(mp.get_context("spawn").Process):
    def start(self):  # Ctrl-C pressed while the processes are being started
        os.kill(os.getpid(), signal.SIGINT)
        super().start()

if __name__ == "__main__":
    q = mp.get_context("spawn").Queue()
    p = Pressed(target=child, args=(q,))
    try:
        start_processes([p])
        print("lost", flush=True)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    print("child blocked" if q.get(timeout=60) else "child open", flush=True)
    p.join(60)
    print("exit", p.exitcode)
"""


def test_ctrl_c_while_processes_start_is_delivered_once_they_are_up_and_the_children_cannot_take_it(tmp_path):
    # It was ignored while they started: a Ctrl-C just after `dataset` drew its first bar did nothing.
    script = tmp_path / "ctrl_c.py"
    script.write_text(_CTRL_C_WHILE_STARTING)
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, preexec_fn=ctrl_c_as_a_terminal_gives_it)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:3] == ["interrupted", "child blocked", "exit 0"], done.stdout + done.stderr
