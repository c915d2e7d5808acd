"""What sharing is worth, measured by queries (the paper's section 3, never tested there).

Held-out query frames come from a dataset recorded with another seed (new speeds,
light, wobble and parked cars: the same places seen anew), never from the training
frames. Every robot's memory is asked for its best node for each query frame
(``Team.query``):

- **recognition**: a query of area k is recognised by a memory when its best node's
  dominant provenance source is the robot that patrols area k (a noise node is a miss);
- **place recall@1**: a node's place is the pose of its nearest recorded training frame
  of its dominant source's robot; a query is placed when it is recognised and its best
  node's place is within ``PLACE_METRES`` and ``PLACE_DEGREES`` of the query's own pose;
- **RMS**: the root mean squared pixel difference between a query and its best node (with
  a feature other than pixels, :mod:`sim.features`, per component of the feature: queries
  are matched in the run's feature, and a node's place is its nearest training frame's in
  that feature);
- the **team's answer** is the robot whose best node is nearest; the **expert rate** of
  area k is the share of area-k queries that the team answers through area k's robot.
"""

from __future__ import annotations

import numpy as np

from common.errors import InputError
from common.frames import FRAME_DIM
from memory import NOISE_SOURCE, QueryVectors
from sim.config import ALL_ROBOT_AREAS
from sim.features import DEFAULT_FEATURE, dataset_features, get_feature
from team.answers import DEFAULT_ANSWER, familiar, own_threshold
from team.team import Team, TeamObserver, query_memories, source_name

QUERY_STRIDE = 5        # every 5th frame of the query dataset (0.5 s apart at 10 fps)
QUERY_EVERY = 250       # rounds between samples of recognition during a run
PLACE_METRES = 5.0
PLACE_DEGREES = 45.0


class QueryError(InputError):
    """Query frames that cannot be used; the message says how to fix it."""


class QuerySet:
    """Every ``stride``-th frame of each team robot's stream in a held-out dataset, as
    float32 vectors, with the pose, area and patrolling robot of each."""

    def __init__(self, ds, team, stride: int = QUERY_STRIDE, training=None, shown: str | None = None,
                 feature: str = DEFAULT_FEATURE):
        if stride <= 0:
            raise QueryError(f"--query-stride must be positive, got {stride}")
        missing = [r for r in team if r not in ds.robots]
        if missing:
            raise QueryError(f"the query dataset {ds.path} has no robot {missing[0]} (it has "
                             f"{','.join(map(str, ds.robots))}): record it with every robot of --team")
        if training is not None and (ds.identity == training.identity
                                     or (ds.manifest["seed"] is not None
                                         and ds.manifest["seed"] == training.manifest["seed"])):
            raise QueryError(f"the query dataset {ds.path} has the training dataset's seed "
                             f"({ds.manifest['seed']}): queries must be held out; record one with another --seed")
        if training is not None and ds.imported and training.imported:
            shared = ({s["sha256"] for s in ds.manifest["sources"]}
                      & {s["sha256"] for s in training.manifest["sources"]})
            if shared:
                raise QueryError(f"the query dataset {ds.path} is imported from footage the training dataset was "
                                 f"imported from too: queries must be held out; import other footage of the areas")
        if training is not None:
            mine = {e["id"]: e["area"] for e in ds.manifest["robots"]}
            theirs = {e["id"]: e["area"] for e in training.manifest["robots"]}
            other = [r for r in team if mine.get(r) != theirs.get(r)]
            if other:
                r = other[0]
                raise QueryError(f"robot {r} of the query dataset {ds.path} is area {mine.get(r)!r}, but of the "
                                 f"training dataset {theirs.get(r)!r}: queries must be of the same areas")
        frames, poses, robots = [], [], []
        for r in team:
            data = ds.load(r)
            frames.append(data["frames"][::stride])
            poses.append(data["poses"][::stride])
            robots += [r] * len(frames[-1])
        self.dataset = ds
        self.shown = str(ds.path) if shown is None else shown  # the path recorded (a copy's original)
        self.stride = stride
        self.feature = get_feature(feature)
        self.images = np.concatenate(frames)  # uint8 [n, 60, 80]: the query frames as seen
        if self.feature.name == DEFAULT_FEATURE:
            self.frames = self.images.reshape(-1, FRAME_DIM).astype(np.float32) / np.float32(255.0)
        else:  # the feature's vectors, from the cache beside the query dataset
            vectors = dataset_features(ds, self.feature, team)
            self.frames = np.concatenate([vectors[r][::stride] for r in team])
        # The same values in float64, the precision memories match in, converted, checked and
        # their norms taken once per query set instead of once per memory per sample.
        self.vectors = QueryVectors.of(self.frames, self.frames.shape[1])
        self.frames64 = self.vectors.X
        self.poses = np.concatenate(poses)
        self.posed = bool(np.all(np.isfinite(self.poses)))  # an imported dataset has no poses
        self.robot = np.asarray(robots)
        names = {e["id"]: e["area"] for e in ds.manifest["robots"]}  # the campus's, or imported names
        self.area_of = {r: names[r] for r in team}
        self.areas = [names[r] for r in team]
        self.area = np.asarray([names[r] for r in robots])
        self.truth = np.asarray([source_name(r) for r in robots])  # the source that recognises each query

    @property
    def dim(self) -> int:
        return self.frames.shape[1]

    def record(self) -> dict:
        out = {"dataset": self.shown, "manifest_sha256": self.dataset.identity,
               "frames": int(len(self.frames)), "stride": self.stride, "areas": list(self.areas)}
        if self.feature.name != DEFAULT_FEATURE:  # a query set of pixels records what it always did
            out["feature"] = self.feature.name
        return out


def place_frames(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A robot's recorded uint8 frames as NodePlaces holds them: float32 [N, 4800] in
    [0, 1], and their squared norms."""
    f32 = frames.reshape(len(frames), -1).astype(np.float32) / np.float32(255.0)
    return f32, np.einsum("ij,ij->i", f32, f32)


def place_vectors(vectors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A robot's recorded frames as feature vectors (float32 [N, dim]), as NodePlaces
    holds them: the vectors and their squared norms."""
    v = np.asarray(vectors, dtype=np.float32)
    return v, np.einsum("ij,ij->i", v, v)


class NodePlaces:
    """The place of every node of a memory: the pose of its nearest recorded training
    frame of its dominant source's robot (NaN for a noise node). ``vectors``: the frames'
    feature vectors per robot, for a feature other than pixels (nearest in its space)."""

    def __init__(self, training_frames: dict, training_poses: dict, vectors: dict | None = None):
        prepared = ({r: place_frames(f) for r, f in training_frames.items()} if vectors is None
                    else {r: place_vectors(vectors[r]) for r in training_frames})
        self._set({r: v[0] for r, v in prepared.items()}, {r: v[1] for r, v in prepared.items()}, training_poses)

    def _set(self, frames: dict, sq: dict, poses: dict) -> None:
        self.frames, self.sq, self.poses = frames, sq, poses
        self.posed = all(bool(np.all(np.isfinite(p))) for p in poses.values())

    @classmethod
    def prepared(cls, frames: dict, sq: dict, poses: dict) -> "NodePlaces":
        """The same from frames already converted by :func:`place_frames` (a cache shares
        them between runs)."""
        self = cls.__new__(cls)
        self._set(frames, sq, poses)
        return self

    def of(self, robot) -> np.ndarray:
        mem = robot.memory
        weights = mem.weights_
        dominant = np.asarray(robot.sources)[mem.dominant_source()]
        places = np.full((len(weights), 3), np.nan)
        for src in set(dominant) - {NOISE_SOURCE}:
            rid = int(src.removeprefix("robot"))
            if rid not in self.frames:
                continue
            rows = np.flatnonzero(dominant == src)
            f = self.frames[rid]
            d2 = self.sq[rid][None, :] - 2.0 * weights[rows] @ f.T
            places[rows] = self.poses[rid][np.argmin(d2, axis=1)]
        return places


def _placed(node_places: np.ndarray, query_poses: np.ndarray) -> np.ndarray:
    dist = np.hypot(*(node_places[:, :2] - query_poses[:, :2]).T)
    turn = np.abs((node_places[:, 2] - query_poses[:, 2] + np.pi) % (2 * np.pi) - np.pi)
    ok = (dist <= PLACE_METRES) & (np.degrees(turn) <= PLACE_DEGREES)
    return ok & np.isfinite(node_places[:, 0])


def _by_area(values: np.ndarray, areas: np.ndarray, names) -> dict:
    return {a: float(np.mean(values[areas == a])) for a in names}


def _rms_by_area(sq: np.ndarray, areas: np.ndarray, names, dim: int = FRAME_DIM) -> dict:
    return {a: float(np.sqrt(np.mean(sq[areas == a]) / dim)) for a in names}


def recognition(team: Team, queries: QuerySet, ans=None) -> dict:
    """Per living robot and for the team: the share of each area's queries recognised;
    per living robot, the RMS distance of each area's queries to its best nodes. ``ans``:
    the living robots' answers (``team.query(queries.vectors)``), if already asked."""
    ans = team.query(queries.vectors) if ans is None else ans
    hit = ans.source == queries.truth[:, None]
    out = {"robots": {name: _by_area(hit[:, j], queries.area, queries.areas) for j, name in enumerate(ans.robots)}}
    out["team"] = _by_area(ans.answering_source() == queries.truth, queries.area, queries.areas)
    out["rms"] = {name: _rms_by_area(ans.sq_distance[:, j], queries.area, queries.areas, queries.dim)
                  for j, name in enumerate(ans.robots)}
    return out


def measure(team: Team, queries: QuerySet, places: NodePlaces, answers=None) -> dict:
    """Recognition, place recall@1 and RMS per living robot and for the team, and the expert
    rate. ``answers``: the living robots' answers to the queries, if already asked (a
    :class:`QueryTrace` sample of the last round). The team answers by its config's rule."""
    return {**queries.record(), **memory_measures(team.living, queries, places, answers=answers,
                                                  rule=team.config.answer),
            "place_threshold": {"metres": PLACE_METRES, "degrees": PLACE_DEGREES},
            **({} if _posed(queries, places) else {"place_recall_skipped": NO_POSES})}


NO_POSES = ("place recall skipped: the training or the query dataset has no poses (imported footage), and "
            "place recall compares the poses of the query and of the best node's frame; place_recall is null")


def _posed(queries: QuerySet, places) -> bool:
    """Whether place recall can be measured: every query and training frame has a pose."""
    return queries.posed and (places is None or places.posed)


def _place_by_area(values, queries: QuerySet, posed: bool) -> dict:
    return _by_area(values, queries.area, queries.areas) if posed else {a: None for a in queries.areas}


def memory_measures(askers, queries: QuerySet, places: NodePlaces, answers=None, rule: str = DEFAULT_ANSWER) -> dict:
    """The query measures of any memories (``askers``: robots, or a baseline's memories,
    each with ``name``, ``memory`` and ``sources``): per memory, recognition, place recall
    and RMS by area; for the set, the same of its answer (by ``rule``, :mod:`team.answers`:
    the nearest best node by default) and the expert rate (the share of each area's queries
    answered through that area's robot). Under another rule than ``nearest``, ``answer``
    says the rule and the mean messages a query cost."""
    askers = list(askers)
    ans = query_memories(askers, queries.vectors, rule) if answers is None else answers
    hit = ans.source == queries.truth[:, None]
    placed = np.zeros_like(hit)
    team_placed = np.zeros(len(hit), dtype=bool)
    posed = _posed(queries, places)
    for j, asker in enumerate(askers):
        if posed:
            node_places = places.of(asker)
            placed[:, j] = hit[:, j] & _placed(node_places[ans.node[:, j]], queries.poses)
            mine = np.flatnonzero(ans.answer == j)
            team_placed[mine] = _placed(node_places[ans.answer_node[mine]], queries.poses[mine])
    robots = {}
    for j, name in enumerate(ans.robots):
        robots[name] = {"recognition": _by_area(hit[:, j], queries.area, queries.areas),
                        "place_recall": _place_by_area(placed[:, j], queries, posed),
                        "rms": _rms_by_area(ans.sq_distance[:, j], queries.area, queries.areas, queries.dim)}
    team_hit = ans.answering_source() == queries.truth
    team_result = {"recognition": _by_area(team_hit, queries.area, queries.areas),
                   "place_recall": _place_by_area(team_hit & team_placed, queries, posed),
                   "rms": _rms_by_area(ans.answer_sq, queries.area, queries.areas, queries.dim)}
    expert = np.asarray(ans.robots)[ans.answer] == queries.truth
    out = {"robots": robots, "team": team_result, "expert_rate": _by_area(expert, queries.area, queries.areas)}
    if ans.rule != DEFAULT_ANSWER:  # a run answered by the paper's rule keeps the measures it always had
        out["answer"] = {"rule": ans.rule, "messages_per_query": float(np.mean(ans.messages))}
    return out


def raw_frame_bound(training_frames: dict, training_poses: dict, queries: QuerySet, chunk: int = 512,
                    vectors: dict | None = None) -> dict:
    """The raw-frame bound: what a memory holding every recorded training frame of every
    robot would answer. Per area: recognition (the nearest training frame is from the
    area's robot), place recall (and its pose is within the place threshold) and RMS.
    ``vectors``: the training frames' feature vectors per robot, for queries of a feature
    other than pixels."""
    robots = sorted(training_frames)
    flat = ([training_frames[r].reshape(len(training_frames[r]), -1).astype(np.float32) / np.float32(255.0)
             for r in robots] if vectors is None else [np.asarray(vectors[r], dtype=np.float32) for r in robots])
    frames = np.vstack(flat)
    owner = np.concatenate([[source_name(r)] * len(f) for r, f in zip(robots, flat)])
    poses = np.vstack([training_poses[r] for r in robots])
    sq = np.einsum("ij,ij->i", frames, frames)
    X = queries.frames
    best = np.empty(len(X), dtype=np.int64)
    d2 = np.empty(len(X))
    for k in range(0, len(X), chunk):
        x = X[k:k + chunk]
        d = sq[None, :] - 2.0 * (x @ frames.T)
        j = np.argmin(d, axis=1)
        best[k:k + chunk] = j
        diff = frames[j].astype(np.float64) - x.astype(np.float64)
        d2[k:k + chunk] = np.einsum("ij,ij->i", diff, diff)
    hit = owner[best] == queries.truth
    posed = queries.posed and bool(np.all(np.isfinite(poses)))
    placed = hit & _placed(poses[best], queries.poses) if posed else hit
    return {"recognition": _by_area(hit, queries.area, queries.areas),
            "place_recall": _place_by_area(placed, queries, posed),
            "rms": _rms_by_area(d2, queries.area, queries.areas, queries.dim), "training_frames": int(len(frames))}


def unseen_queries(training, query_ds, team, stride: int = QUERY_STRIDE, feature: str = DEFAULT_FEATURE) -> QuerySet:
    """Queries of the areas no member of ``team`` saw: every ``stride``-th frame of the
    robots outside the team, from the held-out ``query_ds`` when it has them, else from the
    ``training`` dataset (frames of areas the team never learned)."""
    outside = [r for r in query_ds.robots if r not in team]
    if outside:
        return QuerySet(query_ds, outside, stride, training=training, feature=feature)
    outside = [r for r in training.robots if r not in team]
    if not outside:
        raise QueryError(f"the familiarity verdict is measured on an area no team member saw, and the team "
                         f"{','.join(map(str, team))} has every robot of {training.path} and {query_ds.path}: leave "
                         f"a robot out of --team, or record the datasets with more --robots or --areas")
    return QuerySet(training, outside, stride, feature=feature)


def own_inputs(config, frames: dict, vectors: dict | None = None) -> dict:
    """Each sighted robot's own training inputs, as its memory learned them: float32 [T, dim]
    of its first ``config.rounds`` recorded frames (a dataset replayed with ``loop`` gives
    no other frames), from ``frames`` (uint8 per robot id) or their feature ``vectors``."""
    out = {}
    for rid in config.team:
        if vectors is not None:
            out[rid] = np.asarray(vectors[rid][:config.rounds], dtype=np.float32)
        else:
            f = np.asarray(frames[rid][:config.rounds])
            out[rid] = f.reshape(len(f), -1).astype(np.float32) / np.float32(255.0)
    return out


def thresholds(robots, inputs: dict, percentile: float) -> dict:
    """{robot name: its familiarity threshold}: the ``percentile``-th percentile of its own
    training inputs' squared distances to its memory (:func:`team.answers.own_threshold`).
    A blind robot has no own inputs: it takes the largest of its sighted teammates'."""
    out = {r.name: own_threshold(r.memory, inputs[r.id], percentile) for r in robots if not r.blind}
    for r in robots:
        if r.blind:
            out[r.name] = max(out.values())
    return out


def familiarity_measures(team: Team, queries: QuerySet, unseen: QuerySet, inputs: dict, percentile: float,
                         answers=None) -> dict:
    """The familiarity verdict measured: each living robot's threshold (calibrated on its own
    training ``inputs`` at ``percentile``), the share of held-out queries of the team's areas
    (``queries``) wrongly called unfamiliar, the share of queries of areas no team member saw
    (``unseen``) called unfamiliar (the verdict's recall), and its precision (of the queries
    called unfamiliar, the share that are unseen ones)."""
    living = team.living
    limits = thresholds(living, inputs, percentile)
    beyond = {r.name: float(np.mean(r.memory.match(inputs[r.id].astype(np.float64))[1] > limits[r.name]))
              for r in living if not r.blind}
    seen_ans = team.query(queries.vectors) if answers is None else answers
    unseen_ans = team.query(unseen.vectors)
    cut = [limits[name] for name in seen_ans.robots]
    seen_odd = ~familiar(seen_ans.answer_sq, seen_ans.answer, cut)
    unseen_odd = ~familiar(unseen_ans.answer_sq, unseen_ans.answer, cut)
    called = int(seen_odd.sum() + unseen_odd.sum())
    return {"percentile": percentile, "thresholds": limits, "own_inputs_beyond": beyond,
            "seen_queries": int(len(seen_odd)), "seen_called_unfamiliar": float(np.mean(seen_odd)),
            "unseen": {"dataset": unseen.shown, "manifest_sha256": unseen.dataset.identity,
                       "robots": sorted({int(r) for r in unseen.robot}), "areas": list(unseen.areas),
                       "frames": int(len(unseen.frames)), "stride": unseen.stride},
            "unseen_called_unfamiliar": float(np.mean(unseen_odd)),
            "precision": float(unseen_odd.sum() / called) if called else None,
            "recall": float(np.mean(unseen_odd))}


RECOGNISES = 0.5  # a joiner "recognises" an area once it recognises half of its queries


class QueryTrace(TeamObserver):
    """Team and per-robot recognition (and RMS) of the living robots every ``every``
    rounds, and just before each event (a death or a join), so that what a robot knew
    at its death is measured."""

    def __init__(self, queries: QuerySet, every: int = QUERY_EVERY, event_rounds=()):
        if every <= 0:
            raise QueryError(f"--query-every must be positive, got {every}")
        self.queries = queries
        self.every = every
        self.event_rounds = set(event_rounds)
        self.trace = []
        self._last = None  # (round, living robots, their answers) of the latest sample

    def after_round(self, team: Team) -> None:
        if team.round % self.every == 0 or team.round in self.event_rounds:
            ans = team.query(self.queries.vectors)
            self._last = (team.round, ans.robots, ans)
            self.trace.append({"round": team.round, **recognition(team, self.queries, ans)})

    def answers(self, team: Team):
        """The living robots' answers of a sample taken at the team's current round (the
        memories have not changed since), or None: what the end of a run measures anew."""
        if self._last is None:
            return None
        rnd, robots, ans = self._last
        return ans if rnd == team.round and robots == tuple(r.name for r in team.living) else None


def event_measures(trace: list, events, queries: QuerySet) -> dict:
    """Retention after each death and learning after each join, from the query trace.

    - after a death of robot d at round R: the survivors' mean recognition of d's area
      at each traced round from R on, beside d's own recognition of it at death (the
      sample taken just before R); the half-life is the number of rounds until the
      survivors' recognition first falls to half of its value at R (None if it never
      does within the run);
    - after a join of robot j at round R: per teammate's area, the rounds until j first
      recognises at least ``RECOGNISES`` of that area's queries (None if never)."""
    out = {"deaths": [], "joins": []}
    for rnd, rid, kind in events:
        name = source_name(rid)
        area = queries.area_of.get(rid, ALL_ROBOT_AREAS.get(rid))
        if kind == "kill" and area in queries.areas:
            before = [t for t in trace if t["round"] == rnd and name in t["robots"]]
            own = before[0]["robots"][name][area] if before else None
            own_rms = before[0]["rms"][name][area] if before else None
            curve = []
            for t in trace:
                if t["round"] < rnd:
                    continue
                mates = [r for r in t["robots"] if r != name]
                if mates:
                    curve.append({"round": t["round"],
                                  "survivors_recognition": float(np.mean([t["robots"][r][area] for r in mates])),
                                  "survivors_rms": float(np.mean([t["rms"][r][area] for r in mates]))})
            start = curve[0]["survivors_recognition"] if curve else None
            half = next((c["round"] - rnd for c in curve if start and c["survivors_recognition"] <= start / 2), None)
            out["deaths"].append({"robot": name, "round": rnd, "area": area, "own_recognition_at_death": own,
                                  "own_rms_at_death": own_rms, "curve": curve, "half_life_rounds": half})
        elif kind == "join":
            learned = {}
            for a in queries.areas:
                if a == area:
                    continue
                first = next((t["round"] for t in trace if t["round"] >= rnd and name in t["robots"]
                              and t["robots"][name][a] >= RECOGNISES), None)
                learned[a] = None if first is None else first - rnd
            out["joins"].append({"robot": name, "round": rnd, "rounds_to_recognise": learned,
                                 "threshold": RECOGNISES})
    return out
