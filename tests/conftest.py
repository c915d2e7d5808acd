"""Shared fixtures: datasets recorded once per test session (real MuJoCo rendering)."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco
# One BLAS thread, as robot-team sets for itself (team.cli) and gives its workers, before
# anything imports numpy: a test that compares a run in this process with one in a worker
# compares the same arithmetic (with some OpenBLAS builds, numpy 2.3's, a float32 GEMV on two
# threads sums in another order, and the last bits differ).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _avx2_kernels() -> dict:
    """The environment that makes numpy and OpenBLAS use the kernels of an AVX2 CPU on one with
    AVX-512 too (empty where the CPU lacks AVX2 and FMA, or is not x86-64).

    On an AVX-512 CPU, OpenBLAS's dynamic build picks other matrix-product kernels
    (SkylakeX's) and numpy dispatches exp, log and power to AVX-512 versions: their last bits
    differ from an AVX2 machine's, and every memory learned through them with them. The
    suite's recorded digests (tests/test_defaults_identical.py) were taken on an AVX2
    machine; with these two variables set before anything imports numpy, an AVX-512 machine
    computes the same bits (all 312 digests held on an AMD EPYC with AVX-512 with them, 239
    did not without). Like one BLAS thread, it is the suite's environment, not robot-team's.
    """
    import platform

    if platform.machine() not in ("x86_64", "AMD64"):
        return {}
    try:
        cpuinfo = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {}
    flags = next((line.split(":", 1)[1].split() for line in cpuinfo.splitlines() if line.startswith("flags")), [])
    if not {"avx2", "fma"} <= set(flags):
        return {}
    return {"OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}


for _name, _value in _avx2_kernels().items():
    os.environ.setdefault(_name, _value)

ROOT = Path(__file__).resolve().parent.parent

# The files that take longest, longest first (measured with ``--durations=0``, summed per file;
# see docs/performance.md). ``make test`` gives each file whole to one of three workers
# (``--dist loadfile``: a module's fixtures are made once) in the order collected
# (``--no-loadscope-reorder``: xdist would otherwise order them by their number of tests);
# the long ones first, so that no long file is left to start when the other workers are done.
SLOW_FILES_FIRST = (
    "test_defaults_identical.py", "test_net.py", "test_net_security.py", "test_memory_cli.py",
    "test_dask_engine.py", "test_user_runs.py", "test_experiments.py", "test_cli_hostile.py",
    "test_laps.py", "test_query_command.py", "test_strategies.py", "test_export.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(SLOW_FILES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file's own order kept


def pytest_addoption(parser):
    parser.addoption("--cpu-times", metavar="FILE", default=None,
                     help="append each test's CPU and wall seconds (setup, call and teardown; this process and "
                          "the children it waited for) to FILE, one JSON line per test: "
                          "benchmarks/suite_cpu.py FILE sums them per file")


def _cpu_seconds() -> tuple[float, float]:
    import resource

    mine, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return mine.ru_utime + mine.ru_stime, children.ru_utime + children.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    path = item.config.getoption("--cpu-times")
    if not path:
        yield
        return
    import json
    import time

    (mine, children), start = _cpu_seconds(), time.perf_counter()
    yield
    (mine2, children2), wall = _cpu_seconds(), time.perf_counter() - start
    line = json.dumps({"test": item.nodeid, "worker": os.environ.get("PYTEST_XDIST_WORKER", "main"),
                       "self": round(mine2 - mine, 3), "children": round(children2 - children, 3),
                       "wall": round(wall, 3)})
    with open(path, "a") as f:  # one short append per test: the workers' lines do not interleave
        f.write(line + "\n")


def run_cli(*args, timeout=600, **kwargs):
    """Run ``python -m team ARGS`` in a fresh process; returns the CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "team", *map(str, args)], cwd=kwargs.pop("cwd", ROOT),
                          capture_output=True, text=True, timeout=timeout, **kwargs)


def cli(*args, cwd=None):
    """Run ``robot-team ARGS`` in this process (:func:`team.cli.main`), its standard output
    and error captured; returns a CompletedProcess as :func:`run_cli` does. For bad input,
    where a fresh process proves nothing more than the exit status and the one line, and
    costs 1-2 s of imports (numba, scipy, matplotlib) each time. A bug raises here, as it
    shows its traceback there; signals and the current directory are as they were after."""
    import contextlib
    import io

    from team import cli as team_cli

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    stdout, here = sys.stdout, os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = team_cli.main(argv)
            except SystemExit as exc:  # argparse: a usage error (its one line printed) or --help
                code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    finally:
        os.chdir(here)
        sys.stdout = stdout  # main() guards sys.stdout; the guard wrapped the capture
        for s, h in handlers.items():
            signal.signal(s, h)
    return subprocess.CompletedProcess(["robot-team", *argv], code, out.getvalue(), err.getvalue())


def place_robot(sim, rid, x, y, yaw):
    """Put robot ``rid`` of a CampusSim at (x, y), heading ``yaw``, and update the cameras."""
    import math

    import mujoco

    a = sim._qpos[rid]
    sim.data.qpos[a:a + 2] = (x, y)
    sim.data.qpos[a + 3:a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    mujoco.mj_forward(sim.model, sim.data)


def ctrl_c_as_a_terminal_gives_it():
    # A test runner started in the background of a script inherits SIGINT ignored, and
    # so would every program it starts: give the program Ctrl-C as a terminal would.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def popen_cli(*args, **kwargs):
    """Start ``python -m team ARGS`` (to be interrupted or killed by the test), with
    Ctrl-C at its default, whatever the test runner inherited."""
    return subprocess.Popen([sys.executable, "-m", "team", *map(str, args)], cwd=kwargs.pop("cwd", ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=ctrl_c_as_a_terminal_gives_it, **kwargs)


def _shared_dataset(tmp_path_factory, name: str, config, previews: bool = True):
    """A dataset recorded once per test session, whatever the number of pytest-xdist
    workers: the first worker to want it records it under a lock, the others wait for the
    lock and open it (record() renames a complete dataset into place)."""
    import fcntl

    from sim.dataset import MANIFEST, open_dataset, record

    root = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # shared by the workers of this session
    out = root / "datasets" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f".{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / MANIFEST).is_file():
            record(config, out, previews=previews, progress=False)
    return open_dataset(out)


@pytest.fixture(scope="session")
def dataset_2500(tmp_path_factory):
    """The paper's setting: five robots, 2500 frames each, seed 0 (no previews: no test of it
    watches them, and they are a quarter of the recording's time; test_previews tests them)."""
    from sim.config import SimConfig

    return _shared_dataset(tmp_path_factory, "seed0_2500", SimConfig(seed=0, frames=2500), previews=False)


@pytest.fixture(scope="session")
def dataset_other_seed(tmp_path_factory):
    """Another seed (other jitter, light and parked cars), 1000 frames."""
    from sim.config import SimConfig

    return _shared_dataset(tmp_path_factory, "seed7_1000", SimConfig(seed=7, frames=1000), previews=False)


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """A short five-robot dataset for command-level tests."""
    from sim.config import SimConfig

    return _shared_dataset(tmp_path_factory, "seed3_200", SimConfig(seed=3, frames=200), previews=False)


@pytest.fixture(scope="session")
def live_dataset(tmp_path_factory):
    """The frames a 60-frame ``live`` run of seed 9 renders, recorded: ``learn`` on it must learn what ``live`` does."""
    from sim.config import SimConfig

    return _shared_dataset(tmp_path_factory, "seed9_60", SimConfig(seed=9, frames=60), previews=False)


@pytest.fixture(scope="session")
def query_dataset(tmp_path_factory):
    """Held-out queries for runs on small_dataset: the same places seen anew, another seed, robots 1-3."""
    from sim.config import SimConfig

    return _shared_dataset(tmp_path_factory, "queries_seed8", SimConfig(seed=8, frames=200, robots=(1, 2, 3)),
                           previews=False)


class Lines:
    """The lines a running program prints on its stdout, read by a thread; ``wait`` for one
    (bounded): the tests wait on states the programs print, never on sleeps."""

    def __init__(self, proc):
        import queue
        import threading
        self.proc, self.seen, self._q = proc, [], queue.SimpleQueue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self._q.put(line.decode() if isinstance(line, bytes) else line)
        self._q.put(None)

    def wait(self, match, timeout=120.0):
        import queue
        import re
        import time
        end = time.monotonic() + timeout
        while True:
            try:
                line = self._q.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no line matching {match!r} within {timeout} s; last: {self.seen[-5:]}")
            if line is None:
                raise AssertionError(f"the program ended before a line matching {match!r}; last: {self.seen[-5:]}")
            line = line.rstrip("\n")
            self.seen.append(line)
            m = re.fullmatch(match, line)
            if m:
                return m

    def so_far(self) -> list:
        """Every line printed until now (without waiting), appended to ``seen``."""
        import queue
        while True:
            try:
                line = self._q.get_nowait()
            except queue.Empty:
                return self.seen
            if line is None:
                self._q.put(None)     # ``wait`` and ``rest`` still see the end
                return self.seen
            self.seen.append(line.rstrip("\n"))

    def rest(self, timeout=120.0) -> list:
        """Every line until the program closes its stdout."""
        import queue
        import time
        end = time.monotonic() + timeout
        out = []
        while True:
            try:
                line = self._q.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"the program went on past {timeout} s; last: {(self.seen + out)[-5:]}")
            if line is None:
                self.seen += out
                return out
            out.append(line.rstrip("\n"))
