"""The link model between robots (``--comms SPEC``): range, walls, loss, bursts, latency,
bandwidth and relaying, and the bus that carries keyframes through it.

Without ``--comms`` the keyframe bus is all-to-all, instant and lossless
(:class:`team.messages.KeyframeBus`, the paper's assumption). With it, SPEC is
comma-separated ``key=value`` terms (:func:`parse_comms`):

- ``range=R``: a link exists while the two robots' cameras are within R metres;
- ``walls=on`` (``wall_db=D``, default 10): a log-distance path-loss model
  (:func:`delivery_probability`) in which each wall a ray between the two cameras crosses
  (``sim.radio.WallCounter``, ``mujoco.mj_ray``) costs D dB; a delivery gets through with
  the probability that the received power, with log-normal shadowing, clears the
  receiver's sensitivity;
- ``loss=P``: Bernoulli loss of each delivery;
- ``burst=P_GB:P_BG``: Gilbert-Elliott loss per link (each pair of robots): every round
  a good link turns bad with probability P_GB and a bad one good with P_BG, and what is
  sent on a bad link is lost;
- ``latency=L``: delivery L rounds later than the next round;
- ``bandwidth=B`` (``queue=Q``, default 10): each sender transmits at most B bytes per
  second of simulated time (the source's fps gives the rounds per second), as
  ``KeyframeMessage.to_json`` encodes a message; what waits is queued, and a message put
  on a full queue drops the oldest waiting one (fate ``queue``);
- ``relay=H``: a robot forwards each keyframe it receives, the same round, unless it has
  travelled H hops already, to every teammate but itself and the keyframe's first sender
  (to the remaining recipients of an addressed keyframe; not at all when no one is left);
  every message carries its hop count (``hops``) and its first sender (``origin``), and a
  robot that already has a keyframe drops another copy of it (fate ``duplicate``).

Every delivery (a message and one of its recipients) gets one fate: ``delivered`` (with
its round), ``range``, ``walls`` (the path-loss draw failed), ``loss`` (Bernoulli or
burst), ``queue``, ``dead`` (the recipient, or the sender before it transmitted, was not
alive), ``duplicate`` (relaying only) or ``pending`` (still queued or in flight when the
run ended). The checks run in that order, each only when its term is given.

Randomness: child 3 of the run seed (0 is the simulation's, 1 the team's, 2 the central
memory's), split into three streams: the path-loss draws, the Bernoulli losses and the
Gilbert-Elliott transitions, so adding one term never shifts another's draws, and no
robot's stream moves. A run repeats byte for byte.
"""

from __future__ import annotations

import math
from collections import defaultdict, deque
from dataclasses import dataclass

import numpy as np

from common import seeds
from common.errors import InputError
from common.numbers import number_text, to_float
from common.schema import dataclass_to_dict
from team.messages import check_addressing

# ------------------------------------------------------------------ the path-loss model
#
# Log-distance path loss with log-normal shadowing (T. S. Rappaport, Wireless
# Communications: Principles and Practice, 2nd ed., 2002, sections 4.9.1-4.9.2), walls
# priced as in the multi-wall model (COST 231 final report, 1999, section 4.7; Keenan and
# Motley): PL(d) = PL(d0) + 10 n log10(d / d0) + k * wall_db, received power
# P_t - PL(d) + X, X ~ N(0, sigma^2).
TX_POWER_DBM = 20.0        # 100 mW: the EIRP limit of 2.4 GHz WLAN in Europe (ETSI EN 300 328)
REFERENCE_DISTANCE = 1.0   # d0, metres
REFERENCE_LOSS_DB = 40.05  # free space at 1 m and 2.4 GHz: 20 log10(4 pi d0 f / c)
PATH_LOSS_EXPONENT = 3.0   # n: Rappaport's Table 4.2 gives 2 (free space) to 2.7-3.5 (urban) and 4-6 (obstructed indoors)
SHADOWING_DB = 4.0         # sigma of the log-normal shadowing (Rappaport: typically 4-12 dB)
SENSITIVITY_DBM = -82.0    # IEEE 802.11 minimum input sensitivity at 6 Mb/s OFDM, 20 MHz
WALL_DB = 10.0             # default dB per wall (the issue's; COST 231 puts heavy walls near 7-14 dB)
QUEUE = 10                 # default messages a sender's queue holds with bandwidth=B

PATH_LOSS = {"tx_power_dbm": TX_POWER_DBM, "reference_distance_m": REFERENCE_DISTANCE,
             "reference_loss_db": REFERENCE_LOSS_DB, "path_loss_exponent": PATH_LOSS_EXPONENT,
             "shadowing_db": SHADOWING_DB, "sensitivity_dbm": SENSITIVITY_DBM}

FATES = ("delivered", "range", "walls", "loss", "queue", "dead", "duplicate", "pending")
DELIVERED, RANGE, WALLS, LOSS, QUEUED, DEAD, DUPLICATE, PENDING = FATES


def delivery_probability(distance: float, walls: int, wall_db: float = WALL_DB) -> float:
    """P(received power >= sensitivity) at ``distance`` metres through ``walls`` walls."""
    d = max(float(distance), REFERENCE_DISTANCE)  # within d0 the reference loss holds
    loss = REFERENCE_LOSS_DB + 10.0 * PATH_LOSS_EXPONENT * math.log10(d / REFERENCE_DISTANCE) + walls * wall_db
    margin = TX_POWER_DBM - loss - SENSITIVITY_DBM
    return 0.5 * math.erfc(-margin / (SHADOWING_DB * math.sqrt(2.0)))


# ------------------------------------------------------------------ the spec


class CommsError(InputError):
    """A ``--comms`` term that cannot be used; the message names it."""


_KEYS = ("range", "walls", "wall_db", "loss", "burst", "latency", "bandwidth", "queue", "relay")
_EXAMPLE = "e.g. --comms range=30,loss=0.1,latency=2"


@dataclass(frozen=True)
class CommsSpec:
    range: float | None = None        # metres
    walls: bool = False
    wall_db: float = WALL_DB
    loss: float = 0.0
    burst: tuple | None = None        # (P_GB, P_BG)
    latency: int = 0                  # rounds
    bandwidth: float | None = None    # bytes per second per sender
    queue: int = QUEUE
    relay: int = 0                    # hops

    @property
    def needs_places(self) -> bool:
        return self.range is not None or self.walls

    def text(self) -> str:
        """The canonical SPEC (what a run records; :func:`parse_comms` reads it back)."""
        terms = []
        if self.range is not None:
            terms.append(f"range={number_text(self.range)}")
        if self.walls:
            terms.append("walls=on")
            if self.wall_db != WALL_DB:
                terms.append(f"wall_db={number_text(self.wall_db)}")
        if self.loss:
            terms.append(f"loss={number_text(self.loss)}")
        if self.burst is not None:
            terms.append(f"burst={number_text(self.burst[0])}:{number_text(self.burst[1])}")
        if self.latency:
            terms.append(f"latency={self.latency}")
        if self.bandwidth is not None:
            terms.append(f"bandwidth={number_text(self.bandwidth)}")
            if self.queue != QUEUE:
                terms.append(f"queue={self.queue}")
        if self.relay:
            terms.append(f"relay={self.relay}")
        # A link model that impairs nothing says so term by term (not "loss=0" alone, whatever was asked)
        return ",".join(terms) or "walls=off,loss=0"

    def to_dict(self) -> dict:
        return dataclass_to_dict(self)


def _number(key: str, text: str) -> float:
    try:
        v = to_float(text)
    except ValueError:
        raise CommsError(f"--comms {key}={text}: {key} must be a number ({_EXAMPLE})") from None
    if not math.isfinite(v):
        raise CommsError(f"--comms {key}={text}: {key} must be a finite number ({_EXAMPLE})")
    if v < 0:
        raise CommsError(f"--comms {key}={text}: {key} must not be negative ({_EXAMPLE})")
    return v


def _whole(key: str, text: str, minimum: int = 0) -> int:
    v = _number(key, text)
    if not v.is_integer():
        raise CommsError(f"--comms {key}={text}: {key} must be a whole number ({_EXAMPLE})")
    if v < minimum:
        raise CommsError(f"--comms {key}={text}: {key} must be at least {minimum} ({_EXAMPLE})")
    return int(v)


def _probability(key: str, text: str) -> float:
    v = _number(key, text)
    if v > 1:
        raise CommsError(f"--comms {key}={text}: {key} is a probability, from 0 to 1 ({_EXAMPLE})")
    return v


def parse_comms(text: str) -> CommsSpec:
    """``"range=30,walls=on,loss=0.1"`` -> :class:`CommsSpec`; a bad term raises
    :class:`CommsError` naming it."""
    if not isinstance(text, str) or not text.strip():
        raise CommsError(f"--comms is empty: give key=value terms ({_EXAMPLE}); keys are {', '.join(_KEYS)}")
    values = {}
    for term in (t.strip() for t in text.split(",")):
        if not term:
            raise CommsError(f"--comms {text!r} has an empty term: separate key=value terms by single commas")
        key, sep, value = (s.strip() for s in term.partition("="))
        if not sep or not value:
            raise CommsError(f"--comms term {term!r} is not key=value ({_EXAMPLE})")
        if key not in _KEYS:
            raise CommsError(f"--comms term {term!r}: unknown key {key!r} (keys are {', '.join(_KEYS)})")
        if key in values:
            raise CommsError(f"--comms term {term!r}: {key} is given twice")
        values[key] = value
    kw = {}
    if "range" in values:
        kw["range"] = _number("range", values["range"])
    if "walls" in values:
        if values["walls"] not in ("on", "off"):
            raise CommsError(f"--comms walls={values['walls']}: walls is on or off")
        kw["walls"] = values["walls"] == "on"
    if "wall_db" in values:
        if not kw.get("walls"):
            raise CommsError(f"--comms wall_db={values['wall_db']}: wall_db prices walls, so it needs walls=on")
        kw["wall_db"] = _number("wall_db", values["wall_db"])
    if "loss" in values:
        kw["loss"] = _probability("loss", values["loss"])
    if "burst" in values:
        parts = values["burst"].split(":")
        if len(parts) != 2 or not all(p.strip() for p in parts):
            raise CommsError(f"--comms burst={values['burst']}: burst needs both probabilities, P_GB:P_BG "
                             f"(good to bad, bad to good), e.g. burst=0.05:0.3")
        kw["burst"] = tuple(_probability("burst", p.strip()) for p in parts)
    if "latency" in values:
        kw["latency"] = _whole("latency", values["latency"])
    if "bandwidth" in values:
        kw["bandwidth"] = _number("bandwidth", values["bandwidth"])
        if kw["bandwidth"] == 0:
            raise CommsError(f"--comms bandwidth={values['bandwidth']}: bandwidth must be above 0 bytes per second")
    if "queue" in values:
        if "bandwidth" not in values:
            raise CommsError(f"--comms queue={values['queue']}: a queue fills only with bandwidth=B, so it needs it")
        kw["queue"] = _whole("queue", values["queue"], minimum=1)
    if "relay" in values:
        kw["relay"] = _whole("relay", values["relay"])
    return CommsSpec(**kw)


# ------------------------------------------------------------------ where the robots are


class Places:
    """Where each robot is in each round, for the link model: poses (x, y, yaw) per robot
    id, from a recording (``wrap``: a looped replay) or growing with a live run; ``fps``
    rounds per second; ``walls`` a :class:`sim.radio.WallCounter` (or anything with
    ``camera_point(id, pose)`` and ``crossings(a, b)``), needed for ``walls=on`` only.
    Distances are between camera points in space with ``walls`` (robots on two floors are
    that far apart), else between the robots' (x, y) in the plane."""

    def __init__(self, poses: dict, fps: float, walls=None, wrap: bool = False):
        self.poses = poses
        self.fps = float(fps)
        self.walls = walls
        self.wrap = wrap

    def pose(self, robot_id: int, round_: int) -> np.ndarray:
        poses = self.poses[robot_id]
        k = round_ % len(poses) if self.wrap else round_
        return np.asarray(poses[k], dtype=np.float64)

    def point(self, robot_id: int, round_: int) -> np.ndarray:
        pose = self.pose(robot_id, round_)
        if self.walls is not None:
            return self.walls.camera_point(robot_id, pose)
        return np.array([pose[0], pose[1], 0.0])


def robot_id(name: str) -> int:
    return int(name.removeprefix("robot"))


class LinkedBus:
    """The keyframe bus through a link model: what is sent in round t is transmitted when
    the sender's bandwidth allows (at once without ``bandwidth``), judged by range, walls,
    loss and bursts at the transmission round t', and delivered in round t' + 1 + latency
    to the recipients alive then. Same interface as :class:`team.messages.KeyframeBus`."""

    def __init__(self, members, spec: CommsSpec, seed: int, places: Places | None = None):
        if spec.needs_places and places is None:
            raise CommsError("--comms range or walls needs the robots' positions: run from a dataset or live")
        if spec.walls and (places is None or places.walls is None):
            raise CommsError("--comms walls=on needs the campus model to count walls (sim.radio.WallCounter)")
        if spec.bandwidth is not None and places is None:
            raise CommsError("--comms bandwidth needs the run's frames per second: run from a dataset or live")
        self.members = list(members)
        self.spec = spec
        self.places = places
        channel, loss, burst = seeds.child(seed, seeds.LINKS).spawn(3)
        self._channel_rng = np.random.default_rng(channel)
        self._loss_rng = np.random.default_rng(loss)
        self._burst_rng = np.random.default_rng(burst)
        self.sent = 0
        self._root = []                  # per transmission index: the index of its first sending
        self._sender = []                # per transmission index: its sender
        self._have = defaultdict(set)    # root index -> robots that hold that keyframe (relay only)
        self._queues = {m: deque() for m in self.members}
        self._credit = dict.fromkeys(self.members, 0.0)
        self._arrivals = defaultdict(list)   # round -> [(index, recipient, message)]
        self._fates = []                 # (index, recipient, fate, round delivered or -1)
        self._relays = []
        self._bad = {}                   # link (a, b), a < b in member order -> Gilbert-Elliott bad state
        self._pairs = [(a, b) for i, a in enumerate(self.members) for b in self.members[i + 1:]]
        self._walls_cache = {}
        self._points = (None, {})          # (round, {robot id: camera point}) of the last round asked
        self.transmitted = dict.fromkeys(self.members, 0)
        self.bytes_transmitted = dict.fromkeys(self.members, 0)
        self.queue_drops = dict.fromkeys(self.members, 0)
        self.relayed = dict.fromkeys(self.members, 0)

    # -------------------------------------------------------------- sending

    def _recipients(self, message) -> list:
        """Who a transmission is for: its recipients (every member but the sender for a
        broadcast), never the sender, nor, for a relay, the keyframe's first sender."""
        to = message.recipients
        return [m for m in self.members if m != message.sender and m != message.origin and (to is None or m in to)]

    def broadcast(self, message, parent: int | None = None) -> None:
        """Queue ``message`` at its sender; ``parent``: the index of the transmission a relay forwards."""
        check_addressing(self.members, message)
        index = self.sent
        self.sent += 1
        self._sender.append(message.sender)
        if parent is None:
            self._root.append(index)
            if self.spec.relay:
                self._have[index].add(message.sender)
        else:
            self._root.append(self._root[parent])
            self.relayed[message.sender] += 1
        queue = self._queues[message.sender]
        if self.spec.bandwidth is not None and len(queue) >= self.spec.queue:
            old_index, old = queue.popleft()
            self.queue_drops[message.sender] += 1
            for r in self._recipients(old):
                self._fates.append((old_index, r, QUEUED, -1))
        queue.append((index, message))

    def end_round(self, round_: int, alive) -> None:
        """Transmit what the senders' bandwidth allows this round."""
        if self.spec.burst is not None:
            p_gb, p_bg = self.spec.burst
            u = self._burst_rng.random(len(self._pairs))
            for k, pair in enumerate(self._pairs):
                bad = self._bad.get(pair, False)
                self._bad[pair] = (u[k] >= p_bg) if bad else (u[k] < p_gb)
        budget = None if self.spec.bandwidth is None else self.spec.bandwidth / self.places.fps
        for sender in self.members:
            queue = self._queues[sender]
            if sender not in alive:          # a dead robot transmits nothing: its queue is lost
                while queue:
                    index, msg = queue.popleft()
                    for r in self._recipients(msg):
                        self._fates.append((index, r, DEAD, -1))
                self._credit[sender] = 0.0
                continue
            if budget is not None:
                self._credit[sender] += budget
            while queue:
                index, msg = queue[0]
                size = msg.encoded_size()
                if budget is not None:
                    if self._credit[sender] < size:
                        break
                    self._credit[sender] -= size
                queue.popleft()
                self._transmit(index, msg, size, round_)
            if budget is not None and not queue:  # an idle sender saves up no more than a round's budget
                self._credit[sender] = min(self._credit[sender], budget)

    def _point(self, rid: int, round_: int):
        if self._points[0] != round_:
            self._points = (round_, {})
        points = self._points[1]
        if rid not in points:
            points[rid] = self.places.point(rid, round_)
        return points[rid]

    def _walls(self, a: int, b: int, round_: int) -> int:
        key = (round_, min(a, b), max(a, b))
        if key not in self._walls_cache:
            if len(self._walls_cache) > 4096:
                self._walls_cache.clear()
            self._walls_cache[key] = self.places.walls.crossings(self._point(a, round_), self._point(b, round_))
        return self._walls_cache[key]

    def _transmit(self, index: int, message, size: int, round_: int) -> None:
        spec = self.spec
        sender = message.sender
        self.transmitted[sender] += 1
        self.bytes_transmitted[sender] += size
        arrive = round_ + 1 + spec.latency
        for r in self._recipients(message):
            if spec.needs_places:
                a, b = robot_id(sender), robot_id(r)
                distance = math.dist(self._point(a, round_), self._point(b, round_))
                if spec.range is not None and distance > spec.range:
                    self._fates.append((index, r, RANGE, -1))
                    continue
                if spec.walls:
                    p = delivery_probability(distance, self._walls(a, b, round_), spec.wall_db)
                    if self._channel_rng.random() >= p:
                        self._fates.append((index, r, WALLS, -1))
                        continue
            if spec.loss and self._loss_rng.random() < spec.loss:
                self._fates.append((index, r, LOSS, -1))
                continue
            if spec.burst is not None:
                pair = (sender, r) if self.members.index(sender) < self.members.index(r) else (r, sender)
                if self._bad.get(pair, False):
                    self._fates.append((index, r, LOSS, -1))
                    continue
            self._arrivals[arrive].append((index, r, message))

    # -------------------------------------------------------------- receiving

    def deliver(self, round_: int = 0, alive=None) -> dict:
        """The messages arriving in ``round_`` by recipient, in the order transmitted."""
        inboxes = defaultdict(list)
        self._relays = []
        for index, r, msg in self._arrivals.pop(round_, ()):
            if alive is not None and r not in alive:
                self._fates.append((index, r, DEAD, -1))
                continue
            if self.spec.relay:
                holders = self._have[self._root[index]]
                if r in holders:
                    self._fates.append((index, r, DUPLICATE, -1))
                    continue
                holders.add(r)
                if msg.hops < self.spec.relay:
                    relayed = msg.relayed(r, round_)
                    if relayed is not None and self._recipients(relayed):  # someone else to forward it to
                        self._relays.append((r, index, relayed))
            self._fates.append((index, r, DELIVERED, round_))
            inboxes[r].append(msg)
        return inboxes

    def take_relays(self) -> list:
        """(robot, index, relayed message) for each of this round's deliveries that the
        robot forwards: one hop more, to its recipients but the robot and the first sender."""
        out, self._relays = self._relays, []
        return out

    # -------------------------------------------------------------- accounts

    def fate_log(self) -> list:
        """Every delivery's fate so far (index, recipient, fate, round), and ``pending``
        for what is still queued or in flight, in order of index then recipient order."""
        log = list(self._fates)
        for queue in self._queues.values():
            for index, msg in queue:
                log += [(index, r, PENDING, -1) for r in self._recipients(msg)]
        for arrivals in self._arrivals.values():
            log += [(index, r, PENDING, -1) for index, r, _ in arrivals]
        order = {m: k for k, m in enumerate(self.members)}
        return sorted(log, key=lambda f: (f[0], order[f[1]]))

    def summary(self) -> dict:
        """The link model's spec and parameters, and per robot the fates of what it sent
        and of what was sent to it, its transmissions, bytes, queue drops and relays."""
        robots = {m: {"sent": dict.fromkeys(FATES, 0), "received": dict.fromkeys(FATES, 0),
                      "transmitted": self.transmitted[m], "bytes_transmitted": self.bytes_transmitted[m],
                      "queue_drops": self.queue_drops[m], "relayed": self.relayed[m]} for m in self.members}
        totals = dict.fromkeys(FATES, 0)
        for index, recipient, fate, _ in self.fate_log():
            robots[self._sender[index]]["sent"][fate] += 1
            robots[recipient]["received"][fate] += 1
            totals[fate] += 1
        return {"spec": self.spec.text(), "terms": self.spec.to_dict(),
                "path_loss": {**PATH_LOSS, "wall_db": self.spec.wall_db} if self.spec.walls else None,
                "robots": robots, "totals": totals}
