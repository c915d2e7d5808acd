"""The campus simulation streamed from several processes, each rendering a share of the cameras.

Rendering is what a live run spends its time on (llvmpipe rasterises on the CPU: about 5 ms
per 320x240 camera here, against well under 1 ms of physics per robot and tick), so a live
run at twenty robots needs both cores to render. A :class:`RenderFarm` starts ``jobs``
processes; each runs the whole campus's physics (every robot drives in every process, as in
:class:`sim.simulation.CampusSim`, so the physics, and so every frame, is the same whatever
the split) and renders its round-robin share of the cameras, preprocesses them to the
80x60 grey frames the memories learn, and sends them to the parent tick by tick. The
processes run up to ``ahead`` ticks ahead of the parent, so that they render the next ticks
while the parent learns this one. Frames are those :func:`sim.dataset.record` writes for the
same config, byte for byte (``tests/test_farm.py``).

Each process's llvmpipe is given one thread (``LP_NUM_THREADS=1``) unless the caller set
``LP_NUM_THREADS``: two processes of one thread each render more frames per second on two
cores than one process of two threads (``benchmarks/bench_scale.py`` prints both).
"""

from __future__ import annotations

import os
import queue as queue_mod
import signal
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass


from common.errors import raise_worker_failure, worker_failure
from sim.config import SimConfig

__all__ = ["RenderFarm", "Tick", "split_robots", "start_processes", "ctrl_c_held", "default_render_jobs"]

#: Seconds the parent waits on a process's queue before it checks that the process lives.
_POLL_S = 2.0


@dataclass
class Tick:
    """One tick of the campus: sim time (s), the grey frames (uint8 80x60) of the rendered
    robots and the poses (x, y, yaw) of all recorded ones."""

    t: float
    frames: dict
    poses: dict


def split_robots(robots, jobs: int) -> list[tuple]:
    """Round-robin the cameras over the processes (each process runs all the physics)."""
    robots = tuple(robots)
    return [tuple(robots[i::jobs]) for i in range(jobs) if robots[i::jobs]]


@contextmanager
def ctrl_c_held():
    """A block (the spawning of processes) with Ctrl-C blocked in the calling thread: a
    process started in it inherits Ctrl-C blocked (through fork and exec alike), so a Ctrl-C to
    the process group while it boots cannot print its traceback (once it runs it ignores
    Ctrl-C itself); in this process one pressed meanwhile waits and arrives when the block
    ends, to the handler then in place. (Ignoring it for the block instead, which a child
    inherits too, would lose it: a Ctrl-C in those milliseconds did nothing.) Another thread
    of this process may still take it: the caller's handler, which Python runs in the main
    thread, must only note it. Nothing is held outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def start_processes(procs) -> None:
    """Start ``procs`` with Ctrl-C held back (:func:`ctrl_c_held`), so that one pressed while
    a process boots (before it ignores Ctrl-C itself) cannot print its traceback; the parent
    stops them. A Ctrl-C or SIGTERM that arrives meanwhile is held until every process has its
    start-up data (cut short, a spawned child would print an EOFError's traceback) and then
    delivered to the parent as it came."""
    main = threading.current_thread() is threading.main_thread()
    held = []
    if main:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
        previous_term = signal.signal(signal.SIGTERM, lambda signum, frame: held.append(signum))
    try:
        with ctrl_c_held():
            for p in procs:
                p.start()
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
            signal.signal(signal.SIGTERM, previous_term)
            for signum in held:
                signal.raise_signal(signum)


def default_render_jobs(n_robots: int) -> int:
    """Processes for a live run of ``n_robots`` cameras: one per core, at most one per camera."""
    return max(1, min(n_robots, os.cpu_count() or 1))


def _farm_worker(index: int, config_dict: dict, robot_ids: tuple, send_poses: bool, q, stop) -> None:
    """A farm process: simulate, render ``robot_ids``, put ("tick", ...) per tick on ``q``.
    Ctrl-C is the parent's to handle (it stops these processes): ignored here."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent = os.getppid()
    try:
        from sim.simulation import CampusSim, preprocess

        config = SimConfig.from_dict(config_dict)
        sim = CampusSim(config, render=tuple(robot_ids))
        try:
            q.put(("ready", (index, sim.renderer_name, sim.gl_backend)))
            for _ in range(config.frames):
                if stop.is_set() or os.getppid() != parent:
                    return
                frames, poses, t = {}, {}, None
                busy = time.process_time()
                for f in sim.capture():
                    t = f.t
                    if send_poses:
                        poses[f.robot] = f.pose
                    if f.rgb is not None:
                        frames[f.robot] = preprocess(f.rgb)
                render_s = time.process_time() - busy
                sim.advance()
                q.put(("tick", (t, frames, poses, render_s, time.process_time() - busy - render_s)))
        finally:
            sim.close()
        q.put(("done", index))
    except BaseException as exc:  # reported to the parent, which raises it (a bug with this traceback)
        q.put(("error", worker_failure(exc)))


class RenderFarm:
    """``config``'s campus, rendered by ``jobs`` processes: iterate for one :class:`Tick`
    per frame, in order, ``config.frames`` of them. ``close()`` stops the processes (also
    on leaving a ``with`` block). ``cpu`` holds each process's CPU seconds spent rendering
    (and preprocessing) and on physics, for the benchmarks."""

    def __init__(self, config: SimConfig, jobs: int | None = None, ahead: int = 8):
        import multiprocessing as mp

        config.validate()
        self.config = config
        groups = split_robots(config.robots, jobs or default_render_jobs(len(config.robots)))
        self.jobs = len(groups)
        ctx = mp.get_context("spawn")  # a fresh GL context per process
        self._stop = ctx.Event()
        # One bounded queue per process, so ticks come in order and no process runs far ahead.
        self._queues = [ctx.Queue(maxsize=ahead) for _ in groups]
        self.cpu = {"render": [0.0] * self.jobs, "physics": [0.0] * self.jobs}
        self.renderer_name = None
        self.gl_backend = None
        self._procs = [ctx.Process(target=_farm_worker, args=(i, config.to_dict(), g, i == 0, self._queues[i],
                                                                self._stop), daemon=True)
                       for i, g in enumerate(groups)]
        previous_lp = os.environ.get("LP_NUM_THREADS")
        if previous_lp is None:
            os.environ["LP_NUM_THREADS"] = "1"  # inherited by the spawned processes only
        try:
            start_processes(self._procs)
        finally:
            if previous_lp is None:
                del os.environ["LP_NUM_THREADS"]
        self._next = 0
        try:
            for i in range(self.jobs):
                _, (_, self.renderer_name, self.gl_backend) = self._get(i, "ready")
        except BaseException:
            self.close()
            raise

    def _get(self, i: int, want: str):
        q, proc = self._queues[i], self._procs[i]
        while True:
            try:
                kind, payload = q.get(timeout=_POLL_S)
            except queue_mod.Empty:
                if not proc.is_alive():
                    raise RuntimeError(f"a rendering process died (exit code {proc.exitcode})") from None
                continue
            if kind == "error":
                raise_worker_failure(payload, f"rendering process {i}")
            if kind != want:
                raise RuntimeError(f"a rendering process sent {kind!r} where {want!r} was due")
            return kind, payload

    def __iter__(self):
        return self

    def __next__(self) -> Tick:
        if self._next >= self.config.frames:
            raise StopIteration
        frames, poses, t = {}, {}, None
        for i in range(self.jobs):
            _, (t_i, f_i, p_i, render_s, physics_s) = self._get(i, "tick")
            t = t_i if t is None else t
            frames.update(f_i)
            poses.update(p_i)
            self.cpu["render"][i] += render_s
            self.cpu["physics"][i] += physics_s
        self._next += 1
        return Tick(t, frames, poses)

    def close(self) -> None:
        """Stop the processes: each sees the stop flag at its next tick; its queue is drained
        meanwhile, so that none stays blocked on a full one (terminated after 10 s)."""
        self._stop.set()
        deadline = time.monotonic() + 10.0
        while any(p.is_alive() for p in self._procs) and time.monotonic() < deadline:
            for q in self._queues:
                try:
                    while True:
                        q.get_nowait()
                except (queue_mod.Empty, OSError, ValueError, EOFError):
                    pass
            for p in self._procs:
                p.join(timeout=0.05)
        for p in self._procs:
            if p.is_alive():
                p.terminate()
                p.join(timeout=5)
        for q in self._queues:
            q.close()
            q.cancel_join_thread()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

