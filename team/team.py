"""Robots and the team: Algorithm 2 of the paper in synchronous rounds.

Each round, in this order (DESIGN.md, "The team"):

1. every sighted robot captures its frame for the round;
2. every robot accepts the keyframes broadcast to it in the previous round;
3. it feeds its own frame, then the accepted keyframes, to its memory (each one GNG
   input; a keyframe carries its cluster's provenance, so provenance passes on);
4. every ``period`` rounds, every robot picks one of its clusters at random and
   broadcasts that cluster's keyframe, with its provenance, to every other robot.

A blind robot has no camera: it does steps 2-4 only.

Randomness: child 1 of the run seed is the team's (child 0 is the simulation's); within
it each robot has a stream keyed by its id, split into its memory's start nodes and its
choice of cluster, so adding a robot changes no other robot's randomness.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from memory import GNGParams, GrowingNeuralGas
from team.messages import KeyframeBus, KeyframeMessage

NOISE = "noise"
BLIND_ID = 6          # the blind robot's id: the campus has robots 1-5
FRAME_DIM = 60 * 80


def source_name(robot_id: int) -> str:
    return f"robot{robot_id}"


@dataclass(frozen=True)
class TeamConfig:
    team: tuple                  # sighted robot ids, e.g. (1, 2, 3)
    period: int = 15             # rounds between broadcasts (the paper's sharing frequency)
    blind: bool = False          # add a blind robot
    seed: int = 0
    rounds: int = 2500
    trace_every: int = 10        # rounds between samples of node count and share %
    gng: dict = field(default_factory=lambda: GNGParams().to_dict())

    def validate(self) -> None:
        if not self.team:
            raise ValueError("the team is empty: pass e.g. --team 1,2,3")
        if len(set(self.team)) != len(self.team):
            raise ValueError(f"a robot is listed twice in --team {','.join(map(str, self.team))}")
        if self.period <= 0:
            raise ValueError(f"--period must be a positive number of rounds, got {self.period}")
        if self.rounds <= 0:
            raise ValueError(f"--rounds must be positive, got {self.rounds}")
        if self.trace_every <= 0:
            raise ValueError(f"trace_every must be positive, got {self.trace_every}")

    @property
    def sources(self) -> tuple:
        return tuple(source_name(r) for r in self.team) + (NOISE,)

    @property
    def members(self) -> tuple:
        return tuple(self.team) + ((BLIND_ID,) if self.blind else ())

    def to_dict(self) -> dict:
        d = asdict(self)
        d["team"] = list(self.team)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TeamConfig":
        d = dict(d)
        d["team"] = tuple(d["team"])
        return cls(**d)

    def streams(self) -> dict:
        """Per robot id: (memory generator, cluster-choice generator)."""
        team_seq = np.random.SeedSequence(self.seed).spawn(2)[1]
        out = {}
        for rid in self.members:
            seq = np.random.SeedSequence(team_seq.entropy, spawn_key=team_seq.spawn_key + (rid,))
            mem, choice = seq.spawn(2)
            out[rid] = (np.random.default_rng(mem), np.random.default_rng(choice))
        return out


class Robot:
    """A camera stream (or none: blind), a GNG memory and an inbox."""

    def __init__(self, robot_id: int, sources, params: GNGParams, memory_rng, choice_rng, blind: bool = False):
        self.id = robot_id
        self.name = source_name(robot_id)
        self.blind = blind
        self.own = "" if blind else self.name
        self.sources = tuple(sources)
        self.memory = GrowingNeuralGas(dim=FRAME_DIM, sources=list(self.sources), params=params,
                                       random_state=memory_rng)
        self.choice_rng = choice_rng
        self.inbox = []
        self.received = 0
        self.instrument = False
        # With instrument on: how the foreign part of the memory moves, input by input.
        self.stats = {"own_inputs": 0, "foreign_won_back": 0, "keyframe_inputs": 0, "own_taken_over": 0,
                      "foreign_overwritten": 0, "foreign_won_back_by_echo": 0, "foreign_net_structural": 0}
        self._own_q = None
        if not blind:
            self._own_q = np.zeros(len(self.sources))
            self._own_q[self.sources.index(self.name)] = 1.0

    def learn(self, frame) -> None:
        """Step 3 of Algorithm 2: own frame first, then the accepted keyframes."""
        if frame is not None:
            self._fit(frame, self.name, "own")  # all mass on the own source
        for msg in self.inbox:
            if msg.sources != self.sources:
                raise ValueError(f"{self.name} got a keyframe over sources {msg.sources}, expected {self.sources}")
            self._fit(msg.vector(), msg.provenance_vector(), "keyframe")
        self.received += len(self.inbox)
        self.inbox = []

    def _fit(self, x, q, kind: str) -> None:
        if not self.instrument:
            self.memory.partial_fit(x, provenance=q)
            return
        # What the input does to its winner: the winner's provenance moves by eps_b towards
        # q (the GNG's rule), so its dominant source before and after says whether an own
        # node was taken over by a keyframe, or a foreign node won back by an own frame.
        mem = self.memory
        _, p_old = mem.winner(x)
        p_old = p_old.astype(np.float64)
        skipped = mem.n_skipped_
        foreign_before = self.share()[0]
        mem.partial_fit(x, provenance=q)
        s = self.stats
        s[f"{kind}_inputs"] += 1
        if mem.n_skipped_ != skipped or self.blind:
            return
        delta = self.share()[0] - foreign_before
        own = self.sources.index(self.name)
        q = self._own_q if isinstance(q, str) else np.asarray(q, dtype=np.float64)
        p_new = p_old + mem.params.eps_b * (q - p_old)
        was_own, is_own = int(np.argmax(p_old)) == own, int(np.argmax(p_new)) == own
        by_winner = int(was_own and not is_own) - int((not was_own) and is_own)
        if kind == "keyframe":
            s["own_taken_over"] += was_own and not is_own
            s["foreign_overwritten"] += not was_own
            # An echo: a teammate relays what it learned from this robot, provenance and
            # all, and the keyframe turns a foreign node back into an own one.
            s["foreign_won_back_by_echo"] += (not was_own) and is_own
        else:
            s["foreign_won_back"] += (not was_own) and is_own
        # The rest of the change in foreign nodes is structural: nodes inserted between
        # foreign parents are born foreign, isolated nodes die (Algorithm 1).
        s["foreign_net_structural"] += delta - by_winner

    def broadcast(self, round_: int) -> KeyframeMessage:
        """Step 4: the keyframe of a randomly chosen cluster, with its provenance."""
        clusters = self.memory.clusters()
        c = int(self.choice_rng.integers(len(clusters)))
        keyframe, provenance = self.memory.keyframe(c)
        return KeyframeMessage.make(self.name, round_, keyframe, provenance, self.sources)

    def share(self) -> tuple[int, int]:
        """(x, z): nodes not originating from the own camera, all nodes."""
        dominant = self.memory.dominant_source()
        z = len(dominant)
        if self.blind:
            return z, z
        own = self.sources.index(self.name)
        return int(np.sum(dominant != own)), z


def share_percent(robots) -> float:
    """The paper's share %: 100/n * sum x(i)/z(i) over the n sighted robots."""
    sighted = [r for r in robots if not r.blind]
    return float(100.0 * np.mean([x / z for x, z in (r.share() for r in sighted)]))


class Team:
    """Robots, an in-process keyframe bus and a round clock."""

    def __init__(self, config: TeamConfig, instrument: bool = False, log_messages: bool = False):
        """``instrument`` counts, input by input, foreign nodes gained from keyframes and
        lost to own frames; ``log_messages`` keeps every broadcast. Neither changes learning."""
        config.validate()
        self.config = config
        params = GNGParams.from_dict(config.gng)
        streams = config.streams()
        self.robots = [Robot(rid, config.sources, params, *streams[rid], blind=(rid == BLIND_ID and config.blind))
                       for rid in config.members]
        for robot in self.robots:
            robot.instrument = instrument
        self.bus = KeyframeBus([r.name for r in self.robots])
        self.messages = [] if log_messages else None
        self.round = 0
        self.trace = {"round": [], "team_share_percent": [],
                      "robots": {r.name: {"nodes": [], "share_percent": []} for r in self.robots}}

    def step(self, frames: dict) -> None:
        """One round. ``frames`` maps sighted robot id -> 4800-d float32 frame."""
        t = self.round
        inboxes = self.bus.deliver()                       # step 2: last round's keyframes
        for robot in self.robots:
            robot.inbox = inboxes.get(robot.name, [])
            robot.learn(None if robot.blind else frames[robot.id])  # steps 1 and 3
        if (t + 1) % self.config.period == 0:              # step 4
            for robot in self.robots:
                msg = robot.broadcast(t)
                self.bus.broadcast(msg)
                if self.messages is not None:
                    self.messages.append(msg)
        self.round += 1
        if self.round % self.config.trace_every == 0 or self.round == self.config.rounds:
            self._sample()

    def _sample(self) -> None:
        self.trace["round"].append(self.round)
        self.trace["team_share_percent"].append(share_percent(self.robots))
        for robot in self.robots:
            x, z = robot.share()
            self.trace["robots"][robot.name]["nodes"].append(z)
            self.trace["robots"][robot.name]["share_percent"].append(100.0 * x / z)

    def late_mean(self, values, fraction: float = 0.2) -> float:
        """Mean of a traced series over the last ``fraction`` of the rounds."""
        rounds = np.asarray(self.trace["round"])
        values = np.asarray(values, dtype=float)
        keep = rounds > self.config.rounds * (1.0 - fraction)
        return float(values[keep].mean()) if keep.any() else float(values[-1])

    def run(self, source, progress: bool = True, desc: str = "rounds") -> "Team":
        """Run ``config.rounds`` rounds, taking frames from ``source(round)``."""
        from tqdm import tqdm

        for _ in tqdm(range(self.config.rounds), desc=desc, unit="round", disable=not progress,
                      dynamic_ncols=True, leave=False, mininterval=0.5):
            self.step(source(self.round))
        return self
