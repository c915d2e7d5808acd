"""One robot as its own process: Algorithm 2 for one :class:`team.team.Robot`, over zenoh.

The robot is the in-process team's :class:`team.team.Robot`, built from the same stream
of :meth:`team.team.TeamConfig.streams`, so it learns exactly what that robot learns when
it is given the same inputs in the same order. Each round ``t`` it

1. takes the keyframes its teammates sent in earlier rounds (in ``lockstep``: exactly
   those of round ``t - 1``, sorted by the sender's place in the team and then by its
   sequence number: the in-process bus's order, robot order then order sent);
2. learns its own frame, then those keyframes (``Robot.learn``);
3. every ``period`` rounds, publishes the keyframes its strategy chooses;
4. publishes a round marker: "round ``t`` done, ``k`` keyframes sent in it".

**Links.** With credentials (``--tls-dir``: :mod:`team.net.tls`) every link is zenoh TLS with
mutual authentication by the team's CA, and zenoh's access control lets a teammate publish
only under its own key expressions; ``--insecure`` is plain TCP. Either way every message
carries an HMAC with the team key (:mod:`team.net.wire`).

**A run of its own.** Before round 0 the robots exchange hellos (:class:`team.net.wire.Hello`):
each draws a fresh random process nonce, and echoes the nonces it hears; a teammate counts
as heard only by a hello that echoes this process's own nonce (a hello recorded from an
earlier run cannot: that nonce did not exist then). Once every teammate is heard and has
heard everyone, the run nonce is a hash of all their nonces, and every later message
carries it under the HMAC: a message of any other run is rejected (``run``) and counted.
The hellos also carry a digest of each setting the team must agree on
(:func:`agreement`); a robot whose settings differ is refused, in one line naming the
settings, on both sides.

**Restarts.** A robot whose ``--out`` holds a checkpoint asks for the run it belongs to
(a hello with the join flag). A running teammate answers with a welcome that echoes its
nonce and names the run nonce and the team's round; if the checkpoint is of that run the
robot resumes from it as the next incarnation (counted in ``--out``, so the same command
restarts it), joining at the team's current round (one past the newest marker it hears).
If the team is starting afresh instead, it takes part in the start as a new robot.

**Membership.** A teammate is alive only while its authenticated heartbeats (or other
messages of this run) arrive, at least one every :data:`MEMBER_LEASE_S`; a liveliness
token that goes only speeds up noticing a death, and a token never keeps anyone alive.

Lockstep: before round ``t`` (past its first) a robot waits until every teammate in its
barrier has published its marker of round ``t - 1`` and the keyframes that marker counts.
A teammate leaves the barrier when it stops being alive (a death, or a hang), and comes
back into it when its markers have caught up with this robot's round; both are recorded
(``membership`` in the report). So with no fault the memory files are byte-identical to
``robot-team learn``'s, and no survivor waits for a dead robot longer than the lease.

Free-running (the default): no barrier; each round's inbox is whatever keyframes have
arrived (``--realtime``: at the dataset's fps).

Checkpoints (every ``checkpoint_every`` rounds, and before round 0): the memory file, then
``robot<i>_checkpoint.json`` (the commit point, written atomically, naming the memory file
and its SHA-256) with the run nonce, the next round, the cluster-choice generator's state,
the sequence number, the counts and the trace.

``--viewer ENDPOINT`` (given by ``net --foxglove``): the robot also connects to the launcher's
viewer there, which its access control lets listen but not speak (:mod:`team.net.tls`), and
leaves its earlier checkpoints' memory files for the launcher to read and remove
(:mod:`team.net.watch`).

``--hold-at R``: when it has done R rounds the robot prints ``robot <i> holding at round R``
and waits (for ``net``'s SIGKILL: a death at exactly that round).

Files in ``--out``: ``robot<i>_memory.npz`` at the end, ``robot<i>.inc<K>.json`` (this
incarnation's report, rewritten at every checkpoint and at the end: counts sent, received,
rejected by reason, keyframes by round, membership changes, delivery latencies, trace,
state ``running`` or ``done``), the checkpoint, ``robot<i>_incarnation.json`` (the run and
the last incarnation started). Stdout: ``robot <i> round <r>`` after every round and
``robot <i> rejected REASON=N ...`` when its rejection counts change, for ``net``.
"""

from __future__ import annotations

import hashlib
import json
import queue
import re
import secrets
import sys
import threading
import time
from pathlib import Path

import numpy as np

from common.errors import InputError
from common.files import write_json
from memory import load_memory
from team.messages import DEFAULT_ENCODING, WIRE_DTYPES, KeyframeMessage
from team.net import wire
from team.net.tls import Credentials, access_control, tls_config
from team.team import Robot, TeamConfig, source_name, team_memory

LEASE_MS = 1500            # zenoh transport lease: a silent link is closed after this
KEEP_ALIVE = 4             # keep-alive messages per lease
HEARTBEAT_S = 0.25         # seconds between a robot's heartbeats
MEMBER_LEASE_S = 3.0       # a teammate silent this long (no authenticated message) is not alive
CHECKPOINT_EVERY = 100
START_TIMEOUT = 120.0      # seconds to wait for every teammate before round 0
STALL_TIMEOUT = 300.0      # seconds a barrier may wait in all (teammates alive but silent): a bug
RESEND_AFTER = 1.0         # seconds of waiting at a barrier before the last marker is sent again
CONFIRM_WAIT = 10.0        # seconds a robot done stays for its teammates to say they hold its last marker
LATENCY_SAMPLES = 20000    # delivery latencies kept per robot (the first ones)
HELLO_EVERY = 0.05         # seconds between hellos while starting
CANDIDATES = 4             # nonces remembered per teammate while starting
REFUSE_LINGER = 1.0        # seconds a refusing robot goes on saying hello, so that the other side hears why
EARLY_LIMIT = 4096         # messages kept while the run nonce is not yet known (a joiner's)


class NetError(InputError):
    """A robot process cannot run as asked; the message says how to fix it."""


def agreement(config: TeamConfig, dataset: str, lockstep: bool, loop: bool) -> dict:
    """Everything the robots of one team must agree on, by name (a hello carries a digest of
    each, :func:`team.net.wire.setting_digest`). A new setting is one more line here."""
    return {
        "team": list(config.team),
        "rounds": config.rounds,
        "period": config.period,
        "seed": config.seed,
        "dataset": dataset,
        "loop": loop,
        "strategy": [config.strategy, config.digest_every],
        "gng": config.gng.to_dict(),
        "frame_skip": config.gng.skip_same_winner,
        "lockstep": lockstep,
        "comms": config.comms,
        "memory": config.memory.to_dict() if config.memory is not None else None,
        "feature": config.feature,
        "keyframe_encoding": config.keyframe_encoding,
    }


def zenoh_config(listen, connect, tls: Credentials | None = None, team=(), team_id: bytes = b"",
                 viewer: bool = False):
    """Peer mode, explicit endpoints, multicast scouting off, shared memory off, a short
    lease, zenoh's message size limited to the largest valid message; with ``tls``, mutual
    TLS and access control (:mod:`team.net.tls`; ``viewer``: the team's viewer may listen)."""
    import zenoh
    c = zenoh.Config()
    c.insert_json5("mode", '"peer"')
    c.insert_json5("listen/endpoints", json.dumps(list(listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(connect)))
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("transport/shared_memory/enabled", "false")
    c.insert_json5("transport/link/tx/lease", str(LEASE_MS))
    c.insert_json5("transport/link/tx/keep_alive", str(KEEP_ALIVE))
    # zenoh's own default takes messages of up to 1 GiB into memory; nothing valid is over this
    c.insert_json5("transport/link/rx/max_message_size", str(wire.MAX_MESSAGE_BYTES + wire.ZENOH_OVERHEAD))
    if tls is not None:
        c.insert_json5("transport/link/tls", json.dumps(tls_config(tls)))
        c.insert_json5("access_control", json.dumps(access_control(team, team_id, viewer=viewer)))
    return c


def zenoh_problem(exc) -> str:
    """A zenoh error's message without its source locations."""
    return re.sub(r"\s*at /\S+?:\d+\.?", "", str(exc)).strip(" .[]") or type(exc).__name__


def open_session(config, what: str):
    import zenoh
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise NetError(f"{what}: zenoh cannot open its session ({zenoh_problem(exc)}): give --listen an "
                       f"address of this machine and a free port") from None


class NetRobot:
    """One robot's process state: the learning robot, its zenoh session, counts, trace."""

    def __init__(self, *, robot_id: int, team: tuple, frames, period: int, seed: int, rounds: int, key: bytes,
                 out: Path, listen=(), connect=(), lockstep: bool = False, realtime_fps: float | None = None,
                 checkpoint_every: int = CHECKPOINT_EVERY, frame_skip: bool = False, trace_every: int = 10,
                 hold_at: int | None = None, start_timeout: float = START_TIMEOUT, tls: Credentials | None = None,
                 dataset: str = "", loop: bool = False, say=print, memory: str = "", feature: str = "pixels",
                 viewer: str | None = None, keyframe_encoding: str = DEFAULT_ENCODING):
        # A net team has no blind robot: the campus is taken as large as its ids need (areas
        # only places the blind robot's id; the launcher's result names the dataset's own).
        # ``memory``: the memory's spec (NAME[:key=value,...], "" for the paper's GNG), and
        # ``feature`` what it learns: the same for every robot of the team (net passes them on).
        gng, spec = team_memory(memory or None, frame_skip)
        self.config = TeamConfig(team=tuple(team), period=period, seed=seed, rounds=rounds, gng=gng, memory=spec,
                                 feature=feature, areas=min(50, max(5, *team)) if team else 5,
                                 keyframe_encoding=keyframe_encoding)
        self.config.validate()
        if robot_id not in self.config.team:
            raise NetError(f"--id {robot_id} is not in --team {','.join(map(str, team))}: give one of the team's ids")
        self.id = robot_id
        self.team = self.config.team
        self.others = tuple(r for r in self.team if r != robot_id)
        self.sources = self.config.sources
        self.order = {rid: k for k, rid in enumerate(self.team)}
        self.frames = frames                     # round -> 4800-d float32 (this robot's camera)
        self.key, self.team_id = key, wire.team_id(key)
        self.tls = tls
        self.out = Path(out)
        self.listen, self.connect = tuple(listen), tuple(connect)
        self.viewer = viewer                     # net --foxglove's listening endpoint (it hears the keyframes)
        self.lockstep, self.realtime_fps = lockstep, realtime_fps
        self.checkpoint_every, self.incarnation = checkpoint_every, 0
        self.trace_every, self.hold_at, self.say = trace_every, hold_at, say
        self.start_timeout = start_timeout
        self.settings = agreement(self.config, dataset, lockstep, loop)
        self.digests = {name: wire.setting_digest(v) for name, v in self.settings.items()}
        self.nonce = secrets.token_bytes(wire.NONCE_BYTES)
        self.run_id = wire.NO_RUN
        mem_rng, choice_rng = self.config.streams()[robot_id]
        self.robot = Robot(robot_id, self.sources, self.config.memory_spec, mem_rng, choice_rng,
                           strategy=self.config.make_strategy(), dim=self.config.dim,
                           encoding=self.config.keyframe_encoding)
        self.keyframe_shape = wire.keyframe_shape(self.config.dim)
        self.keyframe_dtype = WIRE_DTYPES[self.config.keyframe_encoding]
        self.receiver = wire.Receiver(key, self.run_id, self.team, self.sources, robot_id, self.team_id,
                                      shape=self.keyframe_shape, dtype=self.keyframe_dtype)
        self.seq = 0
        self.beat_seq = 0
        self.next_round = 0
        self.start_round = 0
        self.sent = {w: 0 for w in wire.KEY_WHATS}
        self.keyframe_bytes = 0                  # as the in-process bandwidth counts them (to_json)
        self.wire_bytes = 0
        self.wire_keyframe_bytes = 0             # keyframes' bytes as published (encode's, HMAC included)
        self.trace = {"round": [], "nodes": [], "not_own": []}
        self.latency_ns = []
        self.history = []                        # earlier incarnations' summaries (from the checkpoint)
        self.keyframes_sent = {}                 # round -> keyframes this incarnation sent in it
        self.received_from = {}                  # sender -> {round: keyframes accepted from it}
        self.membership = []                     # [event, teammate, our round]: "left" / "rejoined"
        self._inbox = queue.Queue(maxsize=wire.INBOX_LIMIT)   # filled by zenoh's threads, drained by the main loop
        self._lock = threading.Lock()            # counters the zenoh and heartbeat threads touch
        self._dropped = {"size": 0, "overflow": 0}
        self._early = []                         # messages of a run not yet known (a joiner's, before its welcome)
        self._pending = {}                       # (round, sender) -> [WireMessage]
        self._latest = {}                        # sender -> newest marker round heard
        self._counts = {}                        # (sender, round) -> keyframes its marker counts
        self._heard_at = {}                      # teammate -> time.monotonic() of its last message of this run
        self._gone_at = {}                       # teammate -> when its liveliness token went
        self._beat_round = {}                    # teammate -> the newest round its heartbeats gave
        self._holds_last = False                 # lockstep: holds every living teammate's last marker
        self._beat_lock = threading.Lock()       # a heartbeat's sequence number and put, from two threads
        self._nonces = {}                        # teammate -> its process nonce of this run
        self._barrier = set()
        self._last_count = 0                     # keyframes sent in the last round done (its marker's count)
        self._welcomed = {}                      # teammate nonce -> when a welcome was last sent to it
        self._refused = set()                    # nonces refused for their settings (said once)
        self._shown_rejected, self._shown_at = 0, -1.0
        self._stop = threading.Event()
        self.resumed_from = None
        self._sent_before = dict(self.sent)      # what earlier incarnations sent (from the checkpoint)
        self._checkpoint = None
        self._other_team = set()                 # teammates heard saying hello under another team key

    # ------------------------------------------------------------------ files

    @property
    def checkpoint_path(self) -> Path:
        return self.out / f"{self.robot.name}_checkpoint.json"

    @property
    def incarnation_path(self) -> Path:
        return self.out / f"{self.robot.name}_incarnation.json"

    def report_path(self, incarnation: int | None = None) -> Path:
        return self.out / f"{self.robot.name}.inc{self.incarnation if incarnation is None else incarnation}.json"

    def read_checkpoint(self) -> dict | None:
        """The checkpoint in ``--out`` (None when there is none); not yet loaded."""
        path = self.checkpoint_path
        try:
            ck = json.loads(path.read_text())
        except FileNotFoundError:
            return None
        except (ValueError, UnicodeDecodeError) as exc:
            raise NetError(f"{path} is not valid JSON ({exc}): the checkpoint is damaged; give the robot "
                           f"a new --out to start it afresh") from None
        if not isinstance(ck, dict) or "run" not in ck:
            raise NetError(f"{path} is not a checkpoint of this version: give the robot a new --out")
        return ck

    def load_checkpoint(self, ck: dict) -> None:
        path = self.checkpoint_path
        mem_path = self.out / ck["memory"]
        data = mem_path.read_bytes()
        if hashlib.sha256(data).hexdigest() != ck["memory_sha256"]:
            raise NetError(f"{mem_path} does not match its checkpoint's checksum: the checkpoint is damaged")
        if ck["config"] != self.config.to_dict():
            raise NetError(f"{path} is a checkpoint of another run (its team, period, seed or rounds differ)")
        self.robot.memory = load_memory(mem_path, dim=self.config.dim)
        self.robot.choice_rng.bit_generator.state = ck["choice_rng"]
        self.robot.received = ck["keyframes_received"]
        self.seq = ck["seq"]
        self.next_round = ck["round"]
        self.sent = {**self.sent, **ck["sent"]}
        self.keyframe_bytes = ck["keyframe_bytes"]
        self.wire_bytes = ck["wire_bytes"]
        self.wire_keyframe_bytes = ck.get("wire_keyframe_bytes", 0)
        self.trace = ck["trace"]
        self.history = ck.get("history", [])
        self.resumed_from = ck["round"]
        self.receiver.restore(ck.get("receiver", {}))
        self._sent_before = dict(self.sent)

    def write_checkpoint(self) -> None:
        name = f"{self.robot.name}_checkpoint_{self.next_round:07d}.npz"
        self.robot.memory.save(self.out / name, own=self.robot.own)
        old = None
        if self.checkpoint_path.exists():
            try:
                old = json.loads(self.checkpoint_path.read_text())["memory"]
            except (OSError, ValueError, KeyError):
                old = None
        with self._lock:
            sent, wire_bytes = dict(self.sent), self.wire_bytes
        write_json(self.checkpoint_path, {
            "run": self.run_id.hex(), "round": self.next_round, "incarnation": self.incarnation, "memory": name,
            "memory_sha256": hashlib.sha256((self.out / name).read_bytes()).hexdigest(),
            "choice_rng": self.robot.choice_rng.bit_generator.state, "seq": self.seq,
            "keyframes_received": self.robot.received, "sent": sent, "keyframe_bytes": self.keyframe_bytes,
            "wire_bytes": wire_bytes, "wire_keyframe_bytes": self.wire_keyframe_bytes, "trace": self.trace,
            "config": self.config.to_dict(), "receiver": self.receiver.state(),
            "history": self.history})
        if old and old != name and self.viewer is None:   # with a viewer: the launcher reads it, then removes it
            (self.out / old).unlink(missing_ok=True)
        self.write_report("running")

    def write_report(self, state: str) -> None:
        with self._lock:
            sent, wire_bytes = dict(self.sent), self.wire_bytes
            self._merge_dropped()
        write_json(self.report_path(), {
            "id": self.id, "name": self.robot.name, "incarnation": self.incarnation, "state": state,
            "run": self.run_id.hex(), "start_round": self.start_round, "resumed_from": self.resumed_from,
            "rounds_done": self.next_round,
            "sent": {k: v - self._sent_before.get(k, 0) for k, v in sent.items()},
            "sent_in_all": sent, "received": dict(self.receiver.accepted), "rejected": dict(self.receiver.rejected),
            "keyframes_received": self.robot.received, "keyframe_bytes": self.keyframe_bytes,
            "wire_bytes": wire_bytes, "wire_keyframe_bytes": self.wire_keyframe_bytes, "trace": self.trace,
            "membership": self.membership,
            "keyframes_sent_by_round": {str(r): n for r, n in sorted(self.keyframes_sent.items())},
            "keyframes_received_by_round": {str(s): {str(r): n for r, n in sorted(by.items())}
                                            for s, by in sorted(self.received_from.items())},
            "latency_ns": self.latency_ns, "lockstep": self.lockstep})

    def _merge_dropped(self) -> None:
        """Count what the zenoh threads dropped unread (call with the lock held)."""
        for reason, n in self._dropped.items():
            if n:
                self.receiver.rejected[reason] += n
                self._dropped[reason] = 0

    # ------------------------------------------------------------------ zenoh

    def _on_sample(self, sample) -> None:
        key = str(sample.key_expr)
        if wire.sender_of_key(key) == self.id:      # its own publications are not received
            return
        if len(sample.payload) > wire.MAX_MESSAGE_BYTES:      # refused unread, never copied
            with self._lock:
                self._dropped["size"] += 1
            return
        try:
            self._inbox.put_nowait(("msg", key, sample.payload.to_bytes(), time.time_ns()))
        except queue.Full:
            with self._lock:
                self._dropped["overflow"] += 1

    def _on_other_team(self, sample) -> None:
        """A hello under another team's key expression: a teammate with another team key."""
        parts = str(sample.key_expr).split("/")
        if len(parts) == 4 and parts[1] != self.team_id.hex():
            try:
                self._inbox.put_nowait(("other team", str(sample.key_expr), "", 0))
            except queue.Full:
                pass

    def _on_alive(self, sample) -> None:
        try:
            self._inbox.put_nowait(("alive", str(sample.key_expr), str(sample.kind), 0))
        except queue.Full:
            with self._lock:
                self._dropped["overflow"] += 1

    def _publish(self, what: str, msg: wire.WireMessage) -> None:
        data = wire.encode(msg, self.key)
        self._publishers[what].put(data)
        with self._lock:
            self.sent[what] += 1
            self.wire_bytes += len(data)
            if what == "keyframe":
                self.wire_keyframe_bytes += len(data)

    def _next_seq(self) -> int:
        self.seq += 1
        return self.seq

    def _heartbeats(self) -> None:
        """The heartbeat thread: an authenticated "alive, at round r" every HEARTBEAT_S."""
        while not self._stop.wait(HEARTBEAT_S):
            self._beat()

    def _beat(self) -> None:
        """One heartbeat: "at round r", the next round to do; once this robot has done its last
        round and holds every living teammate's last marker (lockstep), ``rounds + 1``."""
        with self._beat_lock:
            self.beat_seq += 1
            at = self.next_round + (1 if self._holds_last else 0)
            self._publish("heartbeat", wire.heartbeat(self.run_id, self.id, self.incarnation, self.beat_seq, at,
                                                      time.time_ns()))

    def alive(self, rid: int, now: float | None = None) -> bool:
        """Whether teammate ``rid`` is alive: a message of this run from it within the lease,
        and none of its liveliness tokens gone since."""
        heard = self._heard_at.get(rid)
        if heard is None:
            return False
        now = time.monotonic() if now is None else now
        return now - heard < MEMBER_LEASE_S and self._gone_at.get(rid, -1.0) < heard

    def alive_set(self) -> set:
        now = time.monotonic()
        return {r for r in self.others if self.alive(r, now)}

    def _handle(self, item) -> None:
        kind, key, payload, t_recv = item
        if kind == "other team":
            rid = wire.sender_of_key(key)
            if rid in self.order and rid != self.id:
                self._other_team.add(rid)
            return
        if kind == "alive":
            rid = wire.sender_of_key(key)
            if rid in self.order and rid != self.id and not payload.endswith("PUT"):
                self._gone_at[rid] = time.monotonic()    # a token went: a death noticed at once
            return                                       # a token that comes proves nothing
        try:
            msg = self.receiver.check(key, payload)
        except wire.Rejected as exc:
            if exc.reason == "run" and self.run_id == wire.NO_RUN and len(self._early) < EARLY_LIMIT:
                self._early.append(item)                 # looked at again once the run is known
            else:
                self.receiver.count(exc.reason)
            return
        if msg.kind == wire.HELLO:
            self._on_hello(msg)
            return
        self._heard_at[msg.sender] = time.monotonic()
        if msg.kind == wire.HEARTBEAT:
            self._beat_round[msg.sender] = max(self._beat_round.get(msg.sender, -1), msg.round)
        elif msg.kind == wire.KEYFRAME:
            self._pending.setdefault((msg.round, msg.sender), []).append(msg)
            by = self.received_from.setdefault(msg.sender, {})
            by[msg.round] = by.get(msg.round, 0) + 1
            if len(self.latency_ns) < LATENCY_SAMPLES:
                self.latency_ns.append(t_recv - msg.sent_ns)
        elif msg.kind == wire.MARKER:
            self._latest[msg.sender] = max(self._latest.get(msg.sender, -1), msg.round)
            self._counts[(msg.sender, msg.round)] = msg.count
            if len(self.latency_ns) < LATENCY_SAMPLES:
                self.latency_ns.append(t_recv - msg.sent_ns)

    def _drain(self, timeout: float | None = None) -> None:
        """Handle what has arrived; with ``timeout``, first wait that long for one item."""
        try:
            item = self._inbox.get(timeout=timeout) if timeout else self._inbox.get_nowait()
        except queue.Empty:
            item = None
        if item is not None:
            self._handle(item)
            while True:
                try:
                    self._handle(self._inbox.get_nowait())
                except queue.Empty:
                    break
        self._show_rejections()

    def _show_rejections(self, force: bool = False) -> None:
        """``robot <i> rejected REASON=N ...`` when the counts have changed (at most twice a second)."""
        with self._lock:
            self._merge_dropped()
        total = sum(self.receiver.rejected.values())
        now = time.monotonic()
        if total != self._shown_rejected and (force or now - self._shown_at > 0.5):
            self._shown_rejected, self._shown_at = total, now
            counts = " ".join(f"{k}={v}" for k, v in self.receiver.rejected.items() if v)
            self.say(f"robot {self.id} rejected {counts}")

    # ------------------------------------------------------------------ hellos

    def _hello_body(self, **kw) -> wire.Hello:
        heard = []
        for rid in self.others:
            if rid in self._nonces:
                heard.append((rid, self._nonces[rid]))
            else:
                heard += [(rid, n) for n in self._candidates.get(rid, ())]
        return wire.Hello(self.nonce, tuple(heard), run=self.run_id, round=self.next_round,
                          settings=tuple(self.digests.items()), **kw)

    def _send_hello(self, **kw) -> None:
        self._publish("hello", wire.hello(self.team_id, self.id, self.incarnation, self._next_seq(),
                                          self._hello_body(**kw)))

    def _differences(self, hello: wire.Hello) -> list:
        theirs = dict(hello.settings)
        return [name for name in self.digests if theirs.get(name) != self.digests[name]] + \
               [name for name in theirs if name not in self.digests]

    def _on_hello(self, msg: wire.WireMessage) -> None:
        hello, rid = msg.hello, msg.sender
        differ = self._differences(hello)
        if self._running:
            if hello.welcome or hello.nonce == self._nonces.get(rid):
                return             # a welcome (to whichever robot joins), or its last hellos of the start
            if not hello.join:
                self.receiver.count("run")                  # a hello of no process of this run
                self.receiver.accepted["hello"] -= 1
            elif differ and hello.nonce not in self._refused:
                self._refused.add(hello.nonce)
                self.say(f"robot {self.id} refuses robot {rid}: its settings differ from this robot's "
                         f"({', '.join(differ)})")
            self._welcome(rid, hello)          # a robot started anew learns that the team runs (and with what)
            return
        fresh = hello.echoes(self.id, self.nonce)  # made after this process started: no replay
        if differ and fresh:
            self._mismatch.setdefault(rid, differ)
        if hello.welcome:
            if fresh and not differ and hello.run != wire.NO_RUN:
                self._welcomes[rid] = hello
            return
        cands = self._candidates.setdefault(rid, [])
        if hello.nonce in cands:
            cands.remove(hello.nonce)
        cands.append(hello.nonce)
        del cands[:-CANDIDATES]
        if fresh and not differ:
            self._nonces.setdefault(rid, hello.nonce)    # pinned: this process's genuine teammate
            if hello.nonce == self._nonces[rid]:
                self._ready[rid] = hello.ready and hello.run
            self._heard_at[rid] = time.monotonic()

    def _welcome(self, rid: int, hello: wire.Hello) -> None:
        """Answer a hello of a process that is not part of this run yet (a restarted robot's
        join, or a robot started anew): the run nonce and the team's round, echoing its nonce."""
        now = time.monotonic()
        if now - self._welcomed.get(hello.nonce, -1.0) < HELLO_EVERY:
            return
        self._welcomed[hello.nonce] = now
        body = wire.Hello(self.nonce, ((rid, hello.nonce),), ready=True, welcome=True, run=self.run_id,
                          round=self.next_round, settings=tuple(self.digests.items()))
        self._publish("hello", wire.hello(self.team_id, self.id, self.incarnation, self._next_seq(), body))

    def _refuse(self) -> None:
        """Settings that differ (said by a hello that echoes this process's nonce): go on
        saying hello a little, so that the other side hears this one echo its own, then one
        line naming them."""
        rid, differ = sorted(self._mismatch.items())[0]
        end = time.monotonic() + REFUSE_LINGER
        while time.monotonic() < end:
            self._send_hello(join=self._resumable)
            self._drain(timeout=HELLO_EVERY)
        raise NetError(f"robot {self.id} refuses robot {rid}: their settings differ ({', '.join(differ)}): start "
                       f"every robot of the team with the same {', '.join(_option(n) for n in differ)}")

    def _start(self, checkpoint: dict | None) -> str:
        """Hellos until the run is agreed (see the module docstring): "new" for a start at
        round 0, "resume" to rejoin a running team from ``checkpoint``."""
        self._resumable = checkpoint is not None
        if not self.others and checkpoint is not None:      # a team of one: its run is its checkpoint's
            self.run_id = self.receiver.run_id = bytes.fromhex(checkpoint["run"])
            return "resume"
        deadline = time.monotonic() + self.start_timeout
        last = -1.0
        others = set(self.others)
        while True:
            if self._mismatch:
                self._refuse()
            confirmed = others <= set(self._nonces)
            if confirmed and self.run_id == wire.NO_RUN:
                self.run_id = wire.run_nonce({**{r: self._nonces[r] for r in others}, self.id: self.nonce})
                self.receiver.run_id = self.run_id
                last = -1.0                                  # say ready at once
            if self._welcomes:
                rid, hello = sorted(self._welcomes.items())[0]
                if checkpoint is None:
                    raise NetError(f"robot {self.id}: the team is already running (robot {rid} is at round "
                                   f"{hello.round}) and --out {self.out} holds no checkpoint of robot {self.id}: "
                                   f"give it the --out it ran with to resume it")
                if checkpoint["run"] != hello.run.hex():
                    raise NetError(f"robot {self.id}: the checkpoint in --out {self.out} is of another run than "
                                   f"the team's (robot {rid} is at round {hello.round} of a run started since): "
                                   f"it cannot rejoin; start the whole team again, or wait for it to finish")
                self.run_id = hello.run
                self.receiver.run_id = self.run_id
                return "resume"
            ready_all = confirmed and all(self._ready.get(r) == self.run_id for r in others)
            now = time.monotonic()
            if ready_all or now - last > HELLO_EVERY:        # at most 20 a second
                self._send_hello(ready=confirmed, join=self._resumable)
                last = now
            if ready_all:
                return "new"
            if now > deadline:
                raise NetError(self._start_timeout_message(others))
            self._drain(timeout=HELLO_EVERY)

    def _start_timeout_message(self, others: set) -> str:
        missing = sorted(r for r in others if self._ready.get(r) != self.run_id or self.run_id == wire.NO_RUN)
        hints = []
        other = sorted(set(missing) & self._other_team)
        if other:
            hints.append(f"robots {','.join(map(str, other))} say hello under another team key: give every robot "
                         f"the same team key (--key-file, or team.key in --tls-dir)")
        if self.receiver.rejected["auth"]:
            hints.append(f"{self.receiver.rejected['auth']} message(s) failed the team key check: do all robots use "
                         f"the same team key (--key-file, or team.key in --tls-dir)?")
        if self.receiver.rejected["version"]:
            hints.append("some messages are of another format version: run the same version of robot-team on "
                         "every robot")
        if self._early:
            hints.append(f"{len(self._early)} message(s) of another run (not signed for this run's nonce: replays, or "
                         f"robots of an earlier start still running) were ignored.")
        early_from = {wire.sender_of_key(item[1]) for item in self._early}
        silent = [r for r in missing if r not in self._candidates and r not in self._other_team and r not in early_from]
        if silent and self.tls is not None:
            hints.append(f"nothing at all came from robots {','.join(map(str, silent))}: are they started, with "
                         f"certificates of this team's CA and its team key (the same --tls-dir), and tls/ endpoints "
                         f"that reach each other?")
        elif silent:
            hints.append(f"nothing at all came from robots {','.join(map(str, silent))}: are they started, with "
                         f"the same team key (--key-file), endpoints that reach each other (--listen, --connect), "
                         f"all --insecure or all with --tls-dir?")
        return (f"robot {self.id}: teammates {','.join(map(str, missing))} did not answer within "
                f"{self.start_timeout:g} s (--start-timeout); " + " ".join(hints or [
                    "start every robot of --team, with endpoints that reach each other (--listen, --connect)"]))

    # ------------------------------------------------------------------ the run

    def run(self) -> None:
        import zenoh
        self.out.mkdir(parents=True, exist_ok=True)
        checkpoint = self.read_checkpoint()
        self._candidates, self._ready, self._welcomes = {}, {}, {}
        self._mismatch, self._running = {}, False
        connect = self.connect + ((self.viewer,) if self.viewer else ())
        session = open_session(zenoh_config(self.listen, connect, self.tls, self.team, self.team_id,
                                            viewer=self.viewer is not None), f"robot {self.id}")
        beat = threading.Thread(target=self._heartbeats, daemon=True)
        try:
            prefix = f"{wire.KEY_PREFIX}/{self.team_id.hex()}"
            subscriber = session.declare_subscriber(f"{prefix}/*/*", self._on_sample)
            # hellos of other teams: only to say so when a teammate has another team key (with TLS,
            # access control keeps this subscription to this robot itself)
            others_sub = session.declare_subscriber(f"{wire.KEY_PREFIX}/*/hello/*", self._on_other_team)
            alive_sub = session.liveliness().declare_subscriber(f"{prefix}/alive/*", self._on_alive, history=True)
            token = session.liveliness().declare_token(wire.alive_key(self.team_id, self.id))
            self._publishers = {w: session.declare_publisher(wire.key_expr(self.team_id, w, self.id),
                                                             reliability=zenoh.Reliability.RELIABLE,
                                                             congestion_control=zenoh.CongestionControl.BLOCK)
                                for w in wire.KEY_WHATS}
            how = self._start(checkpoint)
            if how == "resume":
                self.load_checkpoint(checkpoint)
                self.incarnation = self._next_incarnation(checkpoint)
            else:                                  # a new run: reports of an earlier one in --out go
                for old in self.out.glob(f"{self.robot.name}.inc*.json"):
                    old.unlink()
            self._mark_incarnation()
            self._running = True
            self._replay_early()
            beat.start()
            if how == "new":
                self._barrier = set(self.others)
                for r in self.others:
                    self._heard_at.setdefault(r, time.monotonic())
                self.write_checkpoint()            # round 0: a restart before the first checkpoint starts here
            else:
                self._rejoin()
                self.write_report("running")
            self._loop()
            self._linger()
            self._show_rejections(force=True)
            self.save_memory()
            self._stop.set()
            beat.join()
            self.write_report("done")
            token.undeclare()
            others_sub.undeclare()
            subscriber.undeclare()
            alive_sub.undeclare()
        finally:
            self._stop.set()
            session.close()

    def _next_incarnation(self, checkpoint: dict) -> int:
        """One past the last incarnation of this run started from this ``--out``."""
        last = int(checkpoint.get("incarnation", 0))
        try:
            mark = json.loads(self.incarnation_path.read_text())
            if mark.get("run") == self.run_id.hex():
                last = max(last, int(mark["incarnation"]))
        except (OSError, ValueError, KeyError, TypeError):
            pass
        return last + 1

    def _mark_incarnation(self) -> None:
        write_json(self.incarnation_path, {"run": self.run_id.hex(), "incarnation": self.incarnation})

    def _replay_early(self) -> None:
        early, self._early = self._early, []
        for item in early:
            self._handle(item)

    def _rejoin(self) -> None:
        """A restarted robot joins at the team's current round: one past the newest marker heard
        from each teammate alive (waiting up to a lease for them), or its checkpoint's round."""
        deadline = time.monotonic() + (0.0 if not self.others else MEMBER_LEASE_S)
        while time.monotonic() < deadline:
            self._drain(timeout=0.05)
            alive = self.alive_set()
            if alive and alive <= set(self._latest):
                break
        alive = self.alive_set()
        heard = [self._latest[r] for r in alive if r in self._latest]
        if heard:
            self.next_round = max(self.next_round, max(heard) + 1)
        self.start_round = self.next_round
        self.receiver.min_round = self.next_round - 1     # older keyframes are replays to this incarnation
        self._pending = {k: v for k, v in self._pending.items() if k[0] >= self.next_round - 1}
        self._barrier = set(alive)
        self.say(f"robot {self.id} incarnation {self.incarnation} resumed from its checkpoint of round "
                 f"{self.resumed_from}, joining at round {self.next_round}")

    def _update_barrier(self, t: int) -> None:
        """Teammates that stopped being alive leave the barrier; those alive again whose
        markers have caught up with round ``t - 1`` come back into it. Both are recorded."""
        now = time.monotonic()
        last = self.config.rounds - 1
        for rid in sorted(self._barrier):
            if not self.alive(rid, now):
                self._barrier.discard(rid)
                if self._latest.get(rid, -1) >= last:
                    continue                   # it has done its last round and gone: no fault
                self.membership.append(["left", rid, t])
                self.say(f"robot {self.id} sees robot {rid} leave at round {t}")
        for rid in self.others:
            if rid not in self._barrier and self.alive(rid, now) and self._latest.get(rid, -1) >= t - 1:
                self._barrier.add(rid)
                self.membership.append(["rejoined", rid, t])
                self.say(f"robot {self.id} sees robot {rid} rejoin at round {t}")

    def _ready_for(self, t: int) -> bool:
        """Lockstep: has every teammate in the barrier published round t - 1 and its keyframes?"""
        self._update_barrier(t)
        for rid in self._barrier:
            if self._latest.get(rid, -1) < t - 1:
                return False
            want = self._counts.get((rid, t - 1))
            if want is not None and len(self._pending.get((t - 1, rid), ())) < want:
                return False
        return True

    def _wait_barrier(self, t: int) -> None:
        start = resent = time.monotonic()
        self._drain()
        while not self._ready_for(t):
            now = time.monotonic()
            if now - resent > RESEND_AFTER:     # a marker lost in a reconnection must not stall two robots
                self._publish("marker", wire.marker(self.run_id, self.id, self.incarnation, self._next_seq(), t - 1,
                                                    self._last_count, time.time_ns()))
                resent = now
            if now - start > STALL_TIMEOUT:
                raise RuntimeError(f"robot {self.id} waited {STALL_TIMEOUT:.0f} s at round {t} for robots "
                                   f"{sorted(self._barrier)} (alive {sorted(self.alive_set())}, markers {self._latest})")
            self._drain(timeout=0.05)

    def _take_inbox(self, t: int) -> list:
        """The keyframes to learn in round t, in the in-process bus's order."""
        if self.lockstep:
            keys = sorted(k for k in self._pending if k[0] <= t - 1)
        else:
            keys = sorted(self._pending)
        keys.sort(key=lambda k: (k[0], self.order[k[1]]))
        inbox = []
        for k in keys:
            for msg in sorted(self._pending.pop(k), key=lambda m: (m.incarnation, m.seq)):
                inbox.append(KeyframeMessage(source_name(msg.sender), msg.round, msg.pixels, msg.provenance,
                                             msg.sources, encoding=self.config.keyframe_encoding))
        return inbox

    def _loop(self) -> None:
        rounds, period = self.config.rounds, self.config.period
        t0 = time.monotonic()
        first = self.next_round
        for t in range(first, rounds):
            if self.hold_at is not None and t >= self.hold_at:
                self._hold(t)
            if self.lockstep and t > first:
                self._wait_barrier(t)
            else:
                self._drain()
                self._update_barrier(t)
            self.robot.inbox = self._take_inbox(t)
            self.robot.learn(self.frames(t))
            count = 0
            if (t + 1) % period == 0:
                alive = self.alive_set()
                teammates = tuple(source_name(r) for r in self.team if r in alive)
                for msg in self.robot.send_keyframes(t, teammates):
                    self._publish("keyframe", wire.keyframe(self.run_id, self.id, self.incarnation, self._next_seq(),
                                                            t, self.sources, msg.provenance, msg.image,
                                                            time.time_ns(), shape=self.keyframe_shape,
                                                            dtype=self.keyframe_dtype))
                    self.keyframe_bytes += msg.encoded_size()
                    count += 1
            if count:
                self.keyframes_sent[t] = count
            self._publish("marker", wire.marker(self.run_id, self.id, self.incarnation, self._next_seq(), t, count,
                                                time.time_ns()))
            self._last_count = count
            self.next_round = t + 1
            if self.next_round % self.trace_every == 0 or self.next_round == rounds:
                x, z = self.robot.share()
                self.trace["round"].append(self.next_round)
                self.trace["nodes"].append(z)
                self.trace["not_own"].append(x)
            if self.next_round % self.checkpoint_every == 0:
                self.write_checkpoint()
            self.say(f"robot {self.id} round {self.next_round}")
            if self.realtime_fps:
                lag = t0 + (t + 1 - first) / self.realtime_fps - time.monotonic()
                if lag > 0:
                    time.sleep(lag)

    def _hold(self, t: int) -> None:
        if self.lockstep:   # what it sent in round t - 1 has arrived once each teammate has learned round t
            start = time.monotonic()
            while (any(self._latest.get(r, -1) < t for r in self._barrier if self.alive(r))
                   and time.monotonic() - start < STALL_TIMEOUT):
                self._drain(timeout=0.05)
        self.write_report("running")     # what it received up to its death, for the run's counts
        self.say(f"robot {self.id} holding at round {t}")
        sys.stdout.flush()
        sys.stdin.readline()        # net kills it here; if net is gone, stdin closes and it goes on
        self.hold_at = None

    def _linger(self) -> None:
        """Lockstep: stay until every teammate in the barrier has done its last round (or gone),
        so that none waits for a marker of a robot that has left; then say so (a heartbeat of
        round ``rounds + 1``) and stay until every living teammate in the barrier has said so
        too, at most :data:`CONFIRM_WAIT` s: a robot that left at once could take its last
        marker with it (its liveliness token's going can overtake the marker, and a teammate
        that sees it gone stops waiting for it)."""
        if not self.lockstep:
            return
        last = self.config.rounds - 1
        start = time.monotonic()
        self._drain()
        while any(self._latest.get(r, -1) < last for r in self._barrier if self.alive(r)):
            if time.monotonic() - start > STALL_TIMEOUT:
                break
            self._drain(timeout=0.05)
        self._holds_last = True
        self._beat()
        start = time.monotonic()
        while any(self._beat_round.get(r, -1) <= self.config.rounds for r in self._barrier if self.alive(r)):
            if time.monotonic() - start > CONFIRM_WAIT:
                break
            self._drain(timeout=0.05)

    def save_memory(self) -> None:
        self.robot.memory.save(self.out / f"{self.robot.name}_memory.npz", own=self.robot.own)


_OPTIONS = {"team": "--team", "rounds": "--rounds", "period": "--period", "seed": "--seed", "dataset": "--dataset",
            "loop": "--loop", "strategy": "--strategy", "gng": "memory settings", "frame_skip": "--frame-skip",
            "lockstep": "--lockstep", "comms": "--comms", "memory": "--memory", "feature": "--feature"}


def _option(name: str) -> str:
    return _OPTIONS.get(name, name)


def dataset_frames(dataset, camera: int, rounds: int, loop: bool, feature: str = "pixels"):
    """round -> this robot's frame from the dataset (``camera``: which recorded robot's), as
    the vector of ``feature`` (from the cache beside the dataset)."""
    from team.sources import DatasetSource
    source = DatasetSource(dataset, [camera], rounds, loop=loop, feature=feature)
    return lambda t: source(t)[camera], float(source.fps)


class _LiveFrames:
    """round -> this robot's frame from its own run of the campus simulation (the same
    frames as a dataset recorded with the run's seed). Forward only: a robot resumed at a
    later round drives through the rounds it missed first (it was dead, not elsewhere)."""

    def __init__(self, source, camera: int):
        self.source, self.camera = source, camera

    def __call__(self, t: int):
        while self.source._next < t:
            self.source(self.source._next)
        return self.source(t)[self.camera]


def live_frames(camera: int, seed: int, rounds: int, size: str, gl: str, feature: str = "pixels"):
    from sim.config import CameraConfig, parse_size
    from sim.gl import setup_gl
    from team.sources import LiveSource
    w, h = parse_size(size)
    config = CameraConfig(width=w, height=h, gl=gl)
    config.validate()
    setup_gl(gl)
    source = LiveSource([camera], seed, rounds, config, feature=feature)
    return _LiveFrames(source, camera), float(source.fps)


def summarise_latency(latency_ns) -> dict:
    if not latency_ns:
        return {"samples": 0}
    a = np.asarray(latency_ns, dtype=np.float64) / 1e6
    return {"samples": int(a.size), "p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99))}
