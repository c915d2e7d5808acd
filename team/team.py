"""Robots and the team: Algorithm 2 of the paper in synchronous rounds.

Each round, in this order (DESIGN.md, "The team"):

1. every sighted robot captures its frame for the round;
2. every robot accepts the keyframes sent to it in the previous round;
3. it feeds its own frame, then the accepted keyframes, to its memory (each one GNG
   input; a keyframe carries its cluster's provenance, so provenance passes on);
4. every ``period`` rounds, every robot's sharing strategy (:mod:`team.strategies`,
   ``TeamConfig.strategy``) chooses which of its clusters' keyframes it sends, each with
   its provenance, and to which teammates. The paper's, ``random`` (the default), picks
   one cluster at random and broadcasts its keyframe to every other robot. A broadcast
   is delivered to every robot but its sender, an addressed keyframe to its recipients
   only, each inbox in the order sent. With ``targeted``, every ``digest_every`` rounds
   each robot also broadcasts a digest of its memory (after its keyframes); digests are
   delivered the next round too, to the strategies, before they choose.

With a link model (``TeamConfig.comms``, ``--comms SPEC``: :mod:`team.links`) the bus
decides, per message and recipient, whether and when it arrives (range, walls, loss,
bursts, latency, bandwidth), and a robot may forward what it received the same round
(``relay=H``, after step 4). Without one, the bus is the paper's: all-to-all, next round,
lossless. Either way every delivery's fate is recorded (``bus.fate_log()``).

A blind robot has no camera: it does steps 2-4 only. Addressed keyframes go to the
teammates alive in the round; what is sent to a robot that is dead (or not yet joined)
in the next round is lost, as its copy of a broadcast is.

Observers (:class:`TeamObserver`) see each memory input, each keyframe message and digest
sent, and the end of each round; they measure, they never change learning. A team
without observers pays nothing for them.

Randomness: child 1 of the run seed is the team's (child 0 is the simulation's, child 3
the link model's); within
it each robot has a stream keyed by its id, split into its memory's start nodes and its
choice of cluster (the only stream a strategy draws from), so adding a robot changes no
other robot's randomness.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from common import seeds
from common.errors import InputError, SchemaError
from common.schema import describe, is_int, non_default, require_bool, require_int, require_keys, require_list, \
    require_object
from common.frames import FRAME_DIM
from memory import (DEFAULT_SPEC, MODEL_PARAMS, NOISE_SOURCE, GNGParams, MemorySpec, MemorySpecError, QueryVectors,
                    check_budget, make_memory, parse_memory_spec, with_budget)
from sim.areas import DEFAULT_AREAS, MAX_AREAS
from sim.dataset import Dataset
from sim.features import DEFAULT_FEATURE, FEATURES, get_feature
from team.answers import DEFAULT_ANSWER, AnswerRule, choose, parse_answer
from team.links import LinkedBus, parse_comms
from team.messages import (DEFAULT_ENCODING, DEFAULT_STRATEGY, KEYFRAME_ENCODINGS, KeyframeBus, KeyframeMessage,
                           MemoryDigest)
from team.sources import DatasetSource
from team.strategies import DIGEST_EVERY, STRATEGIES, SharingStrategy, make_strategy

BLIND_ID = 6          # the blind robot's id on the five-area campus (robots 1-5); on N areas, N + 1


class TeamConfigError(InputError):
    """A team configuration value is out of range; the message names the option."""


def source_name(robot_id: int) -> str:
    return f"robot{robot_id}"


def team_memory(text: str | None = None, frame_skip: bool = False, max_nodes: int | None = None,
                option: str = "--memory") -> tuple:
    """The ``gng`` and ``memory`` settings of a :class:`TeamConfig` from the command line's
    ``--memory SPEC``, ``--frame-skip`` and ``--max-nodes N``: ``(GNGParams, None)`` for
    the paper's GNG (with its parameters as the spec gives them), ``(GNGParams(), spec)``
    for another model. ``--frame-skip`` is the GNG's (and GNG-U's) frame skipping;
    ``--max-nodes N`` the budget of any model with one (:func:`memory.with_budget`)."""
    spec = parse_memory_spec(text, option) if text else DEFAULT_SPEC
    spec = with_budget(spec, max_nodes)
    if frame_skip:
        if not isinstance(spec.params, GNGParams):
            raise MemorySpecError(f"--frame-skip is the GNG's frame skipping: {spec.model} has none "
                                  f"(models with it: gng, gng-u)")
        spec = MemorySpec(spec.model, dataclasses.replace(spec.params, skip_same_winner=True))
    if spec.model == "gng":
        return spec.params, None
    return GNGParams(), spec


@dataclass(frozen=True)
class TeamConfig:
    """What a team run learns with: Algorithm 2's settings and the memories' parameters.

    The memories: ``gng`` holds the paper's GNG's parameters, the default model; ``memory``
    another model (a :class:`memory.MemorySpec` of gng-u, frames, kcenter or split; a gng
    spec given there is moved into ``gng``), None for the GNG. ``feature`` is what each
    memory learns from a frame (:mod:`sim.features`; ``pixels``, the paper's, by default).
    ``to_dict`` writes ``memory`` (in place of ``gng``) and ``feature`` only when they are
    not the defaults, so that a default run's config is what it always was."""

    team: tuple                  # sighted robot ids, e.g. (1, 2, 3)
    period: int = 15             # rounds between broadcasts (the paper's sharing frequency)
    blind: bool = False          # add a blind robot
    seed: int = 0
    rounds: int = 2500
    gng: GNGParams = field(default_factory=GNGParams)
    events: tuple = ()           # (round, robot id, "kill" | "join"), in round order
    strategy: str = DEFAULT_STRATEGY  # which keyframes to send, to whom (team.strategies)
    digest_every: int = DIGEST_EVERY  # rounds between digests (only the "targeted" strategy sends them)
    comms: str = ""              # the link model's SPEC (team.links); "": all-to-all, instant, lossless
    areas: int = DEFAULT_AREAS   # the campus's areas (robots 1..areas); the blind robot is areas + 1
    memory: MemorySpec | None = None  # another memory model than the GNG (memory.registry); None: the GNG
    feature: str = DEFAULT_FEATURE    # what a memory learns from a frame (sim.features)
    answer: str = DEFAULT_ANSWER      # the team's answer rule (team.answers): nearest, vote:K, expert
    keyframe_encoding: str = DEFAULT_ENCODING  # how keyframes travel (team.messages.KEYFRAME_ENCODINGS)

    def __post_init__(self) -> None:
        if isinstance(self.memory, MemorySpec) and self.memory.model == "gng":  # the GNG's parameters live in gng
            object.__setattr__(self, "gng", self.memory.params)
            object.__setattr__(self, "memory", None)

    @property
    def memory_spec(self) -> MemorySpec:
        """The memories' model and parameters (the GNG's, with ``gng``, by default)."""
        return MemorySpec("gng", self.gng) if self.memory is None else self.memory

    @property
    def dim(self) -> int:
        """The length of the vectors the memories learn: the feature's."""
        return get_feature(self.feature).dim

    @property
    def blind_id(self) -> int:
        """The blind robot's id: one past the campus's robots (6 on the five-area campus)."""
        return self.areas + 1

    def validate(self) -> None:
        if not self.team:
            raise TeamConfigError("the team is empty: pass e.g. --team 1,2,3")
        if not is_int(self.areas) or not 1 <= self.areas <= MAX_AREAS:
            raise TeamConfigError(f"a campus has 1 to {MAX_AREAS} areas, got {self.areas!r}")
        if len(set(self.team)) != len(self.team):
            raise TeamConfigError(f"a robot is listed twice in --team {','.join(map(str, self.team))}")
        if any(r <= 0 for r in self.team):
            raise TeamConfigError(f"robot ids are positive, got --team {','.join(map(str, self.team))}")
        if self.blind_id in self.team:
            campus = "" if self.areas == DEFAULT_AREAS else f" of the campus of {self.areas} areas (robots 1-{self.areas})"
            raise TeamConfigError(f"robot {self.blind_id} is the blind robot{campus}: add it with --blind, not in --team")
        if self.period <= 0:
            raise TeamConfigError(f"--period must be a positive number of rounds, got {self.period}")
        if self.rounds <= 0:
            raise TeamConfigError(f"--rounds must be positive, got {self.rounds}")
        if self.seed < 0:
            raise TeamConfigError(f"--seed must be a non-negative whole number, got {self.seed}")
        self._validate_events()
        self._validate_strategy()
        self._validate_memory()
        if self.keyframe_encoding not in KEYFRAME_ENCODINGS:
            raise TeamConfigError(f"unknown keyframe encoding {self.keyframe_encoding!r}: --keyframe-encoding is one "
                                  f"of {', '.join(KEYFRAME_ENCODINGS)}")
        if parse_answer(self.answer).text() != self.answer:
            raise TeamConfigError(f"answer rule {self.answer!r}: write it as {parse_answer(self.answer).text()!r}")
        if self.comms:
            spec = self.comms_spec()
            if spec.needs_places and self.blind:
                raise TeamConfigError(f"--comms {self.comms}: range and walls need every robot's position, and the "
                                      f"blind robot (--blind) has none: drop --blind or those terms")

    def _validate_memory(self) -> None:
        if self.feature not in FEATURES:
            raise TeamConfigError(f"unknown feature {self.feature!r}: --feature is one of {', '.join(FEATURES)}")
        if self.memory is not None:
            if not isinstance(self.memory, MemorySpec) or self.memory.model not in MODEL_PARAMS:
                raise TeamConfigError(f"memory must be a memory spec, got {self.memory!r}")
            if self.gng != GNGParams():
                raise TeamConfigError(f"the GNG's parameters apply to --memory gng, not to --memory {self.memory.text()}")
        # The robots' memories and their baselines' (no sharing, central): each must fit.
        check_budget(self.memory_spec, self.dim, len(self.sources), memories=2 * len(self.members) + 1)

    def comms_spec(self):
        """The parsed link model, or None without ``--comms``."""
        return parse_comms(self.comms) if self.comms else None

    def _validate_strategy(self) -> None:
        names = ", ".join(STRATEGIES)
        if self.strategy not in STRATEGIES:
            raise TeamConfigError(f"unknown strategy {self.strategy!r}: --strategy is one of {names}")
        if not is_int(self.digest_every) or self.digest_every <= 0:
            raise TeamConfigError(f"--digest-every must be a positive number of rounds, got {self.digest_every!r} "
                                  f"(it sets how often --strategy targeted sends digests; strategies: {names})")
        if self.digest_every != DIGEST_EVERY and not STRATEGIES[self.strategy].uses_digests:
            raise TeamConfigError(f"--digest-every applies only to --strategy targeted, not {self.strategy} "
                                  f"(strategies: {names})")

    @property
    def uses_digests(self) -> bool:
        return STRATEGIES[self.strategy].uses_digests

    def make_strategy(self) -> SharingStrategy:
        """A new instance of the team's strategy, for one robot."""
        return make_strategy(self.strategy, self.digest_every)

    def _validate_events(self) -> None:
        seen = {}
        for rnd, rid, kind in self.events:
            option = f"--{kind} {rid}@{rnd}"
            if kind not in ("kill", "join"):
                raise TeamConfigError(f"unknown event {kind!r}: events are kill and join")
            if rid not in self.members:
                raise TeamConfigError(f"{option}: robot {rid} is not in the team "
                                      f"({','.join(map(str, self.members))})")
            if not 0 < rnd < self.rounds:
                raise TeamConfigError(f"{option}: the round must be between 1 and {self.rounds - 1} "
                                      f"(the run has {self.rounds} rounds)")
            if (rid, kind) in seen:
                raise TeamConfigError(f"{option}: robot {rid} has a {kind} event already")
            seen[(rid, kind)] = rnd
        for rid in self.members:
            join, kill = seen.get((rid, "join")), seen.get((rid, "kill"))
            if join is not None and kill is not None and kill <= join:
                raise TeamConfigError(f"--kill {rid}@{kill} comes before --join {rid}@{join}: a robot dies after it joins")
        if any(kind == "kill" for _, _, kind in self.events):
            survivors = [r for r in self.team if (r, "kill") not in seen]
            if not survivors:
                raise TeamConfigError("every sighted robot is killed: leave at least one alive")
        if list(self.events) != sorted(self.events):
            raise TeamConfigError("events must be in round order")
    @property
    def sources(self) -> tuple:
        return tuple(source_name(r) for r in self.team) + (NOISE_SOURCE,)

    @property
    def members(self) -> tuple:
        return tuple(self.team) + ((self.blind_id,) if self.blind else ())

    def to_dict(self) -> dict:
        d = {"team": list(self.team), "period": self.period, "blind": self.blind, "seed": self.seed,
             "rounds": self.rounds}
        if self.memory is None:  # the paper's GNG: the config it always had
            d["gng"] = self.gng.to_dict()
        if self.events:  # a run without events keeps the config it always had
            d["events"] = [{"round": r, "robot": source_name(i), "event": k} for r, i, k in self.events]
        if self.strategy != DEFAULT_STRATEGY:  # so does a run of the paper's random cluster
            d["strategy"] = self.strategy
            if self.uses_digests:
                d["digest_every"] = self.digest_every
        if self.comms:  # and one without a link model
            d["comms"] = self.comms
        if self.areas != DEFAULT_AREAS:  # and one on the five-area campus
            d["areas"] = self.areas
        if self.memory is not None:  # another model than the GNG, in place of "gng"
            d["memory"] = self.memory.to_dict()
        if self.feature != DEFAULT_FEATURE:  # and a feature other than the paper's pixels
            d["feature"] = self.feature
        if self.answer != DEFAULT_ANSWER:  # and one answered by the paper's nearest best node
            d["answer"] = self.answer
        if self.keyframe_encoding != DEFAULT_ENCODING:  # and one whose keyframes travel as JSON
            d["keyframe_encoding"] = self.keyframe_encoding
        return d

    @classmethod
    def from_dict(cls, d, where: str = "config") -> "TeamConfig":
        """The config of a ``result.json``: every key present (those ``to_dict`` writes only
        when they are not the defaults may be absent), none unknown, each of its type
        (:mod:`common.schema`)."""
        d = require_object(d, where)
        required = ["team", "period", "blind", "seed", "rounds"]
        require_keys(d, where, required, [f.name for f in dataclasses.fields(cls) if f.name not in required])
        if ("gng" in d) == ("memory" in d):
            raise SchemaError(f"{where} must hold the memories' parameters: gng (the paper's GNG) or memory "
                              f"(another model), one of them")
        feature = non_default(d, "feature", DEFAULT_FEATURE, where, f"a feature other than {DEFAULT_FEATURE}: one of "
                              f"{', '.join(FEATURES)}", valid=lambda v: isinstance(v, str) and v in FEATURES)
        memory = _memory_from(d["memory"], where) if "memory" in d else None
        gng = GNGParams.from_dict(d["gng"], strict=True) if "gng" in d else GNGParams()
        strategy = d.get("strategy", DEFAULT_STRATEGY)
        if not isinstance(strategy, str):
            raise SchemaError(f"{where}.strategy must be a strategy's name ({', '.join(STRATEGIES)}), got "
                              f"{describe(strategy)}")
        if "digest_every" in d:
            require_int(d["digest_every"], f"{where}.digest_every")
            if strategy not in STRATEGIES or not STRATEGIES[strategy].uses_digests:
                raise SchemaError(f"{where}.digest_every is a setting of the targeted strategy, not of {strategy!r}")
        team = require_list(d["team"], f"{where}.team")
        if not all(is_int(r) for r in team):
            raise SchemaError(f"{where}.team must be a list of robot ids, got {team!r}")
        for key in ("period", "seed", "rounds"):
            require_int(d[key], f"{where}.{key}")
        require_bool(d["blind"], f"{where}.blind")
        areas = non_default(d, "areas", DEFAULT_AREAS, where, f"a whole number of areas other than {DEFAULT_AREAS}",
                            valid=is_int)
        comms = non_default(d, "comms", "", where, 'a link model\'s SPEC (e.g. "range=30")',
                            valid=lambda v: isinstance(v, str))
        answer = non_default(d, "answer", DEFAULT_ANSWER, where, f"an answer rule other than {DEFAULT_ANSWER}",
                             valid=lambda v: isinstance(v, str))
        others = [e for e in KEYFRAME_ENCODINGS if e != DEFAULT_ENCODING]
        encoding = non_default(d, "keyframe_encoding", DEFAULT_ENCODING, where, f"one of {', '.join(others)}",
                               valid=lambda v: v in others)
        config = cls(team=tuple(team), period=d["period"], blind=d["blind"], seed=d["seed"], rounds=d["rounds"],
                     gng=gng, events=_events_from(d.get("events", []), where),
                     strategy=strategy, digest_every=d.get("digest_every", DIGEST_EVERY), comms=comms, areas=areas,
                     memory=memory, feature=feature, answer=answer, keyframe_encoding=encoding)
        config.validate()
        return config

    def streams(self) -> dict:
        """Per robot id: (memory generator, cluster-choice generator)."""
        team_seq = seeds.child(self.seed, seeds.TEAM)
        out = {}
        for rid in self.members:
            seq = np.random.SeedSequence(team_seq.entropy, spawn_key=team_seq.spawn_key + (rid,))
            mem, choice = seq.spawn(2)
            out[rid] = (np.random.default_rng(mem), np.random.default_rng(choice))
        return out


def _memory_from(d, where: str) -> MemorySpec:
    """A config's ``memory``: {"model": NAME, "params": {...}}, every parameter present."""
    if not isinstance(d, dict) or set(d) != {"model", "params"}:
        raise SchemaError(f"{where}.memory must be {{model, params}}, got {d!r}")
    model = d["model"]
    if model not in MODEL_PARAMS or model == "gng":
        raise SchemaError(f"{where}.memory.model must be one of {', '.join(m for m in MODEL_PARAMS if m != 'gng')} "
                          f"(the GNG's parameters are gng), got {model!r}")
    return MemorySpec(model, MODEL_PARAMS[model].from_dict(d["params"], strict=True))


def _events_from(items, where: str) -> tuple:
    if not isinstance(items, list):
        raise SchemaError(f"{where}.events must be a list, got {items!r}")
    out = []
    for k, e in enumerate(items):
        if (not isinstance(e, dict) or set(e) != {"round", "robot", "event"} or not is_int(e["round"])
                or not isinstance(e["robot"], str) or not e["robot"].removeprefix("robot").isdigit()):
            raise SchemaError(f"{where}.events[{k}] must be {{round, robot, event}}, got {e!r}")
        out.append((e["round"], int(e["robot"].removeprefix("robot")), e["event"]))
    return tuple(out)


def parse_events(text: str, kind: str) -> list:
    """``"3@500,1@900"`` -> [(500, 3, kind), (900, 1, kind)] (the --kill and --join options)."""
    out = []
    for item in (t.strip() for t in text.split(",") if t.strip()):
        rid, sep, rnd = item.partition("@")
        if not sep or not rid.strip().isdigit() or not rnd.strip().isdigit():
            raise TeamConfigError(f"--{kind} {item!r}: write ID@ROUND, e.g. --{kind} 3@500")
        out.append((int(rnd), int(rid), kind))
    if not out:
        raise TeamConfigError(f"--{kind} is empty: write ID@ROUND, e.g. --{kind} 3@500")
    return out


class TeamObserver:
    """Sees the team learn; every hook is optional. ``kind`` is ``"own"`` for a robot's
    camera frame and ``"keyframe"`` for a teammate's keyframe; ``q`` is the input's
    provenance (the own source's name for an own frame, else a vector over the sources)."""

    def before_input(self, robot: "Robot", x: np.ndarray, q, kind: str) -> None:
        pass

    def after_input(self, robot: "Robot", x: np.ndarray, q, kind: str) -> None:
        pass

    def on_broadcast(self, robot: "Robot", message: KeyframeMessage) -> None:
        """Each keyframe message sent (a broadcast, or addressed to some teammates)."""

    def on_digest(self, robot: "Robot", digest: MemoryDigest) -> None:
        """Each digest sent (the ``targeted`` strategy's)."""

    def on_relay(self, robot: "Robot", message: KeyframeMessage) -> None:
        """Each keyframe a robot forwards (``--comms relay=H``): ``message.hops`` >= 1."""

    def after_round(self, team: "Team") -> None:
        pass


class Robot:
    """A camera stream (or none: blind), a memory, a sharing strategy and an inbox.

    ``params`` is the memory's spec (a :class:`memory.MemorySpec`), or a
    :class:`memory.GNGParams` for the paper's GNG; ``dim`` the length of its vectors (the
    feature's: 4800 grey pixels by default). The memory is anything that fulfils
    :class:`memory.Memory`: the robot uses nothing else of it."""

    def __init__(self, robot_id: int, sources, params, memory_rng, choice_rng, blind: bool = False,
                 observers=(), strategy: SharingStrategy | None = None, dim: int = FRAME_DIM,
                 encoding: str = DEFAULT_ENCODING):
        self.id = robot_id
        self.name = source_name(robot_id)
        self.blind = blind
        self.own = "" if blind else self.name
        self.sources = tuple(sources)
        spec = MemorySpec("gng", params) if isinstance(params, GNGParams) else params
        self.memory = make_memory(spec, dim, list(self.sources), random_state=memory_rng, own=self.own)
        self.choice_rng = choice_rng
        self.encoding = encoding  # how its keyframes travel (team.messages.KEYFRAME_ENCODINGS)
        self.strategy = strategy if strategy is not None else make_strategy(DEFAULT_STRATEGY)
        self.observers = tuple(observers)
        self.inbox = []
        self.received = 0
        self.active = True       # learning and sharing; False before it joins and after it dies
        self.joined_round = 0
        self.died_round = None

    def learn(self, frame) -> None:
        """Step 3 of Algorithm 2: own frame first, then the accepted keyframes."""
        observed = bool(self.observers)
        if frame is not None:
            self._fit(frame, self.name, "own")  # all mass on the own source
        for msg in self.inbox:
            if msg.sources != self.sources:
                raise ValueError(f"{self.name} got a keyframe over sources {msg.sources}, expected {self.sources}")
            # Observers get the provenance as an array; a memory alone takes the message's
            # tuple, which it checks once for all the memories the keyframe reaches (memory.gng).
            self._fit(msg.vector(), msg.provenance_vector() if observed else msg.provenance, "keyframe")
        self.received += len(self.inbox)
        self.inbox = []

    def _fit(self, x, q, kind: str) -> None:
        if not self.observers:
            self.memory.partial_fit(x, provenance=q)
            return
        for o in self.observers:
            o.before_input(self, x, q, kind)
        self.memory.partial_fit(x, provenance=q)
        for o in self.observers:
            o.after_input(self, x, q, kind)

    def send_keyframes(self, round_: int, teammates: tuple = ()) -> list:
        """Step 4: the keyframes the strategy chooses, each with its cluster's provenance and
        its recipients (None: every teammate); ``teammates`` are the other robots alive."""
        messages = []
        for send in self.strategy.choose(self, round_, teammates):
            keyframe, provenance = self.memory.keyframe(send.cluster)
            msg = KeyframeMessage.make(self.name, round_, keyframe, provenance, self.sources, self.strategy.name,
                                       send.recipients, encoding=self.encoding)
            self.strategy.sent(round_, keyframe, send.recipients)
            for o in self.observers:
                o.on_broadcast(self, msg)
            messages.append(msg)
        return messages

    def send_digest(self, round_: int) -> MemoryDigest:
        """The strategy's digest of this memory, for every teammate."""
        digest = self.strategy.digest(self, round_)
        for o in self.observers:
            o.on_digest(self, digest)
        return digest

    def composition(self) -> dict:
        """Nodes by the memory's dominant provenance source: ``{source: count}``, every source."""
        counts = np.bincount(self.memory.dominant_source(), minlength=len(self.sources))
        return {s: int(c) for s, c in zip(self.sources, counts)}

    def share(self) -> tuple[int, int]:
        """(x, z): nodes not originating from the own camera, all nodes (the paper's x(i), z(i))."""
        dominant = self.memory.dominant_source()
        z = len(dominant)
        if self.blind:
            return z, z
        own = self.sources.index(self.name)
        return int(np.sum(dominant != own)), z

    def shares(self) -> dict:
        """The three share measures of this memory, in percent of its nodes:

        - ``share_percent``: the paper's x(i)/z(i): nodes not from the own camera (noise included);
        - ``teammate_percent``: nodes whose largest provenance component is a teammate;
        - ``noise_percent``: nodes whose largest component is the random start (``noise``)."""
        comp = self.composition()
        z = sum(comp.values())
        noise = comp[NOISE_SOURCE]
        x = z - comp.get(self.own, 0)  # not from the own camera: x(i) of share(), from the same count
        teammates = x - noise
        return {"nodes": z, "not_own": x, "teammate_nodes": teammates, "noise_nodes": noise,
                "share_percent": 100.0 * x / z, "teammate_percent": 100.0 * teammates / z,
                "noise_percent": 100.0 * noise / z}


def share_percent(robots) -> float:
    """The paper's share %: 100/n * sum x(i)/z(i) over the n sighted robots alive."""
    sighted = [r for r in robots if not r.blind and r.active]
    return float(100.0 * np.mean([x / z for x, z in (r.share() for r in sighted)]))


def team_shares(robots) -> dict:
    """Each share measure averaged over the sighted robots alive, as the paper's share %:
    100/n * sum of the fractions (the same arithmetic as :func:`share_percent`)."""
    sighted = [r.shares() for r in robots if not r.blind and r.active]
    counts = {"share_percent": "not_own", "teammate_percent": "teammate_nodes", "noise_percent": "noise_nodes"}
    return {key: float(100.0 * np.mean([s[n] / s["nodes"] for s in sighted])) for key, n in counts.items()}


@dataclass(frozen=True)
class QueryAnswers:
    """What every robot's memory answers to a set of query frames (``Team.query``).

    ``robots``: the robots asked, in team order; per query frame (row) and robot
    (column): ``node`` the best node's index, ``sq_distance`` its squared distance,
    ``source`` the node's dominant provenance source; per frame, the team's answer by the
    answer rule (:mod:`team.answers`; ``nearest``, the paper's, by default): ``answer`` the
    column of the robot that answers (nearest: the robot whose best node is nearest, ties
    to the first), ``answer_node``, ``answer_sq`` and ``answer_source`` the node it
    answers with, its squared distance and dominant source (under ``nearest`` that
    robot's best node), and ``messages`` what the query cost."""

    robots: tuple
    node: np.ndarray          # int64 [n, R]
    sq_distance: np.ndarray   # float64 [n, R]
    source: np.ndarray        # str [n, R]
    answer: np.ndarray        # int64 [n]
    answer_node: np.ndarray = None    # int64 [n]
    answer_sq: np.ndarray = None      # float64 [n]
    answer_source: np.ndarray = None  # str [n]
    messages: np.ndarray = None       # int64 [n]
    rule: str = DEFAULT_ANSWER

    def __post_init__(self) -> None:
        if self.answer_node is None:  # the answering robot's best node
            rows = np.arange(len(self.answer))
            object.__setattr__(self, "answer_node", self.node[rows, self.answer])
            object.__setattr__(self, "answer_sq", self.sq_distance[rows, self.answer])
            object.__setattr__(self, "answer_source", self.source[rows, self.answer])
            object.__setattr__(self, "messages", np.full(len(self.answer), 2 * len(self.robots), dtype=np.int64))

    def answering_robot(self) -> np.ndarray:
        """The team's answer per frame, as robot names."""
        return np.asarray(self.robots)[self.answer]

    def answering_source(self) -> np.ndarray:
        """The dominant source of the team's answer (the node it answers with) per frame."""
        return self.answer_source


def match_memories(askers, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each of ``askers``' best match of each query frame (n, dim): ``(node, sq_distance,
    source)``, [n, R] each (R askers, in order): the best node's index, its squared distance
    and its dominant source. What :func:`query_memories` asks before its rule answers, for
    a caller that answers the same frames by several rules. ``frames`` may be
    :class:`memory.QueryVectors` (checked once for every memory asked: the same answers)."""
    frames = frames if isinstance(frames, QueryVectors) else np.asarray(frames)
    askers = list(askers)
    if not askers:
        raise ValueError("no memory to ask: every robot of the team is dead or not yet joined")
    nodes, dists, sources = [], [], []
    for asker in askers:
        idx, d2 = asker.memory.match(frames)
        dominant = asker.memory.dominant_source()
        nodes.append(idx)
        dists.append(d2)
        sources.append(np.asarray(asker.sources)[dominant[idx]])
    return np.stack(nodes, axis=1), np.stack(dists, axis=1), np.stack(sources, axis=1)


def query_memories(askers, frames: np.ndarray, rule: str | AnswerRule = DEFAULT_ANSWER,
                   matched: tuple | None = None) -> QueryAnswers:
    """Ask each of ``askers`` (anything with ``name``, ``memory`` and ``sources``: a robot,
    a baseline's memory) for the best match of each query frame (n, 4800); the team's
    answer by ``rule`` (:mod:`team.answers`). ``matched``: :func:`match_memories` of the
    same askers and frames, if already made (the same answers). ``frames`` may be
    :class:`memory.QueryVectors`."""
    frames = frames if isinstance(frames, QueryVectors) else np.asarray(frames)
    askers = list(askers)
    node, dist, source = match_memories(askers, frames) if matched is None else matched
    rule = parse_answer(rule) if isinstance(rule, str) else rule
    if rule.text() == DEFAULT_ANSWER:
        return QueryAnswers(robots=tuple(a.name for a in askers), node=node, sq_distance=dist, source=source,
                            answer=np.argmin(dist, axis=1))
    c = choose(rule, askers, frames.X if isinstance(frames, QueryVectors) else frames, node, dist, source)
    return QueryAnswers(robots=tuple(a.name for a in askers), node=node, sq_distance=dist, source=source,
                        answer=c.column, answer_node=c.node, answer_sq=c.sq_distance, answer_source=c.source,
                        messages=c.messages, rule=rule.text())


class Team:
    """Robots, an in-process keyframe bus and a round clock. With ``config.comms`` the bus
    is a link model (:class:`team.links.LinkedBus`); ``places``
    (:class:`team.links.Places`) says where the robots are, for its range and walls, and
    the rounds per second, for its bandwidth."""

    def __init__(self, config: TeamConfig, observers=(), places=None, *, read_back: bool = False):
        """``read_back``: a team read back from a finished run's files, to answer queries
        (:func:`team.experiments.answer.load_run`): it sends nothing, so its bus is the plain
        one even when the run had a link model (whose range and walls need positions)."""
        config.validate()
        self.config = config
        self.observers = tuple(observers)
        streams = config.streams()
        self.robots = [Robot(rid, config.sources, config.memory_spec, *streams[rid],
                             blind=(rid == config.blind_id and config.blind), observers=self.observers,
                             strategy=config.make_strategy(), dim=config.dim, encoding=config.keyframe_encoding)
                       for rid in config.members]
        spec = config.comms_spec()
        names = [r.name for r in self.robots]
        self.bus = (KeyframeBus(names) if spec is None or read_back
                    else LinkedBus(names, spec, config.seed, places))
        self.digest_bus = KeyframeBus([r.name for r in self.robots])  # digests: used by "targeted" only
        self._digest_every = config.digest_every if config.uses_digests else 0
        self._by_name = {r.name: r for r in self.robots}
        self.round = 0
        self._events = {}
        for rnd, rid, kind in config.events:
            self._events.setdefault(rnd, []).append((rid, kind))
        joiners = {rid for _, rid, kind in config.events if kind == "join"}
        for robot in self.robots:
            if robot.id in joiners:  # idle until its round, then starts from its two noise nodes
                robot.active = False
                robot.joined_round = None

    def step(self, frames: dict) -> None:
        """One round. ``frames`` maps sighted robot id -> its frame's float32 vector (the
        feature's: 4800 grey pixels by default)."""
        inboxes = self._start_round()
        for robot in self.robots:
            if not robot.active:                           # nothing is delivered to it
                continue
            robot.inbox = inboxes.get(robot.name, [])
            robot.learn(None if robot.blind else frames[robot.id])  # steps 1 and 3
        self._finish_round()

    def _start_round(self) -> dict:
        """Events and step 2 of round ``self.round``: the inboxes of the robots alive."""
        t = self.round
        for rid, kind in self._events.get(t, ()):         # a robot dies or joins at the start of a round
            robot = self.robot(rid)
            robot.active = kind == "join"
            if kind == "join":
                robot.joined_round = t
            else:
                robot.died_round = t
        alive = {r.name for r in self.robots if r.active}
        inboxes = self.bus.deliver(t, alive)               # step 2: last round's keyframes
        if self._digest_every:                             # and digests, to the strategies
            for name, digests in self.digest_bus.deliver().items():
                robot = self._by_name[name]
                if robot.active:
                    for digest in digests:
                        robot.strategy.receive_digest(digest)
        return inboxes

    def _finish_round(self) -> None:
        """Step 4 of round ``self.round`` (and relays, digests, the link model), then the
        round's end for the observers."""
        t = self.round
        alive = {r.name for r in self.robots if r.active}
        if (t + 1) % self.config.period == 0:              # step 4, through the strategy
            living = [r.name for r in self.robots if r.active]
            for robot in self.robots:
                if robot.active:
                    for msg in robot.send_keyframes(t, tuple(n for n in living if n != robot.name)):
                        self.bus.broadcast(msg)
        for name, parent, relayed in self.bus.take_relays():   # --comms relay=H: forward what arrived
            for o in self.observers:
                o.on_relay(self._by_name[name], relayed)
            self.bus.broadcast(relayed, parent=parent)
        if self._digest_every and (t + 1) % self._digest_every == 0:
            for robot in self.robots:
                if robot.active:
                    self.digest_bus.broadcast(robot.send_digest(t))
        self.bus.end_round(t, alive)                       # the link model transmits
        self.round += 1
        for o in self.observers:
            o.after_round(self)

    def robot(self, robot_id: int) -> Robot:
        for robot in self.robots:
            if robot.id == robot_id:
                return robot
        raise KeyError(f"robot {robot_id} is not in the team")

    @property
    def living(self) -> list:
        return [r for r in self.robots if r.active]

    def query(self, frames: np.ndarray, rule: str | None = None) -> QueryAnswers:
        """Ask every living robot's memory for the best match of each query frame.

        Parameters
        ----------
        frames : numpy.ndarray
            uint8 grey frames ``(n, 60, 80)`` (or one ``(60, 80)``), as a dataset's
            ``frames`` hold them, which the team's feature turns into vectors; or the
            vectors themselves, float32 ``(n, dim)`` (``(n, 4800)`` in [0, 1] for pixels), or
            :class:`memory.QueryVectors` of them (checked once, for frames asked many times).
        rule : str, optional
            The answer rule (``nearest``, ``vote:K``, ``expert``); default the config's
            ``answer``.

        Returns
        -------
        QueryAnswers
            Each robot's best node and its squared distance per frame, and the team's answer.
        """
        if isinstance(frames, QueryVectors):
            return query_memories(self.living, frames, self.config.answer if rule is None else rule)
        frames = np.asarray(frames)
        if frames.dtype == np.uint8:
            frames = get_feature(self.config.feature).transform(frames)
            if frames.ndim == 1:
                frames = frames[None]
        return query_memories(self.living, frames, self.config.answer if rule is None else rule)

    @property
    def share_percent(self) -> float:
        """The paper's share %: 100/n * sum x(i)/z(i) over the sighted robots alive."""
        return share_percent(self.robots)

    def run(self, source, progress: bool = True, desc: str = "rounds", windows: bool = True) -> "Team":
        """Run ``config.rounds`` rounds, taking frames from ``source(round)``.

        ``source`` is a frame source (:class:`team.sources.DatasetSource`,
        :class:`team.sources.LiveSource`: a callable of the round) or a recorded
        :class:`sim.Dataset`, replayed for the config's team and rounds (looping the patrol
        when the rounds outnumber its frames). Returns the team itself, so that
        ``Team(config).run(dataset)`` is the learned team.

        With ``windows`` (the default), without observers, on the paper's bus (no
        ``--comms``) and without digests, the rounds between two broadcasts run robot by
        robot (:meth:`_run_window`): nothing passes between robots there, so every memory
        gets the very inputs, in the very order, of :meth:`step` round by round, and the
        memories, messages and fates are byte-identical; a memory learns its inputs back
        to back while its rows are in the core's cache. ``windows=False`` runs every
        round by :meth:`step`."""
        if isinstance(source, Dataset):
            source = DatasetSource(source, self.config.team, self.config.rounds,
                                   loop=self.config.rounds > source.frames, feature=self.config.feature)
        total = self.config.rounds
        bar = None
        if progress:  # tqdm only when shown: it creates a process-wide lock (a semaphore)
            bar = tqdm(total=total - self.round, desc=desc, unit="round", dynamic_ncols=True, leave=False,
                       mininterval=0.5)
        while self.round < total:
            start = self.round
            stop = self._window_end(start, total) if windows else start + 1
            if stop - start > 1:
                self._run_window([source(t) for t in range(start, stop)])
            else:
                self.step(source(start))
            if bar is not None:
                bar.update(self.round - start)
        if bar is not None:
            bar.close()
        return self

    def _window_end(self, start: int, total: int) -> int:
        """The end (exclusive) of the rounds from ``start`` that may run robot by robot:
        up to and including the next broadcast round, before the next event; ``start + 1``
        when rounds must run one by one (observers, a link model, digests)."""
        if self.observers or type(self.bus) is not KeyframeBus or self._digest_every:
            return start + 1
        period = self.config.period
        stop = min(start + period - start % period, total)  # after the round that broadcasts
        for t in range(start + 1, stop):
            if t in self._events:
                return t
        return stop

    def _run_window(self, frames: list) -> None:
        """Rounds ``self.round`` .. ``+ len(frames) - 1`` (no event after the first, no
        broadcast before the last: see :meth:`_window_end`), each robot's in turn."""
        inboxes = self._start_round()
        for robot in self.robots:
            if not robot.active:
                continue
            robot.inbox = inboxes.get(robot.name, [])
            for round_frames in frames:  # own frame and the first round's keyframes, then own frames
                robot.learn(None if robot.blind else round_frames[robot.id])
        alive = {r.name for r in self.robots if r.active}
        for _ in frames[1:]:  # the end of each round but the last (no broadcast), the next's start
            self.bus.end_round(self.round, alive)
            self.round += 1
            if self.bus.deliver(self.round, alive):  # nothing was sent: nothing to deliver
                raise AssertionError("a keyframe was sent inside a window of rounds")
        self._finish_round()
