"""Many team runs on one recorded dataset: run specs, the resumable parallel runner, tables.

- A :class:`RunSpec` is one run of an experiment; its directory is ``runs/<name>``.
- :func:`team.experiments.engine.run_specs` runs every spec that is not already complete, on an engine
  (:mod:`team.experiments.engine`): this machine's worker processes (a :class:`RunPool`)
  by default, or a dask cluster.
  A run counts as complete only when its ``result.json`` and memory
  files load and its recorded spec matches the new one in every setting that changes
  its result (the dataset's identity, by its manifest's checksum rather than its path,
  team, period, seed, rounds, loop, frame skip, GNG parameters or memory model, feature, blind, sharing
  strategy, what is measured and the format version); any other run in its place is redone, and replaced only
  when the new one is complete.
- Stopping: Ctrl-C or SIGTERM stops the workers at once (they ignore SIGINT, and are
  terminated by the main process, killed if they do not end within seconds); the main
  process notes the signal while the pool runs and stops the pool itself, so that no lock
  of the pool is left taken (:class:`RunPool`). A worker whose main process dies (even by
  SIGKILL) exits too, by a parent-death signal, so no worker goes on alone.
- :func:`write_tables`: ``results.csv`` (one row per robot per run) and ``teams.csv``
  (one row per run).
"""

from __future__ import annotations

import ctypes
import gc
import json
import multiprocessing as mp
import multiprocessing.connection
import os
import shutil
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from common.errors import InputError
from common.files import STAGED, check_output_dir, process_alive, remove_staging, write_csv, write_json
from memory import GNGParams
from sim.dataset import open_dataset
from sim.farm import ctrl_c_held
from sim.features import DEFAULT_FEATURE
from team.experiments.queries import QUERY_EVERY, QUERY_STRIDE, QuerySet
from team.experiments.runner import RESULT_FORMAT_VERSION, RunCache, RunOptions, dataset_record, lone_key, run_team
from team.sources import DatasetSource
from team.messages import DEFAULT_ENCODING, DEFAULT_STRATEGY
from team.strategies import DIGEST_EVERY, STRATEGIES
from team.answers import DEFAULT_ANSWER
from team.team import TeamConfig, team_memory

EXPERIMENT_MARKER = "robot-team.json"
EXPERIMENT_FORMAT = "robot-team-experiment"


class SweepError(InputError):
    """A sweep's settings or output directory cannot be used; the message says how to fix it."""


@dataclass(frozen=True)
class RunSpec:
    """One team run of an experiment; ``name`` is its directory under ``runs/``."""
    name: str
    team: tuple
    period: int
    seed: int
    rounds: int
    loop: bool = False
    frame_skip: bool = False
    blind: bool = False
    figures: bool = False
    instrument: bool = False
    log_messages: bool = False
    events: tuple = ()          # (round, robot id, "kill" | "join")
    queries: str | None = None  # a held-out query dataset: measure recognition on it
    query_stride: int = QUERY_STRIDE
    query_every: int = QUERY_EVERY
    central: bool = False       # learn the central-memory baseline
    strategy: str = DEFAULT_STRATEGY  # the sharing strategy (team.strategies)
    digest_every: int = DIGEST_EVERY  # its digest period (targeted only)
    comms: str = ""             # the link model's SPEC (team.links), "" for none
    memory: str = ""            # the memory's spec NAME[:key=value,...] (memory.registry), "" for the paper's GNG
    feature: str = DEFAULT_FEATURE  # what the memories learn from a frame (sim.features)
    answer: str = DEFAULT_ANSWER    # the team's answer rule (team.answers)
    keyframe_encoding: str = DEFAULT_ENCODING  # how keyframes travel (team.messages)
    tags: dict = field(default_factory=dict)

    def config(self) -> TeamConfig:
        gng, memory = team_memory(self.memory or None, self.frame_skip)
        return TeamConfig(team=tuple(self.team), period=self.period, blind=self.blind, seed=self.seed,
                          rounds=self.rounds, gng=gng, events=tuple(self.events),
                          strategy=self.strategy, digest_every=self.digest_every, comms=self.comms, memory=memory,
                          feature=self.feature, answer=self.answer,
                          keyframe_encoding=self.keyframe_encoding)

    def options(self) -> RunOptions:
        return RunOptions(figures=self.figures, instrument=self.instrument, log_messages=self.log_messages,
                          central=self.central)

    def to_dict(self) -> dict:
        d = {**asdict(self), "team": list(self.team), "events": [list(e) for e in self.events]}
        # A run without events, queries or the central memory records the spec it always did.
        if not self.events:
            d.pop("events")
        if self.queries is None:
            for key in ("queries", "query_stride", "query_every"):
                d.pop(key)
        if not self.central:
            d.pop("central")
        if self.strategy == DEFAULT_STRATEGY:  # nor one of the paper's random cluster
            d.pop("strategy")
        if not getattr(STRATEGIES.get(self.strategy), "uses_digests", False):
            d.pop("digest_every")
        if not self.comms:  # nor one without a link model
            d.pop("comms")
        if not self.memory:  # nor one of the paper's GNG
            d.pop("memory")
        if self.feature == DEFAULT_FEATURE:  # on the paper's pixels
            d.pop("feature")
        if self.answer == DEFAULT_ANSWER:  # answered by the paper's nearest best node
            d.pop("answer")
        if self.keyframe_encoding == DEFAULT_ENCODING:  # whose keyframes travel as JSON
            d.pop("keyframe_encoding")
        return d


def gng_params(frame_skip: bool) -> GNGParams:
    """The paper's GNG parameters, with its optional frame skipping on or off."""
    return GNGParams(skip_same_winner=True) if frame_skip else GNGParams()


def team_of(size: int) -> tuple:
    if size not in (1, 2, 3, 4, 5):
        raise SweepError(f"unknown team size {size}: the campus has robots 1-5, so sizes are 1-5")
    return tuple(range(1, size + 1))


def run_identity(spec: RunSpec, dataset_sha: str, query_sha: str | None = None) -> dict:
    """Everything that changes a run's result: the spec but its name and tags, the dataset
    (and the query dataset) by checksum, the format."""
    d = spec.to_dict()
    d.pop("name")
    d.pop("tags")
    d.pop("queries", None)  # the query dataset counts by its checksum, not its path
    config = spec.config().to_dict()
    d["gng"] = config.get("gng")
    if "memory" in config:  # another model: its parameters, whole
        d["memory_params"] = config["memory"]
    out = {"spec": d, "dataset": dataset_sha, "format_version": RESULT_FORMAT_VERSION}
    if spec.queries is not None:
        out["queries"] = query_sha
    return out


def recorded_identity(result: dict) -> dict | None:
    try:
        spec = dict(result["spec"])
        spec.pop("name", None)
        spec.pop("tags", None)
        queries = spec.pop("queries", None)
        spec["gng"] = result["config"].get("gng")
        if "memory" in result["config"]:
            spec["memory_params"] = result["config"]["memory"]
        out = {"spec": spec, "dataset": result["dataset"]["manifest_sha256"],
               "format_version": result["format_version"]}
        if queries is not None:
            out["queries"] = result["queries"]["manifest_sha256"]
        return out
    except (KeyError, TypeError):
        return None


# ------------------------------------------------------------------ workers


def _end_worker(signum, frame) -> None:
    remove_staging()
    os._exit(128 + signum)


def _die_with_parent(parent: int) -> None:
    """Pool initializer: ignore Ctrl-C (the main process stops the pool), and exit when
    the main process ``parent`` dies, even by SIGKILL (Linux's parent-death signal, and a
    watcher), including before this worker got here."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _end_worker)   # the pool's abort: what this worker was building goes
    # tqdm's default lock is a multiprocessing semaphore, which a worker ended by SIGTERM would
    # leave to the resource tracker ("leaked semaphore" at exit): a worker draws no bar of its own
    tqdm.set_lock(threading.RLock())
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)

    def watch():
        while True:
            threading.Event().wait(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


_DATASETS = {}  # per worker process: each dataset is read and checked once, not once per run


def cached_dataset(path: str):
    """The dataset at ``path``, opened and checked once per process (again once re-recorded)."""
    key = (path, os.stat(Path(path) / "manifest.json").st_mtime_ns)  # a re-recorded one is new
    if key not in _DATASETS:
        _DATASETS[key] = open_dataset(path)
    return _DATASETS[key]


_QUERIES = {}  # per worker process: each query set is read once


def _queries(spec: RunSpec, ds, where: dict):
    if spec.queries is None:
        return None
    qds = cached_dataset(where.get(spec.queries, spec.queries))
    shown = spec.queries if spec.queries in where else None  # the path a copy records
    key = (str(qds.path), shown, qds.identity, tuple(spec.team), spec.query_stride, ds.identity, spec.feature)
    if key not in _QUERIES:
        # A few query sets at a time (each up to 72 MB: float32 and float64 frames): one pool
        # runs several datasets' runs interleaved.
        while len(_QUERIES) >= 4:
            _QUERIES.pop(next(iter(_QUERIES)))
        _QUERIES[key] = QuerySet(qds, spec.team, spec.query_stride, training=ds, shown=shown, feature=spec.feature)
    return _QUERIES[key]


WORKER_CACHE = RunCache()  # per worker process: what runs on the same datasets share (team.experiments.runner)


def execute(dataset_path: str, spec: RunSpec, run_dir: str, where: dict | None = None, share: bool = False) -> dict:
    """Run one spec (in a worker process); returns its result. ``where`` maps a dataset's
    path (the training one, the query one) to where this process reads it, when it reads a
    copy (a dask worker without shared storage); the result records the given paths.
    ``share``: the no-sharing baseline may come from (or go to) the process's cache, for
    the other runs of a bundle (:func:`execute_bundle`)."""
    where = where or {}
    ds = cached_dataset(where.get(dataset_path, dataset_path))
    source = DatasetSource(ds, spec.team, spec.rounds, loop=spec.loop, feature=spec.feature)
    record = dataset_record(ds, spec.loop, path=dataset_path if dataset_path in where else None)
    queries = _queries(spec, ds, where)
    config = spec.config()
    return run_team(config, source, Path(run_dir), options=spec.options(), progress=False, owned=True,
                    extra={"spec": spec.to_dict(), "dataset": record}, queries=queries,
                    query_every=spec.query_every, cache=WORKER_CACHE,
                    share_lone=lone_key(config, source, queries, extra=(spec.query_every,)) if share else None)


def execute_bundle(dataset_path: str, specs, run_dirs, where: dict | None = None, mode: str = "lone") -> list:
    """Run the specs of a bundle (:func:`bundles`) in this process; returns [(result, CPU
    seconds)] in order. ``lone``: one after another, the first learning the no-sharing
    baseline that the others reuse. ``prefix``: the first (the longest) runs, and the
    others, shorter, are read off it at their last round (``run_team``'s ``read_off``);
    the CPU seconds are all the first's."""
    out = []
    if mode == "prefix" and len(specs) > 1:
        where = where or {}
        base = specs[0]
        ds = cached_dataset(where.get(dataset_path, dataset_path))
        start = time.process_time()
        shorter = [{"config": s.config(), "source": DatasetSource(ds, s.team, s.rounds, loop=s.loop, feature=s.feature),
                    "out": d,
                    "extra": {"spec": s.to_dict(),
                              "dataset": dataset_record(ds, s.loop, path=dataset_path if dataset_path in where else None)}}
                   for s, d in zip(specs[1:], run_dirs[1:])]
        source = DatasetSource(ds, base.team, base.rounds, loop=base.loop, feature=base.feature)
        record = dataset_record(ds, base.loop, path=dataset_path if dataset_path in where else None)
        result = run_team(base.config(), source, Path(run_dirs[0]), options=base.options(), progress=False,
                          owned=True, extra={"spec": base.to_dict(), "dataset": record}, cache=WORKER_CACHE,
                          read_off=shorter)
        return [(result, time.process_time() - start)] + [(s["result"], 0.0) for s in shorter]
    try:
        for spec, run_dir in zip(specs, run_dirs):
            start = time.process_time()
            result = execute(dataset_path, spec, run_dir, where=where, share=len(specs) > 1)
            out.append((result, time.process_time() - start))
    finally:
        if WORKER_CACHE is not None:
            WORKER_CACHE.lone.clear()  # a bundle's baseline is no other bundle's
    return out


def _bundle_key(spec: RunSpec) -> str | None:
    """Runs with the same key differ only in their period, so their no-sharing baselines
    are the same memories (None: a run that learns its own, without queries or with events)."""
    if spec.queries is None or spec.events:
        return None
    d = spec.to_dict()
    for key in ("name", "tags", "period"):
        d.pop(key)
    return json.dumps(d, sort_keys=True)


def _prefix_key(spec: RunSpec) -> str | None:
    """Runs with the same key differ only in their length (and whether the patrol loops),
    so a shorter one is the first rounds of a longer one (None: a run with queries, events,
    message log, central memory, link model or figures, which runs alone)."""
    if spec.queries is not None or spec.events or spec.log_messages or spec.central or spec.comms or spec.figures:
        return None
    d = spec.to_dict()
    for key in ("name", "tags", "rounds", "loop"):
        d.pop(key)
    return json.dumps(d, sort_keys=True)


def bundles(todo) -> list:
    """``todo`` as [(mode, specs)] (for :func:`execute_bundle`), the costliest first: runs
    that differ only in their period share a no-sharing baseline (``lone``, the costliest
    run first); runs that differ only in their length are read off the longest
    (``prefix``, the longest first; a length that is not a multiple of the trace interval,
    or the longest's own, runs alone); any other run alone."""
    lone, prefix, out = {}, {}, []
    for spec in todo:
        key = _bundle_key(spec)
        if key is not None:
            lone.setdefault(key, []).append(spec)
            continue
        key = _prefix_key(spec)
        if key is not None:
            prefix.setdefault(key, []).append(spec)
        else:
            out.append(("lone", [spec]))
    out += [("lone", sorted(g, key=run_cost)) for g in lone.values()]
    for group in prefix.values():
        group = sorted(group, key=lambda s: -s.rounds)
        longest = group[0]
        chain = [longest] + [s for s in group[1:] if s.rounds < longest.rounds
                             and s.rounds % s.options().trace_every == 0]
        out.append(("prefix", chain))
        out += [("lone", [s]) for s in group[1:] if s not in chain]
    return sorted(out, key=lambda t: run_cost(t[1][0]) if t[0] == "prefix" else sum(run_cost(s) for s in t[1]))


# ------------------------------------------------------------------ the runner


def prepare_out(out: Path, command: str, option: str = "--out") -> Path:
    """An experiment's output directory: new, or an earlier output of the same command
    (resumed); anything else is refused and left untouched."""
    out = Path(out)
    state = check_output_dir(out, marker=EXPERIMENT_MARKER, fmt=EXPERIMENT_FORMAT, what=f"{command} output",
                             option=option, replace=True)
    if state == "own":
        recorded = json.loads((out / EXPERIMENT_MARKER).read_text()).get("command")
        if recorded != command:
            raise SweepError(f"{option} {out} holds the output of 'robot-team {recorded}', not of '{command}': "
                             f"give another {option}")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    write_json(out / EXPERIMENT_MARKER, {"format": EXPERIMENT_FORMAT, "command": command})
    _remove_stale_partials(out / "runs")
    return out


def _remove_stale_partials(runs: Path) -> None:
    """Runs that a stopped worker was building: hidden, never taken for complete; removed
    here unless the process that builds them is still alive."""
    for p in runs.iterdir():
        m = STAGED.match(p.name)
        if m and p.is_dir() and not process_alive(int(m.group("pid"))):
            shutil.rmtree(p, ignore_errors=True)


def collect_results(bundle, done, results: dict, cpu: dict | None, bar) -> None:
    """A bundle's results (:func:`execute_bundle`) into ``results`` (and ``cpu``), and the bar on."""
    for spec, (result, seconds) in zip(bundle, done):
        # As result.json holds it (keys sorted): a run just done and one read back when a
        # sweep resumes give the same tables and report, to the last bit (sums over a
        # dict's values follow its key order).
        results[spec.name] = json.loads(json.dumps(result, sort_keys=True))
        if cpu is not None:
            cpu[spec.name] = seconds
    bar.update(len(bundle))


def run_cost(spec: RunSpec) -> float:
    """Sort key: longest runs first, so the last worker is not left with a long tail."""
    return -spec.rounds * len(spec.team) * (1 + (len(spec.team) - 1) / spec.period)


class _Wake:
    """A pipe that wakes a waiting main thread: :meth:`set` from a signal handler or from
    another thread (it takes no lock), :meth:`wait` for it or for other file descriptors."""

    def __init__(self):
        self._read, self._write = os.pipe()
        os.set_blocking(self._read, False)
        os.set_blocking(self._write, False)

    def set(self, *_) -> None:
        try:
            os.write(self._write, b"\0")
        except BlockingIOError:  # the pipe is full: the waiter is woken already
            pass

    def wait(self, fds=()) -> list:
        """Wait until one of ``fds`` is ready or :meth:`set` was called (since the last
        wait); returns the ready ones of ``fds``."""
        ready = mp.connection.wait([self._read, *fds])
        if self._read in ready:
            try:
                while os.read(self._read, 4096):
                    pass
            except BlockingIOError:
                pass
        return [f for f in ready if f != self._read]

    def close(self) -> None:
        os.close(self._read)
        os.close(self._write)


class _NotedSignals:
    """While entered in the main thread, SIGINT and SIGTERM are noted instead of raising
    KeyboardInterrupt wherever the main thread happens to be: each is appended to
    ``signals`` and sets ``wake``, and the code that waits raises KeyboardInterrupt itself,
    where it holds no lock. (concurrent.futures and threading take locks that the pool's
    manager thread needs too, a future's condition, the pool's shutdown lock: a
    KeyboardInterrupt raised between a lock's acquiring and its release leaves it taken
    for ever, and the manager thread, which the interpreter joins at exit, waits for it for
    ever.) On leaving, the handlers are what they were. In another thread than the main
    one (no signal handler runs there) it notes nothing."""

    def __init__(self, wake: _Wake):
        self.signals = []
        self._wake = wake
        self._previous = {}

    def _note(self, signum, frame) -> None:
        self.signals.append(signum)
        self._wake.set()

    def __enter__(self) -> "_NotedSignals":
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._previous[s] = signal.signal(s, self._note)
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)

    @contextmanager
    def holding_ctrl_c(self):
        """A block (the workers' spawning) with Ctrl-C held back (:func:`sim.farm.ctrl_c_held`):
        the workers start with it blocked, and one pressed meanwhile is noted as the block ends."""
        if signal.SIGINT not in self._previous:
            yield
            return
        with ctrl_c_held():
            yield


def _alive(processes) -> dict:
    """{sentinel: process} of those of ``processes`` that have not exited."""
    sentinels = {p.sentinel: p for p in processes}
    gone = set(mp.connection.wait(list(sentinels), 0)) if sentinels else set()
    return {s: p for s, p in sentinels.items() if s not in gone}


def _wait_exited(live: dict, limit: float) -> dict:
    """Wait up to ``limit`` seconds for the processes of ``live`` ({sentinel: process}) to
    exit; returns those still running."""
    live = dict(live)
    deadline = time.monotonic() + limit
    while live:
        left = deadline - time.monotonic()
        if left <= 0:
            break
        for s in mp.connection.wait(list(live), left):
            live.pop(s, None)
    return live


def _signal(live: dict, signum) -> None:
    for p in live.values():
        try:
            os.kill(p.pid, signum)  # it has not exited, so it is not reaped: the pid is still its own
        except ProcessLookupError:
            pass


#: How long a worker has, after SIGTERM, to remove what it was building and exit before it
#: gets SIGKILL (a worker inside a long compiled call runs its handler only after it
#: returns); and how long the pool's manager thread has to end once the workers are gone.
TERM_GRACE = 10.0
MANAGER_GRACE = 10.0


class RunPool:
    """The local worker processes of a sweep (a ``LocalEngine``'s), kept open across :func:`team.experiments.engine.run_specs` calls
    (``reproduce`` runs every stage on one pool: the workers start, import and read each
    dataset once). Started on first use; closed on leaving the ``with`` block (stopped at
    once when an exception leaves it). A failure, Ctrl-C or SIGTERM while it runs stops
    every worker at once and closes the pool, and leaves nothing of it for the interpreter
    to wait for at exit: the signal's KeyboardInterrupt is raised once the workers are gone
    (never inside the pool's own code, whose locks its manager thread needs)."""

    def __init__(self, jobs: int):
        self.jobs = jobs
        self._pool = None
        self._wake = None

    def __enter__(self) -> "RunPool":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()
        else:
            self.close()

    def _start(self) -> ProcessPoolExecutor:
        # The workers start with Ctrl-C blocked (a blocked signal stays blocked through fork and
        # exec), so a Ctrl-C to the process group while one is still starting cannot kill it
        # half-way through Python's start-up; the initializer then ignores it. The main process
        # blocks Ctrl-C only while it spawns them (they are spawned when the first runs are
        # submitted, in call): a Ctrl-C in those milliseconds is noted when they are up.
        if self._pool is None:
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=mp.get_context("spawn"),
                                             initializer=_die_with_parent, initargs=(os.getpid(),))
        return self._pool

    def run(self, out: Path, tasks, results: dict, bar, cpu: dict | None = None) -> None:
        """Run ``tasks`` ([(dataset, mode, bundle of specs)], in this order) on the pool."""
        calls = [(execute_bundle, (str(ds.path), bundle, [str(out / "runs" / s.name) for s in bundle], None, mode),
                  bundle) for ds, mode, bundle in tasks]
        self.call(calls, lambda bundle, done: collect_results(bundle, done, results, cpu, bar))

    def call(self, calls, on_done) -> None:
        """Call each ``(function, args, key)`` of ``calls`` on the pool (submitted in this
        order); ``on_done(key, value)`` as each returns. The first failure, Ctrl-C or
        SIGTERM stops the pool (a signal as KeyboardInterrupt, raised here once the workers
        are gone)."""
        if self._wake is None:
            self._wake = _Wake()
        wake = self._wake
        finished = []  # done futures, appended by the pool's manager thread (or here)

        def done(fut) -> None:
            finished.append(fut)
            wake.set()

        with _NotedSignals(wake) as noted:
            try:
                pending = {}
                with noted.holding_ctrl_c():  # the workers spawn here
                    pool = self._start()
                    for fn, args, key in calls:
                        pending[pool.submit(fn, *args)] = key
                for fut in pending:
                    fut.add_done_callback(done)
                while pending:
                    if noted.signals:
                        raise KeyboardInterrupt
                    if finished:
                        fut = finished.pop(0)
                        on_done(pending.pop(fut), fut.result())
                    else:
                        wake.wait()
            except BaseException:
                self.abort()
                raise

    def close(self) -> None:
        """Let the workers end (no run is pending once :meth:`call` has returned) and close
        the pool; Ctrl-C or SIGTERM meanwhile stops them at once (KeyboardInterrupt)."""
        if self._pool is None:
            return
        self._wake = self._wake or _Wake()
        with _NotedSignals(self._wake) as noted:
            manager = getattr(self._pool, "_executor_manager_thread", None)
            processes = list((getattr(self._pool, "_processes", None) or {}).values())
            live = _alive(processes)
            self._pool.shutdown(wait=False)
            while live and not noted.signals:
                for s in self._wake.wait(list(live)):
                    live.pop(s, None)
            if noted.signals:
                self.abort()
                raise KeyboardInterrupt
            self._pool = None
            self._end(manager, processes)
            del manager, processes
        gc.collect()  # now, not at exit: the pool's queues' semaphores are released when it is collected

    def abort(self) -> None:
        """Stop now: no queued run starts, and the running ones are ended (their staged
        directories are hidden and removed by the next sweep). Every worker is gone and the
        pool's manager thread has ended when this returns (a worker that does not end on
        SIGTERM within ``TERM_GRACE`` seconds is killed). A second Ctrl-C or SIGTERM cannot
        cut it short."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        self._wake = self._wake or _Wake()
        with _NotedSignals(self._wake):
            manager = getattr(pool, "_executor_manager_thread", None)
            processes = list((getattr(pool, "_processes", None) or {}).values())
            results = getattr(pool, "_result_queue", None)
            calls = getattr(pool, "_call_queue", None)
            # A reader of the calls pipe that outlives the workers: stopping them, the manager
            # thread closes its own and may still send a worker that is dying its "stop"
            # (Python 3.11), which would fail with a broken pipe and print its traceback.
            try:
                reader = os.dup(calls._reader.fileno())
            except (AttributeError, OSError):  # no pool started, or the manager closed it already
                reader = None
            pool.shutdown(wait=False, cancel_futures=True)
            live = _alive(processes)
            _signal(live, signal.SIGTERM)
            live = _wait_exited(live, TERM_GRACE)
            _signal(live, signal.SIGKILL)
            _wait_exited(live, TERM_GRACE)
            if results is not None:
                # The workers are gone, and with them every other writer of the results pipe: a
                # result cut short by the stop can no longer hold the manager thread in its read.
                results._writer.close()
            self._end(manager, processes, reader)
            del pool, manager, processes, results, calls, live
        # Drop the pool now, not at exit: its queues' semaphores are released when it is
        # collected (the traceback of a stop would keep it alive until the interpreter exits).
        gc.collect()

    def _end(self, manager, processes, reader=None) -> None:
        """The pool is shut down and its workers have exited: reap them and wait for its
        manager thread (it has nothing left to wait for). ``reader``: a reader of the calls
        pipe, emptied meanwhile (what the manager thread still sends goes nowhere) and closed."""
        for p in processes:
            p.join(0)
        deadline = time.monotonic() + MANAGER_GRACE
        if reader is not None:
            os.set_blocking(reader, False)  # (the only other readers were the workers, gone)
        while manager is not None and manager.is_alive() and time.monotonic() < deadline:
            if reader is not None:
                try:
                    while os.read(reader, 65536):
                        pass
                except BlockingIOError:
                    pass
            manager.join(0.05 if reader is not None else max(0.0, deadline - time.monotonic()))
        if reader is not None:
            os.close(reader)
        if manager is None or not manager.is_alive():  # nothing can set the wake pipe any more
            self._wake.close()
            self._wake = None


# ------------------------------------------------------------------ tables


ROBOT_COLUMNS = ["seed", "team_size", "period", "robot", "area", "nodes", "not_own", "share_percent",
                 "teammate_percent", "noise_percent"]
TEAM_COLUMNS = ["seed", "team_size", "period", "team_share_percent", "team_share_percent_late",
                "team_teammate_percent", "team_noise_percent"]


def write_tables(out: Path, results: dict, specs, prefix: str = "") -> tuple[Path, Path]:
    robot_rows, team_rows = [], []
    for spec in specs:
        r = results[spec.name]
        base = {"seed": spec.seed, "team_size": len(spec.team), "period": spec.period}
        for rob in r["robots"]:
            if rob["blind"]:
                continue
            robot_rows.append({**base, "robot": rob["id"], "area": rob["area"], "nodes": rob["nodes"],
                               "not_own": rob["not_own"], "share_percent": f"{rob['share_percent']:.4f}",
                               "teammate_percent": f"{rob['teammate_percent']:.4f}",
                               "noise_percent": f"{rob['noise_percent']:.4f}"})
        team_rows.append({**base, "team_share_percent": f"{r['team_share_percent']:.4f}",
                          "team_share_percent_late": f"{r['team_share_percent_late']:.4f}",
                          "team_teammate_percent": f"{r['team_teammate_percent']:.4f}",
                          "team_noise_percent": f"{r['team_noise_percent']:.4f}"})
    key = lambda row: (row["team_size"], row["period"], row["seed"], row.get("robot", 0))  # noqa: E731
    robots_csv, teams_csv = out / f"{prefix}results.csv", out / f"{prefix}teams.csv"
    write_csv(robots_csv, ROBOT_COLUMNS, sorted(robot_rows, key=key))
    write_csv(teams_csv, TEAM_COLUMNS, sorted(team_rows, key=key))
    return robots_csv, teams_csv


def check_values(option: str, values, minimum: int = 1) -> list:
    """A list option's values: none twice, each at least ``minimum``."""
    seen = set()
    for v in values:
        if v < minimum:
            raise SweepError(f"{option} {v}: each value must be at least {minimum}")
        if v in seen:
            raise SweepError(f"{option} lists {v} twice: give each value once")
        seen.add(v)
    return list(values)


def grid_specs(teams, periods, seeds, rounds, prefix="grid", **kw) -> list:
    if not periods:
        raise SweepError("the period list is empty: give e.g. --periods 5,15,25")
    if not teams:
        raise SweepError("the team-size list is empty: give e.g. --teams 2,3,4,5")
    check_values("--periods", periods)
    check_values("--teams", teams)
    for n in teams:
        team_of(n)
    if seeds <= 0:
        raise SweepError(f"--seeds must be positive, got {seeds}")
    if rounds <= 0:
        raise SweepError(f"--rounds must be positive, got {rounds}")
    return [RunSpec(f"{prefix}_n{n}_p{p}_s{s}", team_of(n), p, s, rounds, **kw)
            for n in teams for p in periods for s in range(seeds)]


def curves(results: dict, specs, key: str = "team_share_percent") -> dict:
    """{team size: (periods [P], share [samples, P])} from the runs of a grid; a sample is a
    learning seed on one dataset (``tags["dataset"]``, 0 when untagged)."""
    table = {}
    for spec in specs:
        sample = (spec.tags.get("dataset", 0), spec.seed)
        table.setdefault(len(spec.team), {}).setdefault(spec.period, {})[sample] = results[spec.name][key]
    out = {}
    for n, by_period in sorted(table.items()):
        periods = sorted(by_period)
        seeds = sorted(by_period[periods[0]])
        out[n] = (np.array(periods, dtype=float), np.array([[by_period[p][s] for p in periods] for s in seeds]))
    return out


def check_dataset_fits(ds, rounds: int, loop: bool, team_sizes) -> None:
    if rounds > ds.frames and not loop:
        raise SweepError(f"the dataset has {ds.frames} frames per robot, too short for {rounds} rounds: "
                         f"record a longer one (robot-team dataset --frames {rounds}) or pass --loop")
    missing = [r for n in team_sizes for r in team_of(n) if r not in ds.robots]
    if missing:
        raise SweepError(f"robot {missing[0]} is not in dataset {ds.path} (needed for team size {max(team_sizes)})")
