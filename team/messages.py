"""Keyframe messages and the in-process bus that carries them (Algorithm 2's broadcast).

A message is plain data: the keyframe image as little-endian float32 bytes, its
provenance over the team's named sources, the sender and the round. Nothing is pickled,
so a transport between processes (a socket, ROS) can carry the same messages: see
``to_json``/``from_json``.
"""

from __future__ import annotations

import base64
import json
from collections import defaultdict
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KeyframeMessage:
    sender: str                 # source name of the broadcasting robot, e.g. "robot3"
    round: int                  # round in which it was broadcast
    image: bytes                # keyframe, float32 little-endian, 4800 values in [0, 1]
    provenance: tuple           # floats on the simplex, in the order of ``sources``
    sources: tuple              # the team's source names

    @classmethod
    def make(cls, sender: str, round_: int, keyframe: np.ndarray, provenance: np.ndarray, sources) -> "KeyframeMessage":
        return cls(sender, int(round_), np.asarray(keyframe, dtype="<f4").tobytes(),
                   tuple(float(p) for p in provenance), tuple(sources))

    def vector(self) -> np.ndarray:
        return np.frombuffer(self.image, dtype="<f4").astype(np.float32)

    def provenance_vector(self) -> np.ndarray:
        return np.asarray(self.provenance, dtype=np.float64)

    def to_json(self) -> dict:
        return {"sender": self.sender, "round": self.round, "image": base64.b64encode(self.image).decode("ascii"),
                "provenance": list(self.provenance), "sources": list(self.sources)}

    def encoded_size(self) -> int:
        """Bytes of ``json.dumps(self.to_json())``, without encoding the image: base64 of n
        bytes is 4 * ceil(n / 3) characters, none of which JSON escapes."""
        head = json.dumps({**self.to_json_without_image(), "image": ""})
        return len(head.encode()) + 4 * ((len(self.image) + 2) // 3)

    def to_json_without_image(self) -> dict:
        return {"sender": self.sender, "round": self.round, "provenance": list(self.provenance),
                "sources": list(self.sources)}

    @classmethod
    def from_json(cls, d: dict) -> "KeyframeMessage":
        return cls(str(d["sender"]), int(d["round"]), base64.b64decode(d["image"]),
                   tuple(float(p) for p in d["provenance"]), tuple(d["sources"]))


class KeyframeBus:
    """Synchronous broadcast: what is sent in round t is delivered in round t + 1."""

    def __init__(self, members):
        self.members = list(members)
        self._pending = []
        self.sent = 0

    def broadcast(self, message: KeyframeMessage) -> None:
        if message.sender not in self.members:
            raise ValueError(f"unknown sender {message.sender!r}")
        self._pending.append(message)
        self.sent += 1

    def deliver(self) -> dict:
        """Messages of the previous round by recipient: every member but the sender,
        in the order they were sent."""
        inboxes = defaultdict(list)
        for msg in self._pending:
            for member in self.members:
                if member != msg.sender:
                    inboxes[member].append(msg)
        self._pending = []
        return inboxes
