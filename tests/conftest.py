"""Shared fixtures: datasets recorded once per test session (real MuJoCo rendering)."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco

ROOT = Path(__file__).resolve().parent.parent


def run_cli(*args, timeout=600, **kwargs):
    """Run ``python -m team ARGS`` in a fresh process; returns the CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "team", *map(str, args)], cwd=kwargs.pop("cwd", ROOT),
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def _ctrl_c_as_a_terminal_gives_it():
    # A test runner started in the background of a script inherits SIGINT ignored, and
    # so would every program it starts: give the program Ctrl-C as a terminal would.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def popen_cli(*args, **kwargs):
    """Start ``python -m team ARGS`` (to be interrupted or killed by the test), with
    Ctrl-C at its default, whatever the test runner inherited."""
    return subprocess.Popen([sys.executable, "-m", "team", *map(str, args)], cwd=kwargs.pop("cwd", ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=_ctrl_c_as_a_terminal_gives_it, **kwargs)


@pytest.fixture(scope="session")
def dataset_2500(tmp_path_factory):
    """The paper's setting: five robots, 2500 frames each, seed 0."""
    from sim.config import SimConfig
    from sim.dataset import open_dataset, record

    out = tmp_path_factory.mktemp("datasets") / "seed0_2500"
    record(SimConfig(seed=0, frames=2500), out, progress=False)
    return open_dataset(out)


@pytest.fixture(scope="session")
def dataset_other_seed(tmp_path_factory):
    """Another seed (other jitter, light and parked cars), 1000 frames."""
    from sim.config import SimConfig
    from sim.dataset import open_dataset, record

    out = tmp_path_factory.mktemp("datasets") / "seed7_1000"
    record(SimConfig(seed=7, frames=1000), out, previews=False, progress=False)
    return open_dataset(out)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """A short five-robot dataset for command-level tests."""
    from sim.config import SimConfig
    from sim.dataset import open_dataset, record

    out = tmp_path_factory.mktemp("datasets") / "seed3_200"
    record(SimConfig(seed=3, frames=200), out, previews=False, progress=False)
    return open_dataset(out)


@pytest.fixture(scope="session")
def query_dataset(tmp_path_factory):
    """Held-out queries for runs on small_dataset: the same places seen anew, another seed, robots 1-3."""
    from sim.config import SimConfig
    from sim.dataset import open_dataset, record

    out = tmp_path_factory.mktemp("datasets") / "queries_seed8"
    record(SimConfig(seed=8, frames=200, robots=(1, 2, 3)), out, previews=False, progress=False)
    return open_dataset(out)
