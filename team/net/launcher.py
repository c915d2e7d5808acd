"""``robot-team net``: one ``robot-team robot`` process per robot on loopback, real faults,
and the run directory gathered in the format ``learn`` writes.

Each robot listens on its own free TCP port of 127.0.0.1 (chosen by a bind test) and
connects to every other robot's: zenoh peers, no router, so no single process's death
stops the team. ``--kill ID@ROUND`` passes ``--hold-at ROUND`` to that robot, which stops
and says so when it has done ROUND rounds; ``net`` then sends it a real SIGKILL.
``--resume ID@ROUND`` starts it again (a new incarnation, from its last checkpoint) once a
surviving teammate has done ROUND rounds. A robot may be killed and resumed several
times (``--kill 2@100,2@300 --resume 2@200,2@400``).

The run directory: ``robot<i>_memory.npz`` (each robot's memory at its end; a robot
killed and never resumed: its last checkpoint), ``result.json`` as ``learn`` writes it
(the share measures, appearance labels, trace, bandwidth; robots killed and not resumed
are the config's ``kill`` events) plus ``"transport": "zenoh"`` and ``net``: the mode, the
faults, and per robot and incarnation the messages sent, received and rejected by reason,
and the delivery latency; figures. It is staged beside ``--out`` and renamed into place
when complete, like every run.

With a ``feed`` (``net --foxglove``) the launcher also feeds a live Foxglove view while the
robots run (:class:`team.net.watch.NetWatch`): its own zenoh session, with a viewer's
certificate that may listen but not speak, on one more free port of 127.0.0.1 that each robot
connects to.
"""

from __future__ import annotations

import ctypes
import json
import os
import queue
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from tqdm import tqdm

from common.errors import InputError
from common.files import StagedDirectory, copy_file, sweep_stale, write_json
from memory import load_memory
from team.experiments.observers import Bandwidth, ShareTrace
from team.experiments.runner import RunOptions, figure_reference, run_result, write_figures
from team.experiments.runner import dataset_record
from team.net.robot import CHECKPOINT_EVERY, LEASE_MS, MEMBER_LEASE_S, summarise_latency
from team.net.tls import Credentials, make_credentials
from team.net.watch import NetWatch
from team.net.wire import REASONS, read_key_file
from team.sources import DatasetSource
from team.team import Robot, TeamConfig, TeamConfigError, source_name

ROOT = Path(__file__).resolve().parents[2]


class NetRunError(InputError):
    """A net run that cannot go on (a robot failed); the message names the robot and its log."""


def free_ports(n: int) -> list[int]:
    """``n`` distinct free TCP ports of 127.0.0.1 (bind test; the sockets are closed again)."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports


def parse_faults(text: str | None, option: str, team: tuple, rounds: int) -> dict:
    """``"2@300,2@700"`` -> {2: [300, 700]}: each robot's rounds, increasing."""
    out = {}
    if not text:
        return out
    for item in (t.strip() for t in text.split(",")):
        if not item:
            raise TeamConfigError(f"{option} {text!r} has an empty item: write ID@ROUND,ID@ROUND, e.g. {option} 2@300,3@500")
        rid, sep, rnd = item.partition("@")
        if not sep or not _ascii_digits(rid.strip()) or not _ascii_digits(rnd.strip()):
            raise TeamConfigError(f"{option} {item!r}: write ID@ROUND with digits 0-9, e.g. {option} 2@300")
        rid, rnd = int(rid), int(rnd)
        if rid not in team:
            raise TeamConfigError(f"{option} {item}: robot {rid} is not in the team ({','.join(map(str, team))})")
        if not 0 < rnd < rounds:
            raise TeamConfigError(f"{option} {item}: the round must be between 1 and {rounds - 1} "
                                  f"(the run has {rounds} rounds)")
        out.setdefault(rid, []).append(rnd)
    for rid, rs in out.items():
        if rs != sorted(set(rs)):
            raise TeamConfigError(f"{option}: robot {rid}'s rounds must increase, got {','.join(map(str, rs))}")
    return out


def _ascii_digits(text: str) -> bool:
    return text.isascii() and text.isdigit()


def _times(n: int) -> str:
    return {0: "never", 1: "once", 2: "twice"}.get(n, f"{n} times")


def check_faults(kills: dict, resumes: dict, team: tuple) -> None:
    """Each resume comes after a kill of that robot and before its next kill."""
    for rid in team:
        ks, rs = kills.get(rid, []), resumes.get(rid, [])
        if len(rs) > len(ks):
            raise TeamConfigError(f"--resume restarts robot {rid} {_times(len(rs))} but --kill stops it "
                                  f"{_times(len(ks))}: a robot resumes only after a --kill")
        for k, r in enumerate(rs):
            if r <= ks[k]:
                raise TeamConfigError(f"--resume {rid}@{r} is not after --kill {rid}@{ks[k]}: resume it later")
            if k + 1 < len(ks) and ks[k + 1] <= r:
                raise TeamConfigError(f"--kill {rid}@{ks[k + 1]} comes before --resume {rid}@{r}")
    dead = [rid for rid in team if len(kills.get(rid, [])) > len(resumes.get(rid, []))]
    if len(dead) == len(team):
        raise TeamConfigError("every robot is killed and not resumed: leave at least one alive")


@dataclass
class Incarnation:
    number: int
    proc: subprocess.Popen
    log: Path
    killed_at: int | None = None
    done: bool = False
    waiting: bool = True                     # loaded (or loading), not yet told to go
    loaded: bool = False                     # it said so: Python, the dataset and its options are ready
    go_at: int | None = None                 # the team's round when it was told to go
    joined_at: int | None = None             # the round it rejoined at, as it said
    abandoned: bool = False                  # a resume given up: the team finished before it rejoined


@dataclass
class RobotState:
    id: int
    port: int
    camera: int
    kills: list
    resumes: list
    incarnations: list = field(default_factory=list)
    spare: Incarnation | None = None         # its next incarnation, loaded ahead, waiting to be told to go
    round: int = 0
    rejected: dict = field(default_factory=dict)
    first_round_at: float | None = None      # time.monotonic() when it reported its first round
    last_round_at: float | None = None       # ... and its last

    @property
    def current(self) -> Incarnation | None:
        return self.incarnations[-1] if self.incarnations else None

    @property
    def running(self) -> bool:
        cur = self.current
        return cur is not None and cur.proc.poll() is None and cur.killed_at is None and not cur.waiting


def _die_with_net() -> None:
    """A robot's pre-exec: die with ``net`` (Linux's parent-death signal), so that a
    ``net`` killed by SIGKILL leaves no robot running."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


class Launcher:
    """Starts, watches, kills and resumes the robot processes of one run."""

    def __init__(self, *, dataset: Path, team: tuple, period: int, seed: int, rounds: int, loop: bool, work: Path,
                 key_file: Path | None = None, lockstep: bool = False, realtime: bool = False,
                 fps: float | None = None, checkpoint_every: int = CHECKPOINT_EVERY, kills=None, resumes=None,
                 frame_skip: bool = False, cameras=None, timeout: float = 1800.0, say=print, log_every: int = 0,
                 tls: bool = True, progress: bool = False, memory: str = "", feature: str = "pixels",
                 feed=None, feed_every: int = 25, keyframe_encoding: str = "json"):
        # Absolute paths: the robots run in the project's directory, not the user's.
        self.dataset, self.team, self.period, self.seed, self.rounds = (Path(dataset).resolve(), tuple(team), period,
                                                                        seed, rounds)
        self.loop, self.work = loop, Path(work).resolve()
        self.key_file = Path(key_file).resolve() if key_file else None
        self.lockstep, self.realtime = lockstep, realtime
        self.checkpoint_every, self.frame_skip, self.timeout, self.say = checkpoint_every, frame_skip, timeout, say
        self.log_every, self.fps, self.tls = log_every, fps, tls
        self.memory, self.feature = memory, feature  # every robot's memory spec and feature
        self.keyframe_encoding = keyframe_encoding
        self.tls_dir = self.work / "tls"
        if tls:
            make_credentials(self.tls_dir, self.team, days=2, viewer=feed is not None)
        elif self.key_file is None:
            self.key_file = make_key_file(self.work)
        cameras = cameras or {r: r for r in self.team}
        ports = free_ports(len(self.team) + (feed is not None))
        self.watch = None
        if feed is not None:   # the live view: the viewer listens on the last port
            port = ports.pop()
            creds = Credentials.load(self.tls_dir, 0, self.key_file) if tls else None
            self.watch = NetWatch(feed, dataset=self.dataset, work=self.work, cameras=cameras,
                                  key=creds.team_key if tls else read_key_file(self.key_file),
                                  endpoint=f"{'tls' if tls else 'tcp'}/127.0.0.1:{port}", creds=creds,
                                  checkpoint_every=checkpoint_every, every=feed_every, running=self._not_killed)
        kills, resumes = kills or {}, resumes or {}
        self.robots = {rid: RobotState(rid, port, cameras[rid], list(kills.get(rid, [])), list(resumes.get(rid, [])))
                       for rid, port in zip(self.team, ports)}
        self.lines = queue.SimpleQueue()
        self.events = []
        self._shown_at = -1.0
        self.bar = tqdm(total=rounds, desc="net rounds", unit="round", disable=not progress, dynamic_ncols=True,
                        leave=False)

    def endpoint(self, rid: int) -> str:
        return f"{'tls' if self.tls else 'tcp'}/127.0.0.1:{self.robots[rid].port}"

    def command(self, rid: int, number: int) -> list:
        st = self.robots[rid]
        cmd = [sys.executable, "-m", "team.commands.net", "robot", "--id", rid, "--dataset", self.dataset,
               "--team", ",".join(map(str, self.team)), "--period", self.period, "--seed", self.seed,
               "--rounds", self.rounds, "--out", self.work / source_name(rid), "--listen", self.endpoint(rid),
               "--checkpoint-every", self.checkpoint_every, "--camera", st.camera]
        cmd += ["--tls-dir", self.tls_dir] if self.tls else ["--insecure"]
        if self.key_file is not None:
            cmd += ["--key-file", self.key_file]
        others = [self.endpoint(r) for r in self.team if r != rid]
        if others:
            cmd += ["--connect", ",".join(others)]
        if self.loop:
            cmd.append("--loop")
        if self.lockstep:
            cmd.append("--lockstep")
        if self.realtime:
            cmd.append("--realtime")
            if self.fps:
                cmd += ["--fps", self.fps]
        if self.frame_skip:
            cmd.append("--frame-skip")
        if self.memory:
            cmd += ["--memory", self.memory]
        if self.feature != "pixels":
            cmd += ["--feature", self.feature]
        if self.keyframe_encoding != "json":
            cmd += ["--keyframe-encoding", self.keyframe_encoding]
        if self.watch is not None:
            cmd += ["--viewer", self.watch.endpoint]
        if len(st.kills) > number:
            cmd += ["--hold-at", st.kills[number]]
        cmd.append("--wait-go")                # it loads, says so, and starts when net says go
        return [str(c) for c in cmd]

    def start(self, rid: int, spare: bool = False) -> None:
        """Start robot ``rid``'s next incarnation. Every process loads (Python, the dataset)
        and waits for net's word: the team's first incarnations go together once every one
        of them, and every spare, has loaded; a ``spare`` (the next incarnation of a robot
        with a resume ahead, loaded ahead of it) goes at its resume, so that it rejoins then,
        not seconds later."""
        st = self.robots[rid]
        number = len(st.incarnations)
        log = self.work / f"{source_name(rid)}.inc{number}.log"
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
        # Its own session: a Ctrl-C at the terminal is net's to handle (it stops every robot).
        with open(log, "wb") as err:
            proc = subprocess.Popen(self.command(rid, number), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                    stderr=err, cwd=ROOT, env=env, text=True, bufsize=1, start_new_session=True,
                                    preexec_fn=_die_with_net)
        inc = Incarnation(number, proc, log)
        threading.Thread(target=self._read, args=(rid, number, proc), daemon=True).start()
        if spare:
            st.spare = inc
            self._show(f"net: robot {rid} incarnation {number} pid {proc.pid} loaded ahead of its resume")
            return
        st.incarnations.append(inc)
        self._show(f"net: robot {rid} incarnation {number} pid {proc.pid} listening on {self.endpoint(rid)}")
        if len(st.resumes) > number:
            self.start(rid, spare=True)

    def _tell_go(self, inc: Incarnation, team_round: int | None = None) -> None:
        inc.waiting, inc.go_at = False, team_round
        inc.proc.stdin.write("go\n")
        inc.proc.stdin.flush()

    def _go(self, st: RobotState, team_round: int | None) -> None:
        inc, st.spare = st.spare, None
        st.incarnations.append(inc)
        self._tell_go(inc, team_round)
        if len(st.resumes) > inc.number:
            self.start(st.id, spare=True)

    def _start_team(self) -> bool:
        """Tell the first incarnations to go once every process has loaded; whether they have."""
        procs = [inc for st in self.robots.values() for inc in st.incarnations + ([st.spare] if st.spare else [])]
        if not all(inc.loaded for inc in procs):
            return False
        for st in self.robots.values():
            self._tell_go(st.incarnations[0])
        return True

    def _read(self, rid: int, number: int, proc) -> None:
        for line in proc.stdout:
            self.lines.put((rid, number, line.rstrip("\n")))
        self.lines.put((rid, number, None))

    def run(self) -> dict:
        """Start every robot, apply the faults, wait for the end; per robot its incarnations' states."""
        if self.watch is not None:
            self.watch.start()                 # listening before any robot connects to it
        for rid in self.team:
            self.start(rid)
        deadline = time.monotonic() + self.timeout
        started = False
        try:
            while not self._finished():
                if not started:
                    started = self._start_team()
                if time.monotonic() > deadline:
                    raise NetRunError(f"the robots did not finish within --timeout {self.timeout:.0f} s "
                                      f"(their logs: {self.work}/robot<i>.inc<k>.log)")
                try:
                    rid, number, line = self.lines.get(timeout=0.2)
                except queue.Empty:
                    self._check_resumes()
                    continue
                self._on_line(rid, number, line)
                self._check_resumes()
        except BaseException:
            self.stop_all()
            if self.watch is not None:
                self.watch.finish(everything=False)
            raise
        finally:
            self.bar.close()
        if self.watch is not None:
            self.watch.finish()                # all it was told is shown
        for st in self.robots.values():            # a spare never needed (its robot was not killed): let it go
            if st.spare is not None:
                st.spare.abandoned = True
                st.spare.proc.stdin.close()
                st.spare.proc.wait()
        return {rid: st for rid, st in self.robots.items()}

    def _not_killed(self) -> set:
        """The robots whose current process is running or has finished (not killed)."""
        return {rid for rid, st in self.robots.items() if st.current is not None and st.current.killed_at is None}

    def _finished(self) -> bool:
        for st in self.robots.values():
            cur = st.current
            if cur is None or not cur.done:
                return False
            if st.spare is not None and cur.killed_at is not None:
                return False  # a resume still to come
        return True

    def _show(self, line: str) -> None:
        if self.bar.disable:
            self.say(line)
        else:
            self.bar.write(line)

    def _progress(self) -> None:
        running = [st.round for st in self.robots.values() if st.running]
        slowest = min(running) if running else max(st.round for st in self.robots.values())
        self.bar.n = slowest
        rejected = {}
        for st in self.robots.values():
            for k, v in st.rejected.items():
                rejected[k] = rejected.get(k, 0) + v
        text = ", ".join(f"{k} {v}" for k, v in rejected.items() if v)
        self.bar.set_postfix_str(f"rejected {sum(rejected.values())}" + (f" ({text})" if text else ""),
                                 refresh=False)
        now = time.monotonic()
        if now - self._shown_at >= 0.5 or slowest == self.rounds:   # one line, redrawn at most twice a second
            self._shown_at = now
            self.bar.refresh()

    def _on_line(self, rid: int, number: int, line: str | None) -> None:
        st = self.robots[rid]
        inc = st.incarnations[number] if number < len(st.incarnations) else st.spare
        if line is None:
            rc = inc.proc.wait()
            inc.done = True
            if inc.abandoned or (inc.waiting and rc == 0):   # a spare not needed, or a resume given up
                return
            if inc.killed_at is None and rc < 0:       # killed by a signal not from net: a death, the team goes on
                inc.killed_at = st.round
                self.events.append({"robot": source_name(rid), "event": "died", "round": st.round,
                                    "signal": -rc, "incarnation": number})
                self._show(f"net: robot {rid} (pid {inc.proc.pid}) died of signal {-rc} after round {st.round}")
                return
            if inc.killed_at is None and rc != 0:
                tail = inc.log.read_text(errors="replace").strip().splitlines()[-3:]
                raise NetRunError(f"robot {rid} (incarnation {number}) failed with exit status {rc}: "
                                  f"{' / '.join(tail) or 'no message'} (log: {inc.log})")
            return
        words = line.split()
        if len(words) == 4 and words[2] == "round" and words[3].isdigit():
            st.round = int(words[3])
            now = time.monotonic()
            if st.first_round_at is None:
                st.first_round_at = now
            st.last_round_at = now
            if self.log_every and (st.round % self.log_every == 0 or st.round == self.rounds):
                self._show(line)
            if self.watch is not None:
                self.watch.round(rid, st.round)
            self._progress()
        elif len(words) > 3 and words[2] == "rejected":
            st.rejected = {k: int(v) for k, _, v in (w.partition("=") for w in words[3:]) if v.isdigit()}
            self._progress()
        elif line == f"robot {rid} waiting":
            inc.loaded = True                          # told to go by _start_team, or at its resume (_check_resumes)
        elif line.startswith(f"robot {rid} done: "):
            if self.watch is not None:
                self.watch.done(rid)
        elif line.startswith(f"robot {rid} holding at round "):
            at = int(words[-1])
            inc.proc.send_signal(signal.SIGKILL)       # a real death, at exactly that round
            inc.proc.wait()
            inc.killed_at = at
            st.round = at
            self.events.append({"robot": source_name(rid), "event": "kill", "round": at, "incarnation": number})
            self._show(f"net: SIGKILL robot {rid} (pid {inc.proc.pid}) at round {at}")
        else:
            m = re.fullmatch(rf"robot {rid} incarnation (\d+) resumed from its checkpoint of round (\d+), "
                             rf"joining at round (\d+)", line)
            if m:
                inc.joined_at = int(m.group(3))
                self.events.append({"robot": source_name(rid), "event": "resume", "round": inc.joined_at,
                                    "asked": st.resumes[number - 1] if 0 < number <= len(st.resumes) else None,
                                    "team_round_at_start": inc.go_at, "from_checkpoint": int(m.group(2)),
                                    "incarnation": number})
            self._show(line)

    def _check_resumes(self) -> None:
        """Tell a killed robot's spare to go once a surviving teammate has done the round of
        its resume; give the resume up, and say so, if the team finishes first."""
        for st in self.robots.values():
            cur = st.current
            others = [o for o in self.robots.values() if o.id != st.id]
            finished = all(o.current.done and o.current.killed_at is None for o in others)
            if cur is not None and cur.number > 0 and cur.joined_at is None and not cur.done and others and finished:
                cur.abandoned = True                   # told to go, but the team finished before it rejoined
                cur.killed_at = st.incarnations[-2].killed_at
                cur.proc.kill()
                self._not_done(st, st.resumes[cur.number - 1], "the team finished before its new process rejoined")
                continue
            if st.spare is None or cur is None or cur.killed_at is None or not cur.done:
                continue
            asked = st.resumes[len(st.incarnations) - 1]
            survivors = [o for o in others if o.running]
            if others and finished:
                spare, st.spare = st.spare, None
                spare.abandoned = True
                spare.proc.stdin.close()
                self._not_done(st, asked, "the team finished before the round of its resume")
                continue
            if survivors and max(o.round for o in survivors) < asked:
                continue
            self._go(st, max(o.round for o in survivors) if survivors else None)

    def _not_done(self, st: RobotState, asked: int, why: str) -> None:
        self.events.append({"robot": source_name(st.id), "event": "resume not done", "asked": asked, "why": why})
        self._show(f"net: robot {st.id}'s resume at round {asked} was not done: {why}")

    def stop_all(self) -> None:
        for st in self.robots.values():
            for inc in st.incarnations + ([st.spare] if st.spare else []):
                if inc.proc.poll() is None:
                    inc.proc.kill()
                    inc.proc.wait()

    def pids(self) -> dict:
        return {rid: [inc.proc.pid for inc in st.incarnations] for rid, st in self.robots.items()}


# ---------------------------------------------------------------------- the run directory


def _reports(work: Path, rid: int) -> list:
    name = source_name(rid)
    out = []
    k = 0
    while (work / name / f"{name}.inc{k}.json").exists():
        out.append(json.loads((work / name / f"{name}.inc{k}.json").read_text()))
        k += 1
    return out


def _final_memory(work: Path, rid: int) -> Path:
    name = source_name(rid)
    final = work / name / f"{name}_memory.npz"
    if final.exists():
        return final
    ck = json.loads((work / name / f"{name}_checkpoint.json").read_text())
    return work / name / ck["memory"]


def _trace(config: TeamConfig, reports: dict, every: int, dead: dict) -> dict:
    """The run's trace in ShareTrace's layout, from the robots' own traces. A robot with no
    sample at a round (dead, or not yet resumed) keeps its last values there, as a dead
    robot's memory does in-process; the team's share is over the robots sampled."""
    per = {}
    for rid, reps in reports.items():
        samples = {}
        for rep in reps:          # later incarnations overwrite (a resumed robot replays nothing)
            for r, z, x in zip(rep["trace"]["round"], rep["trace"]["nodes"], rep["trace"]["not_own"]):
                samples[r] = (x, z)
        per[rid] = samples
    rounds = sorted(set().union(*[set(s) for s in per.values()]))
    trace = {"round": [], "team_share_percent": [],
             "robots": {source_name(r): {"nodes": [], "share_percent": []} for r in config.team}}
    last = {}
    for r in rounds:
        fractions = []
        for rid in config.team:
            if r in per[rid] and not (rid in dead and r > dead[rid]):
                last[rid] = per[rid][r]
                fractions.append(last[rid][0] / last[rid][1])
            x, z = last.get(rid, (0, 2))
            trace["robots"][source_name(rid)]["nodes"].append(z)
            trace["robots"][source_name(rid)]["share_percent"].append(100.0 * x / z)
        trace["round"].append(r)
        trace["team_share_percent"].append(float(100.0 * np.mean(fractions)) if fractions else 0.0)
    return trace


def gather(config: TeamConfig, dataset, loop: bool, work: Path, out: Path, launcher: Launcher,
           options: RunOptions, replace: bool) -> dict:
    """Write the run directory (see the module docstring) from the robots' files."""
    work = Path(work)
    reports = {rid: _reports(work, rid) for rid in config.team}
    dead = {}
    for rid, st in launcher.robots.items():
        if st.current.killed_at is not None:
            dead[rid] = st.current.killed_at
    events = tuple(sorted((rnd, rid, "kill") for rid, rnd in dead.items()))
    config = TeamConfig(team=config.team, period=config.period, seed=config.seed, rounds=config.rounds,
                        gng=config.gng, events=events, areas=config.areas, memory=config.memory, feature=config.feature,
                        keyframe_encoding=config.keyframe_encoding)
    config.validate()
    streams = config.streams()
    robots = []
    for rid in config.team:
        robot = Robot(rid, config.sources, config.memory_spec, *streams[rid], strategy=config.make_strategy(),
                      dim=config.dim, encoding=config.keyframe_encoding)
        robot.memory = load_memory(_final_memory(work, rid), dim=config.dim)
        last = reports[rid][-1] if reports[rid] else {}
        robot.received = _received_at_end(work, rid, last, rid in dead)
        if rid in dead:
            robot.active, robot.died_round = False, dead[rid]
        robots.append(robot)
    trace = ShareTrace(config, options.trace_every)
    trace.trace = _trace(config, reports, options.trace_every, dead)
    bandwidth = Bandwidth(config)
    for rid in config.team:
        final = reports[rid][-1] if reports[rid] else {"sent": {"keyframe": 0}, "keyframe_bytes": 0}
        bandwidth.messages[source_name(rid)] = final.get("sent_in_all", final["sent"])["keyframe"]
        bandwidth.bytes[source_name(rid)] = final["keyframe_bytes"]
    source = DatasetSource(dataset, config.team, config.rounds, loop=loop, feature=config.feature)
    result = {**run_result(config, options, source, robots, trace, bandwidth, sum(bandwidth.messages.values())),
              "dataset": dataset_record(dataset, loop), "transport": "zenoh",
              "net": _net_section(config, reports, launcher)}
    with StagedDirectory(out, replace=replace) as tmp:
        for robot in robots:
            copy_file(_final_memory(work, robot.id), tmp / f"{robot.name}_memory.npz")
        if options.figures:
            write_figures(SimpleNamespace(robots=robots), trace, result, tmp,
                          reference=figure_reference(config, source, None))
        write_json(tmp / "result.json", result)
    return result


def _received_at_end(work: Path, rid: int, last: dict, dead: bool) -> int:
    if not dead:
        return int(last.get("keyframes_received", 0))
    name = source_name(rid)
    return int(json.loads((work / name / f"{name}_checkpoint.json").read_text())["keyframes_received"])


def _net_section(config: TeamConfig, reports: dict, launcher: Launcher) -> dict:
    robots = {}
    for rid in config.team:
        st = launcher.robots[rid]
        incs = []
        for k, rep in enumerate(reports[rid]):
            inc = st.incarnations[k] if k < len(st.incarnations) else None
            incs.append({"incarnation": k, "pid": inc.proc.pid if inc else None,
                         "state": "killed" if inc and inc.killed_at is not None else rep["state"],
                         "killed_at": inc.killed_at if inc else None, "start_round": rep["start_round"],
                         "resumed_from_checkpoint": rep["resumed_from"], "rounds_done": rep["rounds_done"],
                         "sent": rep["sent"], "received": rep["received"], "rejected": rep["rejected"],
                         "keyframes_received": rep["keyframes_received"], "wire_bytes": rep["wire_bytes"],
                         "wire_keyframe_bytes": rep.get("wire_keyframe_bytes", 0),
                         "membership": rep["membership"], "latency": summarise_latency(rep["latency_ns"])})
        total = lambda key: {k: sum(i[key].get(k, 0) for i in incs) for k in (incs[0][key] if incs else {})}  # noqa: E731
        robots[source_name(rid)] = {"incarnations": incs, "messages_sent": total("sent"),
                                    "messages_received": total("received"), "messages_rejected": total("rejected"),
                                    "rounds_completed": max([i["rounds_done"] for i in incs], default=0)}
    events = sorted(launcher.events + fault_events(config, reports, launcher),
                    key=lambda e: (_event_round(e), e["robot"]))
    return {"mode": "lockstep" if launcher.lockstep else ("realtime" if launcher.realtime else "free-running"),
            "links": "tls" if launcher.tls else "tcp (--insecure)",
            "lease_ms": LEASE_MS, "member_lease_s": MEMBER_LEASE_S, "checkpoint_every": launcher.checkpoint_every,
            "events": events,
            "endpoints": {source_name(r): launcher.endpoint(r) for r in config.team},
            "rejection_reasons": list(REASONS), "robots": robots}


def _event_round(event: dict) -> int:
    for key in ("round", "asked"):
        if event.get(key) is not None:
            return event[key]
    return 1 << 62           # a whole run's (missed keyframes): last


def fault_events(config: TeamConfig, reports: dict, launcher: Launcher) -> list:
    """What each robot saw go wrong, from its reports: a teammate that ``left`` its barrier
    (its process had been killed or had died), or ``stalled`` (its process lived but sent
    nothing for longer than the lease: stopped, hung, cut off), and its ``rejoined``; and the
    keyframes each robot ``missed``: those its teammates sent while it was running (sent in
    round r, due in round r + 1, from its first round to one past its last) that it never
    received."""
    out = []
    deaths = {rid: [(inc.killed_at, inc) for inc in st.incarnations if inc.killed_at is not None and not inc.abandoned]
              for rid, st in launcher.robots.items()}
    joins = {rid: [inc.joined_at for inc in st.incarnations if inc.joined_at is not None]
             for rid, st in launcher.robots.items()}
    for rid in config.team:
        for rep in reports[rid]:
            for what, other, rnd in rep["membership"]:
                if what == "left":
                    dead = any(k <= rnd + 1 and not any(k < j <= rnd for j in joins.get(other, ()))
                               for k, _ in deaths.get(other, ()))
                    what = "left" if dead else "stalled"
                out.append({"event": what, "robot": source_name(other), "seen_by": source_name(rid), "round": rnd})
    sent = {rid: {} for rid in config.team}
    for rid in config.team:
        for rep in reports[rid]:
            for r, n in rep.get("keyframes_sent_by_round", {}).items():
                sent[rid][int(r)] = sent[rid].get(int(r), 0) + n
    for rid in config.team:
        missed = {}
        for rep in reports[rid]:
            lo, hi = rep["start_round"], rep["rounds_done"]
            got = rep.get("keyframes_received_by_round", {})
            for other in config.team:
                if other == rid:
                    continue
                have = got.get(str(other), {})
                n = sum(max(0, c - have.get(str(r), 0)) for r, c in sent[other].items() if lo <= r + 1 <= hi)
                if n:
                    missed[source_name(other)] = missed.get(source_name(other), 0) + n
        if missed:
            out.append({"event": "missed keyframes", "robot": source_name(rid), "count": sum(missed.values()),
                        "from": missed, "round": None})
    return out


def make_key_file(directory: Path) -> Path:
    """A fresh team key, readable by its owner only."""
    path = Path(directory) / "team.key"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(32) + "\n")
    return path


def work_dir(out: Path) -> Path:
    """The robots' work directory, hidden beside ``out`` (0700: it holds the team's keys),
    named with this process's id so that the next run removes it if this one is killed."""
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    sweep_stale(out)
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.net-{os.getpid()}-", dir=out.parent))


def remove_work(work: Path) -> None:
    shutil.rmtree(work, ignore_errors=True)


def remove_secrets(work: Path) -> None:
    """A failed run keeps its work directory (the robots' logs), but not its keys."""
    shutil.rmtree(Path(work) / "tls", ignore_errors=True)
    (Path(work) / "team.key").unlink(missing_ok=True)


__all__ = ["Launcher", "gather", "free_ports", "parse_faults", "check_faults", "make_key_file", "work_dir"]
