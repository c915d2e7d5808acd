"""Where a sweep's runs execute: this machine's process pool (``local``, a
:class:`LocalEngine`), or a dask.distributed cluster (``dask``, a :class:`DaskEngine`).

Both are engines of one interface: ``start()`` (connect, or nothing to do), ``close()``
(stop the workers; a closed engine starts again on its next use), a context manager that
closes on leaving, and ``run(out, work, results, bar, cpu)``, which the sweep's
:func:`run_groups` calls with the runs left to do; ``pool`` is the
engine's local :class:`team.experiments.sweep.RunPool` that other work (recording the
datasets of ``reproduce``) may use, or None.

- ``--engine local`` (the default): ``--jobs`` worker processes, started when the first run
  is submitted and kept until the engine closes, the costliest runs first, runs that share
  work bundled (:func:`team.experiments.sweep.bundles`); with ``--jobs 1``, every run in
  this process.
- ``--engine dask`` without ``--scheduler`` starts a ``LocalCluster`` (``--jobs`` worker
  processes on 127.0.0.1, one thread each, no dashboard); with ``--scheduler
  tcp://HOST:PORT`` it connects to a running scheduler (one started by hand, by
  dask-jobqueue on Slurm/PBS, by dask-kubernetes...). A scheduler that does not answer
  within dask's ``distributed.comm.timeouts.connect`` is one line naming it.
- Each run is one task, :func:`remote_run`, which calls the local engine's own
  :func:`team.experiments.sweep.execute` into a scratch directory on the worker and
  returns the result and every file of the run directory as bytes. The client writes
  the run directory (staged and renamed into place, as the local engine does): results
  never depend on where they ran, a worker that dies leaves nothing in ``--out`` (dask
  gives its runs to another worker), and a partial run directory is always the client's
  own, so resuming works as it does locally.
- A cluster that cannot go on stops the sweep with one line saying how to resume (the
  runs done are in ``--out``; the same command again does the rest): no worker for
  :data:`NO_WORKER_WAIT` seconds (dask config ``robot-team.no-worker-timeout``, e.g. the
  environment variable ``DASK_ROBOT_TEAM__NO_WORKER_TIMEOUT=60``), or a scheduler that
  stopped answering (its runs cancelled).
- The datasets (the training one, and the query one of runs with queries) reach a
  worker by path first: a worker that sees the client's path with the same manifest
  checksum (shared storage) reads it there, checking every robot file's sha256 against
  the manifest before use. When one does not (another machine, another copy), the task
  says so, and from then on the client scatters the dataset's files to every worker
  once (``client.scatter(broadcast=True)``; a worker that joins later fetches it from a
  peer once); each worker writes its copy into its local directory once, checks the
  same checksums, and reads it from there.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import shutil
import tempfile
import threading
import time
import uuid
from concurrent.futures import CancelledError
from pathlib import Path

from tqdm import tqdm

from common.errors import InputError
from common.files import StagedDirectory, write_bytes
from sim.dataset import MANIFEST, DatasetError, open_dataset
from sim.features import DEFAULT_FEATURE, dataset_features
from team.experiments.rundir import complete_result
from team.experiments.sweep import (RunPool, SweepError, bundles, cached_dataset, collect_results, execute,
                                    execute_bundle, recorded_identity, run_cost, run_identity)

ENGINES = ("local", "dask")
WORKER_WAIT = 300.0  # seconds a scheduler may take to get its first worker
NO_WORKER_WAIT = 300.0  # seconds a running sweep waits with no worker before it stops (robot-team.no-worker-timeout)
POLL = 2.0  # seconds between looks at the cluster while no run finishes
GATHER_WAIT = 30.0  # seconds to fetch a finished run's result before taking it for lost with its worker
CLOSE_WAIT = 10.0  # seconds the client's closing may take
QUIET_LOGGERS = ("distributed", "distributed.client", "distributed.worker", "distributed.scheduler",
                 "distributed.nanny", "distributed.core")


class EngineError(InputError):
    """An engine that cannot be used (options, an unreachable scheduler): the message says how to fix it."""


class DatasetNotShared(Exception):
    """Raised on a worker that cannot see a dataset at the client's path (or sees another one there)."""


def make_engine(name: str = "local", scheduler: str | None = None, jobs: int = 2, ship: str = "auto"):
    """The engine of ``--engine NAME [--scheduler ADDRESS]``: a :class:`LocalEngine` of
    ``jobs`` processes, or a :class:`DaskEngine` (not yet connected). Bad options raise EngineError."""
    if name not in ENGINES:
        raise EngineError(f"unknown --engine {name!r}: give --engine local (this machine's processes) or "
                          f"--engine dask")
    if scheduler is not None and name != "dask":
        raise EngineError(f"--scheduler {scheduler} is for the dask engine: add --engine dask, or drop --scheduler")
    if name == "local":
        return LocalEngine(jobs)
    return DaskEngine(scheduler, jobs, ship=ship)



def run_specs(ds, out: Path, specs, jobs: int = 2, progress: bool = True, desc: str = "runs",
              engine=None, cpu: dict | None = None) -> dict:
    """Run every spec not already complete under ``out/runs``; results by spec name.

    ``engine`` runs them (:mod:`team.experiments.engine`): a ``LocalEngine`` (this
    machine's processes, kept open across calls while it is), a ``DaskEngine`` (its dask
    cluster); None, the default, is a ``LocalEngine`` of ``jobs`` processes made for this
    call. ``cpu``, if given, receives the CPU seconds of each run done here (local engine
    only)."""
    return run_groups(out, [(ds, specs)], jobs=jobs, progress=progress, desc=desc, engine=engine, cpu=cpu)


def run_groups(out: Path, groups, jobs: int = 2, progress: bool = True, desc: str = "runs", engine=None,
               cpu: dict | None = None) -> dict:
    """:func:`run_specs` for several datasets at once: ``groups`` is [(dataset, specs)].
    On local processes every run of every group goes to one pool, the costliest first, so
    that no group waits for another's last run."""
    out = Path(out)
    names = [s.name for _, specs in groups for s in specs]
    if len(set(names)) != len(names):
        raise SweepError("two runs of the sweep have the same name: a setting is listed twice")
    results, work = {}, []
    for ds, specs in groups:
        sha = ds.identity
        # Each feature once per dataset, here, before the workers read it (sim.features).
        for feature in sorted({s.feature for s in specs} - {DEFAULT_FEATURE}):
            dataset_features(ds, feature)
            for q in sorted({s.queries for s in specs if s.feature == feature} - {None}):
                dataset_features(open_dataset(q), feature)
        query_sha = {q: open_dataset(q).identity for q in {s.queries for s in specs} - {None}}
        todo = []
        for spec in specs:
            done = complete_result(out / "runs" / spec.name)
            if done is not None and recorded_identity(done) == run_identity(spec, sha, query_sha.get(spec.queries)):
                results[spec.name] = done
            else:
                todo.append(spec)
        work.append((ds, todo))
    bar = tqdm(total=len(names), initial=len(results), desc=desc, unit="run", disable=not progress,
               dynamic_ncols=True, leave=False)
    try:
        with engine_or_local(engine, jobs) as runner:
            runner.run(out, work, results, bar, cpu)
    finally:
        bar.close()
    return results


@contextlib.contextmanager
def engine_or_local(engine, jobs: int = 2):
    """``engine``, or for None a :class:`LocalEngine` of ``jobs`` processes, closed on
    leaving (a given engine is its owner's to close)."""
    if engine is not None:
        yield engine
        return
    with LocalEngine(jobs) as own:
        yield own


class LocalEngine:
    """Runs a sweep's specs on this machine: ``jobs`` worker processes (a
    :class:`team.experiments.sweep.RunPool`, started on the first run and kept open across
    sweeps until :meth:`close`), or in this process when ``jobs`` is 1."""

    def __init__(self, jobs: int = 2):
        self.jobs = jobs
        self.pool = RunPool(jobs) if jobs > 1 else None

    def start(self) -> "LocalEngine":
        """Nothing to connect: the workers start with the first run."""
        return self

    def close(self) -> None:
        """Stop the workers (they start again on the next run)."""
        if self.pool is not None:
            self.pool.__exit__(None, None, None)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        """Closed on leaving; stopped at once (the pool's abort) when an exception leaves."""
        if self.pool is not None:
            self.pool.__exit__(exc_type, exc, tb)
        return False

    def run(self, out: Path, work, results: dict, bar, cpu: dict | None = None) -> None:
        """Run ``work`` ([(dataset, specs)]): every run of every dataset to the pool at once,
        the costliest first, so that no dataset waits for another's last run; each result
        goes into ``results`` (its CPU seconds into ``cpu``) as it arrives."""
        if self.pool is None:
            for ds, todo in work:
                for mode, bundle in bundles(todo):
                    done = execute_bundle(str(ds.path), bundle, [str(out / "runs" / s.name) for s in bundle],
                                          mode=mode)
                    collect_results(bundle, done, results, cpu, bar)
        elif any(todo for _, todo in work):
            tasks = [(ds, mode, b) for ds, todo in work for mode, b in bundles(todo)]
            tasks.sort(key=lambda t: run_cost(t[2][0]) if t[1] == "prefix" else sum(run_cost(s) for s in t[2]))
            self.pool.run(out, tasks, results, bar, cpu)


class DaskEngine:
    """Runs a sweep's specs on a dask.distributed cluster; see the module's docstring.

    ``ship`` is ``"auto"`` (by path when the workers see it, else scattered) or
    ``"scatter"`` (always scattered)."""

    pool = None  # no local worker processes for other work

    def __init__(self, scheduler: str | None = None, jobs: int = 2, ship: str = "auto"):
        if ship not in ("auto", "scatter"):
            raise ValueError(f"ship must be auto or scatter, got {ship!r}")
        self.scheduler = scheduler
        self.jobs = jobs
        self.ship = ship
        self.client = None
        self.cluster = None
        self._blobs = {}  # manifest sha256 -> the future of the dataset's files, once scattered
        self._log_level = None

    # -------------------------------------------------------------- connection

    def start(self) -> "DaskEngine":
        """Connect (or start the LocalCluster); a no-op when connected."""
        if self.client is not None:
            return self
        import dask
        from dask.utils import parse_timedelta
        from distributed import Client, LocalCluster

        # The client's own dask logs: not its INFO lines (a dataset recording configures the
        # root logger, and they would reach it); with a LocalCluster the whole cluster is
        # ours, and what goes wrong in it comes back as an exception.
        # And of a scheduler of the user's: a lost connection is one line of ours (run), not dask's tracebacks.
        self._log_level = {name: logging.getLogger(name).level for name in QUIET_LOGGERS}
        for name in QUIET_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL)
        if self.scheduler is None:
            self.cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                        host="127.0.0.1", dashboard_address=None, silence_logs=logging.CRITICAL,
                                        # its HTTP server (health, metrics) on a free loopback port
                                        scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
            self.client = Client(self.cluster)
            return self
        timeout = dask.config.get("distributed.comm.timeouts.connect", default="30s")
        seconds = parse_timedelta(timeout)
        try:
            kind = asyncio.run(asyncio.wait_for(_identity(self.scheduler, seconds), seconds))
        except ValueError as exc:
            raise EngineError(f"--scheduler {self.scheduler} is not a scheduler address ({exc}): "
                              f"give it as tcp://HOST:PORT") from None
        except (OSError, TimeoutError, asyncio.TimeoutError):
            raise EngineError(f"no dask scheduler answers at {self.scheduler} within {seconds:g} s: start one "
                              f"('dask scheduler') and give its address to --scheduler, or drop --scheduler "
                              f"for a LocalCluster (the wait is dask's distributed.comm.timeouts.connect)") from None
        if kind != "Scheduler":
            raise EngineError(f"{self.scheduler} answers as a dask {kind}, not a scheduler: give --scheduler the "
                              f"scheduler's address") from None
        try:
            self.client = Client(self.scheduler, timeout=timeout)
        except (OSError, TimeoutError):
            raise EngineError(f"the dask scheduler at {self.scheduler} stopped answering: start it again") from None
        try:
            self.client.wait_for_workers(1, timeout=WORKER_WAIT)
        except TimeoutError:
            raise EngineError(f"the dask scheduler at {self.scheduler} has had no worker for {WORKER_WAIT:.0f} s: "
                              f"start some ('dask worker {self.scheduler}')") from None
        return self

    def close(self) -> None:
        if self.client is not None:
            self.client.close(timeout=CLOSE_WAIT)   # a scheduler that is gone is not waited for long
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None
        self._blobs.clear()
        if self._log_level is not None:
            for name, level in self._log_level.items():
                logging.getLogger(name).setLevel(level)
            self._log_level = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # -------------------------------------------------------------- runs

    def run(self, out: Path, work, results: dict, bar, cpu: dict | None = None) -> None:
        """Run ``work`` ([(dataset, specs)]) on the cluster, one dataset after another, the
        costliest runs first; each result goes into ``results`` and its directory under
        ``out/runs`` as it arrives (``cpu`` stays empty: a worker's CPU is not counted)."""
        for ds, todo in work:
            if todo:
                todo.sort(key=run_cost)
                self._run_dataset(ds, out, todo, results, bar)

    def _run_dataset(self, ds, out: Path, todo, results: dict, bar) -> None:
        from distributed import wait

        self.start()
        client = self.client
        datasets = {str(ds.path): ds}
        for spec in todo:
            if spec.queries is not None and spec.queries not in datasets:
                datasets[spec.queries] = open_dataset(spec.queries)
        shas = {path: d.identity for path, d in datasets.items()}
        if self.ship == "scatter":
            for path in datasets:
                self._scatter(datasets[path], shas[path])
        pending = {}

        def submit(spec):
            sources = {}
            for path in [str(ds.path)] + ([spec.queries] if spec.queries is not None else []):
                sources[path] = (os.path.abspath(path), shas[path], self._blobs.get(shas[path]))
            fut = client.submit(remote_run, str(ds.path), spec, sources, pure=False,
                                key=f"robot-team-{spec.name}-{uuid.uuid4().hex}")
            pending[fut] = spec
            return fut

        for spec in todo:
            submit(spec)
        resume = ("the runs done are kept in --out: start workers (or the scheduler) again and run the same "
                  "command to do the rest")
        where = self.scheduler or "the LocalCluster"
        alone_since = None
        try:
            while pending:
                try:
                    done, _ = wait(list(pending), timeout=POLL, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    done = ()
                except CancelledError:        # every run cancelled at once: the client lost its scheduler
                    raise EngineError(f"the dask scheduler at {where} stopped (its runs were cancelled): "
                                      f"{resume}") from None
                gathered = False
                for fut in done:
                    spec = pending.pop(fut)
                    if fut.status == "cancelled" or (fut.status == "error" and isinstance(fut.exception(),
                                                                                          CancelledError)):
                        raise EngineError(f"the dask scheduler at {where} stopped (its runs were cancelled): "
                                          f"{resume}") from None
                    if fut.status == "error" and isinstance(fut.exception(), DatasetNotShared):
                        for path in datasets:  # a worker does not see the datasets: ship them from now on
                            self._scatter(datasets[path], shas[path])
                        submit(spec)
                        continue
                    fetched = fetch_result(fut, GATHER_WAIT, where, resume)  # a run's own error: raised, with its traceback
                    if fetched is None:  # its data went with its worker: the scheduler runs it again
                        pending[fut] = spec
                        continue
                    result, files = fetched
                    write_run(out / "runs" / spec.name, files)
                    results[spec.name] = result
                    bar.update(1)
                    gathered = True
                if gathered:
                    alone_since = None
                    continue
                workers = self._workers(where, resume)
                if workers:
                    alone_since = None
                    continue
                alone_since = alone_since or time.monotonic()
                limit = no_worker_wait()
                if time.monotonic() - alone_since > limit:
                    raise EngineError(f"the dask cluster at {where} has had no worker for {limit:g} s "
                                      f"(robot-team.no-worker-timeout): {resume}")
        except BaseException:
            if client.status == "running":
                client.cancel(list(pending))  # no queued run starts; nothing half-written is in --out
            raise

    def _workers(self, where: str, resume: str) -> int:
        """How many workers the scheduler has; EngineError when it no longer answers."""
        if self.client.status not in ("running", "connecting"):
            raise EngineError(f"the dask scheduler at {where} stopped: {resume}")
        try:
            return len(self.client.scheduler_info(n_workers=-1)["workers"])
        except (OSError, TimeoutError, CancelledError):
            raise EngineError(f"the dask scheduler at {where} stopped answering: {resume}") from None

    def _scatter(self, ds, sha: str) -> None:
        if sha not in self._blobs:
            [self._blobs[sha]] = self.client.scatter([dataset_files(ds)], broadcast=True, hash=False)


def fetch_result(fut, timeout: float, where: str = "the LocalCluster", resume: str = "run the same command"):
    """The value of ``fut``, a run that finished on a worker, or None if it cannot be fetched
    within ``timeout`` seconds: its worker died after the run finished and before its result
    was fetched, and the scheduler has to run it again (``result()`` without a bound would
    wait for that for ever when no worker is left, and the sweep would never see it has
    none). A run's own error is raised, with its traceback; a scheduler (at ``where``) that
    goes before or while the result comes is an EngineError ending with ``resume``."""
    if fut.status == "error":
        return fut.result()
    try:
        return fut.result(timeout=timeout)
    except TimeoutError:
        logging.getLogger("asyncio").addFilter(_drop_orphaned_gathers)
        return None
    except OSError:  # distributed's CommClosedError: the connection the result came on is gone
        raise EngineError(f"the dask scheduler at {where} stopped answering: {resume}") from None
    except CancelledError:  # the client lost its scheduler since the run was seen done
        raise EngineError(f"the dask scheduler at {where} stopped (its runs were cancelled): {resume}") from None


def _drop_orphaned_gathers(record: logging.LogRecord) -> bool:
    """A filter of the asyncio logger: a gather cut short by ``fetch_result``'s bound leaves
    distributed's per-key waiting tasks behind (its ``All`` watches them on an error, not on a
    cancellation); they end with its internal ``AllExit`` once the client lets the runs go, and
    asyncio would print each as "Task exception was never retrieved" with a traceback as the
    command exits, after its one line. Those records only are dropped."""
    from distributed.client import AllExit

    exc = record.exc_info[1] if record.exc_info else None
    return not isinstance(exc, AllExit)


def no_worker_wait() -> float:
    """Seconds a running sweep waits with no worker (dask config ``robot-team.no-worker-timeout``)."""
    import dask
    from dask.utils import parse_timedelta
    return float(parse_timedelta(dask.config.get("robot-team.no-worker-timeout", default=NO_WORKER_WAIT), "s"))


async def _identity(address: str, timeout: float) -> str:
    """What answers at ``address`` ("Scheduler", "Worker", ...): dask's own identity call,
    whose handshake the caller bounds in time (a silent port would keep Client waiting)."""
    from distributed.comm import connect

    comm = await connect(address, timeout=timeout)
    try:
        await comm.write({"op": "identity", "reply": True})
        reply = await comm.read()
    finally:
        comm.abort()
    return reply.get("type", "?") if isinstance(reply, dict) else "?"


def dataset_files(ds) -> dict:
    """What a worker needs of a dataset: its manifest and robot files, by name, as bytes."""
    names = [MANIFEST] + [entry["file"] for entry in ds.manifest["robots"]]
    return {name: (ds.path / name).read_bytes() for name in names}


def write_run(run_dir: Path, files: dict) -> None:
    """A run directory from its files (relative path -> bytes), staged and renamed into
    place; an earlier run there goes only once the new one is complete."""
    with StagedDirectory(run_dir, replace=True) as tmp:
        for rel, data in files.items():
            path = tmp / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes(path, data)


# ------------------------------------------------------------------ on a worker

_LOCK = threading.Lock()
SHIPPED = {}  # per worker process: manifest sha256 -> times a scattered copy was written here (once)


def shipped_counts() -> dict:
    """For ``client.run``: how many scattered copies this worker wrote, by manifest sha256."""
    return dict(SHIPPED)


def _scratch() -> Path:
    try:
        from distributed import get_worker

        return Path(get_worker().local_directory)
    except (ImportError, ValueError):
        return Path(tempfile.gettempdir())


def _checked(path: str, sha: str):
    """The dataset at ``path``, its manifest checksum ``sha`` and every robot file's sha256 checked."""
    ds = cached_dataset(path)
    if ds.identity != sha:
        raise DatasetNotShared(f"the dataset at {path} is another one (manifest checksum {ds.identity[:12]}, "
                               f"expected {sha[:12]})")
    for robot in ds.robots:
        ds.load(robot)  # checks the file's sha256 against the manifest; kept for the next runs
    return ds


def _local_copy(sha: str, blob: dict) -> str:
    """This worker's copy of a scattered dataset, written once."""
    with _LOCK:
        dest = _scratch() / "robot-team-datasets" / sha
        if not (dest / MANIFEST).is_file():
            with StagedDirectory(dest, replace=True) as tmp:
                for name, data in blob.items():
                    write_bytes(tmp / name, data)
            SHIPPED[sha] = SHIPPED.get(sha, 0) + 1
        return str(dest)


def remote_run(dataset_path: str, spec, sources: dict):
    """One run on a worker: (result, {relative path: bytes} of its run directory).

    ``sources`` maps each dataset path the run needs to (the path as an absolute one,
    its manifest sha256, its scattered files or None)."""
    where = {}
    for path, (absolute, sha, blob) in sources.items():
        if blob is None:
            if not (Path(absolute) / MANIFEST).is_file():
                raise DatasetNotShared(f"no dataset at {absolute} on this worker")
            _checked(absolute, sha)
            where[path] = absolute
        else:
            where[path] = _local_copy(sha, blob)
            try:
                _checked(where[path], sha)
            except DatasetNotShared as exc:  # the scattered bytes are not the client's dataset
                raise DatasetError(f"the copy of {path} on this worker does not match its checksum ({exc})") from None
    tmp = Path(tempfile.mkdtemp(prefix="robot-team-run-", dir=_scratch()))
    try:
        run_dir = tmp / spec.name
        result = execute(dataset_path, spec, str(run_dir), where=where)
        files = {str(p.relative_to(run_dir)): p.read_bytes() for p in sorted(run_dir.rglob("*")) if p.is_file()}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return result, files
