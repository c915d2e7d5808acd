"""An impostor on the keyframe key expression: ``python -m team.net.fuzz``.

It joins a running team as one more zenoh peer (``--connect`` the robots' endpoints),
learns the run id from the key expressions it sees, records some real messages of robot
``--as`` and then publishes, on that robot's keyframe key expression, every kind of bad
message: random bytes, truncated headers, a 10 MB payload, NaN pixels, provenance off the
simplex, forged sender ids, an unknown robot, a wrong shape, replays of the real messages
it recorded, and messages signed without the team key. Without ``--key-file`` it signs
with a key of its own (an outsider); with it, it signs with the team key (to test the
validation behind the authentication). It prints, then writes to ``--out``, how many of
each it sent and the reasons they must be rejected with, by the robot id of the key
expression they went on (every robot but that one receives them):
``{"sent": {category: n}, "expected": {robot id: {reason: n}}}``.
"""

from __future__ import annotations

import argparse
import hashlib
import hmac
import json
import queue
import secrets
import sys
import time

import numpy as np

from common.frames import FRAME_SHAPE
from memory import NOISE_SOURCE
from team.net import wire
from team.net.robot import run_id_of, zenoh_config
from team.team import source_name

FRAME = 60 * 80


def _signed(data: bytes, key: bytes) -> bytes:
    return data + hmac.new(key, data, hashlib.sha256).digest()


def bad_messages(run_id: bytes, as_id: int, other_id: int, sources: tuple, key: bytes, team_key: bool,
                 replays: list, rng: np.random.Generator, n: int = 5) -> list:
    """[(category, key expression's robot, payload, expected reason)]."""
    out = []
    image = rng.random(FRAME, dtype=np.float32).astype("<f4")
    prov = [0.0] * len(sources)
    prov[0] = 1.0

    def kf(sender=as_id, seq=None, provenance=prov, pixels=None, **kw):
        msg = wire.keyframe(run_id, sender, 0, 10 ** 9 + int(rng.integers(10 ** 6)) if seq is None else seq, 5,
                            sources, provenance, (image if pixels is None else pixels).tobytes(), time.time_ns())
        if kw:
            msg = wire.WireMessage(**{**msg.__dict__, **kw})
        return wire.encode(msg, key)

    signed_reason = (lambda reason: reason) if team_key else (lambda reason: "auth")
    for _ in range(n):
        out.append(("random bytes", as_id, rng.bytes(int(rng.integers(1, 30000))), "malformed"))
        whole = kf()
        cut = int(rng.integers(wire._FIXED.size + 8 + wire.MAC_BYTES, len(whole) - 40))   # past the shortest check
        out.append(("truncated header", as_id, _signed(whole[:cut], key) if team_key else whole[:cut],
                    "malformed" if team_key else "auth"))
        out.append(("short message", as_id, whole[:int(rng.integers(0, 80))], "malformed"))
        nan = image.copy()
        nan[rng.integers(FRAME)] = np.nan
        out.append(("NaN pixels", as_id, kf(pixels=nan), signed_reason("pixels")))
        out.append(("pixels above 1", as_id, kf(pixels=image + 1.5), signed_reason("pixels")))
        off = list(prov)
        off[-1] = 0.7
        out.append(("provenance off the simplex", as_id, kf(provenance=off), signed_reason("provenance")))
        neg = [1.5, -0.5] + [0.0] * (len(sources) - 2)
        out.append(("negative provenance", as_id, kf(provenance=neg), signed_reason("provenance")))
        out.append(("forged sender id", as_id, kf(sender=other_id), signed_reason("sender")))
        out.append(("unknown robot", 99, kf(sender=99), signed_reason("sender")))
        out.append(("wrong shape", as_id, kf(shape=FRAME_SHAPE[::-1]), signed_reason("shape")))
        out.append(("without the team key", as_id, wire.encode(wire.keyframe(
            run_id, as_id, 0, 10 ** 9, 5, sources, prov, image.tobytes(), 0), secrets.token_bytes(32)), "auth"))
    out.append(("10 MB payload", as_id, b"\0" * (10 * 1024 * 1024), "size"))
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m team.net.fuzz", description=__doc__.splitlines()[0])
    p.add_argument("--connect", required=True, help="the robots' endpoints, comma-separated")
    p.add_argument("--team", required=True, help="the team's robot ids, e.g. 1,2,3")
    p.add_argument("--as", dest="as_id", type=int, required=True, help="the robot whose key expression it uses")
    p.add_argument("--key-file", default=None, help="sign with the team key (default: an outsider's key)")
    p.add_argument("--replays", type=int, default=5, help="real messages to record and replay (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timeout", type=float, default=120.0)
    p.add_argument("--out", required=True, help="JSON file of what was sent")
    args = p.parse_args(argv)
    import zenoh
    team = tuple(int(t) for t in args.team.split(","))
    sources = tuple(source_name(r) for r in team) + (NOISE_SOURCE,)
    other = next(r for r in team if r != args.as_id)
    key = wire.read_key_file(args.key_file) if args.key_file else secrets.token_bytes(32)
    seen = queue.SimpleQueue()
    session = zenoh.open(zenoh_config([], args.connect.split(",")))
    try:
        sub = session.declare_subscriber(f"{wire.KEY_PREFIX}/**",
                                         lambda s: seen.put((str(s.key_expr), s.payload.to_bytes())))
        run_id, replays = None, []
        deadline = time.monotonic() + args.timeout
        while len(replays) < args.replays:     # learn the run id; record real messages of robot --as
            try:
                k, payload = seen.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                print("fuzz: no traffic from the team: is it running, at --connect?", file=sys.stderr)
                return 2
            parts = k.split("/")
            if len(parts) == 4 and parts[2] in ("keyframe", "marker") and parts[3] == str(args.as_id):
                run_id = bytes.fromhex(parts[1])
                replays.append((parts[2], payload))
        if args.key_file and run_id != run_id_of(key):
            print("fuzz: the team key is not this run's", file=sys.stderr)
            return 2
        sub.undeclare()
        rng = np.random.default_rng(args.seed)
        msgs = bad_messages(run_id, args.as_id, other, sources, key, bool(args.key_file), [], rng)
        publishers = {}

        def put(what, rid, payload):
            ke = wire.key_expr(run_id, what, rid)
            if ke not in publishers:
                publishers[ke] = session.declare_publisher(ke, reliability=zenoh.Reliability.RELIABLE,
                                                           congestion_control=zenoh.CongestionControl.BLOCK)
            publishers[ke].put(payload)

        sent, expected = {}, {}     # expected: per robot id of the key expression, reason -> count
        msgs += [("replay of a real message", args.as_id, payload, "replay", what) for what, payload in replays]
        for category, rid, payload, reason, *what in msgs:
            put(what[0] if what else "keyframe", rid, payload)
            sent[category] = sent.get(category, 0) + 1
            by = expected.setdefault(str(rid), {})
            by[reason] = by.get(reason, 0) + 1
        time.sleep(0.5)    # let zenoh flush the last puts before the session closes (not a synchronisation)
    finally:
        session.close()
    doc = {"team_key": bool(args.key_file), "as": args.as_id, "sent": sent, "expected": expected,
           "total": sum(sent.values())}
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=1)
    print(f"fuzz done: {doc['total']} messages, {'with' if args.key_file else 'without'} the team key: "
          f"{json.dumps(sent)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
