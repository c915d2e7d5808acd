"""``--engine dask``: a real dask scheduler and two real ``dask worker`` processes on
loopback (started here, bounded in time, ended by pid), results byte for byte those of
the local engine, resuming, a scattered dataset, a worker killed mid-sweep, bad input.

The worker kill is the module's last test: it leaves one worker."""

import contextlib
import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import ROOT, popen_cli, run_cli
from team.experiments.engine import run_specs
from team.experiments.sweep import grid_specs, write_tables

GRID = ["--teams", "2,3", "--periods", "5,15,25", "--seeds", 3, "--rounds", 200]  # 18 runs
RUNS = 18
DEADLINE = 120  # seconds any wait of this module may take at most


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl"}


def _until(condition, what, deadline=DEADLINE):
    end = time.time() + deadline
    while not condition():
        if time.time() > end:
            raise AssertionError(f"gave up waiting for {what}")
        time.sleep(0.05)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A dask scheduler and two dask workers (one thread each, no nanny: a worker is its process)."""
    from distributed import Client

    tmp = tmp_path_factory.mktemp("dask")
    procs = {}
    client = None
    try:
        sched_file = tmp / "scheduler.json"
        procs["scheduler"] = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file),
             "--idle-timeout", "600"],
            env=_env(), cwd=tmp, stdout=subprocess.DEVNULL, stderr=open(tmp / "scheduler.log", "w"))
        _until(lambda: sched_file.exists() and sched_file.stat().st_size > 0, "the scheduler file")
        address = json.loads(sched_file.read_text())["address"]
        for name in ("w0", "w1"):
            procs[name] = subprocess.Popen(
                [sys.executable, "-m", "distributed.cli.dask_worker", address, "--host", "127.0.0.1", "--nthreads",
                 "1", "--no-nanny", "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--name", name,
                 "--death-timeout", "60", "--local-directory", str(tmp / name)],
                env=_env(), cwd=tmp, stdout=subprocess.DEVNULL, stderr=open(tmp / f"{name}.log", "w"))
        client = Client(address, timeout=DEADLINE)
        client.wait_for_workers(2, timeout=DEADLINE)
        yield {"address": address, "client": client, "procs": procs}
    finally:
        if client is not None:
            client.close()
        for p in procs.values():
            p.kill()
        for p in procs.values():
            p.wait(timeout=30)


@pytest.fixture(scope="module")
def local_sweep(small_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "sweep"
    res = run_cli("sweep", small_dataset.path, "--out", out, *GRID, "--jobs", 2, "--quiet", env=_env())
    assert res.returncode == 0, res.stderr
    return out


def _run_of(key: str) -> str:
    """The run of a task key (robot-team-<run>-<uuid>, :mod:`team.experiments.engine`)."""
    return key.removeprefix("robot-team-").rsplit("-", 1)[0]


def _same_tables(a: Path, b: Path):
    for name in ("results.csv", "teams.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_dask_sweep_is_byte_identical_to_the_local_one_and_resumes(small_dataset, local_sweep, cluster, tmp_path):
    out = tmp_path / "dask"
    res = run_cli("sweep", small_dataset.path, "--out", out, *GRID, "--engine", "dask", "--scheduler",
                  cluster["address"], env=_env())
    assert res.returncode == 0, res.stderr
    assert "sweep:" in res.stderr and f"/{RUNS} [" in res.stderr  # the progress bar, as the local engine's
    _same_tables(out, local_sweep)
    with open(out / "results.csv") as f:
        assert len(list(csv.DictReader(f))) == 3 * 3 * (2 + 3)
    for run in sorted((local_sweep / "runs").iterdir()):  # every file of every run, not only the tables
        files = sorted(p.relative_to(run) for p in run.rglob("*") if p.is_file())
        assert files == sorted(p.relative_to(out / "runs" / run.name) for p in (out / "runs" / run.name).rglob("*")
                               if p.is_file())
        for rel in files:
            assert (run / rel).read_bytes() == (out / "runs" / run.name / rel).read_bytes(), f"{run.name}/{rel}"
    # Resuming, now on a LocalCluster: a missing run and a damaged one are redone, a stale
    # partial is removed, the rest is kept as it was.
    runs = out / "runs"
    mtimes = {p.name: (p / "result.json").stat().st_mtime_ns for p in runs.iterdir()}
    gone, damaged = sorted(mtimes)[:2]
    for p in (runs / gone).iterdir():
        p.unlink()
    (runs / gone).rmdir()
    (runs / damaged / "result.json").write_text('{"format": "robot-team-result", "form')
    stale = runs / f".{gone}.partial-{2 ** 22 + 12345}-abc"  # a pid above Linux's maximum: no such process
    stale.mkdir()
    res = run_cli("sweep", small_dataset.path, "--out", out, *GRID, "--engine", "dask", "--jobs", 2, "--quiet",
                  env=_env())
    assert res.returncode == 0, res.stderr
    assert not stale.exists()
    after = {p.name: (p / "result.json").stat().st_mtime_ns for p in runs.iterdir()}
    assert set(after) == set(mtimes)
    assert sorted(n for n in mtimes if after[n] != mtimes[n]) == sorted([gone, damaged])
    _same_tables(out, local_sweep)


def test_scattered_datasets_are_written_once_per_worker_and_record_the_clients_paths(
        small_dataset, query_dataset, local_sweep, cluster, tmp_path):
    """With held-out queries, so that two datasets travel: the training one and the query one."""
    from team.experiments.engine import DaskEngine, shipped_counts

    specs = grid_specs((2, 3), (5, 15, 25), 3, 200, prefix="sweep", queries=str(query_dataset.path))
    engine = DaskEngine(cluster["address"], ship="scatter")
    try:
        results = run_specs(small_dataset, tmp_path / "out", specs, progress=False, engine=engine)
    finally:
        engine.close()
    write_tables(tmp_path / "out", results, specs)
    _same_tables(tmp_path / "out", local_sweep)  # measuring recognition changes nothing learned
    # One of these runs on the local engine: its result.json, queries and all, byte for byte.
    name = "sweep_n3_p5_s0"
    res = run_cli("sweep", small_dataset.path, "--out", tmp_path / "ref", "--teams", 3, "--periods", 5, "--seeds", 1,
                  "--rounds", 200, "--queries", query_dataset.path, "--jobs", 1, "--quiet", env=_env())
    assert res.returncode == 0, res.stderr
    mine = (tmp_path / "out" / "runs" / name / "result.json").read_bytes()
    assert mine == (tmp_path / "ref" / "runs" / name / "result.json").read_bytes()
    result = json.loads(mine)
    # The client's paths, though the worker read copies.
    assert result["dataset"]["path"] == str(small_dataset.path)
    assert result["queries"]["dataset"] == str(query_dataset.path)
    counts = cluster["client"].run(shipped_counts)
    assert set(counts) == set(cluster["client"].scheduler_info()["workers"])
    # 18 runs, at most one copy of each dataset per worker.
    both = {small_dataset.identity: 1, query_dataset.identity: 1}
    assert all(c in ({}, both) for c in counts.values()), counts
    assert any(counts.values())


def _can_unshare() -> bool:
    try:
        return subprocess.run(["unshare", "-m", "--propagation", "private", "true"], capture_output=True,
                              timeout=30).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


@pytest.mark.skipif(not _can_unshare(), reason="needs unshare -m (root) to hide the dataset from one worker")
def test_a_worker_that_does_not_see_the_dataset_gets_it_scattered(small_dataset, local_sweep, cluster, tmp_path):
    """A third worker in its own mount namespace, with an empty tmpfs over the dataset's
    directory: it cannot see the dataset, so the client scatters it, and the tables are
    still the local engine's."""
    from team.experiments.engine import DaskEngine, shipped_counts

    client = cluster["client"]
    hidden = str(small_dataset.path.resolve())
    worker = subprocess.Popen(
        ["unshare", "-m", "--propagation", "private", "sh", "-c",
         'mount -t tmpfs none "$0" && exec "$1" -m distributed.cli.dask_worker "$2" --host 127.0.0.1 --nthreads 1 '
         '--no-nanny --no-dashboard --dashboard-address 127.0.0.1:0 --name w2 --death-timeout 60 '
         '--local-directory "$3"',
         hidden, sys.executable, cluster["address"], str(tmp_path / "w2")],
        env=_env(), stdout=subprocess.DEVNULL, stderr=open(tmp_path / "w2.log", "w"))
    try:
        client.wait_for_workers(3, timeout=DEADLINE)
        w2 = next(a for a, w in client.scheduler_info()["workers"].items() if w["name"] == "w2")
        specs = grid_specs((2, 3), (5, 15, 25), 3, 200, prefix="sweep")
        engine = DaskEngine(cluster["address"])
        try:
            results = run_specs(small_dataset, tmp_path / "out", specs, progress=False, engine=engine)
            assert set(engine._blobs) == {small_dataset.identity}  # w2 said it cannot see it: scattered
        finally:
            engine.close()
        write_tables(tmp_path / "out", results, specs)
        _same_tables(tmp_path / "out", local_sweep)
        # Each worker that ran a run with the scattered files wrote its copy once, never
        # twice (which workers ran those is the scheduler's choice; w2 ran none by path).
        counts = client.run(shipped_counts)
        assert w2 in counts and all(set(c.values()) <= {1} for c in counts.values()), counts
        assert any(small_dataset.identity in c for c in counts.values()), counts
    finally:
        worker.kill()
        worker.wait(timeout=30)
    _until(lambda: len(client.scheduler_info()["workers"]) == 2, "the scheduler to drop w2")


def _main(argv, capsys):
    """The command line in this process (each case costs no interpreter start): status, stderr lines."""
    from team import cli

    try:
        status = cli.main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's own errors
        status = exc.code
    return status, capsys.readouterr().err.strip().splitlines()


def test_bad_engine_options_get_one_line(small_dataset, tmp_path, capsys):
    import importlib

    import dask

    importlib.import_module("distributed")  # its configuration, before it is set here

    silent = socket.socket()  # listens, never answers: a scheduler that does not answer
    silent.bind(("127.0.0.1", 0))
    silent.listen(8)
    address = f"tcp://127.0.0.1:{silent.getsockname()[1]}"
    try:
        with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
            status, lines = _main(["sweep", small_dataset.path, "--out", tmp_path / "s", *GRID, "--engine", "dask",
                                   "--scheduler", address], capsys)
    finally:
        silent.close()
    assert status == 2 and len(lines) == 1 and f"no dask scheduler answers at {address} within 2 s" in lines[0], lines
    assert not (tmp_path / "s").exists()
    for cmd, args, words in [
        ("sweep", ["--engine", "ray"], "invalid choice: 'ray'"),
        ("sweep", ["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler tcp://127.0.0.1:8786 is for the dask engine"),
        ("reproduce", ["--scheduler", "tcp://127.0.0.1:8786"], "add --engine dask"),
        ("strategies", ["--engine", "local", "--scheduler", "tcp://127.0.0.1:8786"], "add --engine dask"),
        ("sweep", ["--engine", "dask", "--scheduler", "nowhere"], "--scheduler nowhere is not a scheduler address"),
    ]:
        pre = [small_dataset.path, *GRID] if cmd == "sweep" else []
        status, lines = _main([cmd, *pre, "--out", tmp_path / "t", *args, "--quiet"], capsys)
        assert status == 2 and len(lines) == 1 and words in lines[0], (args, lines)
        assert not (tmp_path / "t").exists()


def test_a_worker_killed_mid_sweep_has_its_runs_redone_elsewhere(small_dataset, local_sweep, cluster, tmp_path):
    client, procs = cluster["client"], cluster["procs"]
    victim = next(a for a, w in client.scheduler_info()["workers"].items() if w["name"] == "w1")
    out = tmp_path / "killed"
    proc = popen_cli("sweep", small_dataset.path, "--out", out, *GRID, "--engine", "dask", "--scheduler",
                     cluster["address"], "--quiet", env=_env())
    try:
        # The first run directory is written, and the victim holds runs: 17 runs are left.
        _until(lambda: proc.poll() is not None or (any((out / "runs").glob("*/result.json"))
                                                   and client.processing().get(victim)), "a run on w1")
        assert proc.poll() is None, proc.communicate()
        held = {_run_of(key) for key in client.processing()[victim]}
        procs["w1"].send_signal(signal.SIGKILL)
        procs["w1"].wait(timeout=30)
        done_before = {p.parent.name for p in (out / "runs").glob("*/result.json")}
        stdout, stderr = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=30)
    lost = held - done_before  # the runs w1 held and had not delivered: they died with it
    assert lost and len(done_before) < RUNS, (held, done_before)
    assert proc.returncode == 0, stderr.decode()
    for name in lost:  # redone on w0, identical
        assert (out / "runs" / name / "result.json").read_bytes() == \
            (local_sweep / "runs" / name / "result.json").read_bytes()
    _until(lambda: victim not in client.scheduler_info()["workers"], "the scheduler to drop w1")
    assert len(list((out / "runs").glob("*/result.json"))) == RUNS
    assert not [p for p in (out / "runs").iterdir() if p.name.startswith(".")]
    _same_tables(out, local_sweep)


def _scheduler_and_worker(tmp):
    """A scheduler and one worker of its own (processes; the caller ends them by pid)."""
    sched_file = tmp / "scheduler.json"
    sched = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0",
         "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file),
         "--idle-timeout", "600"], env=_env(), cwd=tmp, stdout=subprocess.DEVNULL,
        stderr=open(tmp / "scheduler.log", "w"))
    _until(lambda: sched_file.exists() and sched_file.stat().st_size > 0, "the scheduler file")
    address = json.loads(sched_file.read_text())["address"]
    worker = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_worker", address, "--host", "127.0.0.1", "--nthreads", "1",
         "--no-nanny", "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--name", "alone", "--death-timeout",
         "60", "--local-directory", str(tmp / "alone")], env=_env(), cwd=tmp, stdout=subprocess.DEVNULL,
        stderr=open(tmp / "alone.log", "w"))
    return address, sched, worker


@contextlib.contextmanager
def _client_of_one_worker(tmp):
    """A client of :func:`_scheduler_and_worker`'s cluster, its one worker up; on leaving, the
    client closed and both processes ended by their pid."""
    from distributed import Client

    address, sched, worker = _scheduler_and_worker(tmp)
    client = None
    try:
        client = Client(address, timeout=DEADLINE)
        client.wait_for_workers(1, timeout=DEADLINE)
        yield address, sched, worker, client
    finally:
        if client is not None:
            client.close(timeout=5)
        for p in (worker, sched):
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)


def test_a_finished_run_whose_worker_died_before_its_result_was_fetched_is_not_waited_for(tmp_path):
    # What hung a sweep whose only worker was killed (seen once in the suite): a run finished on the
    # worker, the sweep saw it done, the worker died before the result was fetched, and result()
    # waited for the scheduler to run it again, for ever, with no worker left.
    from distributed import wait

    from team.experiments.engine import fetch_result

    with _client_of_one_worker(tmp_path) as (_, _, worker, client):
        kept, lost = client.submit(divmod, 7, 2, pure=False), client.submit(divmod, 9, 4, pure=False)
        wait([kept, lost], timeout=DEADLINE)
        assert fetch_result(kept, DEADLINE) == (3, 1)
        failing = client.submit(divmod, 1, 0, pure=False)
        wait([failing], timeout=DEADLINE)
        with pytest.raises(ZeroDivisionError):  # a run's own error, raised
            fetch_result(failing, DEADLINE)
        worker.send_signal(signal.SIGKILL)
        worker.wait(timeout=DEADLINE)
        _until(lambda: not client.scheduler_info(n_workers=-1)["workers"], "the scheduler to drop its worker")
        assert lost.status == "lost"   # what result() without a bound waits on: the scheduler to run it again
        assert fetch_result(lost, 3.0) is None          # lost with its worker: no worker will bring it back


def test_a_finished_run_whose_scheduler_died_before_its_result_was_fetched_is_one_line(tmp_path):
    # Seen once in a suite run: the scheduler killed while a finished run's result was being
    # fetched, and the sweep showed distributed's CommClosedError with its traceback.
    from distributed import wait

    from team.experiments.engine import EngineError, fetch_result

    with _client_of_one_worker(tmp_path) as (address, sched, _, client):
        done = client.submit(divmod, 9, 4, pure=False)
        wait([done], timeout=DEADLINE)
        sched.send_signal(signal.SIGKILL)
        sched.wait(timeout=DEADLINE)
        try:
            value = fetch_result(done, 10.0, address, "run the same command")
        except EngineError as exc:  # its connection closed, or the client cancelled its runs
            assert f"the dask scheduler at {address} stopped" in str(exc), exc
            assert str(exc).endswith("run the same command"), exc
        else:
            assert value is None  # or not fetched in time: the sweep then finds the scheduler gone


def test_a_cut_short_fetch_leaves_no_never_retrieved_line_behind():
    # Seen once after the fix above: the sweep's one line, then asyncio's "Task exception was never
    # retrieved" for distributed's AllExit (the gather's waiting tasks, orphaned by the bound).
    import asyncio
    import gc
    import logging

    from distributed.client import AllExit

    from team.experiments.engine import fetch_result

    class Unfetchable:  # a finished run whose result cannot be fetched in time, as a lost one
        status = "finished"

        def result(self, timeout):
            raise TimeoutError

    seen = []

    class Seen(logging.Handler):
        def emit(self, record):
            seen.append((record.getMessage().splitlines()[0], type(record.exc_info[1]).__name__))

    async def orphans():
        async def ends(exc):
            raise exc
        for exc in (AllExit(), ValueError("kept")):
            asyncio.ensure_future(ends(exc))
        await asyncio.sleep(0)

    log = logging.getLogger("asyncio")
    handler = Seen()
    log.addHandler(handler)
    try:
        assert fetch_result(Unfetchable(), 0.1) is None        # installs the filter
        asyncio.run(orphans())
        gc.collect()
    finally:
        log.removeHandler(handler)
    assert seen == [("Task exception was never retrieved", "ValueError")], seen


@pytest.mark.parametrize("kill", ["every worker", "the scheduler"])
def test_a_sweep_whose_cluster_is_gone_stops_with_one_line_saying_how_to_resume(small_dataset, tmp_path, kill):
    from distributed import Client

    address, sched, worker = _scheduler_and_worker(tmp_path)
    client, proc = None, None
    try:
        client = Client(address, timeout=DEADLINE)
        client.wait_for_workers(1, timeout=DEADLINE)
        out = tmp_path / "sweep"
        proc = popen_cli("sweep", small_dataset.path, "--out", out, *GRID, "--engine", "dask", "--scheduler", address,
                         "--quiet", env={**_env(), "DASK_ROBOT_TEAM__NO_WORKER_TIMEOUT": "3"})
        # the first run delivered, 17 to go: the cluster goes
        _until(lambda: proc.poll() is not None or any((out / "runs").glob("*/result.json")), "a first run")
        assert proc.poll() is None, proc.communicate()
        (worker if kill == "every worker" else sched).send_signal(signal.SIGKILL)
        _, stderr = proc.communicate(timeout=DEADLINE)
    finally:
        if client is not None:
            client.close(timeout=5)
        _end = [p for p in (proc, worker, sched) if p is not None]
        for p in _end:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)
    lines = stderr.decode().strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, stderr.decode()
    words = "has had no worker for 3 s" if kill == "every worker" else "scheduler at"
    assert words in lines[0] and "run the same command" in lines[0], lines[0]
    assert "Traceback" not in stderr.decode()
    done = list((out / "runs").glob("*/result.json"))
    assert 1 <= len(done) < RUNS
    assert not [p for p in (out / "runs").iterdir() if p.name.startswith(".")]   # nothing half-written
